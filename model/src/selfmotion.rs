//! The self-motion manifold { q : f(q) = x₀ } of a fixed TCP: tracing it (r = 1), optimising a criterion
//! on it, and a natural coordinate along it.

use nalgebra::{DVector, Isometry3, Vector3};
use serde::Serialize;

use crate::error::{ModelError, Result};
use crate::linalg::{PinvOptions, null_basis, pinv};
use crate::nullspace::Criterion;
use crate::robot::{JointKind, Robot};

/// Settings of tracing and optimisation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SelfMotionOptions {
    /// Arc-length step of the predictor along the null-space tangent (rad of joint motion).
    pub step_rad: f64,
    /// Most points traced in each direction.
    pub max_points: usize,
    /// The corrector stops when the task error is below this (m, rad).
    pub corrector_tolerance: f64,
    /// Most Newton iterations of the corrector.
    pub corrector_iterations: usize,
    /// Projected-gradient iterations per start (r > 1).
    pub max_iterations: usize,
    /// Projected-gradient stops when ‖P∇c‖ ≤ this · ‖∇c‖ (the gradient has no component left along
    /// the self-motion, relative to its size).
    pub gradient_tolerance: f64,
    /// Starting step of the projected-gradient line search (rad).
    pub initial_step_rad: f64,
    /// Starts of the multi-start search for r > 1 (the given posture plus ± offsets along the null basis).
    pub starts: usize,
    /// Size of those offsets (rad).
    pub start_offset_rad: f64,
}

impl Default for SelfMotionOptions {
    fn default() -> Self {
        Self {
            step_rad: 0.01,
            max_points: 20_000,
            corrector_tolerance: 1e-12,
            corrector_iterations: 20,
            max_iterations: 500,
            gradient_tolerance: 1e-7,
            initial_step_rad: 0.1,
            starts: 9,
            start_offset_rad: 0.5,
        }
    }
}

/// Returns `q` to the manifold f(q) = target by Newton's method with the pseudo-inverse.
pub fn correct_onto(
    robot: &Robot,
    q: &DVector<f64>,
    target: &Isometry3<f64>,
    opts: &SelfMotionOptions,
) -> Result<DVector<f64>> {
    let mut q = q.clone();
    let undamped = PinvOptions {
        max_damping: 0.0,
        ..PinvOptions::default()
    };
    let mut error = f64::INFINITY;
    for _ in 0..opts.corrector_iterations {
        let state = robot.kinematics(&q)?;
        let e = state.task_error_to(target);
        error = e.norm();
        if error <= opts.corrector_tolerance {
            return Ok(q);
        }
        q += pinv(&state.jacobian(), &undamped)?.matrix * e;
    }
    // Newton stalls at round-off: accept anything close to the tolerance.
    if error <= opts.corrector_tolerance.max(1e-10) {
        Ok(q)
    } else {
        Err(ModelError::CorrectorFailed {
            error,
            iterations: opts.corrector_iterations,
        })
    }
}

/// One point of a traced self-motion curve.
#[derive(Debug, Clone, Serialize)]
pub struct ManifoldPoint {
    /// Signed arc length from the start posture (rad of joint motion).
    pub arc_rad: f64,
    /// Joint coordinates (rad).
    pub q: Vec<f64>,
}

/// A traced self-motion curve (r = 1), ordered by arc length.
#[derive(Debug, Clone, Serialize)]
pub struct SelfMotionCurve {
    /// Points in order of arc length.
    pub points: Vec<ManifoldPoint>,
    /// Whether the curve closed on itself (up to 2π turns of revolute joints).
    pub closed: bool,
}

