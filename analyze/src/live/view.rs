//! What the operator sees: the terminal UI (ratatui) and the plain lines written when stdout is not
//! a terminal.

use std::io::Write;
use std::time::Duration;

use nalgebra::DMatrix;
use ratatui::DefaultTerminal;
use ratatui::Frame;
use ratatui::crossterm::event::{self, Event, KeyCode, KeyEventKind, KeyModifiers};
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Style, Stylize};
use ratatui::symbols::Marker;
use ratatui::text::Line as TextLine;
use ratatui::widgets::canvas::{Canvas, Line};
use ratatui::widgets::{Axis, Block, Cell, Chart, Dataset, GraphType, Paragraph, Row, Table, Wrap};

use super::inputs::StreamHealth;
use super::session::{LiveEvent, LiveIdentification, LivePosture, Progress, Session, relative_half_width};
use crate::error::Result;

/// Everything one screen shows.
pub struct View<'a> {
    /// The rig.
    pub rig: &'a str,
    /// The analysis.
    pub session: &'a Session,
    /// The streams.
    pub health: &'a [StreamHealth],
    /// The latest warnings, oldest first.
    pub warnings: &'a [String],
    /// The rig's publishers are gone.
    pub trial_over: bool,
}

/// The terminal, in the alternate screen while the view runs.
pub struct Screen {
    terminal: DefaultTerminal,
}

impl Screen {
    /// Takes over the terminal (restored on drop, and on a panic by ratatui's hook).
    pub fn open() -> Result<Self> {
        Ok(Self {
            terminal: ratatui::try_init()?,
        })
    }

    /// Draws one frame.
    pub fn draw(&mut self, view: &View<'_>) -> Result<()> {
        self.terminal.draw(|frame| draw(frame, view))?;
        Ok(())
    }

    /// Whether the operator pressed `q`, Esc or Ctrl-C (the terminal is raw: no signal comes).
    pub fn quit_requested(&mut self) -> Result<bool> {
        while event::poll(Duration::ZERO)? {
            if let Event::Key(key) = event::read()?
                && key.kind == KeyEventKind::Press
                && (matches!(key.code, KeyCode::Char('q') | KeyCode::Esc)
                    || (key.code == KeyCode::Char('c') && key.modifiers.contains(KeyModifiers::CONTROL)))
            {
                return Ok(true);
            }
        }
        Ok(false)
    }
}

impl Drop for Screen {
    fn drop(&mut self) {
        ratatui::restore();
    }
}

fn diagonal(kx: &DMatrix<f64>) -> String {
    (0..kx.nrows().min(kx.ncols()))
        .map(|i| format!("{:.0}", kx[(i, i)]))
        .collect::<Vec<_>>()
        .join(" / ")
}

fn step_text(p: &Progress) -> String {
    match (p.step.posture, p.step.label.as_str()) {
        (_, "") => "waiting for the rig".into(),
        (_, "move") => "moving to the next posture".into(),
        (Some(i), "zero") => format!("posture {i}: zero load"),
        (Some(i), label) => format!("posture {i}: load {label}"),
        (None, label) => label.to_string(),
    }
}

/// Draws the whole screen.
pub fn draw(frame: &mut Frame<'_>, view: &View<'_>) {
    let [top, middle, traces, bottom] = Layout::vertical([
        Constraint::Length(4),
        Constraint::Min(8),
        Constraint::Length(10),
        Constraint::Length(9),
    ])
    .areas(frame.area());
    let progress = view.session.progress();
    let mut status = vec![
        format!("rig {} · robot {} · ", view.rig, view.session.robot().name).into(),
        step_text(&progress).bold(),
    ];
    if view.trial_over {
        status.push(" · trial over (q quits)".yellow());
    }
    let missing = if progress.missing.is_empty() {
        "nothing missing".to_string()
    } else {
        progress.missing.join("; ")
    };
    frame.render_widget(
        Paragraph::new(vec![TextLine::from(status), TextLine::from(missing)])
            .block(Block::bordered().title(" nullstiff live ")),
        top,
    );
    let [table, ellipse] = Layout::horizontal([Constraint::Min(40), Constraint::Length(34)]).areas(middle);
    draw_postures(frame, table, view);
    draw_ellipse(frame, ellipse, view);
    draw_traces(frame, traces, view.session);
    let [health, notes] =
        Layout::horizontal([Constraint::Percentage(50), Constraint::Percentage(50)]).areas(bottom);
    draw_health(frame, health, view.health);
    let mut lines: Vec<TextLine<'_>> = Vec::new();
    if let Some(id) = view.session.identification() {
        lines.push(TextLine::from(identification_text(id)));
    }
    lines.extend(
        view.warnings
            .iter()
            .rev()
            .map(|w| TextLine::from(w.as_str()).yellow()),
    );
    frame.render_widget(
        Paragraph::new(lines)
            .wrap(Wrap { trim: true })
            .block(Block::bordered().title(" model · warnings ")),
        notes,
    );
}

