//! The robot as viewers draw it: a URDF (the description's own, or one made from the model for a
//! chain given without one) and its link frames at given joint positions, as robot_state_publisher
//! computes them for `/tf` and `/tf_static`, with the model's TCP as a frame of its own.

use std::fmt::Write as _;

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};

use crate::description::{MEDIA_TYPE_TOML, RobotDescription};
use crate::error::{ModelError, Result};
use crate::file::{ChainSpec, RobotFile};
use crate::robot::{JointKind, Robot};

/// The frame of the model's TCP (its tool offset included).
pub const TCP_FRAME: &str = "tcp";
/// The frame of the TCP as the tracker measured it, beside [`TCP_FRAME`]: their distance is the
/// deflection.
pub const TCP_MEASURED_FRAME: &str = "tcp_measured";
/// The base link of a URDF made from the model.
pub const GENERATED_BASE_LINK: &str = "base_link";

/// Radius of a generated URDF's link cylinders (m), and of the spheres drawn at its joints.
const LINK_RADIUS_M: f64 = 0.035;
const JOINT_RADIUS_M: f64 = 0.05;

/// A child frame in its parent.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame<'a> {
    /// Parent frame (a link name).
    pub parent: &'a str,
    /// Child frame.
    pub child: &'a str,
    /// The child's pose in the parent (`parent_from_child * p_child = p_parent`).
    pub parent_from_child: Isometry3<f64>,
}

/// One joint of the URDF's link tree.
#[derive(Debug, Clone, PartialEq)]
struct TreeJoint {
    name: String,
    parent: String,
    child: String,
    /// The child at zero joint position, in the parent.
    origin: Isometry3<f64>,
    /// Kind and unit axis (in the child's frame) of a joint that moves; `None` for a fixed one.
    moving: Option<(JointKind, Unit<Vector3<f64>>)>,
}

impl TreeJoint {
    fn at(&self, q: f64) -> Isometry3<f64> {
        match self.moving {
            Some((JointKind::Revolute, axis)) => self.origin * UnitQuaternion::from_axis_angle(&axis, q),
            Some((JointKind::Prismatic, axis)) => self.origin * Translation3::from(axis.into_inner() * q),
            None => self.origin,
        }
    }
}

/// A robot's URDF with its link tree, and where the model's base and TCP are in it.
#[derive(Debug, Clone, PartialEq)]
pub struct Drawing {
    /// The URDF text, as `/robot_description` carries it.
    pub urdf: String,
    /// The link the model's chain starts from: the frame of its base, of the TCP poses and forces.
    pub base_frame: String,
    /// The link the TCP hangs from (the child of the chain's last moving joint).
    pub tcp_parent: String,
    /// The TCP in [`Drawing::tcp_parent`].
    pub tcp_parent_from_tcp: Isometry3<f64>,
    joints: Vec<TreeJoint>,
}

impl Drawing {
    /// The drawing of `description`: its URDF where it has one, else one made from its model
    /// ([`Robot::to_urdf`]).
    pub fn of(description: &RobotDescription) -> Result<Self> {
        let robot = description.robot();
        let files = description.files();
        let robot_file = files
            .iter()
            .find(|f| f.media_type == MEDIA_TYPE_TOML)
            .map(|f| RobotFile::parse(&String::from_utf8_lossy(&f.bytes)))
            .transpose()?;
        if let Some(RobotFile {
            chain: ChainSpec::Urdf { path, base_link, .. },
            ..
        }) = &robot_file
            && let Some(urdf) = files.iter().find(|f| &f.name == path)
        {
            return Self::from_urdf(
                String::from_utf8_lossy(&urdf.bytes).into_owned(),
                base_link,
                robot,
            );
        }
        Self::from_urdf(robot.to_urdf(), GENERATED_BASE_LINK, robot)
    }

