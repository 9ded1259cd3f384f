//! The one error type of the model crate.

/// Everything that can go wrong when building a robot or evaluating the model.
///
/// Variants carry the numbers that explain the failure, so a message can say what to change.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum ModelError {
    /// The preset name is not one of the built-in robots.
    #[error("unknown robot preset `{name}`; known presets: {known}")]
    UnknownPreset {
        /// The name asked for.
        name: String,
        /// The presets that exist, comma separated.
        known: String,
    },
    /// `--robot SPEC` names neither a built-in preset nor an existing robot file.
    #[error("unknown robot preset `{spec}`, and no robot file of that name; known presets: {known}")]
    UnknownRobot {
        /// What `--robot` said.
        spec: String,
        /// The presets that exist, comma separated.
        known: String,
    },
    /// A robot description (a `--robot` spec or a recording's attached files) does not build a robot.
    #[error("robot `{spec}`: {cause}")]
    RobotDescription {
        /// The `--robot` spec, or the attached robot file's name.
        spec: String,
        /// Why: an unreadable file, a bad robot file, a bad URDF, …
        cause: Box<ModelError>,
    },
    /// A robot file or URDF could not be read from disk.
    #[error("cannot read `{path}`: {cause}")]
    ReadFile {
        /// The file.
        path: String,
        /// The operating system's error, formatted (the error type stays `Clone`).
        cause: String,
    },
    /// A chain with no moving joint cannot be analysed.
    #[error("the robot `{robot}` has no moving joints between its base and tip")]
    ZeroJoints {
        /// Robot name.
        robot: String,
    },
    /// A URDF joint type that a serial stiffness model cannot represent.
    #[error(
        "joint `{joint}` has type `{kind}`; only revolute, continuous, prismatic and fixed joints are supported"
    )]
    UnsupportedJoint {
        /// Joint name.
        joint: String,
        /// Its URDF type.
        kind: String,
    },
    /// The named link does not exist in the description.
    #[error("link `{link}` is not in the robot description (links: {available})")]
    MissingLink {
        /// Link asked for.
        link: String,
        /// Links that exist, comma separated.
        available: String,
    },
    /// No chain of joints leads from the base link to the tip link.
    #[error("no joint chain leads from `{base}` to `{tip}`: the chain breaks at link `{broken_at}`")]
    BrokenChain {
        /// Base link.
        base: String,
        /// Tip link.
        tip: String,
        /// The link that has no parent joint on the way back from the tip.
        broken_at: String,
    },
    /// The URDF text could not be parsed.
    #[error("cannot parse the URDF: {0}")]
    Urdf(String),
    /// The robot file (TOML) is malformed.
    #[error("bad robot file: {0}")]
    RobotFile(String),
    /// A joint axis of zero length.
    #[error("joint `{joint}` has a zero-length axis")]
    ZeroAxis {
        /// Joint name.
        joint: String,
    },
    /// The task selection is empty, repeats an axis or names an unknown one.
    #[error("bad task selection: {0} (use a subset of x, y, z, rx, ry, rz, e.g. `xy` or `x,y,z`)")]
    BadTask(String),
    /// A vector or matrix has the wrong size.
    #[error("{what}: expected {expected} values, got {found}")]
    DimensionMismatch {
        /// What was being checked.
        what: &'static str,
        /// Expected length or dimension.
        expected: usize,
        /// Actual length or dimension.
        found: usize,
    },
    /// A joint stiffness that is zero, negative or not finite.
    #[error("joint stiffness {index} is {value}; every joint stiffness must be finite and > 0")]
    NonPositiveStiffness {
        /// Joint index (0-based).
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// A non-finite number (NaN or infinity) in an input.
    #[error("{what} contains a non-finite value")]
    NonFinite {
        /// What was being checked.
        what: &'static str,
    },
    /// A matrix that had to be inverted is singular or too ill-conditioned.
    #[error("{what} is singular or ill-conditioned: condition number {condition:.3e} exceeds {limit:.1e}")]
    IllConditioned {
        /// What was being inverted.
        what: &'static str,
        /// Its condition number (infinite when exactly singular).
        condition: f64,
        /// The largest accepted condition number.
        limit: f64,
    },
    /// Newton's method for the static equilibrium did not converge.
    #[error(
        "static equilibrium did not converge after {iterations} iterations (residual {residual_nm:.3e} N·m); the load may be beyond the buckling limit of the joint stiffness"
    )]
    EquilibriumNotConverged {
        /// Iterations run.
        iterations: usize,
        /// Final residual norm of K(q−q₀) − JᵀF.
        residual_nm: f64,
    },
    /// The robot has no redundancy for this task, so there is no self-motion.
    #[error("no null space: {joints} joints for a {task_dims}-dimensional task (redundancy must be ≥ 1)")]
    NoRedundancy {
        /// Joints n.
        joints: usize,
        /// Task dimensions m.
        task_dims: usize,
    },
    /// The projection back onto the self-motion manifold failed.
    #[error(
        "could not return to the self-motion manifold: task error {error:.3e} after {iterations} corrector iterations"
    )]
    CorrectorFailed {
        /// Remaining task error norm.
        error: f64,
        /// Iterations run.
        iterations: usize,
    },
    /// Dynamics were asked of a description without link inertials.
    #[error(
        "the robot `{robot}` has no link inertials, so its dynamics (gravity, inertia) are unknown: give a URDF whose links have <inertial> elements"
    )]
    NoInertials {
        /// Robot name.
        robot: String,
    },
    /// A link's inertial is not that of a rigid body.
    #[error("the inertial of `{body}` is not physical: {cause}")]
    BadInertial {
        /// The link, or the joint whose body it is.
        body: String,
        /// What is wrong.
        cause: String,
    },
}

/// Result alias for the model crate.
pub type Result<T> = std::result::Result<T, ModelError>;

pub(crate) fn check_len(what: &'static str, expected: usize, found: usize) -> Result<()> {
    if expected == found {
        Ok(())
    } else {
        Err(ModelError::DimensionMismatch {
            what,
            expected,
            found,
        })
    }
}

pub(crate) fn check_finite<'a>(what: &'static str, values: impl IntoIterator<Item = &'a f64>) -> Result<()> {
    if values.into_iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(ModelError::NonFinite { what })
    }
}
