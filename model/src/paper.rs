//! The seed paper's MRR-R1 simulation (its Fig. 9), with the settings the paper leaves open.
//!
//! The paper gives x₀ = (l₁+l₂)/4, x_d = (l₁+l₂)/1.2 and β = 1, but neither the start posture on
//! x = x₀ nor the gain of Δx. We start from the elbow angle q₂ = [`MRR_R1_START_Q2_RAD`] and use the gain
//! [`MRR_R1_GAIN`]; the paper's reported steps are [`PAPER_STIFFNESS_STEP`] and [`PAPER_POSITION_STEP`].
//!
//! The two steps answer to different settings. J ΔqN = 0 and J ΔqP = g (x_d − x), so the position error
//! shrinks by 1 − g per step at any posture, and the gain alone fixes the position step up to a curvature
//! lag of about one step; the gain was picked for step 359. The stiffness step depends on how far the
//! start posture lies from the minimum of u: never up to q₂ = 1.2413 rad, then 501 at 1.2414, 255 at
//! 1.25 and 170 at 1.30 (the README's table, asserted by the tests below).

use nalgebra::{DMatrix, DVector, dmatrix, dvector};

use crate::error::Result;
use crate::nullspace::{SchemeOptions, SchemeTrajectory, integrate_scheme};
use crate::robot::Robot;

/// Start elbow angle q₂ (rad); q₁ then follows from x(q) = x₀ (elbow-up branch).
pub const MRR_R1_START_Q2_RAD: f64 = 1.25;
/// Gain of the primary task: Δx = gain · (x_d − x); chosen so that the position converges at step 359.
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

/// The start posture: q₂ = [`MRR_R1_START_Q2_RAD`], q₁ such that l(c₁ + c₁₂) = x₀.
pub fn mrr_r1_start_q() -> DVector<f64> {
    start_q_on_x0(MRR_R1_START_Q2_RAD)
}

/// The start posture on x = x₀ for another elbow angle q₂ (rad), q₁ on the elbow-up branch; `None` when
/// q₂ is not finite or the arm with this q₂ cannot reach x₀, 2l cos(q₂/2) < x₀ (within |q₂| ≤ π: when
/// |q₂| > 2 acos(1/4) ≈ 2.636 rad).
pub fn mrr_r1_start_q_at(q2_rad: f64) -> Option<DVector<f64>> {
    let reach_m = 2.0 * MRR_R1_LINK_M * (q2_rad / 2.0).cos();
    (q2_rad.is_finite() && reach_m >= mrr_r1_start_x_m()).then(|| start_q_on_x0(q2_rad))
}

/// Each link of the preset (m); the paper gives only l₁ + l₂ = 0.612 m.
const MRR_R1_LINK_M: f64 = 0.306;

fn start_q_on_x0(q2_rad: f64) -> DVector<f64> {
    // l(c₁ + c₁₂) = 2l cos(q₂/2) cos(q₁ + q₂/2)
    let q1 = (mrr_r1_start_x_m() / (2.0 * MRR_R1_LINK_M * (q2_rad / 2.0).cos())).acos() - q2_rad / 2.0;
    dvector![q1, q2_rad]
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
    run_mrr_r1_from(&mrr_r1_start_q(), &mrr_r1_options())
}

