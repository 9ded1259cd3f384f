//! The ground truth of a trial: the joint stiffness, the true Kx per posture and the secant Kx a
//! noise-free fit of its load set returns, the protocol, the noise model and the joints' play.

use nalgebra::DVector;
use nullstiff_model::{LoadDesign, invert_spd, rest_stiffness, rows};
use nullstiff_schemas::metadata::{
    DynamicsTruth, EvenOrderTruth, GroundTruth, JointTruth, LoadTruth, NoiseTruth, PostureTruth,
    ProtocolTruth,
};

use super::{Trial, task_force};
use crate::error::Result;

/// The dynamic mode's model in words, as the ground truth states it.
const SERVO_MODEL: &str = "each joint a position servo with gravity feed-forward at the command, \
     tau = K (q_cmd - q) + D (qd_cmd - qd) + g(q_cmd), K the true joint stiffness; the arm \
     M(q) qdd + C(q, qd) qd + g(q) = tau + J(q)^T F from the URDF inertials; integrated by the \
     linearly implicit step (M + dt D + dt^2 K) v+ = M v + dt [K (q_cmd - q) + D qd_cmd + g(q_cmd) \
     - C(q, v) v - g(q) + J(q)^T F], q+ = q + dt v+, whose fixed point is the static equilibrium \
     (M recomputed whenever a joint has moved 1e-3 rad since); samples interpolate linearly between \
     steps; damping per posture d_i = 2 zeta_i sqrt(k_i M_ii(q_cmd)) unless given explicitly";

impl Trial {
    /// The ground truth: joint stiffness, per posture the true Kx at the unloaded posture (series
    /// compliance, with gravity's stiffness for a robot with inertials) and the secant Kx a fit of
    /// this load set returns, the protocol, the noise model, the joints' friction and backlash, and
    /// the servo model of a dynamic trial (whose settled samples are the same static equilibrium, so
    /// the same Kx are its truth).
    pub fn ground_truth(&self) -> Result<GroundTruth> {
        let mut postures = Vec::with_capacity(self.postures.len());
        for (i, q) in self.postures.iter().enumerate() {
            // Gravity's stiffness is in the data of a robot with inertials, so it is in the truth too.
            let kx = rest_stiffness(&self.robot, q, &self.k_joint)?;
            let (kx_secant_n_per_m, even_order) = match self.secant_fit(q)? {
                Some((kx_secant, even)) => (Some(rows(&kx_secant)), even),
                None => (None, Vec::new()),
            };
            postures.push(PostureTruth {
                index: i as i32,
                q_rad: q.iter().copied().collect(),
                kx_n_per_m: rows(&kx),
                task: self.robot.task().name(),
                kx_secant_n_per_m,
                even_order,
            });
        }
        let c = &self.config;
        let p = &c.protocol;
        let protocol = ProtocolTruth {
            preset: if p.loads.is_empty() {
                p.preset.name().to_string()
            } else {
                "explicit".to_string()
            },
            loads: self
                .loads
                .iter()
                .map(|l| LoadTruth {
                    label: l.label.clone(),
                    force_n: l.force_n,
                })
                .collect(),
            ramp_s: p.ramp_s,
            hold_s: p.hold_s,
            zero_s: p.zero_s,
            move_s: p.move_s,
            physics: match &self.servo {
                None => "exact static equilibrium K(q - q_cmd) = J(q)^T F at every sample; with joint \
                         friction or backlash each joint's deflection q - q_cmd follows it through a \
                         play operator"
                    .to_string(),
                Some(_) => "simulated in time: joint position servos on the rigid-body dynamics (see \
                            `dynamics`), started at rest; a settled sample is the static equilibrium \
                            K(q - q_cmd) + g(q) - g(q_cmd) = J(q)^T F, a sample after a ramp or a move \
                            lags it; moves follow the self-motion with a quintic time profile"
                    .to_string(),
            },
        };
        let noise = NoiseTruth {
            sensors: c.sensors.clone(),
            clock: c.clock.clone(),
            rates: c.rates.clone(),
            seed: c.seed,
        };
        let joints = JointTruth {
            friction_nm: c.joint_friction_nm.clone(),
            backlash_rad: c.joint_backlash_rad.clone(),
            play_radius_rad: self
                .play
                .as_ref()
                .map(|p| p.radius_rad.iter().copied().collect())
                .unwrap_or_default(),
        };
        Ok(GroundTruth {
            joint_stiffness_nm_per_rad: self.k_joint.iter().copied().collect(),
            postures,
            protocol: Some(protocol),
            noise: Some(noise),
            joints: Some(joints),
            dynamics: self.servo.as_ref().map(|servo| DynamicsTruth {
                servo: SERVO_MODEL.to_string(),
                damping_ratio: servo.damping_ratio.clone(),
                damping_nms_per_rad: servo
                    .damping_nms_per_rad
                    .iter()
                    .map(|d| d.iter().copied().collect())
                    .collect(),
                step_s: servo.step_s(),
                shortest_period_s: servo.shortest_period_s,
            }),
        })
    }