    /// The drawing of the URDF `urdf` of `robot`, whose chain starts at `base_frame`.
    fn from_urdf(urdf: String, base_frame: &str, robot: &Robot) -> Result<Self> {
        let model = urdf_rs::read_from_string(&urdf).map_err(|e| ModelError::Urdf(e.to_string()))?;
        use urdf_rs::JointType as T;
        let joints: Vec<TreeJoint> = model
            .joints
            .iter()
            .filter_map(|j| {
                let moving = match j.joint_type {
                    T::Fixed => None,
                    T::Revolute | T::Continuous => Some(JointKind::Revolute),
                    T::Prismatic => Some(JointKind::Prismatic),
                    // robot_state_publisher draws no floating or planar joint either.
                    _ => return None,
                };
                let moving = match moving {
                    Some(kind) => Some((kind, Unit::try_new(Vector3::from(j.axis.xyz.0), 1e-12)?)),
                    None => None,
                };
                Some(TreeJoint {
                    name: j.name.clone(),
                    parent: j.parent.link.clone(),
                    child: j.child.link.clone(),
                    origin: crate::robot::pose_to_isometry(&j.origin.xyz.0, &j.origin.rpy.0),
                    moving,
                })
            })
            .collect();
        let last = robot.joints().last().map(|j| j.name.as_str()).unwrap_or_default();
        let tcp_parent = joints
            .iter()
            .find(|j| j.name == last && j.moving.is_some())
            .map(|j| j.child.clone())
            .ok_or_else(|| {
                ModelError::Urdf(format!(
                    "the chain's last joint `{last}` is not a moving joint of its URDF"
                ))
            })?;
        let urdf = with_drawn_links(
            &urdf,
            &joints,
            (&tcp_parent, robot.last_from_tcp.translation.vector),
        );
        Ok(Self {
            urdf,
            base_frame: base_frame.to_owned(),
            tcp_parent,
            tcp_parent_from_tcp: robot.last_from_tcp,
            joints,
        })
    }

    /// What does not move: each fixed joint's child in its parent, and the TCP in its link.
    pub fn fixed_frames(&self) -> Vec<Frame<'_>> {
        self.joints
            .iter()
            .filter(|j| j.moving.is_none())
            .map(|j| Frame {
                parent: &j.parent,
                child: &j.child,
                parent_from_child: j.origin,
            })
            .chain(std::iter::once(Frame {
                parent: &self.tcp_parent,
                child: TCP_FRAME,
                parent_from_child: self.tcp_parent_from_tcp,
            }))
            .collect()
    }

    /// Each moving joint's child in its parent, at the position `position_of` gives for the joint's
    /// name; joints it has no position for are left out, as robot_state_publisher leaves them.
    pub fn moving_frames(&self, mut position_of: impl FnMut(&str) -> Option<f64>) -> Vec<Frame<'_>> {
        self.joints
            .iter()
            .filter(|j| j.moving.is_some())
            .filter_map(|j| {
                let q = position_of(&j.name).filter(|q| q.is_finite())?;
                Some(Frame {
                    parent: &j.parent,
                    child: &j.child,
                    parent_from_child: j.at(q),
                })
            })
            .collect()
    }
}

impl Robot {
    /// A URDF of the model, so that a chain given without one (planar or DH) can be drawn: links
    /// [`GENERATED_BASE_LINK`], `link_1` … `link_n` joined by the model's joints, each drawn as a
    /// cylinder to the next joint (the last to the TCP) with a sphere at its joint. No inertials: it
    /// is for drawing only.
    pub fn to_urdf(&self) -> String {
        let mut out = String::new();
        let _ = writeln!(out, "<?xml version=\"1.0\"?>");
        let _ = writeln!(
            out,
            "<!-- Made by nullstiff from the model of {}, for drawing. -->",
            xml(&self.name)
        );
        let _ = writeln!(out, "<robot name=\"{}\">", xml(&self.name));
        let _ = writeln!(
            out,
            "  <material name=\"link\"><color rgba=\"0.55 0.6 0.68 1\"/></material>"
        );
        let _ = writeln!(
            out,
            "  <material name=\"joint\"><color rgba=\"0.95 0.6 0.2 1\"/></material>"
        );
        let link_name = |i: usize| match i {
            0 => GENERATED_BASE_LINK.to_owned(),
            i => format!("link_{i}"),
        };
        for i in 0..=self.joints.len() {
            // The segment this link is drawn as: to the next joint, or to the TCP.
            let to = match self.joints.get(i) {
                Some(next) => next.prev_from_joint.translation.vector,
                None => self.last_from_tcp.translation.vector,
            };
            let _ = writeln!(out, "  <link name=\"{}\">", link_name(i));
            out.push_str(&link_visuals(i > 0, &[to]));
            let _ = writeln!(out, "  </link>");
        }
        for (i, joint) in self.joints.iter().enumerate() {
            let limited = joint.lower.is_finite() && joint.upper.is_finite();
            let kind = match (joint.kind, limited) {
                (JointKind::Revolute, true) => "revolute",
                (JointKind::Revolute, false) => "continuous",
                (JointKind::Prismatic, _) => "prismatic",
            };
            let (lower, upper) = match limited {
                true => (joint.lower, joint.upper),
                // A prismatic joint needs limits in a URDF; an unlimited one gets wide ones.
                false => (-1e3, 1e3),
            };
            let axis = joint.axis.into_inner();
            let _ = writeln!(
                out,
                "  <joint name=\"{}\" type=\"{kind}\">\n    <parent link=\"{}\"/><child link=\"{}\"/>\n    <origin {}/><axis xyz=\"{} {} {}\"/>",
                xml(&joint.name),
                link_name(i),
                link_name(i + 1),
                origin(&joint.prev_from_joint),
                axis.x,
                axis.y,
                axis.z
            );
            if kind != "continuous" {
                let _ = writeln!(
                    out,
                    "    <limit lower=\"{lower}\" upper=\"{upper}\" effort=\"0\" velocity=\"0\"/>"
                );
            }
            let _ = writeln!(out, "  </joint>");
        }
        let _ = writeln!(out, "</robot>");
        out
    }
}