/// The same simulation from another start posture `q0` (rad) or with other scheme settings.
pub fn run_mrr_r1_from(q0: &DVector<f64>, opts: &SchemeOptions) -> Result<SchemeTrajectory> {
    let robot = Robot::preset("mrr-r1")?;
    integrate_scheme(&robot, q0, &dvector![mrr_r1_target_x_m()], &mrr_r1_kxd(), opts)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The README's table: start elbow angle q₂ (rad) → position step, stiffness step and the curvature
    /// lag of the position (steps, see [`curvature_lag_steps`]), for the documented gain.
    const STEPS_BY_START_Q2: [(f64, usize, Option<usize>, f64); 14] = [
        (0.50, 359, None, 0.423),
        (1.00, 359, None, 0.712),
        (1.20, 359, None, 1.005),
        (1.24, 359, None, 1.091),
        (1.2414, 359, Some(501), 1.094),
        (MRR_R1_START_Q2_RAD, 359, Some(255), 1.112),
        (1.2531, 359, Some(PAPER_STIFFNESS_STEP), 1.114),
        (1.26, 359, Some(221), 1.118),
        (1.28, 359, Some(189), 1.130),
        (1.30, 359, Some(170), 1.141),
        (1.40, 360, Some(126), 1.195),
        (1.50, 360, Some(103), 1.239),
        (2.00, 360, Some(54), 1.342),
        (2.50, 360, Some(63), 1.240),
    ];

    fn run_from_q2(q2_rad: f64) -> SchemeTrajectory {
        let q0 = mrr_r1_start_q_at(q2_rad).expect("q₂ of the table reaches x₀");
        run_mrr_r1_from(&q0, &mrr_r1_options()).unwrap()
    }

    /// Signed position error x_d − x at every step (m).
    fn errors_m(t: &SchemeTrajectory) -> Vec<f64> {
        t.steps.iter().map(|s| mrr_r1_target_x_m() - s.x[0]).collect()
    }

    /// Steps the run lags behind pure (1 − g) contraction when it first meets the tolerance:
    /// N − ln(e_N/e₀)/ln(1 − g) at the position step N.
    fn curvature_lag_steps(t: &SchemeTrajectory, gain: f64) -> f64 {
        let e = errors_m(t);
        let n = t.position_reached_at.unwrap();
        n as f64 - (e[n] / e[0]).ln() / (1.0 - gain).ln()
    }

    #[test]
    fn start_postures_lie_on_x0_and_unreachable_elbow_angles_are_refused() {
        let robot = Robot::preset("mrr-r1").unwrap();
        assert_eq!(mrr_r1_start_q_at(MRR_R1_START_Q2_RAD).unwrap(), mrr_r1_start_q());
        for &(q2, ..) in &STEPS_BY_START_Q2 {
            let q0 = mrr_r1_start_q_at(q2).unwrap();
            let x_m = robot.kinematics(&q0).unwrap().task_vector()[0];
            assert!((x_m - mrr_r1_start_x_m()).abs() < 1e-12, "q₂ = {q2}: x = {x_m}");
        }
        // 2l cos(q₂/2) ≥ x₀ needs |q₂| ≤ 2 acos(1/4) ≈ 2.6362 rad.
        assert!(mrr_r1_start_q_at(2.636).is_some());
        assert!(mrr_r1_start_q_at(2.637).is_none());
        assert!(mrr_r1_start_q_at(f64::NAN).is_none());
    }

    #[test]
    fn the_documented_gain_and_start_reach_the_position_at_step_359_and_the_stiffness_at_255() {
        let t = reproduce_mrr_r1().unwrap();
        assert_eq!(t.position_reached_at, Some(PAPER_POSITION_STEP));
        assert_eq!(t.stiffness_reached_at, Some(255));
        // The steps are the first of the tolerance band: one step earlier is still outside it.
        let opts = mrr_r1_options();
        assert!(t.steps[358].position_error_m >= opts.position_tolerance_m);
        assert!(t.steps[359].position_error_m < opts.position_tolerance_m);
        assert!(t.steps[254].stiffness_mismatch >= opts.stiffness_tolerance);
        assert!(t.steps[255].stiffness_mismatch < opts.stiffness_tolerance);
        // For a 1×2 J the mismatch of J⁺ᵀ diag(Jᵀ kxd J) J⁺ is 2J₁₁²J₁₂²/(J₁₁² + J₁₂²)², as the README says.
        let robot = Robot::preset("mrr-r1").unwrap();
        for step in [&t.steps[0], &t.steps[100]] {
            let j = robot
                .kinematics(&DVector::from_column_slice(&step.q))
                .unwrap()
                .jacobian();
            let (a2, b2) = (j[(0, 0)].powi(2), j[(0, 1)].powi(2));
            let closed_form = 2.0 * a2 * b2 / (a2 + b2).powi(2);
            assert!((step.stiffness_mismatch - closed_form).abs() < 1e-12 * closed_form.max(1.0));
        }
    }

    #[test]
    fn convergence_steps_per_start_elbow_angle_are_those_of_the_readme() {
        for &(q2, position_step, stiffness_step, lag_steps) in &STEPS_BY_START_Q2 {
            let t = run_from_q2(q2);
            assert_eq!(t.position_reached_at, Some(position_step), "position, q₂ = {q2}");
            assert_eq!(t.stiffness_reached_at, stiffness_step, "stiffness, q₂ = {q2}");
            let lag = curvature_lag_steps(&t, MRR_R1_GAIN);
            assert!((lag - lag_steps).abs() < 1e-3, "q₂ = {q2}: lag {lag:.4}");
        }
    }

    #[test]
    fn the_thresholds_in_q2_are_those_of_the_readme() {
        // Below 1.2414 rad the stiffness never arrives; from 1.3059 rad the curvature lag exceeds
        // 359 − 357.855 = 1.145 steps and the position needs one step more.
        assert_eq!(run_from_q2(1.2413).stiffness_reached_at, None);
        assert_eq!(run_from_q2(1.2414).stiffness_reached_at, Some(501));
        assert_eq!(run_from_q2(1.3058).position_reached_at, Some(359));
        assert_eq!(run_from_q2(1.3059).position_reached_at, Some(360));
    }

    #[test]
    fn over_the_whole_reachable_range_of_q2_the_position_step_is_359_or_360() {
        for tenths in 1..=26 {
            let q2 = 0.1 * f64::from(tenths);
            let step = run_from_q2(q2).position_reached_at;
            let expected = if q2 < 1.3059 { 359 } else { 360 };
            assert_eq!(step, Some(expected), "q₂ = {q2}");
        }
    }

    #[test]
    fn below_the_threshold_the_null_space_motion_stops_short_of_the_stiffness() {
        // The mismatch where the run ends (step 600, α‖ΔqN‖ = β‖ΔqP‖ ≈ 0 by then), as in the README.
        // Its whole path is β Σ‖ΔqP‖: as long as the primary path, and over when the position is.
        let robot = Robot::preset("mrr-r1").unwrap();
        for (q2, final_mismatch, null_path_rad) in [
            (0.50, 4.88e-1, 0.677),
            (1.00, 3.67e-1, 0.782),
            (1.20, 4.17e-2, 0.866),
            (1.24, 1.44e-3, 0.887),
        ] {
            let t = run_from_q2(q2);
            let last_mismatch = t.steps.last().unwrap().stiffness_mismatch;
            assert!(
                (last_mismatch / final_mismatch - 1.0).abs() < 5e-3,
                "q₂ = {q2}: {last_mismatch:.4e}"
            );
            let (mut null_rad, mut particular_rad) = (0.0, 0.0);
            for pair in t.steps.windows(2) {
                let q = DVector::from_column_slice(&pair[0].q);
                let dq = DVector::from_column_slice(&pair[1].q) - &q;
                let j = robot.kinematics(&q).unwrap().jacobian();
                let along_j = j.row(0).transpose() / j.norm();
                particular_rad += dq.dot(&along_j).abs();
                null_rad += (&dq - &along_j * dq.dot(&along_j)).norm();
            }
            println!("q₂ = {q2}: null path {null_rad:.4} rad, particular path {particular_rad:.4} rad");
            assert!(
                (null_rad - null_path_rad).abs() < 1e-3,
                "q₂ = {q2}: {null_rad:.4}"
            );
            assert!(
                (null_rad - particular_rad).abs() < 1e-9 * particular_rad,
                "q₂ = {q2}"
            );
        }
    }

    #[test]
    fn the_position_error_contracts_by_one_minus_the_gain_at_every_posture() {
        // x(q + Δq) = x + J Δq + ½ Δqᵀ H Δq + …, with J ΔqN = 0 and J ΔqP = J J⁺ g e = g e: the factor
        // is 1 − g whatever the posture, and q₂ enters only through the curvature term.
        let robot = Robot::preset("mrr-r1").unwrap();
        let g = MRR_R1_GAIN;
        let (mut worst_factor, mut worst_second_order): (f64, f64) = (0.0, 0.0);
        for &(q2, ..) in &STEPS_BY_START_Q2 {
            let t = run_from_q2(q2);
            let e = errors_m(&t);
            for k in 0..t.steps.len() - 1 {
                if e[k] < 1e-6 {
                    break;
                }
                let q = DVector::from_column_slice(&t.steps[k].q);
                let dq = DVector::from_column_slice(&t.steps[k + 1].q) - &q;
                let state = robot.kinematics(&q).unwrap();
                // H[(i, l)] = ∂²x/∂q_i∂q_l = ∂J₀ₗ/∂q_i.
                let hessian = DMatrix::from_fn(2, 2, |i, l| state.jacobian_derivative(i)[(0, l)]);
                let curvature_m = 0.5 * (dq.transpose() * hessian * &dq)[(0, 0)];
                worst_factor = worst_factor.max((e[k + 1] / e[k] - (1.0 - g)).abs());
                worst_second_order =
                    worst_second_order.max((e[k + 1] - ((1.0 - g) * e[k] - curvature_m)).abs() / e[k]);
            }
        }
        println!(
            "|e_(k+1)/e_k − (1 − g)| ≤ {worst_factor:.3e}, second-order remainder ≤ {worst_second_order:.3e}"
        );
        assert!(worst_factor < 6e-4, "{worst_factor}");
        assert!(worst_second_order < 1.5e-5, "{worst_second_order}");
    }

    #[test]
    fn the_position_step_follows_the_gain_with_a_gain_independent_lag() {
        // Pure (1 − g) contraction from e₀ = 0.357 m meets 0.1 mm after ln(1e-4/e₀)/ln(1 − g) steps; the
        // curvature adds a lag ≈ Σ ½Δqᵀ H Δq/(g e), which does not depend on g.
        let e0_m = mrr_r1_target_x_m() - mrr_r1_start_x_m();
        for (gain, position_step) in [
            (0.0200, 407),
            (0.0225, 361),
            (0.0226, 359),
            (0.0227, 358),
            (0.0250, 325),
        ] {
            let opts = SchemeOptions {
                gain,
                max_steps: 800,
                ..mrr_r1_options()
            };
            let t = run_mrr_r1_from(&mrr_r1_start_q(), &opts).unwrap();
            let linear = (opts.position_tolerance_m / e0_m).ln() / (1.0 - gain).ln();
            let lag = curvature_lag_steps(&t, gain);
            println!(
                "gain {gain}: position {:?}, linear {linear:.3}, lag {lag:.3}",
                t.position_reached_at
            );
            assert_eq!(t.position_reached_at, Some(position_step), "gain {gain}");
            assert!((lag - 1.112).abs() < 0.005, "gain {gain}: lag {lag}");
        }
    }
}
