//! Joint states by name: a driver's names and order onto the robot description's.
//!
//! Drivers name joints their own way (MotoROS2: `group_1/joint_1`, …; ros2_control: the URDF's joint
//! names, often in alphabetical order) and may add joints the arm model does not have (a gripper).
//! The bridge maps every incoming name, through `--joint-map SRC=DST` renames, to a joint of the
//! robot description, and publishes the robot's joints in the robot's order. An incoming joint that
//! maps to none, or a robot joint that no incoming name maps to, is an error naming both lists; a
//! joint mapped to `-` (or to nothing) is dropped on purpose.
//!
//! The order is worked out once per distinct list of names: a driver sends the same list every
//! time, so the check costs one comparison of the names per message.

use std::collections::BTreeMap;

use nullstiff_schemas::live::JointStateSample;
use nullstiff_schemas::ros::JointState;

use crate::error::{AcquireError, Result};

/// How a driver's joints become the robot's.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct JointMapping {
    /// The robot description's joint names, in its order; `None` publishes names as they come.
    pub robot: Option<Vec<String>>,
    /// Renames, driver name → robot name; an empty target or `-` drops the joint.
    pub renames: BTreeMap<String, String>,
}

impl JointMapping {
    /// Parses `SRC=DST` entries (`group_1/joint_1=joint_1`, `gripper=-`).
    pub fn parse_renames(entries: &[String]) -> Result<BTreeMap<String, String>> {
        entries
            .iter()
            .flat_map(|e| e.split(','))
            .filter(|e| !e.trim().is_empty())
            .map(|e| {
                let (from, to) = e.split_once('=').ok_or_else(|| {
                    AcquireError::Config(format!("--joint-map {e}: expected DRIVER_NAME=ROBOT_NAME"))
                })?;
                Ok((from.trim().to_owned(), to.trim().to_owned()))
            })
            .collect()
    }
}

/// The order of one list of incoming names: for each robot joint, the index of its incoming entry.
#[derive(Debug, Clone)]
struct Order {
    names: Vec<String>,
    source_of: Vec<usize>,
}

/// Maps [`JointState`] messages onto the robot's joints.
#[derive(Debug, Clone)]
pub struct JointMapper {
    mapping: JointMapping,
    order: Option<Order>,
}

impl JointMapper {
    /// A mapper; fails if a rename targets a joint the robot does not have.
    pub fn new(mapping: JointMapping) -> Result<Self> {
        if let Some(robot) = &mapping.robot
            && let Some((from, to)) = mapping
                .renames
                .iter()
                .find(|(_, to)| !is_dropped(to) && !robot.contains(to))
        {
            return Err(AcquireError::Config(format!(
                "--joint-map {from}={to}: the robot has no joint {to:?} (its joints: {})",
                robot.join(", ")
            )));
        }
        Ok(Self { mapping, order: None })
    }

    /// The live sample of `msg` with the robot's joints in the robot's order.
    ///
    /// Fails ([`AcquireError::JointNames`]) when the names do not cover the robot or include one
    /// that maps to no joint; other malformed messages (lengths, too many joints) are
    /// [`AcquireError::Schema`].
    pub fn map(&mut self, msg: &JointState, sequence: u64) -> Result<JointStateSample> {
        let Some(robot) = &self.mapping.robot else {
            let mut renamed = msg.clone();
            for name in &mut renamed.name {
                if let Some(to) = self.mapping.renames.get(name) {
                    name.clone_from(to);
                }
            }
            return Ok(renamed.to_live(sequence)?);
        };
        let order = match self.order.take() {
            Some(order) if order.names == msg.name => order,
            _ => order_of(robot, &self.mapping.renames, &msg.name)?,
        };
        let pick = |values: &[f64]| -> Vec<f64> { order.source_of.iter().map(|&i| values[i]).collect() };
        let n = msg.name.len();
        for (field, len) in [
            ("position", msg.position.len()),
            ("velocity", msg.velocity.len()),
            ("effort", msg.effort.len()),
        ] {
            if len != n && !(len == 0 && field != "position") {
                return Err(AcquireError::Schema(
                    nullstiff_schemas::SchemaError::LengthMismatch {
                        field,
                        len,
                        expected: n,
                    },
                ));
            }
        }
        let mapped = JointState {
            header: msg.header.clone(),
            name: robot.clone(),
            position: pick(&msg.position),
            velocity: if msg.velocity.is_empty() {
                Vec::new()
            } else {
                pick(&msg.velocity)
            },
            effort: if msg.effort.is_empty() {
                Vec::new()
            } else {
                pick(&msg.effort)
            },
        };
        self.order = Some(order);
        Ok(mapped.to_live(sequence)?)
    }
}

fn is_dropped(target: &str) -> bool {
    target.is_empty() || target == "-"
}