    /// What a fit of noise-free, frictionless data with this load set finds at the commanded posture
    /// `q`: [`LoadDesign`] fitted to the exact equilibrium displacements (loaded TCP pose relative to
    /// the unloaded one, task coordinates), as the stiffness C⁻¹ and the even-order terms; `None` when
    /// the load set does not determine C (e.g. a rotation axis is never loaded).
    pub fn secant_fit(
        &self,
        q: &DVector<f64>,
    ) -> Result<Option<(nalgebra::DMatrix<f64>, Vec<EvenOrderTruth>)>> {
        let forces: Vec<DVector<f64>> = self
            .loads
            .iter()
            .map(|l| task_force(&self.robot, l.force_n))
            .collect();
        let unloaded = self.robot.kinematics(q)?.base_from_tcp;
        let mut displacements = Vec::with_capacity(self.loads.len());
        for load in &self.loads {
            let loaded = self.robot.kinematics(&self.loaded_posture(q, load.force_n)?)?;
            // task_error_to is unloaded − loaded, rotations as the base-frame rotation vector.
            displacements.push(-loaded.task_error_to(&unloaded));
        }
        let design = LoadDesign::new(&forces);
        let Some(theta) = design.fit(&forces, &displacements) else {
            return Ok(None);
        };
        let kx = invert_spd(&design.compliance(&theta), "secant compliance")?;
        let even = design
            .even_order(&theta)
            .into_iter()
            .map(|(axis, load_n, e)| EvenOrderTruth {
                axis,
                load_n,
                displacement_m: e.iter().copied().collect(),
            })
            .collect();
        Ok(Some((kx, even)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{ProtocolPreset, TrialConfig};
    use crate::trial::testing::robot;

    fn matrix(rows: &[Vec<f64>]) -> nalgebra::DMatrix<f64> {
        nalgebra::DMatrix::from_fn(rows.len(), rows.len(), |r, c| rows[r][c])
    }

    #[test]
    fn the_secant_truth_is_what_a_fit_of_exact_displacements_returns() {
        let mut config = TrialConfig {
            explicit_postures: Some(vec![vec![0.3, 1.2, -0.9]]),
            ..TrialConfig::default().ideal()
        };
        let mut kx = Vec::new();
        for preset in ProtocolPreset::ALL {
            config.protocol.preset = preset;
            let trial = Trial::plan(robot("sia10f-planar"), config.clone()).unwrap();
            let truth = trial.ground_truth().unwrap();
            let posture = &truth.postures[0];
            let tangent = matrix(&posture.kx_n_per_m);
            let secant = matrix(posture.kx_secant_n_per_m.as_ref().unwrap());
            let rel = (&secant - &tangent).norm() / tangent.norm();
            eprintln!("{}: secant vs tangent Kx {rel:.2e}", preset.name());
            kx.push((secant, rel, posture.even_order.len()));
        }
        // One-sided: the secant carries the loaded (CCT) part, of order F·∂J; both ways: that part
        // goes to the even-order terms, and C is the tangent to second order.
        let (paper, symmetric, asymmetric) = (&kx[0], &kx[1], &kx[2]);
        assert_eq!((paper.2, symmetric.2, asymmetric.2), (0, 2, 2));
        assert!(paper.1 > 1e-4, "{}", paper.1);
        assert!(symmetric.1 < 0.1 * paper.1, "{} vs {}", symmetric.1, paper.1);
        assert!(asymmetric.1 < 0.5 * paper.1, "{} vs {}", asymmetric.1, paper.1);
        // A task with an axis no load reaches has no secant truth.
        let r = robot("sia10f-planar").with_task(nullstiff_model::TaskSpace::parse("x,rz").unwrap());
        let mut c = config.clone();
        c.explicit_postures = Some(vec![vec![0.3, 1.2, -0.9]]);
        let trial = Trial::plan(r, c).unwrap();
        assert_eq!(trial.ground_truth().unwrap().postures[0].kx_secant_n_per_m, None);
    }
}