fn predicted_error(id: Option<&LiveIdentification>, index: usize) -> Option<f64> {
    id?.comparison
        .postures
        .iter()
        .find(|p| p.fit.index == index)
        .map(|p| p.error_rel)
}

fn draw_postures(frame: &mut Frame<'_>, area: Rect, view: &View<'_>) {
    let id = view.session.identification();
    let rows: Vec<Row<'_>> = view
        .session
        .postures()
        .iter()
        .map(|p: &LivePosture| {
            let loop_max = p
                .fit
                .hysteresis
                .iter()
                .map(|h| h.loop_fraction)
                .fold(0.0, f64::max);
            Row::new(vec![
                Cell::from(p.fit.index.to_string()),
                Cell::from(diagonal(&p.fit.kx)),
                Cell::from(format!("±{:.2} %", 100.0 * relative_half_width(&p.fit))),
                Cell::from(format!("{:.5}", p.fit.r2)),
                Cell::from(format!("{:.1} %", 100.0 * loop_max)),
                Cell::from(
                    predicted_error(id, p.fit.index).map_or("—".into(), |e| format!("{:.2} %", 100.0 * e)),
                ),
                Cell::from(p.posture_warnings.len().to_string()),
            ])
            .style(if p.posture_warnings.is_empty() {
                Style::default()
            } else {
                Style::default().fg(Color::Yellow)
            })
        })
        .collect();
    let header = Row::new([
        "posture",
        "Kx diag [N/m]",
        "95 % CI",
        "R²",
        "loop",
        "vs model",
        "warn",
    ])
    .bold();
    let widths = [
        Constraint::Length(7),
        Constraint::Min(14),
        Constraint::Length(9),
        Constraint::Length(8),
        Constraint::Length(7),
        Constraint::Length(9),
        Constraint::Length(4),
    ];
    frame.render_widget(
        Table::new(rows, widths)
            .header(header)
            .block(Block::bordered().title(" postures ")),
        area,
    );
}

/// The stiffness ellipse: the force per unit displacement Kx·u over unit directions u (kN/m).
fn ellipse_points(kx: &DMatrix<f64>) -> Vec<(f64, f64)> {
    if kx.nrows() < 2 || kx.ncols() < 2 {
        return Vec::new();
    }
    (0..=72)
        .map(|k| {
            let a = f64::from(k) * std::f64::consts::TAU / 72.0;
            let (c, s) = (a.cos(), a.sin());
            (
                (kx[(0, 0)] * c + kx[(0, 1)] * s) * 1e-3,
                (kx[(1, 0)] * c + kx[(1, 1)] * s) * 1e-3,
            )
        })
        .collect()
}

fn draw_ellipse(frame: &mut Frame<'_>, area: Rect, view: &View<'_>) {
    let last = view.session.postures().last();
    let measured = last.map(|p| ellipse_points(&p.fit.kx)).unwrap_or_default();
    let predicted = last
        .and_then(|p| {
            view.session
                .identification()?
                .comparison
                .postures
                .iter()
                .find(|c| c.fit.index == p.fit.index)
                .map(|c| ellipse_points(&c.kx_predicted))
        })
        .unwrap_or_default();
    let extent = measured
        .iter()
        .chain(&predicted)
        .map(|(x, y)| x.abs().max(y.abs()))
        .fold(1e-9, f64::max)
        * 1.1;
    let title = match last {
        Some(p) => format!(" Kx, posture {} (kN/m) ", p.fit.index),
        None => " Kx (kN/m) ".into(),
    };
    let canvas = Canvas::default()
        .block(Block::bordered().title(title))
        .marker(Marker::Braille)
        .x_bounds([-extent, extent])
        .y_bounds([-extent, extent])
        .paint(move |ctx| {
            for (points, color) in [(&predicted, Color::Yellow), (&measured, Color::Cyan)] {
                for w in points.windows(2) {
                    ctx.draw(&Line::new(w[0].0, w[0].1, w[1].0, w[1].1, color));
                }
            }
            ctx.print(-extent, extent, "measured".cyan());
            ctx.print(-extent, -extent, "model".yellow());
        });
    frame.render_widget(canvas, area);
}

