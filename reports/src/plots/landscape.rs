//! Cost landscapes: the criterion along the self-motion curve, and for 2-DOF robots the fields over joint
//! space (the paper's Fig. 8a potential with stream lines of −∇u, Fig. 8b stiffness maps).

use std::f64::consts::PI;
use std::ops::Range;

use nalgebra::{DMatrix, DVector};
use nullstiff_model::{Robot, offdiag_cost_gradient};
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::figure::{
    DrawResult, Key, Shape, font, legend, markers, mesh, note, padded_range, palette, panels, viridis,
};

/// The criterion along the traced self-motion curve.
#[derive(Debug, Clone, Default)]
pub(crate) struct CostCurve {
    /// Criterion name.
    pub(crate) criterion: String,
    /// y-axis label with unit.
    pub(crate) y_desc: String,
    /// (arc length rad, value).
    pub(crate) curve: Vec<(f64, f64)>,
    /// Measured postures placed on the curve: (label, arc, value).
    pub(crate) postures: Vec<(String, f64, f64)>,
    /// The optimum: (arc, value).
    pub(crate) optimum: Option<(f64, f64)>,
}

/// Draws one panel per criterion.
pub(crate) fn draw_curves<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    curves: &[CostCurve],
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let (top, body) = root.split_vertically(40);
    legend(
        &top,
        &[
            (
                Key::Line(palette::LINK, 2),
                "criterion along the self-motion".to_string(),
            ),
            (
                Key::Marker(palette::MEASURED, Shape::Circle),
                "measured postures".to_string(),
            ),
            (
                Key::Marker(palette::OPTIMUM, Shape::Triangle),
                "optimum".to_string(),
            ),
        ],
    )?;
    let areas = panels(&body, curves.len(), 2);
    for (c, area) in curves.iter().zip(&areas) {
        let xr = padded_range(c.curve.iter().map(|p| p.0), 0.02);
        let yr = padded_range(c.curve.iter().map(|p| p.1).chain([0.0]), 0.08);
        let mut chart = ChartBuilder::on(area)
            .caption(format!("criterion: {}", c.criterion), font(17))
            .margin(8)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(xr, yr)?;
        mesh(
            &mut chart,
            "arc length along the self-motion from posture 0 (rad)",
            &c.y_desc,
            true,
        )?;
        if c.curve.is_empty() {
            note(area, "no traced curve")?;
            continue;
        }
        chart.draw_series(LineSeries::new(
            c.curve.iter().copied(),
            palette::LINK.stroke_width(2),
        ))?;
        let pts: Vec<(f64, f64)> = c.postures.iter().map(|p| (p.1, p.2)).collect();
        markers(&mut chart, &pts, Shape::Circle, palette::MEASURED, 6)?;
        for (label, x, y) in &c.postures {
            chart.draw_series(std::iter::once(
                EmptyElement::at((*x, *y)) + Text::new(label.clone(), (6, -18), font(13)),
            ))?;
        }
        if let Some(o) = c.optimum {
            markers(&mut chart, &[o], Shape::Triangle, palette::OPTIMUM, 8)?;
        }
    }
    Ok(())
}

/// A scalar field on an `n × n` grid of cell centres over a joint-space window.
#[derive(Debug, Clone)]
pub(crate) struct Field {
    /// Panel title.
    pub(crate) title: String,
    /// Values, index `i * n + j` for q₁ cell i and q₂ cell j; NaN where undefined (singular).
    pub(crate) values: Vec<f64>,
    /// Cells per axis.
    pub(crate) n: usize,
    /// q₁ window (rad).
    pub(crate) q1: Range<f64>,
    /// q₂ window (rad).
    pub(crate) q2: Range<f64>,
}

impl Field {
    /// Evaluates `f(q)` at the cell centres; errors become NaN (singular postures).
    pub(crate) fn sample(
        title: String,
        robot: &Robot,
        n: usize,
        q1: Range<f64>,
        q2: Range<f64>,
        f: impl Fn(&DMatrix<f64>) -> Option<f64>,
    ) -> Self {
        let mut values = Vec::with_capacity(n * n);
        for i in 0..n {
            for j in 0..n {
                let q = DVector::from_vec(vec![cell(&q1, n, i), cell(&q2, n, j)]);
                let v = robot
                    .kinematics(&q)
                    .ok()
                    .and_then(|s| f(&s.jacobian()))
                    .unwrap_or(f64::NAN);
                values.push(v);
            }
        }
        Self {
            title,
            values,
            n,
            q1,
            q2,
        }
    }

