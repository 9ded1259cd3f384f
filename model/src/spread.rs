//! Postures along a TCP point's self-motion: the dense curve of one period through a posture, its
//! acceptable stretches, and points spread evenly in arc length over them. `datasets` spreads a
//! trial's postures with it, and `analyze plan` compares its plans with that even spread.

use nalgebra::DVector;

use crate::error::Result;
use crate::linalg::{PinvOptions, pinv};
use crate::robot::Robot;
use crate::selfmotion::{SelfMotionOptions, continue_self_motion, wrapped_distance};

/// A default reference posture for a robot: known good ones for the presets.
pub fn default_q0(robot: &Robot) -> DVector<f64> {
    match robot.name.as_str() {
        "mrr-r1" => crate::paper::mrr_r1_start_q(),
        "sia10f-planar" => DVector::from_vec(vec![0.3, 1.2, -0.9]),
        "sia10f" => DVector::from_vec(vec![0.0, 0.7, 0.0, -1.3, 0.0, 0.9, 0.0]),
        _ => DVector::from_fn(robot.dof(), |i, _| if i % 2 == 0 { 0.3 } else { 0.9 }),
    }
}

/// Which points of `curve` a trial may use: within the joint limits, and J's condition number
/// σ_max/σ_min at most `max_condition`.
pub fn acceptable(robot: &Robot, curve: &[DVector<f64>], max_condition: f64) -> Vec<bool> {
    let condition = |q: &DVector<f64>| -> f64 {
        robot
            .kinematics(q)
            .ok()
            .and_then(|s| pinv(&s.jacobian(), &PinvOptions::default()).ok())
            .map_or(f64::INFINITY, |p| p.condition())
    };
    curve
        .iter()
        .map(|q| robot.within_limits(q) && condition(q) <= max_condition)
        .collect()
}

/// The smallest joint-space distance between two of `postures` (∞ for fewer than two).
pub fn smallest_separation(postures: &[DVector<f64>]) -> f64 {
    let mut smallest = f64::INFINITY;
    for (i, a) in postures.iter().enumerate() {
        for b in &postures[..i] {
            smallest = smallest.min((a - b).norm());
        }
    }
    smallest
}

/// Cumulative joint-space arc length along `curve` (rad), 0 at its first point.
pub fn arc_lengths(curve: &[DVector<f64>]) -> Vec<f64> {
    let mut s = Vec::with_capacity(curve.len());
    let mut total = 0.0;
    for (i, q) in curve.iter().enumerate() {
        if i > 0 {
            total += (q - &curve[i - 1]).norm();
        }
        s.push(total);
    }
    s
}

/// The maximal stretches of consecutive acceptable points: (first index, last index, arc length rad).
pub fn acceptable_runs(curve: &[DVector<f64>], good: &[bool]) -> Vec<(usize, usize, f64)> {
    let s = arc_lengths(curve);
    let mut runs = Vec::new();
    let mut start = None;
    for i in 0..=good.len() {
        match (start, good.get(i).copied().unwrap_or(false)) {
            (None, true) => start = Some(i),
            (Some(first), false) => {
                runs.push((first, i - 1, s[i - 1] - s[first]));
                start = None;
            }
            _ => {}
        }
    }
    runs
}

/// Indices of `count` points evenly spread in arc length over the acceptable stretches, in curve order.
pub fn spread_picks(curve: &[DVector<f64>], good: &[bool], count: usize) -> Vec<usize> {
    let s = arc_lengths(curve);
    let runs = acceptable_runs(curve, good);
    let total: f64 = runs.iter().map(|r| r.2).sum();
    let good_indices: Vec<usize> = (0..good.len()).filter(|&i| good[i]).collect();
    if total <= 0.0 {
        // Isolated acceptable points only: spread by count instead.
        return (0..count)
            .map(|k| good_indices[(2 * k + 1) * good_indices.len() / (2 * count)])
            .collect();
    }
    (0..count)
        .map(|k| {
            // Position along the acceptable stretches laid end to end.
            let mut u = (k as f64 + 0.5) * total / count as f64;
            for (r, &(first, last, length)) in runs.iter().enumerate() {
                if u <= length || r + 1 == runs.len() {
                    let target = s[first] + u.min(length);
                    return (first..=last)
                        .min_by(|&a, &b| (s[a] - target).abs().total_cmp(&(s[b] - target).abs()))
                        .unwrap_or(first);
                }
                u -= length;
            }
            good_indices[0]
        })
        .collect()
}

/// A one-dimensional self-motion curve through `q0`, ordered along it, dense enough to pick postures
/// from and to move along between them.
pub fn self_motion_curve(robot: &Robot, q0: &DVector<f64>) -> Result<Vec<DVector<f64>>> {
    let opts = SelfMotionOptions {
        max_points: 700,
        ..SelfMotionOptions::default()
    };
    let curve = continue_self_motion(robot, q0, &opts)?;
    let points: Vec<DVector<f64>> = curve.points.into_iter().map(|p| DVector::from_vec(p.q)).collect();
    Ok(one_period(robot, points, opts.step_rad))
}

/// The curve up to where it first comes back to its first point: a closed self-motion traced from
/// both ends (or round more than once) covers part of its loop twice, and postures spread over the
/// repeat would come in near-identical pairs. The tracer's own closure test misses a loop whose
/// points come back more than ¾ of a step from the start, so this looks within two steps.
fn one_period(robot: &Robot, curve: Vec<DVector<f64>>, step_rad: f64) -> Vec<DVector<f64>> {
    let Some(first) = curve.first() else {
        return curve;
    };
    let distance = |q: &DVector<f64>| wrapped_distance(robot, q, first);
    let Some(left) = curve.iter().position(|q| distance(q) > 10.0 * step_rad) else {
        return curve;
    };
    let near = |i: &usize| distance(&curve[*i]) < 2.0 * step_rad;
    let Some(arrival) = (left..curve.len()).find(near) else {
        return curve;
    };
    // Where the curve is nearest its start on its first way back.
    let end = (arrival..curve.len())
        .take_while(near)
        .min_by(|&a, &b| distance(&curve[a]).total_cmp(&distance(&curve[b])))
        .unwrap_or(arrival);
    curve.into_iter().take(end).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_loop_traced_from_both_ends_is_cut_to_one_period() {
        // The planar 3R's self-motion is a closed loop that the tracer goes round more than once.
        let r = crate::RobotDescription::read("sia10f-planar")
            .unwrap()
            .into_robot();
        let q0 = default_q0(&r);
        let raw = continue_self_motion(
            &r,
            &q0,
            &SelfMotionOptions {
                max_points: 700,
                ..SelfMotionOptions::default()
            },
        )
        .unwrap()
        .points;
        let curve = self_motion_curve(&r, &q0).unwrap();
        assert!(curve.len() < raw.len(), "{} of {}", curve.len(), raw.len());
        // No point comes back to another, except the ends, which meet.
        let n = curve.len();
        for (i, a) in curve.iter().enumerate() {
            for (j, b) in curve.iter().enumerate().skip(i + 20) {
                if n - (j - i) >= 20 {
                    assert!((a - b).norm() > 0.02, "point {j} comes back to {i} of {n}");
                }
            }
        }
        // The loop closes: its last point is within two steps of its first.
        assert!((&curve[0] - curve.last().unwrap()).norm() < 0.03);
    }
}
