//! The robot at each measured posture with its measured and predicted TCP stiffness.

use nalgebra::{DMatrix, Matrix2, Vector2};
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::figure::{Chart, DrawResult, Key, Shape, equal_aspect, font, legend, mesh, palette};

/// 95 % intervals: ±1.96 standard errors.
pub(crate) const Z95: f64 = 1.96;

/// One posture to draw.
#[derive(Debug, Clone)]
pub(crate) struct Pose {
    /// Panel title.
    pub(crate) label: String,
    /// Joint points then the TCP, in the base frame (m).
    pub(crate) chain_m: Vec<[f64; 3]>,
    /// Measured Kx (N/m).
    pub(crate) kx: Option<DMatrix<f64>>,
    /// Its standard errors.
    pub(crate) stderr: Option<DMatrix<f64>>,
    /// Predicted Kx (series compliance).
    pub(crate) predicted: Option<DMatrix<f64>>,
    /// Ground truth.
    pub(crate) truth: Option<DMatrix<f64>>,
}

/// The robot figure's data.
#[derive(Debug, Clone)]
pub(crate) struct RobotDrawing {
    /// Postures.
    pub(crate) poses: Vec<Pose>,
    /// For each world axis x, y, z: the task row of that position coordinate, if the task has it.
    pub(crate) task_row_of_axis: [Option<usize>; 3],
}

/// A view plane: two world axes.
#[derive(Debug, Clone, Copy)]
struct Plane(usize, usize);

const AXIS: [&str; 3] = ["x", "y", "z"];

impl RobotDrawing {
    fn planes(&self) -> Vec<Plane> {
        if self.task_row_of_axis[2].is_some() {
            vec![Plane(0, 1), Plane(0, 2)]
        } else {
            vec![Plane(0, 1)]
        }
    }

    fn matrices(&self) -> impl Iterator<Item = &DMatrix<f64>> {
        self.poses.iter().flat_map(|p| {
            [p.kx.as_ref(), p.predicted.as_ref(), p.truth.as_ref()]
                .into_iter()
                .flatten()
        })
    }