fn bounds(points: &[(f64, f64)]) -> ([f64; 2], [f64; 2]) {
    let (mut x, mut y) = (
        [f64::INFINITY, f64::NEG_INFINITY],
        [f64::INFINITY, f64::NEG_INFINITY],
    );
    for &(a, b) in points {
        x = [x[0].min(a), x[1].max(a)];
        y = [y[0].min(b), y[1].max(b)];
    }
    if !x[0].is_finite() {
        return ([0.0, 1.0], [0.0, 1.0]);
    }
    let pad = ((y[1] - y[0]) * 0.05).max(1e-9);
    ([x[0], x[1].max(x[0] + 1e-3)], [y[0] - pad, y[1] + pad])
}

fn trace_chart<'a>(title: &'a str, unit: &'a str, points: &'a [(f64, f64)], color: Color) -> Chart<'a> {
    let (x, y) = bounds(points);
    Chart::new(vec![
        Dataset::default()
            .marker(Marker::Braille)
            .graph_type(GraphType::Line)
            .style(Style::default().fg(color))
            .data(points),
    ])
    .block(Block::bordered().title(title))
    .x_axis(
        Axis::default()
            .bounds(x)
            .labels([format!("{:.1} s", x[0]), format!("{:.1} s", x[1])]),
    )
    .y_axis(
        Axis::default()
            .bounds(y)
            .labels([format!("{:.1} {unit}", y[0]), format!("{:.1} {unit}", y[1])]),
    )
}

fn draw_traces(frame: &mut Frame<'_>, area: Rect, session: &Session) {
    let traces = session.traces();
    let force: Vec<(f64, f64)> = traces.force.iter().copied().collect();
    let displacement: Vec<(f64, f64)> = traces.displacement.iter().copied().collect();
    let [left, right] =
        Layout::horizontal([Constraint::Percentage(50), Constraint::Percentage(50)]).areas(area);
    frame.render_widget(
        trace_chart(" |F| of the current load ", "N", &force, Color::Green),
        left,
    );
    frame.render_widget(
        trace_chart(
            " displacement along the load ",
            "µm",
            &displacement,
            Color::Magenta,
        ),
        right,
    );
}

fn draw_health(frame: &mut Frame<'_>, area: Rect, health: &[StreamHealth]) {
    let rows: Vec<Row<'_>> = health
        .iter()
        .map(|h| {
            let silent = h.silent_s.is_some_and(|s| s > 0.5) && h.publishers > 0;
            Row::new(vec![
                h.role.to_string(),
                format!("{:.0} Hz", h.rate_hz),
                h.received.to_string(),
                h.gaps.to_string(),
                h.flagged.to_string(),
                h.publishers.to_string(),
            ])
            .style(if h.gaps > 0 || h.flagged > 0 || silent {
                Style::default().fg(Color::Red)
            } else {
                Style::default()
            })
        })
        .collect();
    let widths = [
        Constraint::Min(16),
        Constraint::Length(8),
        Constraint::Length(9),
        Constraint::Length(6),
        Constraint::Length(7),
        Constraint::Length(4),
    ];
    frame.render_widget(
        Table::new(rows, widths)
            .header(Row::new(["stream", "rate", "samples", "gaps", "flagged", "pub"]).bold())
            .block(Block::bordered().title(" streams ")),
        area,
    );
}