/// The joint-space distance of `a` and `b`, each revolute joint's difference wrapped to (−π, π].
pub(crate) fn wrapped_distance(robot: &Robot, a: &DVector<f64>, b: &DVector<f64>) -> f64 {
    robot
        .joints()
        .iter()
        .zip(a.iter().zip(b.iter()))
        .map(|(j, (x, y))| {
            let d = x - y;
            let d = if j.kind == JointKind::Revolute {
                (d + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
            } else {
                d
            };
            d * d
        })
        .sum::<f64>()
        .sqrt()
}

/// The unit tangent of the self-motion at `q` that continues `previous` (`None` at the start of a trace).
///
/// For r = 1 it is the null-space basis vector, turned to agree with `previous`. For r > 1 the null
/// space has several directions; projecting the previous tangent onto the new null space keeps the path
/// going the way it went instead of jumping between basis vectors, and the path ends (`None`) where
/// nothing of that direction is left.
fn tangent(robot: &Robot, q: &DVector<f64>, previous: Option<&DVector<f64>>) -> Result<Option<DVector<f64>>> {
    let j = robot.kinematics(q)?.jacobian();
    if robot.redundancy() > 1 {
        let start;
        let previous = match previous {
            Some(p) => p,
            None => {
                start = null_basis(&j, &PinvOptions::default())?.column(0).into_owned();
                &start
            }
        };
        let jp = pinv(&j, &PinvOptions::default())?.matrix;
        let projected = crate::linalg::null_projector(&j, &jp) * previous;
        return Ok((projected.norm() >= 1e-9).then(|| projected.normalize()));
    }
    let basis = null_basis(&j, &PinvOptions::default())?;
    if basis.ncols() != 1 {
        return Err(ModelError::NoRedundancy {
            joints: robot.dof(),
            task_dims: robot.dof() - basis.ncols(),
        });
    }
    let t = basis.column(0).into_owned();
    Ok(Some(match previous {
        Some(p) if p.dot(&t) < 0.0 => -t,
        _ => t,
    }))
}

/// Traces the self-motion curve through `q0` (redundancy 1) by predictor–corrector, in both directions,
/// until it closes, meets a joint limit or reaches `max_points`.
pub fn trace_self_motion(
    robot: &Robot,
    q0: &DVector<f64>,
    opts: &SelfMotionOptions,
) -> Result<SelfMotionCurve> {
    robot.check_q(q0)?;
    if robot.redundancy() != 1 {
        return Err(ModelError::NoRedundancy {
            joints: robot.dof(),
            task_dims: robot.task().dim(),
        });
    }
    continue_self_motion(robot, q0, opts)
}

/// A one-dimensional path along the self-motion manifold through `q0`, for any redundancy ≥ 1, by
/// predictor–corrector in both directions until it closes, meets a joint limit or reaches `max_points`.
///
/// For r = 1 it is [`trace_self_motion`]'s curve. For r > 1 it follows the first null direction at `q0`
/// and, at every step, the previous direction projected onto the new null space; it ends early where that
/// projection vanishes.
pub fn continue_self_motion(
    robot: &Robot,
    q0: &DVector<f64>,
    opts: &SelfMotionOptions,
) -> Result<SelfMotionCurve> {
    robot.check_q(q0)?;
    if robot.redundancy() < 1 {
        return Err(ModelError::NoRedundancy {
            joints: robot.dof(),
            task_dims: robot.task().dim(),
        });
    }
    let target = robot.kinematics(q0)?.base_from_tcp;
    let start = correct_onto(robot, q0, &target, opts)?;
    let mut forward = vec![ManifoldPoint {
        arc_rad: 0.0,
        q: start.iter().copied().collect(),
    }];
    let mut backward = Vec::new();
    let mut closed = false;
    for direction in [1.0, -1.0] {
        let mut q = start.clone();
        let Some(first) = tangent(robot, &q, None)? else {
            continue;
        };
        let mut t = first * direction;
        let mut arc = 0.0;
        for i in 0..opts.max_points {
            let predicted = &q + &t * opts.step_rad;
            let next = correct_onto(robot, &predicted, &target, opts)?;
            if !robot.within_limits(&next) {
                break;
            }
            arc += direction * (&next - &q).norm();
            let following = tangent(robot, &next, Some(&t))?;
            q = next;
            if i > 2 && wrapped_distance(robot, &q, &start) < 0.75 * opts.step_rad {
                closed = true;
                break;
            }
            let point = ManifoldPoint {
                arc_rad: arc,
                q: q.iter().copied().collect(),
            };
            if direction > 0.0 {
                forward.push(point)
            } else {
                backward.push(point)
            }
            match following {
                Some(f) => t = f,
                None => break,
            }
        }
        if closed {
            break;
        }
    }
    backward.reverse();
    backward.extend(forward);
    Ok(SelfMotionCurve {
        points: backward,
        closed,
    })
}

/// How the optimum was found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum OptimumMethod {
    /// r = 1: the whole curve was traced; the optimum is global along it.
    CurveTrace,
    /// r > 1: projected gradient from several starts on the manifold.
    MultiStartProjectedGradient,
}