    /// Length (m) that the largest stiffness in the figure is drawn with, and N/m per metre of drawing.
    pub(crate) fn scale(&self) -> (f64, f64) {
        let reach = self
            .poses
            .iter()
            .flat_map(|p| p.chain_m.iter())
            .map(|p| (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt())
            .fold(0.0_f64, f64::max)
            .max(0.1);
        let kmax = self
            .matrices()
            .map(|k| k.iter().fold(0.0_f64, |a, v| a.max(v.abs())))
            .fold(0.0_f64, f64::max);
        let length_m = 0.3 * reach;
        let per_m = if kmax > 0.0 { kmax / length_m } else { 1.0 };
        (length_m, nice_ceil(per_m))
    }

    /// The legend's sentence on how the stiffness is drawn.
    pub(crate) fn scale_note(&self) -> String {
        let (_, per_m) = self.scale();
        let kind = if self.task_row_of_axis.iter().flatten().count() >= 2 {
            "ellipse = image of the unit circle under Kx"
        } else {
            "bar length = kx"
        };
        format!(
            "{kind}; 0.1 m of drawing = {} N/m",
            crate::escape::num(per_m * 0.1)
        )
    }
}

/// Rounds up to 1, 2 or 5 × 10ⁿ so the legend's scale reads well.
fn nice_ceil(v: f64) -> f64 {
    if !(v.is_finite() && v > 0.0) {
        return 1.0;
    }
    let e = 10f64.powf(v.log10().floor());
    [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|m| m * e)
        .find(|&c| c >= v * 0.999)
        .unwrap_or(10.0 * e)
}

fn block(k: &DMatrix<f64>, ra: usize, rb: usize) -> Option<Matrix2<f64>> {
    (ra < k.nrows() && rb < k.nrows() && k.ncols() == k.nrows())
        .then(|| Matrix2::new(k[(ra, ra)], k[(ra, rb)], k[(rb, ra)], k[(rb, rb)]))
}

fn ellipse(center: (f64, f64), k: &Matrix2<f64>, per_m: f64) -> Vec<(f64, f64)> {
    (0..=96)
        .map(|i| {
            let t = f64::from(i) / 96.0 * std::f64::consts::TAU;
            let v = k * Vector2::new(t.cos(), t.sin()) / per_m;
            (center.0 + v.x, center.1 + v.y)
        })
        .collect()
}

/// Draws the figure: one panel per posture and view plane, a legend strip on top.
pub(crate) fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, d: &RobotDrawing) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let (top, body) = root.split_vertically(64);
    let has_truth = d.poses.iter().any(|p| p.truth.is_some());
    let mut keys = vec![
        (Key::Line(palette::LINK, 4), "links and joints".to_string()),
        (Key::Line(palette::MEASURED, 3), "measured Kx".to_string()),
        (
            Key::Light(palette::MEASURED),
            "measured Kx ± 1.96 σ (95 %)".to_string(),
        ),
        (
            Key::Line(palette::PREDICTED, 2),
            "predicted (series compliance)".to_string(),
        ),
    ];
    if has_truth {
        keys.push((Key::Line(palette::TRUTH, 1), "ground truth".to_string()));
    }
    keys.push((Key::Marker(palette::TRUTH, Shape::Cross), "TCP".to_string()));
    keys.push((Key::Text, d.scale_note()));
    legend(&top, &keys)?;
    let planes = d.planes();
    let n = d.poses.len().max(1);
    let cols = n.min(4);
    let rows_per_plane = n.div_ceil(cols);
    let areas = body.split_evenly((rows_per_plane * planes.len(), cols));
    let (length_m, per_m) = d.scale();
    for (pi, plane) in planes.iter().enumerate() {
        let (xr, yr) = ranges(d, *plane, length_m);
        for (i, pose) in d.poses.iter().enumerate() {
            let Some(area) = areas.get(pi * rows_per_plane * cols + i) else {
                continue;
            };
            let (w, h) = area.dim_in_pixel();
            let (xr, yr) = equal_aspect(
                xr.clone(),
                yr.clone(),
                (w.saturating_sub(75), h.saturating_sub(75)),
            );
            let mut chart = ChartBuilder::on(area)
                .caption(
                    format!("{} — {}{} plane", pose.label, AXIS[plane.0], AXIS[plane.1]),
                    font(16),
                )
                .margin(8)
                .x_label_area_size(36)
                .y_label_area_size(52)
                .build_cartesian_2d(xr, yr)?;
            mesh(
                &mut chart,
                &format!("{} (m)", AXIS[plane.0]),
                &format!("{} (m)", AXIS[plane.1]),
                true,
            )?;
            draw_pose(&mut chart, d, pose, *plane, per_m)?;
        }
    }
    Ok(())
}

fn ranges(d: &RobotDrawing, plane: Plane, length_m: f64) -> (std::ops::Range<f64>, std::ops::Range<f64>) {
    let mut xs = Vec::new();
    let mut ys = Vec::new();
    for pose in &d.poses {
        for p in &pose.chain_m {
            xs.push(p[plane.0]);
            ys.push(p[plane.1]);
        }
        if let Some(tcp) = pose.chain_m.last() {
            xs.extend([tcp[plane.0] - length_m, tcp[plane.0] + length_m]);
            ys.extend([tcp[plane.1] - length_m, tcp[plane.1] + length_m]);
        }
    }
    (
        crate::figure::padded_range(xs, 0.08),
        crate::figure::padded_range(ys, 0.08),
    )
}