    fn finite(&self) -> impl Iterator<Item = f64> + '_ {
        self.values.iter().copied().filter(|v| v.is_finite())
    }

    /// Isolines at `levels` by marching squares over the cell centres.
    pub(crate) fn isolines(&self, levels: &[f64]) -> Vec<[(f64, f64); 2]> {
        let n = self.n;
        let at = |i: usize, j: usize| self.values[i * n + j];
        let mut segments = Vec::new();
        for i in 0..n.saturating_sub(1) {
            for j in 0..n.saturating_sub(1) {
                let corners = [(i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)];
                let v = corners.map(|(a, b)| at(a, b));
                if v.iter().any(|x| !x.is_finite()) {
                    continue;
                }
                let p = corners.map(|(a, b)| (cell(&self.q1, n, a), cell(&self.q2, n, b)));
                for &level in levels {
                    let mut hits = Vec::with_capacity(4);
                    for e in 0..4 {
                        let (a, b) = (e, (e + 1) % 4);
                        if (v[a] < level) != (v[b] < level) {
                            let t = (level - v[a]) / (v[b] - v[a]);
                            hits.push((p[a].0 + t * (p[b].0 - p[a].0), p[a].1 + t * (p[b].1 - p[a].1)));
                        }
                    }
                    for pair in hits.chunks_exact(2) {
                        segments.push([pair[0], pair[1]]);
                    }
                }
            }
        }
        segments
    }
}

fn cell(r: &Range<f64>, n: usize, i: usize) -> f64 {
    r.start + (i as f64 + 0.5) * (r.end - r.start) / n as f64
}

/// Stream lines of −∇u(q) with u the off-diagonal cost, seeded on a grid, integrated with unit-speed
/// midpoint steps; each stops at the window's edge, where the gradient vanishes, or where the flow turns
/// back (u has a kink on its zero set, where it would otherwise zig-zag).
pub(crate) fn stream_lines(
    robot: &Robot,
    kxd: &DMatrix<f64>,
    window: Range<f64>,
    seeds: usize,
) -> Vec<Vec<(f64, f64)>> {
    let dir = |q: (f64, f64)| -> Option<(f64, f64)> {
        let state = robot.kinematics(&DVector::from_vec(vec![q.0, q.1])).ok()?;
        let (_, g) = offdiag_cost_gradient(&state, kxd).ok()?;
        let norm = g.norm();
        (norm > 1e-12).then(|| (-g[0] / norm, -g[1] / norm))
    };
    let h = (window.end - window.start) / 120.0;
    let inside = |q: (f64, f64)| window.contains(&q.0) && window.contains(&q.1);
    let mut lines = Vec::new();
    for a in 0..seeds {
        for b in 0..seeds {
            let mut q = (cell(&window, seeds, a), cell(&window, seeds, b));
            let mut line = vec![q];
            let mut previous: Option<(f64, f64)> = None;
            for _ in 0..40 {
                let Some(d1) = dir(q) else { break };
                let mid = (q.0 + 0.5 * h * d1.0, q.1 + 0.5 * h * d1.1);
                let Some(d2) = dir(mid) else { break };
                if previous.is_some_and(|p| p.0 * d2.0 + p.1 * d2.1 < 0.0) {
                    break;
                }
                q = (q.0 + h * d2.0, q.1 + h * d2.1);
                if !inside(q) {
                    break;
                }
                line.push(q);
                previous = Some(d2);
            }
            if line.len() > 3 {
                lines.push(line);
            }
        }
    }
    lines
}

/// A set of heat-map panels sharing one colour scale, with optional stream lines and marked points.
#[derive(Debug, Clone)]
pub(crate) struct FieldFigure {
    /// Panels.
    pub(crate) fields: Vec<Field>,
    /// Colour-bar label with unit.
    pub(crate) colour_desc: String,
    /// Stream lines (drawn on every panel).
    pub(crate) stream_lines: Vec<Vec<(f64, f64)>>,
    /// Points to mark: (label, q₁, q₂).
    pub(crate) points: Vec<(String, f64, f64)>,
    /// Extra legend text (e.g. what grey means).
    pub(crate) legend_note: String,
}