/// The optimum posture on a self-motion manifold.
#[derive(Debug, Clone, Serialize)]
pub struct Optimum {
    /// Optimal joint coordinates (rad).
    pub q: Vec<f64>,
    /// Criterion value there.
    pub value: f64,
    /// Criterion value at the start posture.
    pub start_value: f64,
    /// How it was found.
    pub method: OptimumMethod,
    /// Criterion evaluations or gradient iterations spent.
    pub iterations: usize,
    /// The traced curve with the criterion at each point (r = 1 only).
    pub curve: Option<Vec<(f64, f64)>>,
}

/// Finds the posture on the self-motion manifold of `q0`'s TCP that minimises `criterion`.
pub fn optimize_self_motion(
    robot: &Robot,
    q0: &DVector<f64>,
    criterion: &Criterion,
    opts: &SelfMotionOptions,
) -> Result<Optimum> {
    robot.check_q(q0)?;
    let start_value = criterion.value(&robot.kinematics(q0)?)?;
    match robot.redundancy() {
        r if r < 1 => Err(ModelError::NoRedundancy {
            joints: robot.dof(),
            task_dims: robot.task().dim(),
        }),
        1 => optimize_on_curve(robot, q0, criterion, opts, start_value),
        _ => optimize_projected_gradient(robot, q0, criterion, opts, start_value),
    }
}

fn optimize_on_curve(
    robot: &Robot,
    q0: &DVector<f64>,
    criterion: &Criterion,
    opts: &SelfMotionOptions,
    start_value: f64,
) -> Result<Optimum> {
    let curve = trace_self_motion(robot, q0, opts)?;
    let mut values = Vec::with_capacity(curve.points.len());
    for p in &curve.points {
        let q = DVector::from_column_slice(&p.q);
        values.push(criterion.value(&robot.kinematics_unchecked(&q))?);
    }
    let (best, _) = values
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))
        .ok_or(ModelError::CorrectorFailed {
            error: f64::NAN,
            iterations: 0,
        })?;
    // Refine between the neighbours by golden-section search on the chord, corrected onto the manifold.
    let target = robot.kinematics(q0)?.base_from_tcp;
    let at = |i: usize| DVector::from_column_slice(&curve.points[i].q);
    let lo = at(best.saturating_sub(1));
    let hi = at((best + 1).min(curve.points.len() - 1));
    let eval = |t: f64| -> Result<(f64, DVector<f64>)> {
        let q = correct_onto(robot, &(&lo + (&hi - &lo) * t), &target, opts)?;
        Ok((criterion.value(&robot.kinematics_unchecked(&q))?, q))
    };
    let (mut a, mut b) = (0.0_f64, 1.0_f64);
    let g = 0.5 * (5f64.sqrt() - 1.0);
    let mut best_q = at(best);
    let mut best_value = values[best];
    let mut evaluations = values.len();
    for _ in 0..60 {
        let c = b - g * (b - a);
        let d = a + g * (b - a);
        let (fc, qc) = eval(c)?;
        let (fd, qd) = eval(d)?;
        evaluations += 2;
        for (f, q) in [(fc, qc), (fd, qd)] {
            if f < best_value {
                best_value = f;
                best_q = q;
            }
        }
        if fc < fd {
            b = d
        } else {
            a = c
        }
        if b - a < 1e-9 {
            break;
        }
    }
    Ok(Optimum {
        q: best_q.iter().copied().collect(),
        value: best_value,
        start_value,
        method: OptimumMethod::CurveTrace,
        iterations: evaluations,
        curve: Some(
            curve
                .points
                .iter()
                .zip(values)
                .map(|(p, v)| (p.arc_rad, v))
                .collect(),
        ),
    })
}

