//! Robot descriptions: serial chains from planar links, DH rows or URDF, a tool offset and a task selection.

use nalgebra::{DVector, Isometry3, Translation3, Unit, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::dynamics::{BodyInertia, DEFAULT_GRAVITY_M_S2};
use crate::error::{ModelError, Result};

/// How a joint moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JointKind {
    /// Rotation about the axis; coordinate in rad, stiffness in N·m/rad.
    Revolute,
    /// Translation along the axis; coordinate in m, stiffness in N/m.
    Prismatic,
}

/// One moving joint of a serial chain.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// Joint name (from the URDF, or `joint_<i>`).
    pub name: String,
    /// Revolute or prismatic.
    pub kind: JointKind,
    /// Transform from the previous joint's moving frame (the base for the first joint) to this joint's
    /// frame at zero joint coordinate; fixed joints in between are folded in.
    pub prev_from_joint: Isometry3<f64>,
    /// Unit joint axis in this joint's frame.
    pub axis: Unit<Vector3<f64>>,
    /// Lower limit (rad or m); `-inf` when unlimited.
    pub lower: f64,
    /// Upper limit (rad or m); `+inf` when unlimited.
    pub upper: f64,
}

impl Joint {
    /// The motion of this joint at coordinate `q`, as a transform of its own frame.
    pub fn motion(&self, q: f64) -> Isometry3<f64> {
        match self.kind {
            JointKind::Revolute => Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_axis_angle(&self.axis, q),
            ),
            JointKind::Prismatic => Isometry3::from_parts(
                Translation3::from(self.axis.into_inner() * q),
                UnitQuaternion::identity(),
            ),
        }
    }

    /// Whether `q` lies within the joint limits.
    pub fn within_limits(&self, q: f64) -> bool {
        q >= self.lower && q <= self.upper
    }
}

/// One task coordinate of the TCP.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TaskAxis {
    /// Position along base x (m).
    X,
    /// Position along base y (m).
    Y,
    /// Position along base z (m).
    Z,
    /// Small rotation about base x (rad).
    Rx,
    /// Small rotation about base y (rad).
    Ry,
    /// Small rotation about base z (rad).
    Rz,
}

impl TaskAxis {
    /// All axes in the row order of the geometric Jacobian (linear, then angular).
    pub const ALL: [TaskAxis; 6] = [Self::X, Self::Y, Self::Z, Self::Rx, Self::Ry, Self::Rz];

    /// Row of this axis in the 6×n geometric Jacobian.
    pub fn row(self) -> usize {
        match self {
            Self::X => 0,
            Self::Y => 1,
            Self::Z => 2,
            Self::Rx => 3,
            Self::Ry => 4,
            Self::Rz => 5,
        }
    }

    /// Short name: `x`, `y`, `z`, `rx`, `ry`, `rz`.
    pub fn name(self) -> &'static str {
        ["x", "y", "z", "rx", "ry", "rz"][self.row()]
    }

    /// Whether the axis is a rotation.
    pub fn is_rotation(self) -> bool {
        self.row() >= 3
    }
}

/// The task coordinates: an ordered, non-empty subset of x, y, z, rx, ry, rz.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TaskSpace {
    axes: Vec<TaskAxis>,
}

impl TaskSpace {
    /// A task space from axes, rejecting an empty or repeated selection.
    pub fn new(axes: Vec<TaskAxis>) -> Result<Self> {
        if axes.is_empty() {
            return Err(ModelError::BadTask("no task axes".into()));
        }
        for (i, a) in axes.iter().enumerate() {
            if axes[..i].contains(a) {
                return Err(ModelError::BadTask(format!("axis `{}` appears twice", a.name())));
            }
        }
        Ok(Self { axes })
    }

    /// Parses `xy`, `xyz`, `x,y,rz` or `x y rz`.
    pub fn parse(text: &str) -> Result<Self> {
        let mut axes = Vec::new();
        let cleaned: String = text
            .chars()
            .filter(|c| !matches!(c, ',' | ' ' | '[' | ']'))
            .collect();
        let mut chars = cleaned.chars().peekable();
        while let Some(c) = chars.next() {
            let axis = match c.to_ascii_lowercase() {
                'x' => TaskAxis::X,
                'y' => TaskAxis::Y,
                'z' => TaskAxis::Z,
                'r' => match chars.next().map(|c| c.to_ascii_lowercase()) {
                    Some('x') => TaskAxis::Rx,
                    Some('y') => TaskAxis::Ry,
                    Some('z') => TaskAxis::Rz,
                    other => {
                        return Err(ModelError::BadTask(format!(
                            "`r{}` in `{text}` is not a rotation axis",
                            other.map(String::from).unwrap_or_default()
                        )));
                    }
                },
                other => return Err(ModelError::BadTask(format!("unknown axis `{other}` in `{text}`"))),
            };
            axes.push(axis);
        }
        Self::new(axes)
    }

