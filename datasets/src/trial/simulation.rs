//! The link posture each sample sees in the quasi-static mode: the exact static equilibrium under the
//! commanded posture and the applied force, and the joints' friction and backlash as a play on its
//! deflection. The dynamic mode simulates it in time instead (`dynamics`).

use nalgebra::DVector;
use nullstiff_model::{EquilibriumOptions, static_equilibrium};

use super::{Trial, protocol::PhaseKind, task_force};
use crate::error::{DatasetsError, Result};

/// Knots of the play path per ramp: the play is exact between knots where each joint's frictionless
/// deflection is monotone, which a ramp of a nearly linear equilibrium is on this grid.
const PLAY_KNOTS_PER_RAMP: usize = 64;

/// The joints' play (friction and backlash) along the schedule: the play state after each knot, so
/// that any sample time gets its deflection from the last knot before it, the same for every stream.
#[derive(Debug, Clone)]
pub(super) struct Play {
    /// ρ = τ_c/k + b/2 per joint (rad).
    pub(super) radius_rad: DVector<f64>,
    /// (trial time ns, deflection δ at that time), in time order; several may share a time.
    knots: Vec<(u64, DVector<f64>)>,
}

impl Play {
    /// δ = clamp(δ⁻, δ* − ρ, δ* + ρ) per joint.
    fn clamp(&self, previous: &DVector<f64>, frictionless: &DVector<f64>) -> DVector<f64> {
        DVector::from_fn(previous.len(), |i, _| {
            let r = self.radius_rad[i];
            previous[i].clamp(frictionless[i] - r, frictionless[i] + r)
        })
    }

    /// The deflection at `t_ns` whose frictionless value is `frictionless`.
    fn deflection_at(&self, t_ns: u64, frictionless: &DVector<f64>) -> DVector<f64> {
        let i = self.knots.partition_point(|(t, _)| *t <= t_ns);
        match i.checked_sub(1).and_then(|i| self.knots.get(i)) {
            Some((_, previous)) => self.clamp(previous, frictionless),
            None => self.clamp(&DVector::zeros(frictionless.len()), frictionless),
        }
    }
}

impl Trial {
    /// Runs the play operator along the schedule, reset at each posture's first phase (the posture
    /// changed, so the joints start from their frictionless state), with knots at every phase start
    /// and along every ramp.
    pub(super) fn plan_play(&self, radius_rad: DVector<f64>) -> Result<Play> {
        let n = self.robot.dof();
        let mut play = Play {
            radius_rad,
            knots: Vec::new(),
        };
        let mut state = DVector::zeros(n);
        let mut posture = None;
        for phase in &self.phases {
            if posture != Some(phase.posture) {
                state = DVector::zeros(n);
                posture = Some(phase.posture);
            }
            let steps = match phase.kind {
                PhaseKind::RampUp(_) | PhaseKind::RampDown(_) => PLAY_KNOTS_PER_RAMP,
                _ => 0,
            };
            let duration_ns = (phase.end_ns - phase.start_ns) as f64;
            for j in 0..=steps {
                let frac = if steps == 0 { 0.0 } else { j as f64 / steps as f64 };
                let (q_cmd, force) = self.state_in(phase, frac);
                let frictionless = self.loaded_posture(&q_cmd, force)? - &q_cmd;
                state = play.clamp(&state, &frictionless);
                let t_ns = phase.start_ns + (duration_ns * frac).round() as u64;
                play.knots.push((t_ns, state.clone()));
            }
        }
        Ok(play)
    }

    /// The link-side posture at true time `t_ns` for the commanded posture and force there: the
    /// frictionless equilibrium, then each joint's deflection through its play. A dynamic trial's
    /// posture depends on its history, not on the time's command: it is refused here, and
    /// [`Trial::motion`] simulates it.
    pub fn link_posture_at(
        &self,
        t_ns: u64,
        q_cmd: &DVector<f64>,
        force_n: [f64; 3],
    ) -> Result<DVector<f64>> {
        if self.servo.is_some() {
            return Err(DatasetsError::Config(
                "a dynamic trial's link posture is simulated in time: use Trial::motion".into(),
            ));
        }
        let q_star = self.loaded_posture(q_cmd, force_n)?;
        Ok(match &self.play {
            None => q_star,
            Some(play) => q_cmd + play.deflection_at(t_ns, &(q_star - q_cmd)),
        })
    }

