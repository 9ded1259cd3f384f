//! Measured against predicted: Kx element by element, and the joint stiffness.

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::figure::{Chart, DrawResult, Key, Shape, font, legend, markers, padded_range, palette, panels};
use crate::plots::robot::Z95;

/// One Kx element across the postures.
#[derive(Debug, Clone, Default)]
pub(crate) struct ElementSeries {
    /// Name, e.g. `k_xy`.
    pub(crate) name: String,
    /// Per posture: measured value (N/m).
    pub(crate) measured: Vec<Option<f64>>,
    /// Its standard error.
    pub(crate) stderr: Vec<Option<f64>>,
    /// Series-compliance prediction.
    pub(crate) predicted: Vec<Option<f64>>,
    /// Loaded (CCT) prediction.
    pub(crate) predicted_cct: Vec<Option<f64>>,
    /// Ground truth.
    pub(crate) truth: Vec<Option<f64>>,
}

/// The Kx comparison: one panel per upper-triangle element.
#[derive(Debug, Clone, Default)]
pub(crate) struct KxComparison {
    /// Posture labels along x.
    pub(crate) postures: Vec<String>,
    /// Elements.
    pub(crate) elements: Vec<ElementSeries>,
}

/// The joint stiffness comparison.
#[derive(Debug, Clone, Default)]
pub(crate) struct JointComparison {
    /// Joint names along x.
    pub(crate) names: Vec<String>,
    /// Values used for the predictions (N·m/rad) and their source (`identified`, `nominal`).
    pub(crate) values: Vec<Option<f64>>,
    /// Their standard errors.
    pub(crate) stderr: Vec<Option<f64>>,
    /// `identified` or `nominal`.
    pub(crate) source: String,
    /// Nominal values.
    pub(crate) nominal: Option<Vec<f64>>,
    /// Ground truth.
    pub(crate) truth: Option<Vec<f64>>,
}

/// Chooses N/m or kN/m (or N·m/rad, kN·m/rad) so tick labels stay short.
fn unit_scale(values: impl IntoIterator<Item = f64>, unit: &str) -> (f64, String) {
    let max = values
        .into_iter()
        .filter(|v| v.is_finite())
        .fold(0.0_f64, |a, v| a.max(v.abs()));
    if max >= 1e6 {
        (1e-6, format!("M{unit}"))
    } else if max >= 1e3 {
        (1e-3, format!("k{unit}"))
    } else {
        (1.0, unit.to_string())
    }
}

fn category_axis<DB: DrawingBackend>(
    chart: &mut Chart<'_, '_, DB>,
    labels: &[String],
    x_desc: &str,
    y_desc: &str,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let yf = crate::figure::ticks(&chart.y_range());
    let fmt = |v: &f64| {
        let i = v.round();
        if (v - i).abs() < 1e-6 && i >= 0.0 {
            labels.get(i as usize).cloned().unwrap_or_default()
        } else {
            String::new()
        }
    };
    chart
        .configure_mesh()
        .disable_x_mesh()
        .light_line_style(TRANSPARENT)
        .bold_line_style(BLACK.mix(0.1))
        .x_labels(labels.len() * 2 + 1)
        .y_label_formatter(&yf)
        .x_label_formatter(&fmt)
        .x_desc(x_desc)
        .y_desc(y_desc)
        .label_style(font(13))
        .axis_desc_style(font(14))
        .draw()?;
    Ok(())
}

/// Vertical interval bars with end ticks.
fn intervals<DB: DrawingBackend>(
    chart: &mut Chart<'_, '_, DB>,
    bars: &[(f64, f64, f64)],
    color: RGBColor,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    for &(x, lo, hi) in bars.iter().filter(|b| b.1.is_finite() && b.2.is_finite()) {
        chart.draw_series(std::iter::once(PathElement::new(
            vec![(x, lo), (x, hi)],
            color.stroke_width(2),
        )))?;
        for y in [lo, hi] {
            chart.draw_series(std::iter::once(
                EmptyElement::at((x, y)) + PathElement::new(vec![(-5, 0), (5, 0)], color.stroke_width(2)),
            ))?;
        }
    }
    Ok(())
}

