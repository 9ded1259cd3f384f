//! The trajectories `acquire run` sends: from one planned posture to the next along the self-motion
//! (the TCP stays where it is), timed so that no joint exceeds the speed limit and the arm starts and
//! stops smoothly.

use nalgebra::DVector;
use nullstiff_model::{Robot, SelfMotionOptions, correct_onto};

use crate::error::{AcquireError, Result};

/// Largest joint step between two points of a path (rad): small enough that the corrector returns
/// every step to the same branch of the self-motion.
const STEP_RAD: f64 = 0.02;
/// Steps after which a walk along the self-motion that has not arrived gives up.
const MAX_STEPS: usize = 20_000;

/// A timed path: points (rad) and the time each is due from the start (s).
#[derive(Debug, Clone, PartialEq)]
pub struct TimedPath {
    /// Joint positions, the first where the arm starts.
    pub points: Vec<DVector<f64>>,
    /// Seconds from the start, one per point.
    pub due_s: Vec<f64>,
}

/// The posture `to`, reached from `from` along the self-motion through `from`'s TCP pose: each step
/// goes straight toward `to` in joint space, then back onto the self-motion. `from` and `to` must hold
/// the TCP at the same place (two postures of one plan).
pub fn along_self_motion(robot: &Robot, from: &DVector<f64>, to: &DVector<f64>) -> Result<Vec<DVector<f64>>> {
    let target = robot.kinematics(from)?.base_from_tcp;
    let options = SelfMotionOptions::default();
    let mut points = vec![from.clone()];
    let mut q = from.clone();
    for _ in 0..MAX_STEPS {
        let left = to - &q;
        let distance = left.amax();
        if distance <= STEP_RAD {
            points.push(to.clone());
            return Ok(points);
        }
        let next = correct_onto(robot, &(&q + left * (STEP_RAD / distance)), &target, &options)?;
        if (&next - &q).amax() < 1e-9 {
            break;
        }
        q = next;
        points.push(q.clone());
    }
    Err(AcquireError::Run(format!(
        "no path along the self-motion reaches {:?} from {:?}: do both postures hold the TCP at the \
         same place?",
        to.as_slice(),
        from.as_slice()
    )))
}

/// A straight joint-space path from `from` to `to` (the TCP moves: only before any load).
pub fn straight(from: &DVector<f64>, to: &DVector<f64>) -> Vec<DVector<f64>> {
    let steps = ((to - from).amax() / STEP_RAD).ceil().max(1.0) as usize;
    (0..=steps)
        .map(|k| from + (to - from) * (k as f64 / steps as f64))
        .collect()
}

/// The quintic smoothstep: zero velocity and acceleration at both ends; its peak rate is 15/8.
fn smoothstep(s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
}
const SMOOTHSTEP_PEAK_RATE: f64 = 15.0 / 8.0;

/// Times `points` so that the fastest joint's speed, at the profile's peak, is `max_speed_rad_per_s`.
pub fn timed(points: Vec<DVector<f64>>, max_speed_rad_per_s: f64) -> TimedPath {
    // Progress along the path, measured by the joint that moves most in each step.
    let mut progress = vec![0.0];
    for pair in points.windows(2) {
        let step = (&pair[1] - &pair[0]).amax();
        progress.push(progress.last().copied().unwrap_or(0.0) + step);
    }
    let length = progress.last().copied().unwrap_or(0.0);
    let duration_s = (length / max_speed_rad_per_s * SMOOTHSTEP_PEAK_RATE).max(0.1);
    let mut due_s: Vec<f64> = progress
        .iter()
        .map(|&p| {
            // The time at which the smoothstep has covered this share of the path (bisection).
            let share = if length > 0.0 { p / length } else { 1.0 };
            let (mut lo, mut hi) = (0.0, 1.0);
            for _ in 0..50 {
                let mid = 0.5 * (lo + hi);
                if smoothstep(mid) < share {
                    lo = mid
                } else {
                    hi = mid
                }
            }
            hi * duration_s
        })
        .collect();
    // The sum of the steps rounds: the last point is due at the end, exactly.
    if let Some(last) = due_s.last_mut() {
        *last = duration_s;
    }
    TimedPath { points, due_s }
}

/// Whether every point is within the joint limits; the error names the first that is not.
pub fn check_limits(robot: &Robot, points: &[DVector<f64>], what: &str) -> Result<()> {
    for q in points {
        for (joint, &v) in robot.joints().iter().zip(q.iter()) {
            if !joint.within_limits(v) {
                return Err(AcquireError::Run(format!(
                    "{what}: {} = {v:.4} rad is outside its limits [{}, {}]; nothing was sent",
                    joint.name, joint.lower, joint.upper
                )));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn planar() -> Robot {
        Robot::preset("sia10f-planar").unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn a_path_along_the_self_motion_keeps_the_tcp_in_place_and_ends_at_the_posture() {
        let robot = planar();
        let curve =
            nullstiff_model::spread::self_motion_curve(&robot, &nullstiff_model::spread::default_q0(&robot))
                .unwrap_or_else(|e| panic!("{e}"));
        let (from, to) = (&curve[0], &curve[curve.len() / 8]);
        let path = along_self_motion(&robot, from, to).unwrap_or_else(|e| panic!("{e}"));
        let tcp = |q: &DVector<f64>| {
            robot
                .kinematics(q)
                .unwrap_or_else(|e| panic!("{e}"))
                .base_from_tcp
        };
        let start = tcp(from).translation.vector;
        for q in &path {
            assert!((tcp(q).translation.vector - start).norm() < 1e-9);
        }
        assert_eq!(path.last(), Some(to));
        assert!(path.windows(2).all(|w| (&w[1] - &w[0]).amax() <= STEP_RAD + 1e-9));
    }

    #[test]
    fn a_timed_path_keeps_every_joint_below_the_speed_limit_and_starts_and_stops_at_rest() {
        let from = DVector::from_vec(vec![0.0, 0.0]);
        let to = DVector::from_vec(vec![1.0, -0.5]);
        let path = timed(straight(&from, &to), 0.5);
        let mut fastest = 0.0f64;
        for (w, t) in path.points.windows(2).zip(path.due_s.windows(2)) {
            fastest = fastest.max((&w[1] - &w[0]).amax() / (t[1] - t[0]));
        }
        assert!(fastest <= 0.5 * 1.02, "{fastest}");
        assert!(fastest >= 0.5 * 0.9, "{fastest}");
        let n = path.due_s.len();
        let first = 0.02 / (path.due_s[1] - path.due_s[0]);
        let last = 0.02 / (path.due_s[n - 1] - path.due_s[n - 2]);
        assert!(first < 0.1 && last < 0.1, "{first} {last}");
        assert!(
            (path.due_s[n - 1] - 2.0 * 1.875).abs() < 1e-6,
            "{:?}",
            path.due_s.last()
        );
    }

    #[test]
    fn a_posture_outside_the_limits_is_refused_by_name() {
        // The SIA10F's URDF has limits (the planar chain's joints have none).
        let robot = Robot::preset("sia10f").unwrap_or_else(|e| panic!("{e}"));
        let mut q = DVector::zeros(robot.dof());
        q[1] = robot.joints()[1].upper + 0.1;
        let e = check_limits(&robot, &[q], "posture 0").unwrap_err().to_string();
        assert!(
            e.contains("posture 0") && e.contains(&robot.joints()[1].name),
            "{e}"
        );
    }
}