/// The visuals drawn for a link: a sphere at its joint (if it is a joint's child) and a cylinder along
/// each segment from its origin (m, in its frame) to a child joint or the TCP.
fn link_visuals(at_joint: bool, segments: &[Vector3<f64>]) -> String {
    let mut out = String::new();
    if at_joint {
        let _ = writeln!(
            out,
            "    <visual><geometry><sphere radius=\"{JOINT_RADIUS_M}\"/></geometry><material name=\"nullstiff_joint\"><color rgba=\"0.95 0.6 0.2 1\"/></material></visual>"
        );
    }
    for to in segments.iter().filter(|to| to.norm() > 1e-9) {
        let rotation = UnitQuaternion::rotation_between(&Vector3::z(), to)
            .unwrap_or_else(|| UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI));
        let _ = writeln!(
            out,
            "    <visual><origin {}/><geometry><cylinder radius=\"{LINK_RADIUS_M}\" length=\"{}\"/></geometry><material name=\"nullstiff_link\"><color rgba=\"0.55 0.6 0.68 1\"/></material></visual>",
            origin(&Isometry3::from_parts(Translation3::from(to / 2.0), rotation)),
            to.norm()
        );
    }
    out
}

/// A URDF without a single visual (a kinematic skeleton, as the iiwa14 and sia10f presets are), with
/// the links drawn as a made URDF draws them; any other URDF as it is. The text is kept and the
/// visuals inserted into its link elements, so that nothing else of it changes.
fn with_drawn_links(urdf: &str, joints: &[TreeJoint], tcp: (&str, Vector3<f64>)) -> String {
    if urdf.contains("<visual") {
        return urdf.to_owned();
    }
    let mut out = String::with_capacity(urdf.len() * 2);
    let mut rest = urdf;
    while let Some(at) = rest.find("<link") {
        let (before, tag_on) = rest.split_at(at);
        out.push_str(before);
        let Some(end) = tag_on.find('>') else { break };
        let tag = &tag_on[..=end];
        let name = ["name=\"", "name='"].iter().find_map(|q| {
            let start = tag.find(q)? + q.len();
            let close = if q.ends_with('"') { '"' } else { '\'' };
            Some(&tag[start..start + tag[start..].find(close)?])
        });
        let is_link = tag_on[5..].starts_with(|c: char| c.is_whitespace() || c == '>' || c == '/');
        match (name, is_link) {
            (Some(name), true) => {
                let mut segments: Vec<Vector3<f64>> = joints
                    .iter()
                    .filter(|j| j.parent == name)
                    .map(|j| j.origin.translation.vector)
                    .collect();
                if tcp.0 == name {
                    segments.push(tcp.1);
                }
                let at_joint = joints.iter().any(|j| j.child == name && j.moving.is_some());
                let visuals = link_visuals(at_joint, &segments);
                match tag.strip_suffix("/>") {
                    Some(open) => {
                        out.push_str(open.trim_end());
                        out.push_str(">\n");
                        out.push_str(&visuals);
                        out.push_str("  </link>");
                    }
                    None => {
                        out.push_str(tag);
                        out.push('\n');
                        out.push_str(&visuals);
                    }
                }
            }
            _ => out.push_str(tag),
        }
        rest = &tag_on[end + 1..];
    }
    out.push_str(rest);
    out
}

/// A URDF `origin`'s attributes: `xyz` (m) and `rpy` (rad, roll-pitch-yaw about fixed axes).
fn origin(pose: &Isometry3<f64>) -> String {
    let t = pose.translation.vector;
    let (roll, pitch, yaw) = pose.rotation.euler_angles();
    format!("xyz=\"{} {} {}\" rpy=\"{roll} {pitch} {yaw}\"", t.x, t.y, t.z)
}

/// Text for an XML attribute or comment.
fn xml(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
        .replace("--", "- -")
}

#[cfg(test)]
mod tests {
    use nalgebra::DVector;

    use super::*;

