//! The postures of a trial: spread along the self-motion manifold of one TCP point, with the dense
//! self-motion path between consecutive ones.

use nalgebra::DVector;
use nullstiff_model::Robot;
use nullstiff_model::spread::{acceptable, acceptable_runs, self_motion_curve, spread_picks};
pub use nullstiff_model::spread::{default_q0, smallest_separation};

use crate::config::TrialConfig;
use crate::error::{DatasetsError, Result};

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
    let good = acceptable(robot, &curve, max_condition);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trial::Trial;
    use crate::trial::testing::robot;
    use nullstiff_model::{PinvOptions, pinv};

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