fn order_of(robot: &[String], renames: &BTreeMap<String, String>, incoming: &[String]) -> Result<Order> {
    let mut source_of = vec![None; robot.len()];
    let mut unknown = Vec::new();
    for (i, name) in incoming.iter().enumerate() {
        let target = renames.get(name).map_or(name.as_str(), String::as_str);
        if is_dropped(target) {
            continue;
        }
        match robot.iter().position(|r| r == target) {
            Some(j) if source_of[j].is_none() => source_of[j] = Some(i),
            Some(_) => unknown.push(format!("{name} (a second {target})")),
            None => unknown.push(name.clone()),
        }
    }
    let missing: Vec<&str> = robot
        .iter()
        .zip(&source_of)
        .filter(|(_, s)| s.is_none())
        .map(|(r, _)| r.as_str())
        .collect();
    if !unknown.is_empty() || !missing.is_empty() {
        return Err(AcquireError::JointNames {
            received: incoming.join(", "),
            robot: robot.join(", "),
            unknown: unknown.join(", "),
            missing: missing.join(", "),
        });
    }
    Ok(Order {
        names: incoming.to_vec(),
        source_of: source_of.into_iter().flatten().collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nullstiff_schemas::ros::Header;

    fn robot(n: usize) -> Option<Vec<String>> {
        Some((1..=n).map(|i| format!("joint_{i}")).collect())
    }

    fn message(names: &[&str], positions: &[f64]) -> JointState {
        JointState {
            header: Header::new(7, "").unwrap(),
            name: names.iter().map(|s| s.to_string()).collect(),
            position: positions.to_vec(),
            velocity: Vec::new(),
            effort: positions.iter().map(|p| p * 10.0).collect(),
        }
    }

    #[test]
    fn motoros2_names_in_any_order_land_on_the_robots_joints() {
        let renames = JointMapping::parse_renames(&[
            "group_1/joint_1=joint_1,group_1/joint_2=joint_2".into(),
            "group_1/joint_3=joint_3".into(),
            "gripper=-".into(),
        ])
        .unwrap();
        let mut mapper = JointMapper::new(JointMapping {
            robot: robot(3),
            renames,
        })
        .unwrap();
        let msg = message(
            &["gripper", "group_1/joint_3", "group_1/joint_1", "group_1/joint_2"],
            &[9.0, 0.3, 0.1, 0.2],
        );
        let s = mapper.map(&msg, 4).unwrap();
        assert_eq!(s.joint_names().unwrap(), ["joint_1", "joint_2", "joint_3"]);
        assert_eq!(s.positions_rad().unwrap(), [0.1, 0.2, 0.3]);
        assert_eq!(s.efforts_nm().unwrap(), Some(&[1.0, 2.0, 3.0][..]));
        assert_eq!((s.sequence, s.stamp_ns), (4, 7));
        // The same list again reuses the order; a reordered one is worked out anew.
        let msg = message(
            &["group_1/joint_1", "group_1/joint_2", "group_1/joint_3", "gripper"],
            &[0.1, 0.2, 0.3, 9.0],
        );
        assert_eq!(
            mapper.map(&msg, 5).unwrap().positions_rad().unwrap(),
            [0.1, 0.2, 0.3]
        );
    }

    #[test]
    fn unknown_and_missing_joints_are_errors_naming_both_lists() {
        let mut mapper = JointMapper::new(JointMapping {
            robot: robot(3),
            renames: BTreeMap::new(),
        })
        .unwrap();
        let e = mapper
            .map(&message(&["joint_1", "joint_2", "finger"], &[0.0; 3]), 0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("finger") && e.contains("joint_3"), "{e}");
        let e = mapper
            .map(
                &message(&["joint_1", "joint_1", "joint_2", "joint_3"], &[0.0; 4]),
                0,
            )
            .unwrap_err()
            .to_string();
        assert!(e.contains("a second joint_1"), "{e}");
        let e = mapper
            .map(&message(&["joint_1", "joint_2", "joint_3"], &[0.0; 2]), 0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("position"), "{e}");
        let e = JointMapper::new(JointMapping {
            robot: robot(2),
            renames: JointMapping::parse_renames(&["a=joint_9".into()]).unwrap(),
        })
        .unwrap_err()
        .to_string();
        assert!(e.contains("joint_9"), "{e}");
        assert!(JointMapping::parse_renames(&["a".into()]).is_err());
    }

    #[test]
    fn without_a_robot_names_pass_through_renamed() {
        let mut mapper = JointMapper::new(JointMapping {
            robot: None,
            renames: JointMapping::parse_renames(&["a=joint_1".into()]).unwrap(),
        })
        .unwrap();
        let s = mapper.map(&message(&["a", "b"], &[1.0, 2.0]), 0).unwrap();
        assert_eq!(s.joint_names().unwrap(), ["joint_1", "b"]);
    }
}
