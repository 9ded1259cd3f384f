//! The null-space optimisation trajectory of the paper's Fig. 9.

use std::ops::Range;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::figure::{Chart, DrawResult, Key, Shape, equal_aspect, font, legend, mesh, padded_range, palette};

/// Fig. 9 data, one entry per step.
#[derive(Debug, Clone, Default)]
pub(crate) struct Trajectory {
    /// TCP x (m).
    pub(crate) x_m: Vec<f64>,
    /// Kx by the paper's pseudo-inverse congruence (N/m).
    pub(crate) kx_pinv: Vec<f64>,
    /// Kx by series compliance from the same K_j (N/m).
    pub(crate) kx_series: Vec<f64>,
    /// (q₁, q₂) (rad).
    pub(crate) q: Vec<(f64, f64)>,
    /// The arm (joint points and TCP, xy in m) at a few steps: (step, chain).
    pub(crate) arms: Vec<(usize, Vec<(f64, f64)>)>,
    /// TCP path (xy, m).
    pub(crate) tcp_path: Vec<(f64, f64)>,
    /// x₀ and x_d (m).
    pub(crate) x_start_m: f64,
    /// Target x_d (m).
    pub(crate) x_target_m: f64,
    /// kxd (N/m).
    pub(crate) kxd: f64,
    /// Our convergence steps.
    pub(crate) stiffness_reached_at: Option<usize>,
    /// Our convergence steps.
    pub(crate) position_reached_at: Option<usize>,
    /// The paper's reported steps (stiffness, position).
    pub(crate) paper_steps: (usize, usize),
    /// Isolines of u in the joint-space window.
    pub(crate) isolines: Vec<[(f64, f64); 2]>,
    /// Joint-space window (q₁, q₂).
    pub(crate) window: (Range<f64>, Range<f64>),
}

fn step_markers<DB: DrawingBackend>(
    chart: &mut Chart<'_, '_, DB>,
    ours: Option<usize>,
    paper: usize,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let y = chart.y_range();
    let vline = |s: usize| vec![(s as f64, y.start), (s as f64, y.end)];
    if let Some(s) = ours {
        chart.draw_series(std::iter::once(PathElement::new(
            vline(s),
            palette::OPTIMUM.stroke_width(2),
        )))?;
        chart.draw_series(std::iter::once(Text::new(
            format!("step {s}"),
            (s as f64, y.end),
            font(13),
        )))?;
    }
    chart.draw_series(DashedLineSeries::new(
        vline(paper),
        6,
        4,
        palette::LINK.stroke_width(1),
    ))?;
    Ok(())
}

