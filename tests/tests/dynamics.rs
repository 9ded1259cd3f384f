//! The model's dynamics against Pinocchio's on the iiwa14 preset's URDF: forward kinematics, the mass
//! matrix, the non-linear effects, the gravity torques and their derivative ∂g/∂q, and inverse
//! dynamics, at random postures, velocities and accelerations. Pinocchio runs in the test venv
//! (`nullstiff_e2e::python`).

use std::path::Path;

use anyhow::{Context, Result, ensure};
use nalgebra::{DMatrix, DVector};
use nullstiff_model::{IIWA14_URDF, Robot};
use rand::{RngExt, SeedableRng};
use serde::Serialize;

#[derive(Serialize)]
struct Case {
    q: Vec<f64>,
    qd: Vec<f64>,
    qdd: Vec<f64>,
    tcp_position_m: Vec<f64>,
    mass_matrix: Vec<Vec<f64>>,
    nonlinear_effects: Vec<f64>,
    gravity_torques: Vec<f64>,
    gravity_stiffness: Vec<Vec<f64>>,
    inverse_dynamics: Vec<f64>,
}

#[derive(Serialize)]
struct Cases {
    urdf: String,
    tip_link: &'static str,
    joint_names: Vec<String>,
    gravity_m_s2: Vec<f64>,
    cases: Vec<Case>,
}

fn rows(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    m.row_iter().map(|r| r.iter().copied().collect()).collect()
}

#[test]
fn the_dynamics_match_pinocchio_on_the_iiwa14() -> Result<()> {
    let robot = Robot::preset("iiwa14")?;
    let n = robot.dof();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(31);
    let mut draw = |scale: f64| DVector::from_fn(n, |_, _| rng.random_range(-scale..scale));
    let mut cases = Vec::new();
    for _ in 0..20 {
        let (q, qd, qdd) = (draw(2.0), draw(1.5), draw(3.0));
        cases.push(Case {
            tcp_position_m: robot.kinematics(&q)?.tcp_position_m().iter().copied().collect(),
            mass_matrix: rows(&robot.mass_matrix(&q)?),
            nonlinear_effects: robot.nonlinear_effects(&q, &qd)?.iter().copied().collect(),
            gravity_torques: robot.gravity_torques(&q)?.iter().copied().collect(),
            gravity_stiffness: rows(&robot.gravity_stiffness(&q)?),
            inverse_dynamics: robot
                .inverse_dynamics(&q, &qd, &qdd, true)?
                .iter()
                .copied()
                .collect(),
            q: q.iter().copied().collect(),
            qd: qd.iter().copied().collect(),
            qdd: qdd.iter().copied().collect(),
        });
    }
    let dir = tempfile::tempdir()?;
    let urdf = dir.path().join("iiwa14.urdf");
    std::fs::write(&urdf, IIWA14_URDF)?;
    let spec = Cases {
        urdf: urdf.to_string_lossy().into_owned(),
        tip_link: "iiwa_link_ee",
        joint_names: robot.joints().iter().map(|j| j.name.clone()).collect(),
        gravity_m_s2: robot.gravity_m_s2().iter().copied().collect(),
        cases,
    };
    let json = dir.path().join("cases.json");
    std::fs::write(&json, serde_json::to_vec(&spec)?)?;
    let python = nullstiff_e2e::python::venv(Path::new(env!("CARGO_TARGET_TMPDIR")))?;
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("pinocchio/check_dynamics.py");
    let out = std::process::Command::new(&python)
        .arg(&script)
        .arg(&json)
        .output()
        .context("running pinocchio")?;
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    ensure!(out.status.success(), "pinocchio disagrees:\n{text}");
    println!("{text}");
    ensure!(text.contains("20 postures"), "{text}");
    Ok(())
}