    /// The play radius ρ = τ_c/k + b/2 per joint (rad); zeros without friction and backlash.
    pub fn play_radius_rad(&self) -> DVector<f64> {
        self.play
            .as_ref()
            .map_or_else(|| DVector::zeros(self.robot.dof()), |p| p.radius_rad.clone())
    }

    /// The loaded (link-side) posture under a base-frame force.
    pub fn loaded_posture(&self, q_cmd: &DVector<f64>, force_n: [f64; 3]) -> Result<DVector<f64>> {
        if force_n == [0.0; 3] {
            return Ok(q_cmd.clone());
        }
        let f = task_force(&self.robot, force_n);
        Ok(static_equilibrium(
            &self.robot,
            q_cmd,
            &self.k_joint,
            &f,
            &EquilibriumOptions::default(),
        )?
        .q)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    use crate::config::{ProtocolPreset, TrialConfig};
    use crate::trial::Sample;
    use crate::trial::protocol::seconds_ns;
    use crate::trial::testing::{robot, samples};

    /// sia10f-planar at one posture, ideal sensors, x+ then y+ loads, with `friction_nm` per joint.
    fn friction_trial(friction_nm: Vec<f64>, backlash_rad: Vec<f64>) -> Trial {
        let mut config = TrialConfig {
            explicit_postures: Some(vec![vec![0.3, 1.2, -0.9]]),
            joint_friction_nm: friction_nm,
            joint_backlash_rad: backlash_rad,
            ..TrialConfig::default().ideal()
        };
        config.protocol.preset = ProtocolPreset::Paper;
        Trial::plan(robot("sia10f-planar"), config).unwrap()
    }

    /// Mean tracked TCP position over [from_s, to_s) of trial time.
    fn tracked(all: &[(u64, Sample)], start_ns: u64, from_s: f64, to_s: f64) -> Vector3<f64> {
        let sel: Vec<Vector3<f64>> = all
            .iter()
            .filter_map(|(_, s)| match s {
                Sample::TcpPose(p) => {
                    let t = (p.stamp_ns - start_ns) as f64 * 1e-9;
                    (t >= from_s && t < to_s).then(|| Vector3::from(p.position_m))
                }
                _ => None,
            })
            .collect();
        assert!(!sel.is_empty());
        sel.iter().sum::<Vector3<f64>>() / sel.len() as f64
    }

    #[test]
    fn friction_lags_the_hold_by_the_play_and_leaves_a_set_after_the_load() {
        let friction_nm = vec![4.0, 2.5, 1.0];
        let trial = friction_trial(friction_nm.clone(), vec![]);
        let free = friction_trial(vec![], vec![]);
        let k = trial.k_joint.clone();
        let r = DVector::from_vec(friction_nm.clone()).component_div(&k);
        assert_eq!(trial.play_radius_rad(), r);
        let q = trial.postures()[0].clone();
        let state = trial.robot().kinematics(&q).unwrap();
        let j = state.jacobian();
        let start = trial.config().start_ns;
        let (with, without) = (samples(&trial), samples(&free));
        // Schedule: zero [0, 1), x+ ramp [1, 1.5), hold [1.5, 3.5), ramp down, zero [4, 5), y+ ...
        let zero_before = tracked(&with, start, 0.2, 1.0);
        approx::assert_relative_eq!(zero_before, state.tcp_position_m(), epsilon = 1e-12);
        let f = task_force(trial.robot(), [40.0, 0.0, 0.0]);
        // Every joint deflects by more than its play here, so each lags by exactly ρ behind δ*.
        let delta_star = trial.loaded_posture(&q, [40.0, 0.0, 0.0]).unwrap() - &q;
        assert!(
            delta_star.iter().zip(r.iter()).all(|(d, r)| d.abs() > 2.0 * r),
            "{delta_star}"
        );
        let lag = -delta_star.map(f64::signum).component_mul(&r);
        let hold_lag = tracked(&with, start, 1.7, 3.5) - tracked(&without, start, 1.7, 3.5);
        let predicted_lag = &j * &lag;
        // The set after unloading: each joint stays at δ* − ρ until the spring pulls it back to ρ.
        let set = delta_star.zip_map(&r, |d, r| d.signum() * (d.abs() - r).min(r));
        let residual = tracked(&with, start, 4.2, 5.0) - zero_before;
        let predicted_set = &j * &set;
        eprintln!(
            "hold lag {:.2} µm (predicted {:.2}), set {:.2} µm (predicted {:.2}); elastic {:.1} µm",
            hold_lag.norm() * 1e6,
            predicted_lag.norm() * 1e6,
            residual.norm() * 1e6,
            predicted_set.norm() * 1e6,
            (series(&j, &k) * &f).norm() * 1e6,
        );
        for axis in 0..2 {
            // Linearisation of the kinematics about q: second order in the µrad deflections.
            assert!((hold_lag[axis] - predicted_lag[axis]).abs() < 0.02 * predicted_lag.norm());
            assert!((residual[axis] - predicted_set[axis]).abs() < 0.02 * predicted_set.norm());
        }
        assert!(
            predicted_set.norm() > 1e-6,
            "the set is {} m",
            predicted_set.norm()
        );
        assert!(hold_lag.z.abs() < 1e-12);
        // The link encoders see the same play as the tracker: their forward kinematics is the pose.
        let mut checked = 0;
        let poses: std::collections::BTreeMap<u64, Vector3<f64>> = with
            .iter()
            .filter_map(|(_, s)| match s {
                Sample::TcpPose(p) => Some((p.stamp_ns, Vector3::from(p.position_m))),
                _ => None,
            })
            .collect();
        for (_, s) in &with {
            if let Sample::JointState(js) = s
                && let Some(p) = poses.get(&js.stamp_ns)
            {
                let q_link = DVector::from_iterator(3, js.position_rad.iter().take(3).copied());
                let tcp = trial.robot().kinematics(&q_link).unwrap().tcp_position_m();
                assert!((tcp - p).norm() < 1e-12);
                checked += 1;
            }
        }
        assert!(checked > 1000);
        let truth = trial.ground_truth().unwrap().joints.unwrap();
        assert_eq!(truth.friction_nm, friction_nm);
        assert_eq!(truth.play_radius_rad, r.iter().copied().collect::<Vec<_>>());
    }

    fn series(j: &nalgebra::DMatrix<f64>, k: &DVector<f64>) -> nalgebra::DMatrix<f64> {
        nullstiff_model::series_compliance(j, k).unwrap()
    }

    #[test]
    fn backlash_is_a_play_of_half_its_width_and_resets_at_a_new_posture() {
        let b = vec![2e-4, 1e-4, 0.0];
        let trial = friction_trial(vec![], b.clone());
        assert_eq!(trial.play_radius_rad().as_slice(), &[1e-4, 5e-5, 0.0]);
        let both = friction_trial(vec![8.0, 0.0, 0.0], b);
        assert!((both.play_radius_rad()[0] - (8.0 / 40000.0 + 1e-4)).abs() < 1e-15);
        // Two postures: after the move the play starts from zero, so the new zero plateau is exactly
        // the unloaded posture.
        let mut config = TrialConfig {
            explicit_postures: Some(vec![vec![0.3, 1.2, -0.9], vec![0.35, 1.1, -0.8]]),
            joint_friction_nm: vec![8.0, 5.0, 2.0],
            ..TrialConfig::default().ideal()
        };
        config.protocol.preset = ProtocolPreset::Paper;
        let trial = Trial::plan(robot("sia10f-planar"), config).unwrap();
        // Per posture: zero 1 + 2 × (0.5 + 2 + 0.5 + 1) = 9 s, then a 2 s move.
        let q1 = trial.postures()[1].clone();
        let end_of_first = seconds_ns(9.0 - 0.1);
        let (q_cmd, force) = trial.state_at(end_of_first).unwrap();
        assert_eq!(force, [0.0; 3]);
        let set = trial.link_posture_at(end_of_first, &q_cmd, force).unwrap() - &q_cmd;
        assert!(set.norm() > 1e-5, "the first posture keeps a set: {set}");
        let t = seconds_ns(11.5);
        let (q_cmd, force) = trial.state_at(t).unwrap();
        assert_eq!(q_cmd, q1);
        assert_eq!(trial.link_posture_at(t, &q_cmd, force).unwrap(), q1);
    }
}