fn optimize_projected_gradient(
    robot: &Robot,
    q0: &DVector<f64>,
    criterion: &Criterion,
    opts: &SelfMotionOptions,
    start_value: f64,
) -> Result<Optimum> {
    let target = robot.kinematics(q0)?.base_from_tcp;
    let basis = null_basis(&robot.kinematics(q0)?.jacobian(), &PinvOptions::default())?;
    let mut starts = vec![q0.clone()];
    'outer: for c in 0..basis.ncols() {
        for sign in [1.0, -1.0] {
            if starts.len() >= opts.starts.max(1) {
                break 'outer;
            }
            let offset = basis.column(c) * (sign * opts.start_offset_rad);
            if let Ok(q) = correct_onto(robot, &(q0 + offset), &target, opts)
                && robot.within_limits(&q)
            {
                starts.push(q);
            }
        }
    }
    let mut best: Option<(f64, DVector<f64>)> = None;
    let mut iterations = 0;
    for start in starts {
        let (value, q, its) = descend(robot, start, &target, criterion, opts)?;
        iterations += its;
        if best.as_ref().is_none_or(|(v, _)| value < *v) {
            best = Some((value, q));
        }
    }
    let (value, q) = best.ok_or(ModelError::CorrectorFailed {
        error: f64::NAN,
        iterations: 0,
    })?;
    Ok(Optimum {
        q: q.iter().copied().collect(),
        value,
        start_value,
        method: OptimumMethod::MultiStartProjectedGradient,
        iterations,
        curve: None,
    })
}

/// Projected gradient with Barzilai–Borwein steps and Armijo backtracking; each trial point is corrected
/// back onto the manifold. BB steps adapt to the curvature along the self-motion, which plain gradient
/// descent needs hundreds of iterations to feel its way through.
fn descend(
    robot: &Robot,
    mut q: DVector<f64>,
    target: &Isometry3<f64>,
    criterion: &Criterion,
    opts: &SelfMotionOptions,
) -> Result<(f64, DVector<f64>, usize)> {
    let (mut value, mut grad) = criterion.value_gradient(robot, &q)?;
    let mut previous: Option<(DVector<f64>, DVector<f64>)> = None;
    for iteration in 0..opts.max_iterations {
        let j = robot.kinematics_unchecked(&q).jacobian();
        let jp = pinv(&j, &PinvOptions::default())?.matrix;
        let projected = crate::linalg::null_projector(&j, &jp) * &grad;
        let slope = projected.norm_squared();
        if slope.sqrt() <= opts.gradient_tolerance * grad.norm() {
            return Ok((value, q, iteration));
        }
        let mut t = match &previous {
            Some((q_prev, pg_prev)) => {
                let s = &q - q_prev;
                let y = &projected - pg_prev;
                let sy = s.dot(&y);
                if sy > 0.0 {
                    s.norm_squared() / sy
                } else {
                    opts.initial_step_rad / slope.sqrt()
                }
            }
            None => opts.initial_step_rad / slope.sqrt(),
        };
        // Never move further than the initial step in one go.
        t = t.min(opts.initial_step_rad / slope.sqrt());
        let mut accepted = None;
        while t * slope.sqrt() > 1e-14 {
            if let Ok(candidate) = correct_onto(robot, &(&q - &projected * t), target, opts)
                && robot.within_limits(&candidate)
            {
                let (v, g) = criterion.value_gradient(robot, &candidate)?;
                if v <= value - 1e-4 * t * slope {
                    accepted = Some((candidate, v, g));
                    break;
                }
            }
            t *= 0.5;
        }
        let Some((candidate, v, g)) = accepted else {
            return Ok((value, q, iteration));
        };
        previous = Some((std::mem::replace(&mut q, candidate), projected));
        value = v;
        grad = g;
    }
    Ok((value, q, opts.max_iterations))
}

/// The natural coordinate along a robot's self-motion.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum SelfMotionCoordinateKind {
    /// Planar chains: the absolute angle of the last link, Σ qᵢ (rad).
    EndLinkAngle,
    /// 7-DOF S-R-S arms: the elbow swivel angle about the shoulder–wrist line (rad).
    ElbowSwivel,
    /// Otherwise: arc length along the traced curve (rad), available from [`trace_self_motion`].
    ArcLength,
}