    /// The TCP in `drawing.base_frame`, through the drawing's frames at `q`: what a viewer's tf tree
    /// gives.
    fn tcp_through_frames(drawing: &Drawing, robot: &Robot, q: &DVector<f64>) -> Isometry3<f64> {
        let names: Vec<&str> = robot.joints().iter().map(|j| j.name.as_str()).collect();
        let mut frames = drawing.fixed_frames();
        frames.extend(drawing.moving_frames(|name| names.iter().position(|n| *n == name).map(|i| q[i])));
        let mut pose = Isometry3::identity();
        let mut frame = TCP_FRAME;
        while frame != drawing.base_frame {
            let f = frames
                .iter()
                .find(|f| f.child == frame)
                .unwrap_or_else(|| panic!("no parent of {frame}"));
            pose = f.parent_from_child * pose;
            frame = f.parent;
        }
        pose
    }

    fn postures(robot: &Robot) -> Vec<DVector<f64>> {
        (0..5)
            .map(|k| {
                DVector::from_fn(robot.dof(), |i, _| {
                    (0.37 * (i + 1) as f64 * (k as f64 - 2.0)).sin()
                })
            })
            .collect()
    }

    /// Every preset, with a URDF of its own (iiwa14, sia10f) or one made from its model (planar, DH):
    /// the TCP through the frames a viewer gets is the model's forward kinematics.
    #[test]
    fn the_tcp_through_the_drawn_frames_is_the_models_forward_kinematics() {
        for preset in crate::PRESETS {
            let description = RobotDescription::preset(preset.name).unwrap();
            let robot = description.robot();
            let drawing = Drawing::of(&description).unwrap();
            assert_eq!(
                drawing.urdf.contains("Made by nullstiff"),
                preset.urdf.is_none(),
                "{}",
                preset.name
            );
            // Drawn: a sphere at every joint, whether the URDF had visuals or was a skeleton, and
            // still a URDF of the same joints.
            assert_eq!(
                drawing.urdf.matches("<sphere").count(),
                robot.dof(),
                "{}",
                preset.name
            );
            let drawn = urdf_rs::read_from_string(&drawing.urdf).unwrap();
            assert_eq!(drawn.joints.len(), drawing.joints.len(), "{}", preset.name);
            assert!(drawn.links.iter().filter(|l| !l.visual.is_empty()).count() >= robot.dof());
            for q in postures(robot) {
                let expected = robot.kinematics(&q).unwrap().base_from_tcp;
                let drawn = tcp_through_frames(&drawing, robot, &q);
                assert!(
                    (drawn.to_homogeneous() - expected.to_homogeneous()).amax() < 1e-12,
                    "{}: {drawn} vs {expected}",
                    preset.name
                );
            }
        }
    }

    /// A made URDF, read back as a URDF chain, has the model's kinematics and joint limits.
    #[test]
    fn a_made_urdf_read_back_is_the_same_chain() {
        for name in ["sia10f-planar", "mrr-r1"] {
            let robot = RobotDescription::preset(name).unwrap().into_robot();
            let urdf = robot.to_urdf();
            let tip = format!("link_{}", robot.dof());
            let back = Robot::urdf(&urdf, GENERATED_BASE_LINK, &tip, robot.task().clone())
                .unwrap()
                .with_tool(robot.last_from_tcp);
            for (a, b) in robot.joints().iter().zip(back.joints()) {
                assert_eq!((a.name.as_str(), a.kind), (b.name.as_str(), b.kind));
                assert_eq!((a.lower, a.upper), (b.lower, b.upper), "{name}: {}", a.name);
            }
            for q in postures(&robot) {
                let (a, b) = (robot.kinematics(&q).unwrap(), back.kinematics(&q).unwrap());
                assert!(
                    (a.base_from_tcp.to_homogeneous() - b.base_from_tcp.to_homogeneous()).amax() < 1e-12,
                    "{name}"
                );
            }
            // Drawn: one cylinder per link that has a length, one sphere per joint.
            assert_eq!(urdf.matches("<sphere").count(), robot.dof(), "{name}");
            assert!(urdf.matches("<cylinder").count() >= robot.dof(), "{name}");
        }
    }

    #[test]
    fn joints_without_a_position_are_left_out() {
        let description = RobotDescription::preset("iiwa14").unwrap();
        let drawing = Drawing::of(&description).unwrap();
        let moving = drawing.moving_frames(|name| (name == "iiwa_joint_2" || name == "x").then_some(0.3));
        assert_eq!(moving.len(), 1, "{moving:?}");
        assert!(drawing.moving_frames(|_| Some(f64::NAN)).is_empty());
    }

    #[test]
    fn names_are_escaped_in_a_made_urdf() {
        let mut robot = RobotDescription::preset("sia10f-planar").unwrap().into_robot();
        robot.name = "a \"<robot>\" & -- co".into();
        let urdf = robot.to_urdf();
        urdf_rs::read_from_string(&urdf).unwrap();
        assert!(urdf.contains("a &quot;&lt;robot&gt;&quot; &amp; - - co"));
    }
}
