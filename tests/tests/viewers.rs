//! Viewers read what we write (issue 33): the robot's drawing in a recording (`/robot_description`,
//! `/tf_static`, `/tf`), read back
//! - by the Python mcap + mcap-ros2-support readers and checked against Pinocchio's forward
//!   kinematics of the joint states (`tests/viewers/check_tf.py`);
//! - by Rerun: `rerun mcap convert`, then its `.rrd` reader (`tests/viewers/check_rerun.py`);
//! - by Foxglove's TypeScript readers, @mcap/core and @foxglove/rosmsg2-serialization
//!   (`tests/viewers/check_foxglove.mjs`).
//!
//! The files are `datasets generate`'s; `record.rs` checks that `acquire record` draws the same.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, ensure};
use nullstiff_e2e::{bin, python};

fn checked(out: &str, robot: &str, what: &str) -> Result<serde_json::Value> {
    let value: serde_json::Value =
        serde_json::from_str(out.trim()).with_context(|| format!("{robot}: {what} printed {out}"))?;
    println!("{robot} ({what}): {value}");
    Ok(value)
}

/// A URDF robot with fixed joints and no visuals (iiwa14, whose links are drawn for it), and a DH
/// chain drawn from a URDF made from its model (mrr-r1).
#[test]
fn pinocchio_rerun_and_foxglove_read_the_drawn_robot_back() -> Result<()> {
    let cache = Path::new(env!("CARGO_TARGET_TMPDIR"));
    let python = python::venv(cache)?;
    let rerun = python.with_file_name("rerun");
    let node_dir = PathBuf::from(
        python::run(
            &Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/test-node"),
            &[&cache.to_string_lossy()],
            "scripts/test-node",
        )?
        .trim(),
    );
    let script = |name: &str| Path::new(env!("CARGO_MANIFEST_DIR")).join("viewers").join(name);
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
        let file = out.to_string_lossy();

        let pinocchio = python::run(
            &python,
            &[&script("check_tf.py").to_string_lossy(), &file],
            "check_tf.py",
        )?;
        let pinocchio = checked(&pinocchio, robot, "pinocchio")?;
        ensure!(
            pinocchio["tf_messages"].as_u64() > Some(100),
            "{robot}: {pinocchio}"
        );

        let rerun = python::run(
            &python,
            &[
                &script("check_rerun.py").to_string_lossy(),
                &file,
                &rerun.to_string_lossy(),
            ],
            "check_rerun.py",
        )?;
        let rerun = checked(&rerun, robot, "rerun")?;
        // Every moving joint's child link is drawn (iiwa14 also its base and tool links).
        ensure!(rerun["links_drawn"].as_u64() >= Some(2), "{robot}: {rerun}");

        // Node resolves a module's imports from where the module is: beside node_modules.
        let foxglove_script = node_dir.join(format!("check_foxglove-{}.mjs", std::process::id()));
        std::fs::copy(script("check_foxglove.mjs"), &foxglove_script)?;
        let foxglove = std::process::Command::new("node")
            .arg(&foxglove_script)
            .arg(&out)
            .output()
            .context("running node");
        let _ = std::fs::remove_file(&foxglove_script);
        let foxglove = foxglove?;
        ensure!(
            foxglove.status.success(),
            "{robot}: Foxglove's readers: {}",
            String::from_utf8_lossy(&foxglove.stderr)
        );
        let foxglove = checked(&String::from_utf8_lossy(&foxglove.stdout), robot, "foxglove")?;
        // The links' messages and the measured TCP's, as Python read them.
        let python_tf = pinocchio["tf_messages"]
            .as_u64()
            .zip(pinocchio["tcp_measured"].as_u64());
        ensure!(
            foxglove["counts"]["/tf"].as_u64() == python_tf.map(|(links, tcp)| links + tcp),
            "{robot}: Foxglove read {} /tf messages, Python {pinocchio}",
            foxglove["counts"]["/tf"]
        );
    }
    Ok(())
}
