//! From the input to figures and files.

use std::path::{Path, PathBuf};

use nalgebra::{DMatrix, DVector};
use nullstiff_model::{
    JointStiffnessChoice, Robot, SelfMotionOptions, StiffnessMap, TaskAxis, achieved_stiffness, offdiag_cost,
    trace_self_motion,
};

use crate::error::{ReportError, Result};
use crate::figure::Figure;
use crate::input::{PostureReport, ReportInput};
use crate::plots::compare::{ElementSeries, JointComparison, KxComparison};
use crate::plots::landscape::{CostCurve, Field, FieldFigure, all_undefined, stream_lines};
use crate::plots::loads::{LoadFigure, LoadPanel};
use crate::plots::robot::{Pose, RobotDrawing};
use crate::plots::{compare, landscape, loads, robot as robot_plot};
use crate::summary::element_names;

/// The files of one figure.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FigureFiles {
    /// File stem, e.g. `robot`.
    pub name: String,
    /// Heading in the report.
    pub title: String,
    /// The SVG file.
    pub svg: PathBuf,
    /// The PNG file.
    pub png: PathBuf,
}

/// What [`render`](crate::render) wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ReportFiles {
    /// `report.html`.
    pub html: PathBuf,
    /// `summary.md`.
    pub markdown: PathBuf,
    /// Every figure, in report order (each also inline in the HTML).
    pub figures: Vec<FigureFiles>,
}

/// Grid cells per axis of the joint-space fields in reports (the paper figures use more): 60² rectangles
/// keep each inline SVG field near 400 kB.
const REPORT_GRID: usize = 60;

/// A matrix of the input, `None` when empty (not measured), an error when present with the wrong shape.
fn matrix(posture: usize, what: &'static str, rows: &[Vec<f64>], m: usize) -> Result<Option<DMatrix<f64>>> {
    if rows.is_empty() {
        return Ok(None);
    }
    let cols = rows.iter().map(Vec::len).min().unwrap_or(0);
    if rows.len() != m || rows.iter().any(|r| r.len() != m) {
        return Err(ReportError::Shape {
            posture,
            what,
            rows: rows.len(),
            cols,
            expected: m,
        });
    }
    Ok(Some(DMatrix::from_fn(m, m, |i, j| rows[i][j])))
}

/// The parsed matrices of one posture.
struct Matrices {
    kx: Option<DMatrix<f64>>,
    stderr: Option<DMatrix<f64>>,
    predicted: Option<DMatrix<f64>>,
    cct: Option<DMatrix<f64>>,
    truth: Option<DMatrix<f64>>,
}

fn matrices(p: &PostureReport, m: usize) -> Result<Matrices> {
    Ok(Matrices {
        kx: matrix(p.index, "kx", &p.kx, m)?,
        stderr: matrix(p.index, "kx_stderr", &p.kx_stderr, m)?,
        predicted: matrix(p.index, "kx_predicted", &p.kx_predicted, m)?,
        cct: matrix(p.index, "kx_predicted_cct", &p.kx_predicted_cct, m)?,
        truth: match &p.kx_true {
            Some(t) => matrix(p.index, "kx_true", t, m)?,
            None => None,
        },
    })
}

fn label(p: &PostureReport) -> String {
    format!("posture {}", p.index)
}

fn chain(robot: &Robot, q: &[f64]) -> Result<Vec<[f64; 3]>> {
    let state = robot.kinematics(&DVector::from_column_slice(q))?;
    let mut pts: Vec<[f64; 3]> = state.joint_points_m.iter().map(|p| [p.x, p.y, p.z]).collect();
    let t = state.base_from_tcp.translation.vector;
    pts.push([t.x, t.y, t.z]);
    Ok(pts)
}