    /// The axes in order.
    pub fn axes(&self) -> &[TaskAxis] {
        &self.axes
    }

    /// Number of task coordinates m.
    pub fn dim(&self) -> usize {
        self.axes.len()
    }

    /// Compact name, e.g. `xy` or `xyzrz`.
    pub fn name(&self) -> String {
        self.axes.iter().map(|a| a.name()).collect()
    }
}

/// A kinematic description with its task: what every model computation needs.
#[derive(Debug, Clone, PartialEq)]
pub struct Robot {
    /// Robot name (preset name or file name).
    pub name: String,
    pub(crate) joints: Vec<Joint>,
    /// Last joint frame → TCP, including the tool offset.
    pub(crate) last_from_tcp: Isometry3<f64>,
    pub(crate) task: TaskSpace,
    /// Nominal diagonal joint stiffness (N·m/rad, N/m for prismatic), when the description gives one.
    pub nominal_joint_stiffness: Option<DVector<f64>>,
    /// Whether every joint axis is parallel to base z and the chain moves in one horizontal plane.
    pub(crate) planar: bool,
    /// The body each joint moves, in its frame, when the description has link inertials.
    pub(crate) bodies: Option<Vec<BodyInertia>>,
    /// Gravity in the base frame (m/s²).
    pub(crate) gravity_m_s2: Vector3<f64>,
}

impl Robot {
    /// A robot from moving joints, a last-joint → TCP transform and a task.
    pub fn from_joints(
        name: impl Into<String>,
        joints: Vec<Joint>,
        last_from_tcp: Isometry3<f64>,
        task: TaskSpace,
    ) -> Result<Self> {
        let name = name.into();
        if joints.is_empty() {
            return Err(ModelError::ZeroJoints { robot: name });
        }
        let planar = joints.iter().all(|j| {
            j.kind == JointKind::Revolute
                && (j.axis.into_inner() - Vector3::z()).norm() < 1e-12
                && j.prev_from_joint.rotation.angle() < 1e-12
                && j.prev_from_joint.translation.vector.z.abs() < 1e-12
        });
        Ok(Self {
            name,
            joints,
            last_from_tcp,
            task,
            nominal_joint_stiffness: None,
            planar,
            bodies: None,
            gravity_m_s2: Vector3::from(DEFAULT_GRAVITY_M_S2),
        })
    }

    /// A planar chain of revolute joints about base z, links along each joint's x axis (m).
    pub fn planar(name: impl Into<String>, link_lengths_m: &[f64], task: TaskSpace) -> Result<Self> {
        check_lengths(link_lengths_m)?;
        let joints = link_lengths_m
            .iter()
            .enumerate()
            .map(|(i, _)| Joint {
                name: format!("joint_{}", i + 1),
                kind: JointKind::Revolute,
                prev_from_joint: if i == 0 {
                    Isometry3::identity()
                } else {
                    Isometry3::translation(link_lengths_m[i - 1], 0.0, 0.0)
                },
                axis: Vector3::z_axis(),
                lower: f64::NEG_INFINITY,
                upper: f64::INFINITY,
            })
            .collect();
        let last = link_lengths_m.last().copied().unwrap_or(0.0);
        Self::from_joints(name, joints, Isometry3::translation(last, 0.0, 0.0), task)
    }

    /// A chain from Denavit–Hartenberg rows, in the standard or the modified (Craig) convention.
    pub fn dh(
        name: impl Into<String>,
        rows: &[DhRow],
        convention: DhConvention,
        task: TaskSpace,
    ) -> Result<Self> {
        for row in rows {
            crate::error::check_finite("DH row", [&row.a_m, &row.alpha_rad, &row.d_m, &row.theta_rad])?;
        }
        let mut joints = Vec::with_capacity(rows.len());
        let mut carry = Isometry3::identity();
        for (i, row) in rows.iter().enumerate() {
            let rot_x = |a: f64| Isometry3::rotation(Vector3::x() * a);
            let rot_z = |a: f64| Isometry3::rotation(Vector3::z() * a);
            let (joint_frame, after) = match convention {
                // T_i = Rz(θ+q) Tz(d) Tx(a) Rx(α): the motion comes first, the constant part after it.
                DhConvention::Standard => (
                    carry,
                    rot_z(row.theta_rad)
                        * Isometry3::translation(0.0, 0.0, row.d_m)
                        * Isometry3::translation(row.a_m, 0.0, 0.0)
                        * rot_x(row.alpha_rad),
                ),
                // T_i = Rx(α) Tx(a) Rz(θ+q) Tz(d): Rz(q) commutes with Tz(d), so the motion comes last.
                DhConvention::Modified => (
                    carry
                        * rot_x(row.alpha_rad)
                        * Isometry3::translation(row.a_m, 0.0, 0.0)
                        * rot_z(row.theta_rad)
                        * Isometry3::translation(0.0, 0.0, row.d_m),
                    Isometry3::identity(),
                ),
            };
            joints.push(Joint {
                name: format!("joint_{}", i + 1),
                // A prismatic row slides along z; its motion commutes with the same parts as Rz(q).
                kind: row.kind,
                prev_from_joint: joint_frame,
                axis: Vector3::z_axis(),
                lower: row.lower.unwrap_or(f64::NEG_INFINITY),
                upper: row.upper.unwrap_or(f64::INFINITY),
            });
            carry = after;
        }
        Self::from_joints(name, joints, carry, task)
    }

