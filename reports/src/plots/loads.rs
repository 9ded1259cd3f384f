//! Force–displacement per posture and load direction (the layout of the paper's Fig. 11).

use nalgebra::DMatrix;
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::figure::{
    DrawResult, Key, Shape, font, legend, markers, mesh, note, padded_range, palette, panels,
};

/// One posture's plateaus.
#[derive(Debug, Clone)]
pub(crate) struct LoadPanel {
    /// Panel title.
    pub(crate) label: String,
    /// (force N, displacement m) per plateau, task components.
    pub(crate) loads: Vec<(Vec<f64>, Vec<f64>)>,
    /// Predicted compliance Cx (m/N), for the reference lines.
    pub(crate) compliance: Option<DMatrix<f64>>,
}

/// Force–displacement data.
#[derive(Debug, Clone)]
pub(crate) struct LoadFigure {
    /// Task coordinate names.
    pub(crate) axes: Vec<String>,
    /// Panels.
    pub(crate) panels: Vec<LoadPanel>,
}

const SHAPES: [Shape; 4] = [Shape::Circle, Shape::Triangle, Shape::Square, Shape::Cross];

/// The task axis a plateau loads: its largest force component.
fn load_axis(force: &[f64]) -> Option<usize> {
    force
        .iter()
        .enumerate()
        .filter(|(_, f)| f.is_finite())
        .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))
        .map(|(i, _)| i)
}

/// Draws one panel per posture.
pub(crate) fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, d: &LoadFigure) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let (top, body) = root.split_vertically(64);
    let m = d.axes.len();
    let mut keys = Vec::new();
    for (a, axis_a) in d.axes.iter().enumerate() {
        for (c, axis_c) in d.axes.iter().enumerate() {
            let color = palette::COMPONENT[c % 3];
            keys.push((
                Key::Marker(color, SHAPES[a % 4]),
                format!("δ{axis_c} under F{axis_a} (measured)"),
            ));
        }
    }
    keys.push((
        Key::Line(palette::LINK, 2),
        "lines: Cx·F, series-compliance prediction".to_string(),
    ));
    legend(&top, &keys)?;
    let cols = d.panels.len().clamp(1, 4);
    let areas = panels(&body, d.panels.len(), cols);
    // One force range for all panels so the slopes (compliances) compare at a glance.
    let forces = d
        .panels
        .iter()
        .flat_map(|p| p.loads.iter().filter_map(|(f, _)| load_axis(f).map(|a| f[a])));
    let xr = padded_range(forces.chain([0.0]), 0.08);
    let disps = d
        .panels
        .iter()
        .flat_map(|p| p.loads.iter().flat_map(|(_, x)| x.iter().map(|v| v * 1e3)));
    let yr = padded_range(disps.chain([0.0]), 0.1);
    for (panel, area) in d.panels.iter().zip(&areas) {
        let mut chart = ChartBuilder::on(area)
            .caption(panel.label.clone(), font(16))
            .margin(8)
            .x_label_area_size(40)
            .y_label_area_size(56)
            .build_cartesian_2d(xr.clone(), yr.clone())?;
        mesh(
            &mut chart,
            "force along the load axis (N)",
            "displacement (mm)",
            true,
        )?;
        if panel.loads.is_empty() {
            note(area, "no load plateaus")?;
            continue;
        }
        for a in 0..m {
            for c in 0..m {
                let color = palette::COMPONENT[c % 3];
                if let Some(cx) = &panel.compliance
                    && c < cx.nrows()
                    && a < cx.ncols()
                {
                    let slope_mm = cx[(c, a)] * 1e3;
                    let line = [xr.start, xr.end].map(|f| (f, slope_mm * f));
                    chart.draw_series(std::iter::once(PathElement::new(
                        line.to_vec(),
                        color.mix(0.7).stroke_width(1),
                    )))?;
                }
                let pts: Vec<(f64, f64)> = panel
                    .loads
                    .iter()
                    .filter(|(f, x)| load_axis(f) == Some(a) && c < x.len())
                    .map(|(f, x)| (f[a], x[c] * 1e3))
                    .collect();
                markers(&mut chart, &pts, SHAPES[a % 4], color, 5)?;
            }
        }
    }
    Ok(())
}