fn identification_text(id: &LiveIdentification) -> String {
    let js = &id.comparison.joint_stiffness;
    let values: Vec<String> = js
        .values
        .iter()
        .map(|v| v.map_or("rigid".into(), |k| format!("{k:.0}")))
        .collect();
    let mut text = format!(
        "after {} postures: joint stiffness [{}] N·m/rad ({:?}",
        id.postures,
        values.join(", "),
        js.source
    );
    if let Some(i) = &js.identifiability {
        text.push_str(&format!(", {i}"));
    }
    text.push(')');
    if let Some(o) = &id.comparison.optimum
        && let Some(best) = o.optima.first()
    {
        text.push_str(&format!(
            "; optimum ({}) at self-motion {}",
            best.criterion,
            best.self_motion_coordinate
                .map_or("—".into(), |s| format!("{s:.3} rad"))
        ));
    }
    if !id.upcoming.is_empty() {
        let along: Vec<String> = id
            .upcoming
            .iter()
            .map(|u| {
                format!(
                    "{}: {}",
                    u.self_motion_coordinate.map_or("—".into(), |s| format!("{s:.2}")),
                    diagonal(&u.kx_predicted)
                )
            })
            .collect();
        text.push_str(&format!(
            "; predicted Kx diag along the self-motion: {}",
            along.join(", ")
        ));
    }
    text
}

/// The plain lines: step changes, fits, warnings and identification as they happen.
#[derive(Debug, Default)]
pub struct Lines {
    last_step: String,
}

impl Lines {
    /// A line when the running step changes.
    pub fn progress(&mut self, p: &Progress, out: &mut dyn Write) -> Result<()> {
        let text = step_text(p);
        if text != self.last_step {
            let missing = if p.missing.is_empty() {
                String::new()
            } else {
                format!(" ({})", p.missing.join("; "))
            };
            writeln!(out, "{text}{missing}")?;
            self.last_step = text;
        }
        Ok(())
    }

    /// One event as lines.
    pub fn event(&mut self, event: &LiveEvent, out: &mut dyn Write) -> Result<()> {
        match event {
            LiveEvent::PostureFitted(p) => {
                writeln!(
                    out,
                    "posture {} fitted ({}, {:.0} ms after its last zero plateau arrived): Kx diag {} N/m, \
                     95 % CI ±{:.2} %, R² {:.5}, {} samples",
                    p.fit.index,
                    p.segmentation,
                    p.latency_ms,
                    diagonal(&p.fit.kx),
                    100.0 * relative_half_width(&p.fit),
                    p.fit.r2,
                    p.fit.samples
                )?;
                for h in &p.fit.hysteresis {
                    writeln!(
                        out,
                        "  hysteresis {}: loop {:.1} µm ({:.1} %), {}",
                        h.label,
                        h.loop_width_m * 1e6,
                        h.loop_fraction * 100.0,
                        h.cause
                    )?;
                }
            }
            LiveEvent::IdentificationUpdated(id) => writeln!(out, "model: {}", identification_text(id))?,
            LiveEvent::LoadDone {
                posture,
                label,
                hold_s,
            } => writeln!(out, "posture {posture} {label}: held {hold_s:.1} s, released")?,
            LiveEvent::OptimumVerified(v) => writeln!(out, "optimum: {}", verified_text(v))?,
            LiveEvent::Warning { message, .. } => writeln!(out, "warning: {message}")?,
        }
        Ok(())
    }

    /// The closing lines.
    pub fn summary(&mut self, session: &Session, health: &[StreamHealth], out: &mut dyn Write) -> Result<()> {
        writeln!(out, "{} postures fitted", session.postures().len())?;
        for h in health.iter().filter(|h| h.received > 0) {
            writeln!(
                out,
                "  {}: {} samples, {} gaps, {} flagged, {} out of order",
                h.role, h.received, h.gaps, h.flagged, h.out_of_order
            )?;
        }
        Ok(())
    }
}

/// The optimum measured against its prediction, in a line.
pub fn verified_text(v: &nullstiff_schemas::results::VerifiedOptimum) -> String {
    format!(
        "Kx measured diag {} N/m, predicted {} N/m: {:.2} % apart ({} the 95 % intervals), {:.1} % from Kxd",
        diagonal(&v.kx_measured),
        diagonal(&v.kx_predicted),
        100.0 * v.error_rel,
        if v.prediction_within_interval {
            "within"
        } else {
            "outside"
        },
        100.0 * v.kxd_error_rel
    )
}