    /// A serial chain from a URDF text, from `base_link` to `tip_link`; fixed joints are folded in.
    pub fn urdf(urdf_text: &str, base_link: &str, tip_link: &str, task: TaskSpace) -> Result<Self> {
        let model = urdf_rs::read_from_string(urdf_text).map_err(|e| ModelError::Urdf(e.to_string()))?;
        let links: Vec<&str> = model.links.iter().map(|l| l.name.as_str()).collect();
        for link in [base_link, tip_link] {
            if !links.contains(&link) {
                return Err(ModelError::MissingLink {
                    link: link.into(),
                    available: links.join(", "),
                });
            }
        }
        // Walk back from the tip to the base through parent joints.
        let mut path = Vec::new();
        let mut link = tip_link;
        while link != base_link {
            let Some(joint) = model.joints.iter().find(|j| j.child.link == link) else {
                return Err(ModelError::BrokenChain {
                    base: base_link.into(),
                    tip: tip_link.into(),
                    broken_at: link.into(),
                });
            };
            if path.len() > model.joints.len() {
                return Err(ModelError::BrokenChain {
                    base: base_link.into(),
                    tip: tip_link.into(),
                    broken_at: link.into(),
                });
            }
            path.push(joint);
            link = joint.parent.link.as_str();
        }
        path.reverse();
        let mut joints = Vec::new();
        let mut carry = Isometry3::identity();
        for j in path {
            let origin = pose_to_isometry(&j.origin.xyz.0, &j.origin.rpy.0);
            use urdf_rs::JointType as T;
            let kind = match j.joint_type {
                T::Fixed => {
                    carry *= origin;
                    continue;
                }
                T::Revolute | T::Continuous => JointKind::Revolute,
                T::Prismatic => JointKind::Prismatic,
                ref other => {
                    return Err(ModelError::UnsupportedJoint {
                        joint: j.name.clone(),
                        kind: format!("{other:?}").to_lowercase(),
                    });
                }
            };
            let axis = Vector3::from(j.axis.xyz.0);
            let axis = Unit::try_new(axis, 1e-12).ok_or_else(|| ModelError::ZeroAxis {
                joint: j.name.clone(),
            })?;
            let limited = j.joint_type != urdf_rs::JointType::Continuous;
            let (lower, upper) = if limited && j.limit.lower < j.limit.upper {
                (j.limit.lower, j.limit.upper)
            } else {
                (f64::NEG_INFINITY, f64::INFINITY)
            };
            joints.push(Joint {
                name: j.name.clone(),
                kind,
                prev_from_joint: carry * origin,
                axis,
                lower,
                upper,
            });
            carry = Isometry3::identity();
        }
        let name = if model.name.is_empty() {
            "urdf".to_string()
        } else {
            model.name.clone()
        };
        let chain: Vec<&str> = joints.iter().map(|j| j.name.as_str()).collect();
        let bodies = urdf_bodies(&model, &chain)?;
        let robot = Self::from_joints(name, joints, carry, task)?;
        match bodies {
            Some(bodies) => robot.with_bodies(bodies),
            None => Ok(robot),
        }
    }

    /// Appends a tool offset (flange → TCP) to the chain.
    pub fn with_tool(mut self, flange_from_tcp: Isometry3<f64>) -> Self {
        self.last_from_tcp *= flange_from_tcp;
        self
    }

    /// Replaces the task selection.
    pub fn with_task(mut self, task: TaskSpace) -> Self {
        self.task = task;
        self
    }

    /// Sets the nominal diagonal joint stiffness (N·m/rad per revolute joint).
    pub fn with_nominal_joint_stiffness(mut self, k: DVector<f64>) -> Result<Self> {
        check_joint_stiffness(&k, self.dof())?;
        self.nominal_joint_stiffness = Some(k);
        Ok(self)
    }

