//! The postures of a trial: spread along the self-motion manifold of one TCP point, with the dense
//! self-motion path between consecutive ones.

use nalgebra::DVector;
use nullstiff_model::{PinvOptions, Robot, SelfMotionOptions, continue_self_motion, pinv};

use crate::config::TrialConfig;
use crate::error::{DatasetsError, Result};

/// A default reference posture for a robot: known good ones for the presets.
pub fn default_q0(robot: &Robot) -> DVector<f64> {
    match robot.name.as_str() {
        "mrr-r1" => nullstiff_model::paper::mrr_r1_start_q(),
        "sia10f-planar" => DVector::from_vec(vec![0.3, 1.2, -0.9]),
        "sia10f" => DVector::from_vec(vec![0.0, 0.7, 0.0, -1.3, 0.0, 0.9, 0.0]),
        _ => DVector::from_fn(robot.dof(), |i, _| if i % 2 == 0 { 0.3 } else { 0.9 }),
    }
}

/// The postures `config` asks for, explicit or chosen along the self-motion, with the moves into them.
pub(super) fn plan_postures(robot: &Robot, config: &TrialConfig) -> Result<PosturePlan> {
    Ok(match &config.explicit_postures {
        Some(list) => {
            let postures: Vec<DVector<f64>> = list.iter().map(|q| DVector::from_column_slice(q)).collect();
            for q in &postures {
                robot.check_q(q)?;
            }
            let moves = (0..postures.len())
                .map(|p| {
                    if p == 0 {
                        Vec::new()
                    } else {
                        vec![postures[p - 1].clone(), postures[p].clone()]
                    }
                })
                .collect();
            (postures, moves)
        }
        None => {
            let q0 = config
                .q0_rad
                .as_ref()
                .map(|q| DVector::from_column_slice(q))
                .unwrap_or_else(|| default_q0(robot));
            robot.check_q(&q0)?;
            choose_postures(
                robot,
                &q0,
                config.postures,
                config.max_condition,
                config.min_posture_separation_rad,
            )?
        }
    })
}

/// Chosen postures and the dense self-motion path into each (empty for the first).
pub type PosturePlan = (Vec<DVector<f64>>, Vec<Vec<DVector<f64>>>);