fn draw_pose<DB: DrawingBackend>(
    chart: &mut Chart<'_, '_, DB>,
    d: &RobotDrawing,
    pose: &Pose,
    plane: Plane,
    per_m: f64,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let pts: Vec<(f64, f64)> = pose.chain_m.iter().map(|p| (p[plane.0], p[plane.1])).collect();
    chart.draw_series(std::iter::once(PathElement::new(
        pts.clone(),
        palette::LINK.stroke_width(4),
    )))?;
    let joints = &pts[..pts.len().saturating_sub(1)];
    chart.draw_series(joints.iter().map(|&p| Circle::new(p, 5, WHITE.filled())))?;
    chart.draw_series(
        joints
            .iter()
            .map(|&p| Circle::new(p, 5, palette::LINK.stroke_width(2))),
    )?;
    if let Some(base) = pts.first() {
        chart.draw_series(std::iter::once(
            EmptyElement::at(*base) + Rectangle::new([(-9, 5), (9, 11)], palette::LINK.filled()),
        ))?;
    }
    let Some(&tcp) = pts.last() else {
        return Ok(());
    };
    let rows = (d.task_row_of_axis[plane.0], d.task_row_of_axis[plane.1]);
    match rows {
        (Some(ra), Some(rb)) => {
            let mut curve = |k: Option<&DMatrix<f64>>, style: ShapeStyle| -> DrawResult {
                if let Some(b) = k.and_then(|k| block(k, ra, rb)) {
                    chart.draw_series(std::iter::once(PathElement::new(ellipse(tcp, &b, per_m), style)))?;
                }
                Ok(())
            };
            if let (Some(k), Some(s)) = (&pose.kx, &pose.stderr)
                && k.shape() == s.shape()
            {
                curve(Some(&(k + s * Z95)), palette::MEASURED.mix(0.4).stroke_width(2))?;
                curve(Some(&(k - s * Z95)), palette::MEASURED.mix(0.4).stroke_width(2))?;
            }
            curve(pose.kx.as_ref(), palette::MEASURED.stroke_width(3))?;
            curve(pose.predicted.as_ref(), palette::PREDICTED.stroke_width(2))?;
            curve(pose.truth.as_ref(), palette::TRUTH.stroke_width(1))?;
        }
        (Some(r), None) | (None, Some(r)) => {
            // A 1-D task: a bar from the TCP along the task axis, one row per source.
            let along_first = rows.0.is_some();
            let span = chart.y_range().end - chart.y_range().start;
            let span_x = chart.x_range().end - chart.x_range().start;
            let offset = 0.04 * if along_first { span } else { span_x };
            let mut bar = |k: Option<&DMatrix<f64>>,
                           s: Option<&DMatrix<f64>>,
                           row: f64,
                           color: RGBColor|
             -> DrawResult {
                let Some(v) = k.and_then(|k| k.get((r, r)).copied()) else {
                    return Ok(());
                };
                let at = |len: f64| {
                    if along_first {
                        (tcp.0 + len / per_m, tcp.1 + row * offset)
                    } else {
                        (tcp.0 + row * offset, tcp.1 + len / per_m)
                    }
                };
                chart.draw_series(std::iter::once(PathElement::new(
                    vec![at(0.0), at(v)],
                    color.stroke_width(7),
                )))?;
                if let Some(e) = s.and_then(|s| s.get((r, r)).copied()) {
                    let (lo, hi) = (at(v - Z95 * e), at(v + Z95 * e));
                    chart.draw_series(std::iter::once(PathElement::new(
                        vec![lo, hi],
                        color.mix(0.5).stroke_width(2),
                    )))?;
                    for end in [lo, hi] {
                        chart.draw_series(std::iter::once(
                            EmptyElement::at(end)
                                + PathElement::new(vec![(0, -6), (0, 6)], color.mix(0.5).stroke_width(2)),
                        ))?;
                    }
                }
                Ok(())
            };
            bar(pose.kx.as_ref(), pose.stderr.as_ref(), 1.0, palette::MEASURED)?;
            bar(pose.predicted.as_ref(), None, -1.0, palette::PREDICTED)?;
            bar(pose.truth.as_ref(), None, 0.0, palette::TRUTH)?;
        }
        (None, None) => {}
    }
    chart.draw_series(std::iter::once(Cross::new(
        tcp,
        6,
        palette::TRUTH.stroke_width(2),
    )))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scale_rounds_to_one_two_five() {
        assert_eq!(nice_ceil(3.2e4), 5e4);
        assert_eq!(nice_ceil(1.0e4), 1e4);
        assert_eq!(nice_ceil(0.0), 1.0);
    }
}