/// All figures of a report, and notes on the ones left out.
pub(crate) fn figures(input: &ReportInput, robot: &Robot) -> Result<(Vec<Figure>, Vec<String>)> {
    let m = robot.task().dim();
    let parsed: Vec<Matrices> = input
        .postures
        .iter()
        .map(|p| matrices(p, m))
        .collect::<Result<_>>()?;
    let mut figs = Vec::new();
    let mut notes = Vec::new();

    // Robot drawing.
    let mut task_row_of_axis = [None; 3];
    for (row, axis) in robot.task().axes().iter().enumerate() {
        match axis {
            TaskAxis::X => task_row_of_axis[0] = Some(row),
            TaskAxis::Y => task_row_of_axis[1] = Some(row),
            TaskAxis::Z => task_row_of_axis[2] = Some(row),
            _ => {}
        }
    }
    let mut poses = Vec::new();
    for (p, k) in input.postures.iter().zip(&parsed) {
        poses.push(Pose {
            label: label(p),
            chain_m: chain(robot, &p.q)?,
            kx: k.kx.clone(),
            stderr: k.stderr.clone(),
            predicted: k.predicted.clone(),
            truth: k.truth.clone(),
        });
    }
    let drawing = RobotDrawing {
        poses,
        task_row_of_axis,
    };
    let planes = if task_row_of_axis[2].is_some() { 2 } else { 1 };
    let n = input.postures.len().max(1);
    let rows = planes * n.div_ceil(n.min(4));
    let note = drawing.scale_note();
    figs.push(crate::figure::figure!(
        "robot",
        "Robot and TCP stiffness at each posture".into(),
        format!(
            "The robot at each measured posture with the measured (blue, 95 % bounds lighter) and predicted \
             (series compliance) TCP stiffness{}; {note}.",
            if planes == 2 {
                ", projected on the XY and XZ planes"
            } else {
                ""
            }
        ),
        (1200, 64 + 380 * rows as u32),
        |root| robot_plot::draw(root, &drawing)
    )?);

    // Force–displacement.
    let axes: Vec<String> = robot.task().axes().iter().map(|a| a.name().to_string()).collect();
    let load_fig = LoadFigure {
        axes,
        panels: input
            .postures
            .iter()
            .zip(&parsed)
            .map(|(p, k)| LoadPanel {
                label: label(p),
                loads: p
                    .loads
                    .iter()
                    .map(|l| (l.force_n.clone(), l.displacement_m.clone()))
                    .collect(),
                compliance: k.predicted.as_ref().and_then(|kx| kx.clone().try_inverse()),
            })
            .collect(),
    };
    let rows = n.div_ceil(n.min(4));
    figs.push(crate::figure::figure!(
        "force-displacement",
        "Force–displacement per posture".into(),
        "Mean displacement of each load plateau against the force along its load axis, per posture (the \
         layout of the paper's Fig. 11); lines are the series-compliance prediction Cx·F."
            .into(),
        (1200, 64 + 340 * rows as u32),
        |root| loads::draw(root, &load_fig)
    )?);

    // Measured against predicted Kx.
    let elements = element_names(&input.task, m)
        .into_iter()
        .map(|(i, j, name)| {
            let pick = |f: &dyn Fn(&Matrices) -> Option<&DMatrix<f64>>| -> Vec<Option<f64>> {
                parsed.iter().map(|k| f(k).map(|x| x[(i, j)])).collect()
            };
            ElementSeries {
                name,
                measured: pick(&|k| k.kx.as_ref()),
                stderr: pick(&|k| k.stderr.as_ref()),
                predicted: pick(&|k| k.predicted.as_ref()),
                predicted_cct: pick(&|k| k.cct.as_ref()),
                truth: pick(&|k| k.truth.as_ref()),
            }
        })
        .collect::<Vec<_>>();
    let kx_cmp = KxComparison {
        postures: input.postures.iter().map(|p| p.index.to_string()).collect(),
        elements,
    };
    let rows = kx_cmp.elements.len().div_ceil(3).max(1);
    figs.push(crate::figure::figure!(
        "kx-comparison",
        "Measured against predicted TCP stiffness".into(),
        "Each element of Kx per posture: measured with 95 % intervals (± 1.96 σ), the series-compliance and \
         loaded (CCT) predictions, and the ground truth when known."
            .into(),
        (1200, 40 + 330 * rows as u32),
        |root| compare::draw_kx(root, &kx_cmp)
    )?);

    // Joint stiffness.
    let js = &input.joint_stiffness;
    let joints = JointComparison {
        names: if js.names.is_empty() {
            robot.joints().iter().map(|j| j.name.clone()).collect()
        } else {
            js.names.clone()
        },
        values: js.values.clone(),
        stderr: js.stderr.clone(),
        source: if js.source.is_empty() {
            "used".into()
        } else {
            js.source.clone()
        },
        nominal: js.nominal.clone(),
        truth: js.truth.clone(),
    };
    figs.push(crate::figure::figure!(
        "joint-stiffness",
        "Joint stiffness".into(),
        format!(
            "The joint stiffness behind the predictions ({}), with 95 % intervals, beside the nominal values \
             and the ground truth when known.",
            joints.source
        ),
        (900, 440),
        |root| compare::draw_joints(root, &joints)
    )?);

    // Cost along the self-motion.
    if let Some(o) = &input.optimum {
        let curves = cost_curves(input, robot, o);
        if curves.is_empty() {
            notes.push(
                "No cost landscape: the optimum has no traced self-motion curve (redundancy > 1).".into(),
            );
        } else {
            figs.push(crate::figure::figure!(
                "cost-landscape",
                "Cost along the self-motion".into(),
                "Each criterion along the self-motion curve through the first posture's TCP point, against arc \
                 length in joint space, with the measured postures and the optimum."
                    .into(),
                (1200, 460),
                |root| landscape::draw_curves(root, &curves)
            )?);
        }
        if robot.dof() == 2 {
            let kxd = matrix(0, "optimum kxd", &o.kxd, m)?.unwrap_or_else(|| DMatrix::identity(m, m));
            let mut points: Vec<(String, f64, f64)> = input
                .postures
                .iter()
                .filter(|p| p.q.len() == 2)
                .map(|p| (p.index.to_string(), p.q[0], p.q[1]))
                .collect();
            points.extend(
                o.optima
                    .iter()
                    .filter(|c| c.q.len() == 2)
                    .map(|c| (format!("{} optimum", c.criterion), c.q[0], c.q[1])),
            );
            figs.push(potential_field(
                robot,
                &kxd,
                REPORT_GRID,
                points.clone(),
                "potential-field",
            )?);
            figs.push(stiffness_maps(robot, &kxd, REPORT_GRID, points, "stiffness-map")?);
        }
    } else {
        notes.push("No cost landscape: the analysis computed no null-space optimum.".into());
    }
    if robot.name == "mrr-r1" {
        figs.push(crate::paper::trajectory_figure()?.0);
        notes.push(
            "The null-space trajectory figure is the seed paper's MRR-R1 simulation (its Fig. 9), reproduced \
             by the model, shown as the reference for this robot."
                .into(),
        );
    }
    Ok((figs, notes))
}