/// The coordinate kind a robot uses.
pub fn self_motion_coordinate_kind(robot: &Robot) -> SelfMotionCoordinateKind {
    if robot.is_planar() {
        SelfMotionCoordinateKind::EndLinkAngle
    } else if robot.dof() == 7 {
        SelfMotionCoordinateKind::ElbowSwivel
    } else {
        SelfMotionCoordinateKind::ArcLength
    }
}

/// The self-motion coordinate of a posture, or `None` for [`SelfMotionCoordinateKind::ArcLength`].
pub fn self_motion_coordinate(robot: &Robot, q: &DVector<f64>) -> Result<Option<f64>> {
    let state = robot.kinematics(q)?;
    Ok(match self_motion_coordinate_kind(robot) {
        SelfMotionCoordinateKind::EndLinkAngle => Some(q.sum()),
        SelfMotionCoordinateKind::ElbowSwivel => {
            // Shoulder at joint 2, elbow at joint 4, wrist at joint 6 (S-L-E-U-R-B-T numbering).
            let s = state.joint_points_m[1].coords;
            let e = state.joint_points_m[3].coords;
            let w = state.joint_points_m[5].coords;
            Some(swivel_angle(&s, &e, &w))
        }
        SelfMotionCoordinateKind::ArcLength => None,
    })
}

/// Swivel angle of the elbow `e` about the shoulder–wrist axis, zero when the elbow points up (+z).
pub fn swivel_angle(s: &Vector3<f64>, e: &Vector3<f64>, w: &Vector3<f64>) -> f64 {
    let axis = (w - s).normalize();
    let reference = {
        let up = Vector3::z();
        let r = up - axis * axis.dot(&up);
        if r.norm() > 1e-6 {
            r.normalize()
        } else {
            (Vector3::x() - axis * axis.x).normalize()
        }
    };
    let elbow = e - s;
    let elbow = elbow - axis * axis.dot(&elbow);
    axis.dot(&reference.cross(&elbow)).atan2(reference.dot(&elbow))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn points(curve: &SelfMotionCurve) -> Vec<DVector<f64>> {
        curve
            .points
            .iter()
            .map(|p| DVector::from_column_slice(&p.q))
            .collect()
    }

    #[test]
    fn continuation_is_the_trace_for_one_redundant_dof() {
        let robot = Robot::preset("sia10f-planar").unwrap();
        let q0 = DVector::from_vec(vec![0.3, 1.2, -0.9]);
        let opts = SelfMotionOptions {
            max_points: 300,
            ..SelfMotionOptions::default()
        };
        let traced = trace_self_motion(&robot, &q0, &opts).unwrap();
        let continued = continue_self_motion(&robot, &q0, &opts).unwrap();
        assert_eq!(points(&traced), points(&continued));
        assert_eq!(traced.closed, continued.closed);
    }

    #[test]
    fn continuation_with_several_redundant_dofs_stays_on_the_manifold_in_even_steps() {
        let robot = Robot::preset("sia10f").unwrap();
        let q0 = DVector::from_vec(vec![0.0, 0.7, 0.0, -1.3, 0.0, 0.9, 0.0]);
        let opts = SelfMotionOptions {
            max_points: 100,
            ..SelfMotionOptions::default()
        };
        // The trace is for r = 1 only; the continuation takes any r ≥ 1.
        assert!(matches!(
            trace_self_motion(&robot, &q0, &opts),
            Err(ModelError::NoRedundancy { .. })
        ));
        let curve = continue_self_motion(&robot, &q0, &opts).unwrap();
        let qs = points(&curve);
        assert!(qs.len() > 100, "{} points", qs.len());
        assert!(qs.contains(&q0));
        let target = robot.kinematics(&q0).unwrap().base_from_tcp;
        for q in &qs {
            assert!(robot.kinematics(q).unwrap().task_error_to(&target).norm() < 1e-10);
        }
        for (pair, arcs) in qs.windows(2).zip(curve.points.windows(2)) {
            let step = (&pair[1] - &pair[0]).norm();
            assert!((step / opts.step_rad - 1.0).abs() < 0.05, "step {step}");
            assert!(arcs[1].arc_rad > arcs[0].arc_rad);
        }
        // Consecutive tangents keep their direction: the path does not turn back on itself.
        for w in qs.windows(3) {
            assert!((&w[1] - &w[0]).dot(&(&w[2] - &w[1])) > 0.0);
        }
    }
}