/// Kx elements against posture.
pub(crate) fn draw_kx<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, d: &KxComparison) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let (top, body) = root.split_vertically(40);
    let mut keys = vec![
        (
            Key::Marker(palette::MEASURED, Shape::Circle),
            "measured ± 1.96 σ (95 %)".to_string(),
        ),
        (
            Key::Marker(palette::PREDICTED, Shape::Triangle),
            "predicted, series compliance".to_string(),
        ),
        (
            Key::Marker(palette::PREDICTED_CCT, Shape::Square),
            "predicted, loaded (CCT)".to_string(),
        ),
    ];
    if d.elements.iter().any(|e| e.truth.iter().any(Option::is_some)) {
        keys.push((
            Key::Marker(palette::TRUTH, Shape::Cross),
            "ground truth".to_string(),
        ));
    }
    legend(&top, &keys)?;
    let cols = if d.elements.len() > 3 { 3 } else { d.elements.len() };
    let areas = panels(&body, d.elements.len(), cols);
    for (e, area) in d.elements.iter().zip(&areas) {
        let all = e
            .measured
            .iter()
            .zip(&e.stderr)
            .flat_map(|(v, s)| {
                let (v, s) = (v.unwrap_or(f64::NAN), s.unwrap_or(0.0));
                [v - Z95 * s, v + Z95 * s]
            })
            .chain(
                e.predicted
                    .iter()
                    .chain(&e.predicted_cct)
                    .chain(&e.truth)
                    .flatten()
                    .copied(),
            );
        let all: Vec<f64> = all.collect();
        let (scale, unit) = unit_scale(all.iter().copied(), "N/m");
        let yr = padded_range(all.iter().map(|v| v * scale), 0.1);
        let n = d.postures.len().max(1) as f64;
        let mut chart = ChartBuilder::on(area)
            .caption(e.name.clone(), font(17))
            .margin(8)
            .x_label_area_size(40)
            .y_label_area_size(64)
            .build_cartesian_2d(-0.5..n - 0.5, yr)?;
        category_axis(
            &mut chart,
            &d.postures,
            "posture",
            &format!("{} ({unit})", e.name),
        )?;
        let at = |v: &[Option<f64>], dx: f64| -> Vec<(f64, f64)> {
            v.iter()
                .enumerate()
                .filter_map(|(i, x)| x.map(|x| (i as f64 + dx, x * scale)))
                .collect()
        };
        let bars: Vec<(f64, f64, f64)> = e
            .measured
            .iter()
            .zip(&e.stderr)
            .enumerate()
            .filter_map(|(i, (v, s))| {
                let (v, s) = ((*v)?, s.unwrap_or(0.0));
                Some((i as f64 - 0.12, (v - Z95 * s) * scale, (v + Z95 * s) * scale))
            })
            .collect();
        intervals(&mut chart, &bars, palette::MEASURED)?;
        markers(
            &mut chart,
            &at(&e.measured, -0.12),
            Shape::Circle,
            palette::MEASURED,
            5,
        )?;
        markers(
            &mut chart,
            &at(&e.predicted, 0.0),
            Shape::Triangle,
            palette::PREDICTED,
            5,
        )?;
        markers(
            &mut chart,
            &at(&e.predicted_cct, 0.12),
            Shape::Square,
            palette::PREDICTED_CCT,
            4,
        )?;
        markers(&mut chart, &at(&e.truth, 0.0), Shape::Cross, palette::TRUTH, 6)?;
    }
    Ok(())
}

/// The joint stiffness with intervals, beside nominal and truth.
pub(crate) fn draw_joints<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    d: &JointComparison,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let (top, body) = root.split_vertically(40);
    let mut keys = vec![(
        Key::Marker(palette::MEASURED, Shape::Circle),
        format!("{} ± 1.96 σ (95 %)", d.source),
    )];
    if d.nominal.is_some() {
        keys.push((
            Key::Marker(palette::NOMINAL, Shape::Square),
            "nominal".to_string(),
        ));
    }
    if d.truth.is_some() {
        keys.push((
            Key::Marker(palette::TRUTH, Shape::Cross),
            "ground truth".to_string(),
        ));
    }
    legend(&top, &keys)?;
    let lohi: Vec<(f64, f64, f64)> = d
        .values
        .iter()
        .zip(d.stderr.iter().chain(std::iter::repeat(&None)))
        .enumerate()
        .filter_map(|(i, (v, s))| {
            let (v, s) = (v.as_ref()?, s.unwrap_or(0.0));
            Some((i as f64 - 0.1, v - Z95 * s, v + Z95 * s))
        })
        .collect();
    let others = d.nominal.iter().chain(&d.truth).flatten().copied();
    let all: Vec<f64> = lohi
        .iter()
        .flat_map(|b| [b.1, b.2])
        .chain(others)
        .chain([0.0])
        .collect();
    let (scale, unit) = unit_scale(all.iter().copied(), "N·m/rad");
    let yr = padded_range(all.iter().map(|v| v * scale), 0.1);
    let n = d.names.len().max(d.values.len()).max(1) as f64;
    let mut chart = ChartBuilder::on(&body)
        .caption("joint stiffness", font(17))
        .margin(8)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(-0.5..n - 0.5, yr)?;
    category_axis(&mut chart, &d.names, "joint", &format!("k ({unit})"))?;
    let scaled: Vec<(f64, f64, f64)> = lohi
        .iter()
        .map(|&(x, lo, hi)| (x, lo * scale, hi * scale))
        .collect();
    intervals(&mut chart, &scaled, palette::MEASURED)?;
    let values: Vec<(f64, f64)> = d
        .values
        .iter()
        .enumerate()
        .filter_map(|(i, v)| v.map(|v| (i as f64 - 0.1, v * scale)))
        .collect();
    markers(&mut chart, &values, Shape::Circle, palette::MEASURED, 5)?;
    if let Some(nominal) = &d.nominal {
        let pts: Vec<(f64, f64)> = nominal
            .iter()
            .enumerate()
            .map(|(i, v)| (i as f64 + 0.1, v * scale))
            .collect();
        markers(&mut chart, &pts, Shape::Square, palette::NOMINAL, 5)?;
    }
    if let Some(truth) = &d.truth {
        let pts: Vec<(f64, f64)> = truth
            .iter()
            .enumerate()
            .map(|(i, v)| (i as f64, v * scale))
            .collect();
        markers(&mut chart, &pts, Shape::Cross, palette::TRUTH, 7)?;
    }
    Ok(())
}
