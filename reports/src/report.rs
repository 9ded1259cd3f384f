//! From the input to the report's figures.

use nalgebra::{DMatrix, DVector};
use nullstiff_model::{Robot, SelfMotionOptions, TaskAxis, trace_self_motion};
use nullstiff_schemas::results::{ComparedPosture, Optimum};

use crate::error::{ReportError, Result};
use crate::figure::Figure;
use crate::input::ReportInput;
use crate::paper_figures::{potential_field, stiffness_maps};
use crate::plots::compare::{ElementSeries, JointComparison, KxComparison};
use crate::plots::landscape::CostCurve;
use crate::plots::loads::{LoadFigure, LoadPanel};
use crate::plots::robot::{Pose, RobotDrawing};
use crate::plots::{compare, landscape, loads, robot as robot_plot};
use crate::summary::element_names;

/// Grid cells per axis of the joint-space fields in reports (the paper figures use more): 60² rectangles
/// keep each inline SVG field near 400 kB.
const REPORT_GRID: usize = 60;

/// A matrix of the input, `None` when empty (not measured), an error when present with the wrong shape.
fn matrix<'a>(
    posture: usize,
    what: &'static str,
    k: &'a DMatrix<f64>,
    m: usize,
) -> Result<Option<&'a DMatrix<f64>>> {
    if k.is_empty() {
        return Ok(None);
    }
    if k.shape() != (m, m) {
        return Err(ReportError::Shape {
            posture,
            what,
            rows: k.nrows(),
            cols: k.ncols(),
            expected: m,
        });
    }
    Ok(Some(k))
}

/// The parsed matrices of one posture.
struct Matrices<'a> {
    kx: Option<&'a DMatrix<f64>>,
    stderr: Option<&'a DMatrix<f64>>,
    predicted: Option<&'a DMatrix<f64>>,
    cct: Option<&'a DMatrix<f64>>,
    truth: Option<&'a DMatrix<f64>>,
}

fn matrices(p: &ComparedPosture, m: usize) -> Result<Matrices<'_>> {
    let i = p.fit.index;
    Ok(Matrices {
        kx: matrix(i, "kx", &p.fit.kx, m)?,
        stderr: matrix(i, "kx_stderr", &p.fit.kx_stderr, m)?,
        predicted: matrix(i, "kx_predicted", &p.kx_predicted, m)?,
        cct: matrix(i, "kx_predicted_cct", &p.kx_predicted_cct, m)?,
        truth: match &p.kx_true {
            Some(t) => matrix(i, "kx_true", t, m)?,
            None => None,
        },
    })
}

fn label(p: &ComparedPosture) -> String {
    format!("posture {}", p.fit.index)
}

fn chain(robot: &Robot, q: &DVector<f64>) -> Result<Vec<[f64; 3]>> {
    let state = robot.kinematics(q)?;
    let mut pts: Vec<[f64; 3]> = state.joint_points_m.iter().map(|p| [p.x, p.y, p.z]).collect();
    let t = state.base_from_tcp.translation.vector;
    pts.push([t.x, t.y, t.z]);
    Ok(pts)
}

