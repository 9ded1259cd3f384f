//! `analyze predict`: the model's Kx at one posture.

use std::io::Write;

use nalgebra::DVector;
use nullstiff_model::{StiffnessMap, TaskSpace, rows, tcp_stiffness};
use serde::Serialize;

use crate::cli::{MapArg, PredictArgs};
use crate::error::Result;
use crate::robot::{load_robot, parse_numbers};

/// The prediction, in the JSON shape `{"kx": [[...]]}` plus context.
#[derive(Debug, Clone, Serialize)]
pub struct Prediction {
    /// TCP stiffness (N/m), row-major.
    pub kx: Vec<Vec<f64>>,
    /// Task coordinates of the rows and columns.
    pub task: String,
    /// The map used.
    pub map: &'static str,
    /// Joint stiffness used (N·m/rad).
    pub joint_stiffness: Vec<f64>,
}

/// Computes the prediction.
pub fn predict(args: &PredictArgs) -> Result<Prediction> {
    let mut robot = load_robot(&args.robot)?;
    if let Some(task) = &args.task {
        robot = robot.with_task(TaskSpace::parse(task)?);
    }
    let q = DVector::from_vec(parse_numbers("--q", &args.q)?);
    let k = match &args.joint_stiffness {
        Some(text) => DVector::from_vec(parse_numbers("--joint-stiffness", text)?),
        None => robot
            .nominal_joint_stiffness
            .clone()
            .ok_or(nullstiff_model::ModelError::RobotFile(
                "the robot has no nominal joint stiffness; pass --joint-stiffness".into(),
            ))?,
    };
    let map = match args.map {
        MapArg::SeriesCompliance => StiffnessMap::SeriesCompliance,
        MapArg::PseudoInverseCongruence => StiffnessMap::PseudoInverseCongruence,
    };
    let j = robot.kinematics(&q)?.jacobian();
    let kx = tcp_stiffness(&j, &k, map)?;
    Ok(Prediction {
        kx: rows(&kx),
        task: robot.task().name(),
        map: map.name(),
        joint_stiffness: k.iter().copied().collect(),
    })
}

/// `analyze predict`.
pub fn run(args: &PredictArgs, out: &mut dyn Write) -> Result<()> {
    let p = predict(args)?;
    if args.json {
        serde_json::to_writer(&mut *out, &p)?;
        writeln!(out)?;
        return Ok(());
    }
    writeln!(out, "Kx ({}; task {}) in N/m:", p.map, p.task)?;
    for row in &p.kx {
        let cells: Vec<String> = row.iter().map(|v| format!("{v:>14.1}")).collect();
        writeln!(out, "  {}", cells.join(" "))?;
    }
    Ok(())
}
