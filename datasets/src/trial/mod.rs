//! Planning a synthetic trial (postures, schedule, ground truth) and generating its samples in the order
//! a recorder would receive them.
//!
//! The parts: the load protocol and its schedule (`protocol`), the postures along the self-motion
//! (`postures`), the link posture each sample sees (`simulation`; `dynamics` for the servo model of
//! the dynamic mode), the sensor noise and the merged sample stream (`noise`) and the ground truth
//! (`truth`).

mod dynamics;
mod noise;
mod postures;
mod protocol;
mod simulation;
mod truth;

use nalgebra::DVector;
use nullstiff_model::Robot;

use crate::config::{Load, TrialConfig};
use crate::error::{DatasetsError, Result};

pub use dynamics::Motion;
pub use noise::{Sample, SampleStream};
pub use postures::{PosturePlan, choose_postures, default_q0, smallest_separation};
pub(crate) use protocol::seconds_ns;
pub use protocol::{default_loads, preset_loads, task_force};

use dynamics::Servo;
use protocol::Phase;
use simulation::Play;

/// The frame every synthetic wrench and pose is expressed in.
pub const BASE_FRAME: &str = "base_link";

/// A planned trial: everything needed to generate its samples deterministically.
#[derive(Debug, Clone)]
pub struct Trial {
    robot: Robot,
    config: TrialConfig,
    k_joint: DVector<f64>,
    postures: Vec<DVector<f64>>,
    /// Dense self-motion paths from posture p−1 to p (index p; empty for p = 0).
    moves: Vec<Vec<DVector<f64>>>,
    loads: Vec<Load>,
    phases: Vec<Phase>,
    joint_names: Vec<String>,
    play: Option<Play>,
    /// The servo model of the dynamic mode; `None` for a quasi-static trial.
    servo: Option<Servo>,
}

impl Trial {
    /// Plans a trial: chooses the postures, builds the schedule and checks the joint stiffness.
    pub fn plan(robot: Robot, config: TrialConfig) -> Result<Self> {
        config.validate()?;
        let n = robot.dof();
        let k_joint = match (&config.joint_stiffness_nm_per_rad, &robot.nominal_joint_stiffness) {
            (Some(k), _) => DVector::from_column_slice(k),
            (None, Some(k)) => k.clone(),
            (None, None) => {
                return Err(DatasetsError::Config(
                    "the robot has no nominal joint stiffness; set joint_stiffness_nm_per_rad".into(),
                ));
            }
        };
        nullstiff_model::check_joint_stiffness(&k_joint, n)?;
        let per_joint = |name: &str, values: &[f64]| -> Result<DVector<f64>> {
            match values.len() {
                0 => Ok(DVector::zeros(n)),
                len if len == n => Ok(DVector::from_column_slice(values)),
                len => Err(DatasetsError::Config(format!(
                    "{name} has {len} values, the robot has {n} joints"
                ))),
            }
        };
        let friction_nm = per_joint("joint_friction_nm", &config.joint_friction_nm)?;
        let backlash_rad = per_joint("joint_backlash_rad", &config.joint_backlash_rad)?;
        let play_radius_rad = friction_nm.component_div(&k_joint) + backlash_rad * 0.5;
        let (postures, moves) = postures::plan_postures(&robot, &config)?;
        let loads = if config.protocol.loads.is_empty() {
            preset_loads(&robot, config.protocol.preset, config.protocol.force_n)
        } else {
            config.protocol.loads.clone()
        };
        let phases = protocol::schedule(&config.protocol, postures.len(), loads.len());
        let servo = Servo::plan(&robot, &k_joint, &postures, &config)?;
        let joint_names = robot.joints().iter().map(|j| j.name.clone()).collect();
        let mut trial = Self {
            robot,
            config,
            k_joint,
            postures,
            moves,
            loads,
            phases,
            joint_names,
            play: None,
            servo,
        };
        if play_radius_rad.iter().any(|&r| r > 0.0) {
            trial.play = Some(trial.plan_play(play_radius_rad)?);
        }
        Ok(trial)
    }

    /// The robot.
    pub fn robot(&self) -> &Robot {
        &self.robot
    }

    /// The configuration.
    pub fn config(&self) -> &TrialConfig {
        &self.config
    }

    /// The chosen postures (rad).
    pub fn postures(&self) -> &[DVector<f64>] {
        &self.postures
    }

    /// The loads of the protocol.
    pub fn loads(&self) -> &[Load] {
        &self.loads
    }

    /// Whether the trial simulates the arm's dynamics (`[dynamics]`) rather than its static
    /// equilibrium.
    pub fn is_dynamic(&self) -> bool {
        self.servo.is_some()
    }

    /// Trial duration (ns).
    pub fn duration_ns(&self) -> u64 {
        self.phases.last().map(|p| p.end_ns).unwrap_or(0)
    }
}

#[cfg(test)]
mod testing {
    use nullstiff_model::Robot;

    use super::{Sample, Trial};
    use crate::error::Result;

    pub(super) fn robot(name: &str) -> Robot {
        Robot::preset(name).unwrap()
    }

    pub(super) fn samples(trial: &Trial) -> Vec<(u64, Sample)> {
        trial.samples().collect::<Result<_>>().unwrap()
    }
}
