//! The seed paper's MRR-R1 simulation (its Fig. 9), with the settings the paper leaves open.
//!
//! The paper gives x₀ = (l₁+l₂)/4, x_d = (l₁+l₂)/1.2 and β = 1, but neither the start posture on
//! x = x₀ nor the gain of Δx. We start from the elbow angle q₂ = [`MRR_R1_START_Q2_RAD`] and use the gain
//! [`MRR_R1_GAIN`]; the paper's reported steps are [`PAPER_STIFFNESS_STEP`] and [`PAPER_POSITION_STEP`].

use nalgebra::{DMatrix, DVector, dmatrix, dvector};

use crate::error::Result;
use crate::nullspace::{SchemeOptions, SchemeTrajectory, integrate_scheme};
use crate::robot::Robot;

/// Start elbow angle q₂ (rad); q₁ then follows from x(q) = x₀ (elbow-up branch).
pub const MRR_R1_START_Q2_RAD: f64 = 1.25;
/// Gain of the primary task: Δx = gain · (x_d − x).
pub const MRR_R1_GAIN: f64 = 0.0226;
/// Desired TCP stiffness kxd (N/m); the trajectory does not depend on its scale.
pub const MRR_R1_KXD_N_PER_M: f64 = 1000.0;
/// The step at which the paper reports kx = kxd.
pub const PAPER_STIFFNESS_STEP: usize = 241;
/// The step at which the paper reports x = x_d.
pub const PAPER_POSITION_STEP: usize = 359;

/// x₀ = (l₁+l₂)/4 (m).
pub fn mrr_r1_start_x_m() -> f64 {
    0.612 / 4.0
}

/// x_d = (l₁+l₂)/1.2 (m).
pub fn mrr_r1_target_x_m() -> f64 {
    0.612 / 1.2
}

/// The start posture: q₂ fixed, q₁ such that l(c₁ + c₁₂) = x₀.
pub fn mrr_r1_start_q() -> DVector<f64> {
    let l = 0.306;
    let q2 = MRR_R1_START_Q2_RAD;
    // l(c₁ + c₁₂) = 2l cos(q₂/2) cos(q₁ + q₂/2)
    let q1 = (mrr_r1_start_x_m() / (2.0 * l * (q2 / 2.0).cos())).acos() - q2 / 2.0;
    dvector![q1, q2]
}

/// Kxd as a 1×1 matrix.
pub fn mrr_r1_kxd() -> DMatrix<f64> {
    dmatrix![MRR_R1_KXD_N_PER_M]
}

/// The scheme settings of the reproduction.
pub fn mrr_r1_options() -> SchemeOptions {
    SchemeOptions {
        gain: MRR_R1_GAIN,
        beta: 1.0,
        max_steps: 600,
        ..SchemeOptions::default()
    }
}

/// Runs the MRR-R1 simulation of the paper's Fig. 9.
pub fn reproduce_mrr_r1() -> Result<SchemeTrajectory> {
    let robot = Robot::preset("mrr-r1")?;
    integrate_scheme(
        &robot,
        &mrr_r1_start_q(),
        &dvector![mrr_r1_target_x_m()],
        &mrr_r1_kxd(),
        &mrr_r1_options(),
    )
}
