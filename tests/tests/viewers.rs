//! Viewers read what we write (issue 33): the robot's drawing in a recording, read back by the Python
//! mcap + mcap-ros2-support readers and checked against Pinocchio's forward kinematics of the joint
//! states (`tests/viewers/check_tf.py`, in the test venv).

use std::path::Path;

use anyhow::{Context, Result, ensure};
use nullstiff_e2e::{bin, python};

/// A URDF robot with fixed joints (iiwa14), and a DH chain drawn from a URDF made from its model.
#[test]
fn every_drawn_frame_is_pinocchios_forward_kinematics_of_its_joint_state() -> Result<()> {
    let python = python::venv(Path::new(env!("CARGO_TARGET_TMPDIR")))?;
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("viewers/check_tf.py");
    let dir = tempfile::tempdir()?;
    for robot in ["iiwa14", "mrr-r1"] {
        let out = dir.path().join(format!("{robot}.mcap"));
        let generated = std::process::Command::new(bin("datasets")?)
            .args(["generate", "--robot", robot, "--postures", "1", "--out"])
            .arg(&out)
            .output()?;
        ensure!(
            generated.status.success(),
            "{robot}: {}",
            String::from_utf8_lossy(&generated.stderr)
        );
        let checked = python::run(
            &python,
            &[&script.to_string_lossy(), &out.to_string_lossy()],
            "check_tf.py",
        )
        .with_context(|| robot.to_string())?;
        let checked: serde_json::Value = serde_json::from_str(checked.trim())?;
        println!("{robot}: {checked}");
        ensure!(checked["tf_messages"].as_u64() > Some(100), "{robot}: {checked}");
    }
    Ok(())
}
