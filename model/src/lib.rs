//! The stiffness model of nullstiff: robot kinematics, stiffness maps, static equilibrium and null-space
//! optimisation for redundant arms, after Petrović, Lukić & Danilov (2015). No I/O, except
//! [`RobotDescription::read`], the one reader of robot files.
//!
//! Main types and functions:
//! - [`Robot`]: a serial chain (planar, DH or URDF) with a tool offset and a task selection
//!   ([`TaskSpace`]); built-in presets via [`Robot::preset`], robot files via [`RobotFile`].
//! - [`RobotDescription`]: a robot with the files that describe it, from a preset, a `--robot` spec or
//!   a recording's attached [`DescriptionFile`]s.
//! - [`BodyInertia`] and the dynamics on [`Robot`] (from a URDF's link inertials): inverse dynamics
//!   by recursive Newton–Euler, the mass matrix, gravity torques g(q) and their stiffness ∂g/∂q.
//! - [`KinematicState`]: forward kinematics, the task Jacobian J and its analytic derivatives ∂J/∂q_k.
//! - [`pinv`], [`null_projector`], [`null_basis`]: J⁺ by damped SVD, P = I − J⁺J, a basis of N(J).
//! - [`congruent_joint_stiffness`], [`tcp_stiffness`] with a named [`StiffnessMap`],
//!   [`loaded_compliance`] (conservative congruence) and [`static_equilibrium`].
//! - [`offdiag_cost_gradient`], [`Criterion`], [`integrate_scheme`] (the paper's eqs. 14–22) and
//!   [`optimize_self_motion`] on the self-motion manifold.
//!
//! ```
//! use nalgebra::{dmatrix, dvector};
//! use nullstiff_model::{Robot, StiffnessMap, tcp_stiffness};
//!
//! let robot = Robot::preset("sia10f-planar")?;
//! let q = dvector![0.3, 1.2, -0.9];
//! let j = robot.kinematics(&q)?.jacobian();
//! let k_joint = robot.nominal_joint_stiffness.clone().unwrap_or(dvector![4e4, 2.5e4, 1.2e4]);
//! let kx = tcp_stiffness(&j, &k_joint, StiffnessMap::SeriesCompliance)?;
//! assert_eq!(kx.shape(), (2, 2));
//! # let _ = dmatrix![1.0];
//! # Ok::<(), nullstiff_model::ModelError>(())
//! ```
#![forbid(unsafe_code)]
#![warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod description;
mod dynamics;
mod error;
mod file;
mod frames;
mod kinematics;
mod linalg;
mod load_design;
mod nullspace;
pub mod paper;
mod robot;
mod selfmotion;
pub mod spread;
mod stiffness;

pub use description::{DescriptionFile, MEDIA_TYPE_TOML, MEDIA_TYPE_URDF, RobotDescription, RobotSpec};
pub use dynamics::{BodyInertia, DEFAULT_GRAVITY_M_S2};
pub use error::{ModelError, Result};
pub use file::{ChainSpec, IIWA14_URDF, PRESETS, Preset, RobotFile, SIA10F_URDF, ToolSpec};
pub use frames::{Drawing, Frame, GENERATED_BASE_LINK, TCP_FRAME, TCP_MEASURED_FRAME};
pub use kinematics::KinematicState;
pub use linalg::{Pinv, PinvOptions, null_basis, null_projector, pinv, pinv_by_svd};
pub use load_design::{LoadDesign, Prediction};
pub use nullspace::{
    Criterion, JointStiffnessChoice, NullSpaceStep, SchemeOptions, SchemeStep, SchemeTrajectory,
    achieved_stiffness, integrate_scheme, null_space_step, null_space_step_fd, offdiag_cost,
    offdiag_cost_gradient, rows,
};
pub use robot::{DhConvention, DhRow, Joint, JointKind, Robot, TaskAxis, TaskSpace, check_joint_stiffness};
pub use selfmotion::continue_self_motion;
pub use selfmotion::{
    ManifoldPoint, Optimum, OptimumMethod, SelfMotionCoordinateKind, SelfMotionCurve, SelfMotionOptions,
    correct_onto, optimize_self_motion, self_motion_coordinate, self_motion_coordinate_kind, swivel_angle,
    trace_self_motion,
};
pub use stiffness::{
    CONDITION_LIMIT, Equilibrium, EquilibriumOptions, StiffnessMap, condition_number,
    congruent_joint_stiffness, geometric_stiffness, invert_spd, loaded_compliance, rest_stiffness,
    series_compliance, static_equilibrium, tcp_stiffness,
};