fn cost_curves(input: &ReportInput, robot: &Robot, o: &crate::input::OptimumInput) -> Vec<CostCurve> {
    // The curves' arc length starts at the first posture (as analyze traces them); tracing again here
    // places the postures and optima on that axis.
    let traced = input.postures.first().and_then(|p| {
        trace_self_motion(
            robot,
            &DVector::from_column_slice(&p.q),
            &SelfMotionOptions::default(),
        )
        .ok()
    });
    let arc_of = |q: &[f64]| -> Option<f64> {
        let curve = traced.as_ref()?;
        let (d, arc) = curve
            .points
            .iter()
            .map(|p| {
                let d =
                    p.q.iter()
                        .zip(q)
                        .map(|(a, b)| wrap(a - b).powi(2))
                        .sum::<f64>()
                        .sqrt();
                (d, p.arc_rad)
            })
            .min_by(|a, b| a.0.total_cmp(&b.0))?;
        (d < 0.05).then_some(arc)
    };
    let posture_arcs: Vec<(String, Option<f64>)> = input
        .postures
        .iter()
        .map(|p| (p.index.to_string(), arc_of(&p.q)))
        .collect();
    o.optima
        .iter()
        .filter_map(|c| {
            let curve = c.curve.clone()?;
            let value_at = |arc: f64| interpolate(&curve, arc);
            Some(CostCurve {
                criterion: c.criterion.clone(),
                y_desc: match c.criterion.as_str() {
                    "offdiag" => "u = ‖offdiag(Jᵀ Kxd J)‖ (N·m/rad)".into(),
                    "mismatch" => "‖Kx − Kxd‖_F / ‖Kxd‖_F (–)".into(),
                    other => format!("{other} (criterion units)"),
                },
                postures: posture_arcs
                    .iter()
                    .filter_map(|(l, a)| a.and_then(|a| value_at(a).map(|v| (l.clone(), a, v))))
                    .collect(),
                optimum: arc_of(&c.q).map(|a| (a, c.value)),
                curve,
            })
        })
        .collect()
}