/// Draws the four panels: TCP motion, position, stiffness, configuration-space path.
pub(crate) fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, t: &Trajectory) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let (top, body) = root.split_vertically(64);
    legend(
        &top,
        &[
            (
                Key::Line(palette::PREDICTED, 2),
                "kx, pseudo-inverse congruence (paper, eq. 17)".to_string(),
            ),
            (
                Key::Line(palette::SECONDARY, 2),
                "kx, series compliance".to_string(),
            ),
            (Key::Line(palette::TRUTH, 1), "target x_d, kxd".to_string()),
            (Key::Line(palette::OPTIMUM, 2), "reached (ours)".to_string()),
            (
                Key::Light(palette::LINK),
                format!("paper: steps {} and {}", t.paper_steps.0, t.paper_steps.1),
            ),
        ],
    )?;
    let areas = body.split_evenly((2, 2));
    let n = t.x_m.len().max(2) as f64;

    // (a) TCP motion.
    let (w, h) = areas[0].dim_in_pixel();
    let xs = t
        .arms
        .iter()
        .flat_map(|(_, c)| c.iter().map(|p| p.0))
        .chain([t.x_start_m, t.x_target_m]);
    let ys = t.arms.iter().flat_map(|(_, c)| c.iter().map(|p| p.1));
    let (xr, yr) = equal_aspect(
        padded_range(xs, 0.1),
        padded_range(ys, 0.1),
        (w.saturating_sub(80), h.saturating_sub(80)),
    );
    let mut chart = ChartBuilder::on(&areas[0])
        .caption("(a) TCP motion", font(17))
        .margin(8)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(xr, yr.clone())?;
    mesh(&mut chart, "x (m)", "y (m)", true)?;
    for x in [t.x_start_m, t.x_target_m] {
        chart.draw_series(DashedLineSeries::new(
            vec![(x, yr.start), (x, yr.end)],
            6,
            4,
            palette::TRUTH.stroke_width(1),
        ))?;
    }
    let count = t.arms.len().max(1) as f64;
    for (k, (_, chain)) in t.arms.iter().enumerate() {
        let shade = 0.25 + 0.75 * k as f64 / count;
        chart.draw_series(std::iter::once(PathElement::new(
            chain.clone(),
            palette::LINK.mix(shade).stroke_width(2),
        )))?;
    }
    chart.draw_series(std::iter::once(PathElement::new(
        t.tcp_path.clone(),
        palette::PREDICTED.stroke_width(2),
    )))?;
    for (label, x) in [("x₀", t.x_start_m), ("x_d", t.x_target_m)] {
        chart.draw_series(std::iter::once(Text::new(label, (x, yr.end), font(13))))?;
    }

    // (b) position against step.
    let yr = padded_range(t.x_m.iter().copied().chain([t.x_target_m]), 0.08);
    let mut chart = ChartBuilder::on(&areas[1])
        .caption("(b) TCP position", font(17))
        .margin(8)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..n - 1.0, yr)?;
    mesh(&mut chart, "step", "x (m)", true)?;
    chart.draw_series(LineSeries::new(
        [(0.0, t.x_target_m), (n - 1.0, t.x_target_m)],
        palette::TRUTH.stroke_width(1),
    ))?;
    chart.draw_series(LineSeries::new(
        t.x_m.iter().enumerate().map(|(i, x)| (i as f64, *x)),
        palette::MEASURED.stroke_width(2),
    ))?;
    step_markers(&mut chart, t.position_reached_at, t.paper_steps.1)?;

    // (c) stiffness against step.
    let yr = padded_range(
        t.kx_pinv.iter().chain(&t.kx_series).copied().chain([t.kxd, 0.0]),
        0.08,
    );
    let mut chart = ChartBuilder::on(&areas[2])
        .caption("(c) TCP stiffness", font(17))
        .margin(8)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..n - 1.0, yr)?;
    mesh(&mut chart, "step", "kx (N/m)", true)?;
    chart.draw_series(LineSeries::new(
        [(0.0, t.kxd), (n - 1.0, t.kxd)],
        palette::TRUTH.stroke_width(1),
    ))?;
    chart.draw_series(LineSeries::new(
        t.kx_pinv.iter().enumerate().map(|(i, k)| (i as f64, *k)),
        palette::PREDICTED.stroke_width(2),
    ))?;
    chart.draw_series(LineSeries::new(
        t.kx_series.iter().enumerate().map(|(i, k)| (i as f64, *k)),
        palette::SECONDARY.stroke_width(2),
    ))?;
    step_markers(&mut chart, t.stiffness_reached_at, t.paper_steps.0)?;

    // (d) path in configuration space over the isolines of u.
    let (q1, q2) = t.window.clone();
    let mut chart = ChartBuilder::on(&areas[3])
        .caption("(d) path in joint space over isolines of u", font(17))
        .margin(8)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(q1, q2)?;
    mesh(&mut chart, "q₁ (rad)", "q₂ (rad)", false)?;
    chart.draw_series(
        t.isolines
            .iter()
            .map(|s| PathElement::new(s.to_vec(), palette::SECONDARY.mix(0.8).stroke_width(1))),
    )?;
    chart.draw_series(std::iter::once(PathElement::new(
        t.q.clone(),
        palette::PREDICTED.stroke_width(2),
    )))?;
    if let (Some(a), Some(b)) = (t.q.first(), t.q.last()) {
        crate::figure::markers(&mut chart, &[*a], Shape::Circle, palette::MEASURED, 5)?;
        crate::figure::markers(&mut chart, &[*b], Shape::Triangle, palette::OPTIMUM, 7)?;
        chart.draw_series(std::iter::once(
            EmptyElement::at(*a) + Text::new("start", (8, 4), font(13)),
        ))?;
        chart.draw_series(std::iter::once(
            EmptyElement::at(*b) + Text::new("end", (8, 4), font(13)),
        ))?;
    }
    Ok(())
}