    /// Number of joints n.
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// The moving joints, base to tip.
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }

    /// The task selection.
    pub fn task(&self) -> &TaskSpace {
        &self.task
    }

    /// Degree of redundancy r = n − m (may be zero or negative for non-redundant tasks).
    pub fn redundancy(&self) -> isize {
        self.dof() as isize - self.task.dim() as isize
    }

    /// Whether the chain is planar in the horizontal plane (all axes along base z).
    pub fn is_planar(&self) -> bool {
        self.planar
    }

    /// Checks a joint vector's length and finiteness.
    pub fn check_q(&self, q: &DVector<f64>) -> Result<()> {
        crate::error::check_len("joint vector", self.dof(), q.len())?;
        crate::error::check_finite("joint vector", q.iter())
    }

    /// Whether every joint coordinate lies within its limits.
    pub fn within_limits(&self, q: &DVector<f64>) -> bool {
        self.joints.iter().zip(q.iter()).all(|(j, &v)| j.within_limits(v))
    }
}

/// Checks a diagonal joint stiffness: n finite, positive values.
pub fn check_joint_stiffness(k: &DVector<f64>, n: usize) -> Result<()> {
    crate::error::check_len("joint stiffness", n, k.len())?;
    match k.iter().enumerate().find(|(_, v)| !(v.is_finite() && **v > 0.0)) {
        Some((index, &value)) => Err(ModelError::NonPositiveStiffness { index, value }),
        None => Ok(()),
    }
}

fn check_lengths(lengths: &[f64]) -> Result<()> {
    crate::error::check_finite("link lengths", lengths.iter())
}

/// URDF origin (xyz, roll-pitch-yaw about fixed axes) to a transform.
/// The body each chain joint moves, from the URDF's `<inertial>` elements: every link whose way up to
/// the base first meets that joint, through fixed joints and through joints off the chain (held at
/// zero). `None` when no such link has mass, as in a kinematic skeleton.
fn urdf_bodies(model: &urdf_rs::Robot, chain: &[&str]) -> Result<Option<Vec<BodyInertia>>> {
    let mut bodies = vec![BodyInertia::ZERO; chain.len()];
    let mut any_mass = false;
    for link in &model.links {
        let inertial = &link.inertial;
        let i = &inertial.inertia;
        let own = BodyInertia {
            mass_kg: inertial.mass.value,
            com_m: Vector3::zeros(),
            inertia_kg_m2: nalgebra::Matrix3::new(
                i.ixx, i.ixy, i.ixz, //
                i.ixy, i.iyy, i.iyz, //
                i.ixz, i.iyz, i.izz,
            ),
        };
        own.check(&link.name)?;
        if own.mass_kg == 0.0 {
            continue;
        }
        let mut owner_from_link = pose_to_isometry(&inertial.origin.xyz.0, &inertial.origin.rpy.0);
        let mut at = link.name.as_str();
        // Up through the parents; a loop in a hostile file ends after as many steps as joints.
        for _ in 0..=model.joints.len() {
            let Some(joint) = model.joints.iter().find(|j| j.child.link == at) else {
                break; // the root: a base link, which no joint moves
            };
            if let Some(index) = chain.iter().position(|&c| c == joint.name) {
                bodies[index] = bodies[index].combined(&own.transformed(&owner_from_link));
                any_mass = true;
                break;
            }
            owner_from_link = pose_to_isometry(&joint.origin.xyz.0, &joint.origin.rpy.0) * owner_from_link;
            at = joint.parent.link.as_str();
        }
    }
    Ok(any_mass.then_some(bodies))
}

pub(crate) fn pose_to_isometry(xyz: &[f64; 3], rpy: &[f64; 3]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(xyz[0], xyz[1], xyz[2]),
        UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    )
}

/// Denavit–Hartenberg convention.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum DhConvention {
    /// Standard (distal): Rz(θ) Tz(d) Tx(a) Rx(α).
    #[default]
    Standard,
    /// Modified (proximal, Craig): Rx(α) Tx(a) Rz(θ) Tz(d).
    Modified,
}

/// One Denavit–Hartenberg row.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DhRow {
    /// Link length a (m).
    pub a_m: f64,
    /// Link twist α (rad).
    pub alpha_rad: f64,
    /// Link offset d (m).
    pub d_m: f64,
    /// Joint angle offset θ (rad).
    #[serde(default)]
    pub theta_rad: f64,
    /// Joint kind; revolute unless stated.
    #[serde(default = "revolute")]
    pub kind: JointKind,
    /// Lower joint limit.
    #[serde(default)]
    pub lower: Option<f64>,
    /// Upper joint limit.
    #[serde(default)]
    pub upper: Option<f64>,
}

fn revolute() -> JointKind {
    JointKind::Revolute
}