/// Chooses `count` well-conditioned postures spread along the self-motion manifold of `q0`'s TCP point,
/// with the dense self-motion path between consecutive ones.
///
/// The postures sit evenly in arc length over the acceptable (well-conditioned, within limits) points
/// of the traced curve, taken together when they form several disjoint stretches, half a spacing in
/// from the ends of that set so that none sits on the conditioning limit. Every two of them are at
/// least `min_separation_rad` apart in joint space, or planning fails with
/// [`DatasetsError::PosturesTooClose`].
pub fn choose_postures(
    robot: &Robot,
    q0: &DVector<f64>,
    count: usize,
    max_condition: f64,
    min_separation_rad: f64,
) -> Result<PosturePlan> {
    let curve = self_motion_curve(robot, q0)?;
    let condition = |q: &DVector<f64>| -> f64 {
        robot
            .kinematics(q)
            .ok()
            .and_then(|s| pinv(&s.jacobian(), &PinvOptions::default()).ok())
            .map_or(f64::INFINITY, |p| p.condition())
    };
    let good: Vec<bool> = curve
        .iter()
        .map(|q| condition(q) <= max_condition && robot.within_limits(q))
        .collect();
    let found = good.iter().filter(|&&g| g).count();
    if found < count {
        return Err(DatasetsError::TooFewPostures {
            wanted: count,
            found,
            limit: max_condition,
        });
    }
    let picks = spread_picks(&curve, &good, count);
    let postures: Vec<DVector<f64>> = picks.iter().map(|&i| curve[i].clone()).collect();
    let separation_rad = smallest_separation(&postures);
    if separation_rad < min_separation_rad {
        return Err(DatasetsError::PosturesTooClose {
            wanted: count,
            separation_rad,
            minimum_rad: min_separation_rad,
            acceptable_arc_rad: acceptable_runs(&curve, &good).iter().map(|r| r.2).sum(),
        });
    }
    let moves = (0..picks.len())
        .map(|p| {
            if p == 0 {
                Vec::new()
            } else {
                curve[picks[p - 1]..=picks[p]].to_vec()
            }
        })
        .collect();
    Ok((postures, moves))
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
fn arc_lengths(curve: &[DVector<f64>]) -> Vec<f64> {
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
fn acceptable_runs(curve: &[DVector<f64>], good: &[bool]) -> Vec<(usize, usize, f64)> {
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
fn spread_picks(curve: &[DVector<f64>], good: &[bool], count: usize) -> Vec<usize> {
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
fn self_motion_curve(robot: &Robot, q0: &DVector<f64>) -> Result<Vec<DVector<f64>>> {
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
    let distance = |q: &DVector<f64>| {
        robot
            .joints()
            .iter()
            .zip(q.iter().zip(first.iter()))
            .map(|(joint, (a, b))| {
                let d = a - b;
                let d = if joint.kind == nullstiff_model::JointKind::Revolute {
                    (d + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
                } else {
                    d
                };
                d * d
            })
            .sum::<f64>()
            .sqrt()
    };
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
    use crate::trial::Trial;
    use crate::trial::testing::robot;

    fn check_spread(robot: &Robot, count: usize) {
        let q0 = default_q0(robot);
        let max_condition = 25.0;
        let min_separation = TrialConfig::default().min_posture_separation_rad;
        let (postures, moves) = choose_postures(robot, &q0, count, max_condition, min_separation).unwrap();
        assert_eq!(postures.len(), count);
        let target = robot.kinematics(&q0).unwrap().base_from_tcp;
        for (i, q) in postures.iter().enumerate() {
            let state = robot.kinematics(q).unwrap();
            assert!(
                state.task_error_to(&target).norm() < 1e-9,
                "posture {i} left the TCP point"
            );
            let condition = pinv(&state.jacobian(), &PinvOptions::default())
                .unwrap()
                .condition();
            assert!(condition <= max_condition, "posture {i}: condition {condition}");
            assert!(robot.within_limits(q));
            for other in &postures[..i] {
                assert!(
                    (q - other).norm() >= min_separation,
                    "posture {i} is {} rad from another",
                    (q - other).norm()
                );
            }
        }
        // The moves follow the manifold from one posture to the next.
        assert!(moves[0].is_empty());
        for p in 1..count {
            assert_eq!(moves[p].first(), Some(&postures[p - 1]));
            assert_eq!(moves[p].last(), Some(&postures[p]));
            for q in &moves[p] {
                assert!(robot.kinematics(q).unwrap().task_error_to(&target).norm() < 1e-9);
            }
        }
    }

    #[test]
    fn postures_are_distinct_well_conditioned_and_share_the_tcp_point() {
        // Redundancy 1 (the traced curve) and 4 (the continuation along one null direction).
        check_spread(&robot("mrr-r1"), 3);
        check_spread(&robot("sia10f-planar"), 4);
        check_spread(&robot("sia10f"), 3);
    }

    #[test]
    fn a_robot_without_redundancy_has_no_self_motion_to_spread_over() {
        let square = robot("mrr-r1").with_task(nullstiff_model::TaskSpace::parse("xy").unwrap());
        assert!(matches!(
            choose_postures(&square, &DVector::from_vec(vec![0.3, 1.0]), 2, 25.0, 0.2),
            Err(DatasetsError::Model(
                nullstiff_model::ModelError::NoRedundancy { .. }
            ))
        ));
    }

    #[test]
    fn the_default_postures_are_pairwise_separated_by_the_minimum() {
        for (_, robot, count, _) in crate::write::SAMPLES {
            for count in [count, TrialConfig::default().postures] {
                let trial = Trial::plan(
                    Robot::preset(robot).unwrap(),
                    TrialConfig {
                        postures: count,
                        ..TrialConfig::default().ideal()
                    },
                )
                .unwrap();
                let separation = smallest_separation(trial.postures());
                let coordinates: Vec<String> = trial
                    .postures()
                    .iter()
                    .map(|q| {
                        let c = nullstiff_model::self_motion_coordinate(trial.robot(), q).unwrap();
                        c.map_or("-".into(), |c| format!("{c:.2}"))
                    })
                    .collect();
                eprintln!(
                    "{robot} × {count}: smallest separation {separation:.3} rad, self-motion coordinates {}",
                    coordinates.join(", ")
                );
                assert!(
                    separation >= TrialConfig::default().min_posture_separation_rad,
                    "{robot} × {count}: {separation}"
                );
            }
        }
    }

    #[test]
    fn the_16_postures_of_the_benchmark_trial_fit_on_the_7dof_manifold() {
        let trial = Trial::plan(
            robot("sia10f"),
            TrialConfig {
                postures: 16,
                ..TrialConfig::default().ideal()
            },
        )
        .unwrap();
        let separation = smallest_separation(trial.postures());
        assert!(separation >= 0.2, "{separation}");
    }

    #[test]
    fn a_loop_traced_from_both_ends_is_cut_to_one_period() {
        // The planar 3R's self-motion is a closed loop that the tracer goes round more than once.
        let r = robot("sia10f-planar");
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

    #[test]
    fn postures_that_cannot_be_held_apart_are_refused_with_the_numbers() {
        let r = robot("sia10f-planar");
        let e = choose_postures(&r, &default_q0(&r), 40, 25.0, 0.5).unwrap_err();
        match &e {
            DatasetsError::PosturesTooClose {
                wanted,
                separation_rad,
                minimum_rad,
                acceptable_arc_rad,
            } => {
                assert_eq!((*wanted, *minimum_rad), (40, 0.5));
                assert!(*separation_rad < 0.5 && *acceptable_arc_rad > 0.0);
            }
            other => panic!("{other}"),
        }
        assert!(e.to_string().contains("min_posture_separation_rad"), "{e}");
    }
}