fn wrap(d: f64) -> f64 {
    (d + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

fn interpolate(curve: &[(f64, f64)], x: f64) -> Option<f64> {
    curve.windows(2).find_map(|w| {
        let (a, b) = (w[0], w[1]);
        let (lo, hi) = if a.0 <= b.0 { (a, b) } else { (b, a) };
        (lo.0 <= x && x <= hi.0).then(|| {
            let t = if hi.0 > lo.0 {
                (x - lo.0) / (hi.0 - lo.0)
            } else {
                0.0
            };
            lo.1 + t * (hi.1 - lo.1)
        })
    })
}

/// Fig. 8a: u(q₁, q₂) with stream lines of −∇u.
pub(crate) fn potential_field(
    robot: &Robot,
    kxd: &DMatrix<f64>,
    grid: usize,
    points: Vec<(String, f64, f64)>,
    name: &str,
) -> Result<Figure> {
    let field = Field::sample(
        "u(q₁, q₂) = ‖offdiag(Jᵀ Kxd J)‖".into(),
        robot,
        grid,
        landscape::FULL,
        landscape::FULL,
        |j| Some(offdiag_cost(j, kxd)),
    );
    let fig = FieldFigure {
        fields: vec![field],
        colour_desc: "u (N·m/rad)".into(),
        stream_lines: stream_lines(robot, kxd, landscape::FULL, 14),
        points,
        legend_note: format!("Kxd = {} N/m", crate::escape::num(kxd.norm())),
    };
    crate::figure::figure!(
        name,
        "Potential field of the off-diagonal cost (paper's Fig. 8a)".into(),
        "The cost u(q) = ‖off-diagonal elements of Jᵀ Kxd J‖ over joint space, with stream lines of −∇u: \
         the null-space gradient step moves the posture along them."
            .into(),
        (820, 700),
        |root| landscape::draw_fields(root, &fig)
    )
}

/// Fig. 8b: the TCP stiffness from K_j = diag(Jᵀ Kxd J), by the paper's pseudo-inverse congruence and by
/// series compliance, on one colour scale.
pub(crate) fn stiffness_maps(
    robot: &Robot,
    kxd: &DMatrix<f64>,
    grid: usize,
    points: Vec<(String, f64, f64)>,
    name: &str,
) -> Result<Figure> {
    let m = kxd.nrows();
    let scalar = move |k: DMatrix<f64>| if m == 1 { k[(0, 0)] } else { k.norm() };
    let map = |title: &str, map: StiffnessMap| {
        Field::sample(title.into(), robot, grid, landscape::FULL, landscape::FULL, |j| {
            achieved_stiffness(j, kxd, &JointStiffnessChoice::RequiredDiagonal, map)
                .ok()
                .map(scalar)
        })
    };
    let pinv = map(
        "pseudo-inverse congruence J⁺ᵀ K J⁺ (paper)",
        StiffnessMap::PseudoInverseCongruence,
    );
    let series = map("series compliance (J K⁻¹ Jᵀ)⁻¹", StiffnessMap::SeriesCompliance);
    let fields: Vec<Field> = [pinv, series].into_iter().filter(|f| !all_undefined(f)).collect();
    let fig = FieldFigure {
        fields,
        colour_desc: if m == 1 {
            "kx (N/m)".into()
        } else {
            "‖Kx‖_F (N/m)".into()
        },
        stream_lines: Vec::new(),
        points,
        legend_note: format!(
            "grey: singular (K_j not positive); Kxd = {} N/m",
            crate::escape::num(kxd.norm())
        ),
    };
    crate::figure::figure!(
        name,
        "TCP stiffness map over joint space (paper's Fig. 8b, and series compliance)".into(),
        format!(
            "The TCP stiffness that monoarticular joints K_j = diag(Jᵀ Kxd J) give, by the paper's \
             pseudo-inverse congruence (left) and by series compliance (right), on one colour scale. {}",
            crate::summary::CONVENTIONS
        ),
        (1400, 700),
        |root| landscape::draw_fields(root, &fig)
    )
}

/// Writes the figures' SVG and PNG files under `dir/figures/`.
pub(crate) fn write_figures(dir: &Path, figures: &[Figure]) -> Result<Vec<FigureFiles>> {
    figures.iter().map(|f| write_figure(dir, f)).collect()
}

/// Writes one figure's SVG and PNG files under `dir/figures/`.
pub(crate) fn write_figure(dir: &Path, f: &Figure) -> Result<FigureFiles> {
    let fig_dir = dir.join("figures");
    create_dir(&fig_dir)?;
    let svg = fig_dir.join(format!("{}.svg", f.name));
    let png = fig_dir.join(format!("{}.png", f.name));
    write(&svg, f.svg.as_bytes())?;
    write(&png, &f.png)?;
    Ok(FigureFiles {
        name: f.name.clone(),
        title: f.title.clone(),
        svg,
        png,
    })
}

pub(crate) fn create_dir(path: &Path) -> Result<()> {
    std::fs::create_dir_all(path).map_err(|source| ReportError::Io {
        path: path.to_path_buf(),
        source,
    })
}

pub(crate) fn write(path: &Path, bytes: &[u8]) -> Result<()> {
    std::fs::write(path, bytes).map_err(|source| ReportError::Io {
        path: path.to_path_buf(),
        source,
    })
}