/// All figures of a report, and notes on the ones left out.
pub(crate) fn figures(input: &ReportInput, robot: &Robot) -> Result<(Vec<Figure>, Vec<String>)> {
    let m = robot.task().dim();
    let postures = &input.comparison.postures;
    let parsed: Vec<Matrices> = postures.iter().map(|p| matrices(p, m)).collect::<Result<_>>()?;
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
    for (p, k) in postures.iter().zip(&parsed) {
        poses.push(Pose {
            label: label(p),
            chain_m: chain(robot, &p.fit.q)?,
            kx: k.kx.cloned(),
            stderr: k.stderr.cloned(),
            predicted: k.predicted.cloned(),
            truth: k.truth.cloned(),
        });
    }
    let drawing = RobotDrawing {
        poses,
        task_row_of_axis,
    };
    let planes = if task_row_of_axis[2].is_some() { 2 } else { 1 };
    let n = postures.len().max(1);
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
        panels: postures
            .iter()
            .zip(&parsed)
            .map(|(p, k)| LoadPanel {
                label: label(p),
                loads: p
                    .fit
                    .loads
                    .iter()
                    .map(|l| {
                        (
                            l.force_n.iter().copied().collect(),
                            l.displacement_m.iter().copied().collect(),
                        )
                    })
                    .collect(),
                compliance: k.predicted.and_then(|kx| kx.clone().try_inverse()),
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
    let elements = element_names(&input.comparison.task, m)
        .into_iter()
        .map(|(i, j, name)| {
            let pick = |f: &dyn for<'m> Fn(&Matrices<'m>) -> Option<&'m DMatrix<f64>>| -> Vec<Option<f64>> {
                parsed.iter().map(|k| f(k).map(|x| x[(i, j)])).collect()
            };
            ElementSeries {
                name,
                measured: pick(&|k| k.kx),
                stderr: pick(&|k| k.stderr),
                predicted: pick(&|k| k.predicted),
                predicted_cct: pick(&|k| k.cct),
                truth: pick(&|k| k.truth),
            }
        })
        .collect::<Vec<_>>();
    let kx_cmp = KxComparison {
        postures: postures.iter().map(|p| p.fit.index.to_string()).collect(),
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
    let js = &input.comparison.joint_stiffness;
    let list = |v: &Option<DVector<f64>>| v.as_ref().map(|v| v.iter().copied().collect());
    let joints = JointComparison {
        names: if input.joint_names.is_empty() {
            robot.joints().iter().map(|j| j.name.clone()).collect()
        } else {
            input.joint_names.clone()
        },
        values: js.values.clone(),
        stderr: js.stderr.clone(),
        source: js.source.to_string(),
        nominal: list(&input.nominal_joint_stiffness),
        truth: list(&input.true_joint_stiffness),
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
    if let Some(o) = &input.comparison.optimum {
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
            let kxd = matrix(0, "optimum kxd", &o.kxd, m)?
                .cloned()
                .unwrap_or_else(|| DMatrix::identity(m, m));
            let mut points: Vec<(String, f64, f64)> = postures
                .iter()
                .filter(|p| p.fit.q.len() == 2)
                .map(|p| (p.fit.index.to_string(), p.fit.q[0], p.fit.q[1]))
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
        figs.push(crate::paper_figures::trajectory_figure()?.0);
        notes.push(
            "The null-space trajectory figure is the seed paper's MRR-R1 simulation (its Fig. 9), reproduced \
             by the model, shown as the reference for this robot."
                .into(),
        );
    }
    Ok((figs, notes))
}

fn cost_curves(input: &ReportInput, robot: &Robot, o: &Optimum) -> Vec<CostCurve> {
    // The curves' arc length starts at the first posture (as analyze traces them); tracing again here
    // places the postures and optima on that axis.
    let postures = &input.comparison.postures;
    let traced = postures
        .first()
        .and_then(|p| trace_self_motion(robot, &p.fit.q, &SelfMotionOptions::default()).ok());
    let arc_of = |q: &DVector<f64>| -> Option<f64> {
        let curve = traced.as_ref()?;
        let (d, arc) = curve
            .points
            .iter()
            .map(|p| {
                let d =
                    p.q.iter()
                        .zip(q.iter())
                        .map(|(a, b)| wrap(a - b).powi(2))
                        .sum::<f64>()
                        .sqrt();
                (d, p.arc_rad)
            })
            .min_by(|a, b| a.0.total_cmp(&b.0))?;
        (d < 0.05).then_some(arc)
    };
    let posture_arcs: Vec<(String, Option<f64>)> = postures
        .iter()
        .map(|p| (p.fit.index.to_string(), arc_of(&p.fit.q)))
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
