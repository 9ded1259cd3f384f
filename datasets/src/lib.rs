//! Synthetic stiffness trials from the nullstiff model, with ground truth: written as MCAP files with the
//! same topics, schemas and metadata as a real recording, or published live on iceoryx2 as a simulated rig.
//!
//! Main items: [`TrialConfig`] (postures, load protocol, sensor and clock models; TOML), [`Trial`]
//! (a planned trial and its log-time-ordered [`Sample`]s), [`write::generate_file`], [`write::write_samples`] and
//! [`publish::publish`]; the robot comes as a [`RobotDescription`].
//!
//! Displacements come from the exact static equilibrium K(q − q_cmd) = J(q)ᵀF at every sample, not
//! from C·F, so the loaded (CCT) effects are in the data; or, with a `[dynamics]` section
//! ([`Dynamics`], the [`TRIAL_PRESETS`]), from the arm's motion as joint position servos with
//! inertia, damping and gravity, integrated in time ([`Motion`]), whose settled samples are that
//! same equilibrium. Optional rig effects: AR(1) noise on the tracker and the F/T, joint friction and
//! backlash as play operators on the joints' deflections (quasi-static mode), and one-sided
//! (`paper`) or asymmetric load sets; the ground truth records them, with the secant Kx a fit of each
//! posture's noise-free plateaus returns.
//!
//! ```
//! use nullstiff_datasets::{RobotDescription, Trial, TrialConfig};
//! let source = RobotDescription::read("sia10f-planar")?;
//! let trial = Trial::plan(source.robot().clone(), TrialConfig::default().ideal())?;
//! assert_eq!(trial.postures().len(), 4);
//! let (written, _) = nullstiff_datasets::write::write_trial(&trial, &source, std::io::Cursor::new(Vec::new()), || {})?;
//! assert!(written.messages["/wrench"] > 1000);
//! # Ok::<(), nullstiff_datasets::DatasetsError>(())
//! ```
#![warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

pub mod cli;
mod config;
mod error;
pub mod publish;
mod trial;
pub mod write;

pub use config::{
    Clock, DEFAULT_DAMPING_RATIO, Dynamics, EncoderSide, Load, Protocol, ProtocolPreset, Rates, Sensors,
    TRIAL_PRESETS, TrialConfig, TrialOverrides, TrialPreset,
};
pub use error::{DatasetsError, Result};
// What `write_trial` takes, so its callers need not depend on the model crate.
pub use nullstiff_model::RobotDescription;
pub use trial::{
    BASE_FRAME, Motion, PosturePlan, Sample, SampleStream, Trial, choose_postures, default_loads, default_q0,
    preset_loads, smallest_separation, task_force,
};
