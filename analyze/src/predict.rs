//! `analyze predict`: the model's Kx at one posture.

use std::io::Write;

use nalgebra::{DMatrix, DVector};
use nullstiff_model::{StiffnessMap, TaskSpace, tcp_stiffness};
use nullstiff_schemas::results::row_major;
use serde::Serialize;

use crate::error::Result;
use crate::robot::{RobotSpec, load_robot};

/// Options of [`predict`] and [`run`].
#[derive(Debug, Clone)]
pub struct PredictOptions {
    /// Robot preset (mrr-r1, sia10f-planar, sia10f, iiwa14), robot file (TOML) or bare URDF with its tip.
    pub robot: RobotSpec,
    /// Joint coordinates (rad).
    pub q: DVector<f64>,
    /// Diagonal joint stiffness (N·m/rad); the robot's nominal one when `None`.
    pub joint_stiffness: Option<DVector<f64>>,
    /// Task coordinates, e.g. `xy` or `xyz`; the robot's own when `None`.
    pub task: Option<String>,
    /// Map from joint to TCP stiffness.
    pub map: StiffnessMap,
    /// Print JSON instead of text.
    pub json: bool,
}

/// The prediction, in the JSON shape `{"kx": [[...]]}` plus context.
#[derive(Debug, Clone, Serialize)]
pub struct Prediction {
    /// TCP stiffness (N/m), written row-major.
    #[serde(with = "row_major")]
    pub kx: DMatrix<f64>,
    /// Task coordinates of the rows and columns.
    pub task: String,
    /// The map used.
    pub map: &'static str,
    /// Joint stiffness used (N·m/rad).
    #[serde(with = "row_major")]
    pub joint_stiffness: DVector<f64>,
}

/// Computes the prediction.
pub fn predict(opts: &PredictOptions) -> Result<Prediction> {
    let mut robot = load_robot(&opts.robot)?;
    if let Some(task) = &opts.task {
        robot = robot.with_task(TaskSpace::parse(task)?);
    }
    let k = match &opts.joint_stiffness {
        Some(k) => k.clone(),
        None => robot
            .nominal_joint_stiffness
            .clone()
            .ok_or(nullstiff_model::ModelError::RobotFile(
                "the robot has no nominal joint stiffness; pass --joint-stiffness".into(),
            ))?,
    };
    let j = robot.kinematics(&opts.q)?.jacobian();
    let kx = tcp_stiffness(&j, &k, opts.map)?;
    Ok(Prediction {
        kx,
        task: robot.task().name(),
        map: opts.map.name(),
        joint_stiffness: k,
    })
}

/// `analyze predict`.
pub fn run(opts: &PredictOptions, out: &mut dyn Write) -> Result<()> {
    let p = predict(opts)?;
    if opts.json {
        serde_json::to_writer(&mut *out, &p)?;
        writeln!(out)?;
        return Ok(());
    }
    writeln!(out, "Kx ({}; task {}) in N/m:", p.map, p.task)?;
    for row in p.kx.row_iter() {
        let cells: Vec<String> = row.iter().map(|v| format!("{v:>14.1}")).collect();
        writeln!(out, "  {}", cells.join(" "))?;
    }
    Ok(())
}