/// Draws heat maps with a shared colour bar.
pub(crate) fn draw_fields<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, d: &FieldFigure) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let (top, body) = root.split_vertically(40);
    let mut keys = Vec::new();
    if !d.stream_lines.is_empty() {
        keys.push((
            Key::Line(palette::LINK, 1),
            "stream lines of −∇u (white on the map; arrow: flow direction)".to_string(),
        ));
    }
    if !d.points.is_empty() {
        keys.push((
            Key::Marker(palette::OPTIMUM, Shape::Circle),
            "postures".to_string(),
        ));
    }
    keys.push((
        Key::Marker(RGBColor(0xBB, 0xBB, 0xBB), Shape::Square),
        d.legend_note.clone(),
    ));
    legend(&top, &keys)?;
    let (w, _) = body.dim_in_pixel();
    let (maps, bar) = body.split_horizontally(w.saturating_sub(130));
    let range = padded_range(d.fields.iter().flat_map(Field::finite), 0.0);
    let t = |v: f64| (v - range.start) / (range.end - range.start);
    let areas = panels(&maps, d.fields.len(), d.fields.len());
    for (f, area) in d.fields.iter().zip(&areas) {
        let (aw, ah) = area.dim_in_pixel();
        // Square panels: both axes are joint angles in rad.
        let side = aw.min(ah);
        let area = area.margin(0, ah.saturating_sub(side), 0, aw.saturating_sub(side));
        let mut chart = ChartBuilder::on(&area)
            .caption(f.title.clone(), font(17))
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(f.q1.clone(), f.q2.clone())?;
        let (dq1, dq2) = (
            (f.q1.end - f.q1.start) / f.n as f64,
            (f.q2.end - f.q2.start) / f.n as f64,
        );
        // Runs of equal colour along q₂ become one rectangle: the SVG of a flat map (series compliance)
        // shrinks from n² elements to about n.
        let mut cells = Vec::new();
        for i in 0..f.n {
            let x = f.q1.start + i as f64 * dq1;
            let mut j = 0;
            while j < f.n {
                let colour = viridis(t(f.values[i * f.n + j]));
                let start = j;
                while j < f.n && viridis(t(f.values[i * f.n + j])) == colour {
                    j += 1;
                }
                let (y0, y1) = (f.q2.start + start as f64 * dq2, f.q2.start + j as f64 * dq2);
                cells.push(Rectangle::new([(x, y0), (x + dq1, y1)], colour.filled()));
            }
        }
        chart.draw_series(cells)?;
        mesh(&mut chart, "q₁ (rad)", "q₂ (rad)", false)?;
        for line in &d.stream_lines {
            chart.draw_series(std::iter::once(PathElement::new(
                line.clone(),
                WHITE.mix(0.85).stroke_width(1),
            )))?;
            // The arrow sits mid-line: the ends pile up on the zero set of u.
            let mid = line.len() / 2;
            if let (Some(a), Some(b)) = (line.get(mid.saturating_sub(1)), line.get(mid)) {
                chart.draw_series(std::iter::once(arrow_head(
                    *a,
                    *b,
                    0.018 * (f.q1.end - f.q1.start),
                )))?;
            }
        }
        for (label, q1, q2) in &d.points {
            chart.draw_series(std::iter::once(Circle::new(
                (*q1, *q2),
                6,
                palette::OPTIMUM.filled(),
            )))?;
            chart.draw_series(std::iter::once(Circle::new((*q1, *q2), 6, WHITE.stroke_width(1))))?;
            // A white box keeps the label readable on both ends of the colour map.
            let width = 8 * label.chars().count() as i32 + 6;
            chart.draw_series(std::iter::once(
                EmptyElement::at((*q1, *q2))
                    + Rectangle::new([(7, -19), (7 + width, -3)], WHITE.mix(0.8).filled())
                    + Text::new(label.clone(), (10, -18), font(14)),
            ))?;
        }
    }
    colour_bar(&bar, range, &d.colour_desc)
}

fn arrow_head(a: (f64, f64), b: (f64, f64), size: f64) -> Polygon<(f64, f64)> {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let norm = (dx * dx + dy * dy).sqrt().max(1e-12);
    let (ux, uy) = (dx / norm * size, dy / norm * size);
    let base = (b.0 - ux, b.1 - uy);
    Polygon::new(
        vec![
            b,
            (base.0 - 0.5 * uy, base.1 + 0.5 * ux),
            (base.0 + 0.5 * uy, base.1 - 0.5 * ux),
        ],
        WHITE.mix(0.9).filled(),
    )
}

fn colour_bar<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, range: Range<f64>, desc: &str) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let mut chart = ChartBuilder::on(area)
        .margin_top(40)
        .margin_bottom(50)
        .margin_left(4)
        .margin_right(18)
        .set_label_area_size(LabelAreaPosition::Right, 86)
        .build_cartesian_2d(0.0..1.0, range.clone())?;
    let bins = 64;
    let step = (range.end - range.start) / f64::from(bins);
    chart.draw_series((0..bins).map(|b| {
        let y = range.start + f64::from(b) * step;
        Rectangle::new(
            [(0.0, y), (1.0, y + step)],
            viridis((f64::from(b) + 0.5) / f64::from(bins)).filled(),
        )
    }))?;
    chart
        .configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_label_formatter(&crate::figure::ticks(&range))
        .y_desc(desc)
        .label_style(font(12))
        .axis_desc_style(font(14))
        .draw()?;
    Ok(())
}

/// The default joint-space window of the 2-DOF fields.
pub(crate) const FULL: Range<f64> = -PI..PI;

/// A note drawn when a field could not be computed at all.
pub(crate) fn all_undefined(f: &Field) -> bool {
    f.finite().next().is_none()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn isolines_of_a_plane_are_straight() {
        let n = 10;
        let values = (0..n * n).map(|k| (k / n) as f64).collect();
        let f = Field {
            title: String::new(),
            values,
            n,
            q1: 0.0..10.0,
            q2: 0.0..10.0,
        };
        let segments = f.isolines(&[4.5]);
        assert_eq!(segments.len(), n - 1);
        assert!(
            segments
                .iter()
                .all(|s| (s[0].0 - 5.0).abs() < 1e-9 && (s[1].0 - 5.0).abs() < 1e-9)
        );
    }
}
