//! The joint stiffness with a play per joint, where friction or backlash stiffens the secants.
//!
//! A joint with Coulomb friction τ_c or backlash b moves its link through a play of radius
//! ρ = τ_c/k + b/2 around its elastic deflection u = c·τ. Whatever the history before a load, once the
//! load is on, the joint sits at the edge of its play (it slid), or it never left where it was (it
//! stuck). Unloading then moves it by the dead zone of the elastic change, sgn(Δu)·max(|Δu| − 2ρ, 0).
//! So each load's unloading step, the hold's mean less the zero plateau's after it, is
//!
//!   Δx = Σᵢ Jᵢ · sgn(τᵢ) · max(cᵢ |τᵢ| − wᵢ, 0),   τ = Jᵀ F,  wᵢ = 2ρᵢ,
//!
//! with no state to carry from load to load. Given which joints slid at which load, Δx is linear in
//! (c, w), so the fit alternates: the sliding sets from the current estimate, then (c, w) ≥ 0 by the
//! same whitened NNLS as the series identification, until the sets no longer change. It starts from
//! the secants' identification, which friction stiffens, so every joint starts out sliding.
//!
//! The steps are first corrected for what series compliance leaves out: the loads' geometric
//! stiffness (the paper's one-sided loads make it +29 % on a distal joint) and gravity's, as the
//! exact equilibrium of the starting estimate gives them for each load.
//!
//! A joint that never slides under the trial's loads leaves no trace in the steps: it keeps the
//! starting estimate, and the warning says so.

use nalgebra::{DMatrix, DVector};
use nullstiff_model::{Robot, static_equilibrium};

use super::{IdentificationModel, JointStiffness, solve_nonnegative};
use crate::error::{AnalyzeError, Result};
use crate::fit::PostureFit;

/// Rounds of the sliding sets before the fit gives up.
const MAX_ROUNDS: usize = 50;

/// Uncertainty floor of a step, relative to the largest step: noise-free synthetic data would
/// otherwise get infinite weights.
const STEP_FLOOR_REL: f64 = 1e-6;

/// One load's unloading step and the joint torques of its force.
struct Step {
    /// Task Jacobian at the posture (m×n).
    jacobian: DMatrix<f64>,
    /// τ = Jᵀ F (N·m).
    torque_nm: DVector<f64>,
    /// Hold less zero plateau after it (m).
    step_m: DVector<f64>,
    /// Its standard errors (m).
    stderr_m: DVector<f64>,
}

/// The joint stiffness with the play model, and each joint's play radius ρ (`None`: it never slid).
pub(super) struct PlayFit {
    /// Stiffness, with `model` [`IdentificationModel::LoadedWithPlay`] and `play_rad` filled in.
    pub(super) stiffness: JointStiffness,
    /// Joints that never slid and keep the starting estimate.
    pub(super) stuck: Vec<usize>,
}

/// What the exact equilibrium under `force_n` moves the TCP by beyond series compliance J C Jᵀ F, for
/// the joint stiffness `k` (compliances `c`): the loads' and gravity's own stiffness.
fn beyond_series(
    robot: &Robot,
    q: &DVector<f64>,
    (k, c): (&DVector<f64>, &DVector<f64>),
    jacobian: &DMatrix<f64>,
    force_n: &DVector<f64>,
) -> Result<DVector<f64>> {
    let options = Default::default();
    let unloaded = static_equilibrium(robot, q, k, &DVector::zeros(force_n.len()), &options)?;
    let loaded = static_equilibrium(robot, q, k, force_n, &options)?;
    let moved = robot
        .kinematics(&unloaded.q)?
        .task_error_to(&robot.kinematics(&loaded.q)?.base_from_tcp);
    let torque = jacobian.transpose() * force_n;
    let series = jacobian * torque.component_mul(c);
    Ok(moved - series)
}

/// Every load's unloading step of every posture, with its joint torques, less what series compliance
/// leaves out under the stiffness `start`.
fn steps(robot: &Robot, fits: &[PostureFit], start: &JointStiffness) -> Result<Vec<Step>> {
    let (k, c) = (start.finite_stiffness(), start.compliances());
    let mut out = Vec::new();
    for fit in fits {
        let jacobian = robot.kinematics(&fit.q)?.jacobian();
        for h in &fit.hysteresis {
            let (Some(step_m), Some(stderr_m)) = (&h.unloading_step_m, &h.unloading_step_stderr_m) else {
                continue;
            };
            let Some(load) = fit.loads.iter().find(|l| l.label == h.label) else {
                continue;
            };
            if step_m.len() != jacobian.nrows() || load.force_n.len() != jacobian.nrows() {
                continue;
            }
            let excess = beyond_series(robot, &fit.q, (&k, &c), &jacobian, &load.force_n)?;
            out.push(Step {
                torque_nm: jacobian.transpose() * &load.force_n,
                jacobian: jacobian.clone(),
                step_m: step_m - excess,
                stderr_m: stderr_m.clone(),
            });
        }
    }
    Ok(out)
}

/// The whitened design of the steps for the sliding sets `sliding` (per step, per joint): unknowns
/// (c₀ … cₙ₋₁, w₀ … wₙ₋₁).
fn design(steps: &[Step], sliding: &[Vec<bool>], floor_m: f64) -> (DMatrix<f64>, DVector<f64>) {
    let n = steps[0].torque_nm.len();
    let rows: usize = steps.iter().map(|s| s.step_m.len()).sum();
    let mut a = DMatrix::zeros(rows, 2 * n);
    let mut b = DVector::zeros(rows);
    let mut row = 0;
    for (s, slid) in steps.iter().zip(sliding) {
        for r in 0..s.step_m.len() {
            let sd = s.stderr_m[r].max(floor_m);
            b[row] = s.step_m[r] / sd;
            for i in (0..n).filter(|&i| slid[i]) {
                let tau = s.torque_nm[i];
                a[(row, i)] = s.jacobian[(r, i)] * tau / sd;
                a[(row, n + i)] = -s.jacobian[(r, i)] * tau.signum() / sd;
            }
            row += 1;
        }
    }
    (a, b)
}

/// Fits the joint compliances and plays to the unloading steps of `fits`, from the estimate `start`.
pub(super) fn identify_with_play(
    robot: &Robot,
    fits: &[PostureFit],
    start: &JointStiffness,
) -> Result<PlayFit> {
    let n = robot.dof();
    let steps = steps(robot, fits, start)?;
    let equations: usize = steps.iter().map(|s| s.step_m.len()).sum();
    if equations < 2 * n {
        return Err(AnalyzeError::Identification(format!(
            "{equations} unloading step coordinates for {} unknowns (a compliance and a play per joint)",
            2 * n
        )));
    }
    let largest = steps.iter().map(|s| s.step_m.amax()).fold(0.0, f64::max);
    let floor_m = (STEP_FLOOR_REL * largest).max(f64::MIN_POSITIVE);
    let mut c = start.compliances();
    let mut w = DVector::zeros(n);
    let mut sliding: Vec<Vec<bool>> = Vec::new();
    for _ in 0..MAX_ROUNDS {
        let now: Vec<Vec<bool>> = steps
            .iter()
            .map(|s| (0..n).map(|i| c[i] * s.torque_nm[i].abs() > w[i]).collect())
            .collect();
        let settled = now == sliding;
        sliding = now;
        let (a, b) = design(&steps, &sliding, floor_m);
        let solved = solve_nonnegative(&a, &b, n)?;
        let slid: Vec<bool> = (0..n).map(|i| sliding.iter().any(|s| s[i])).collect();
        if settled {
            let mut stiffness = solved.joint_stiffness(robot, IdentificationModel::LoadedWithPlay);
            // A joint the start holds rigid (unobserved, or at the bound) is reported as such, not as
            // stuck.
            let stuck: Vec<usize> = (0..n).filter(|&i| !slid[i] && c[i] > 0.0).collect();
            for &i in &stuck {
                stiffness.values[i] = start.values[i];
                stiffness.stderr[i] = start.stderr[i];
            }
            stiffness.at_bound = (0..n).filter(|&i| stiffness.values[i].is_none()).collect();
            if let Some(id) = stiffness.identifiability.as_mut() {
                for &i in &stuck {
                    id.relative_stderr[i] = match (start.values[i], start.stderr[i]) {
                        (Some(k), Some(se)) => se / k,
                        _ => f64::INFINITY,
                    };
                }
                id.play_rad = (0..n).map(|i| slid[i].then(|| 0.5 * solved.x[n + i])).collect();
            }
            return Ok(PlayFit { stiffness, stuck });
        }
        for i in (0..n).filter(|&i| slid[i]) {
            c[i] = solved.x[i];
            w[i] = solved.x[n + i];
        }
    }
    Err(AnalyzeError::Identification(format!(
        "the joints' sliding under the loads did not settle in {MAX_ROUNDS} rounds of the play model"
    )))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nullstiff_schemas::results::{Hysteresis, LoadPoint};

    fn dead_zone(u: f64, width: f64) -> f64 {
        u.signum() * (u.abs() - width).max(0.0)
    }

    /// Exact unloading steps of a planar 3R arm with plays: the fit returns the compliances and plays
    /// from a secant-like start (every joint 30 % stiffer).
    #[test]
    fn the_play_model_recovers_compliances_and_plays_from_exact_unloading_steps() {
        let robot = nullstiff_model::RobotDescription::read("sia10f-planar")
            .unwrap()
            .into_robot();
        let n = robot.dof();
        let k_true = DVector::from_vec(vec![40_000.0, 25_000.0, 12_000.0]);
        let rho = DVector::from_vec(vec![2e-5, 4e-5, 1e-4]);
        let postures = [
            [0.3, 1.2, -0.9],
            [0.6, 0.8, -0.5],
            [0.1, 1.5, -1.2],
            [0.4, 1.0, 0.2],
        ];
        let start = JointStiffness::nominal(&(&k_true * 1.3));
        let (k_start, c_start) = (start.finite_stiffness(), start.compliances());
        let forces = [[40.0, 0.0], [-40.0, 0.0], [0.0, 40.0], [0.0, -40.0]];
        let fits: Vec<PostureFit> = postures
            .iter()
            .enumerate()
            .map(|(index, q)| {
                let q = DVector::from_row_slice(q);
                let j = robot.kinematics(&q).unwrap().jacobian();
                let mut fit = PostureFit {
                    index,
                    q,
                    ..Default::default()
                };
                for (l, f) in forces.iter().enumerate() {
                    let force_n = DVector::from_row_slice(f);
                    let force = force_n.clone();
                    let tau = j.transpose() * &force_n;
                    let dy = DVector::from_fn(n, |i, _| dead_zone(tau[i] / k_true[i], 2.0 * rho[i]));
                    let label = format!("load{l}");
                    fit.loads.push(LoadPoint {
                        label: label.clone(),
                        force_n,
                        ..Default::default()
                    });
                    fit.hysteresis.push(Hysteresis {
                        label,
                        // As measured: what series compliance leaves out is the equilibrium's
                        // of the start, which the fit takes off again.
                        unloading_step_m: Some(
                            &j * dy
                                + beyond_series(&robot, &fit.q, (&k_start, &c_start), &j, &force).unwrap(),
                        ),
                        unloading_step_stderr_m: Some(DVector::from_element(2, 1e-7)),
                        ..Default::default()
                    });
                }
                fit
            })
            .collect();
        let fit = identify_with_play(&robot, &fits, &start).unwrap();
        assert!(fit.stuck.is_empty());
        let id = fit.stiffness.identifiability.as_ref().unwrap();
        assert_eq!(id.model, IdentificationModel::LoadedWithPlay);
        for i in 0..n {
            let k = fit.stiffness.values[i].unwrap();
            assert!(
                (k / k_true[i] - 1.0).abs() < 1e-6,
                "joint {i}: {k} against {}",
                k_true[i]
            );
            let r = id.play_rad[i].unwrap();
            assert!(
                (r / rho[i] - 1.0).abs() < 1e-4,
                "joint {i}: play {r} against {}",
                rho[i]
            );
        }
    }

    #[test]
    fn too_few_steps_are_an_error_not_a_guess() {
        let robot = nullstiff_model::RobotDescription::read("sia10f-planar")
            .unwrap()
            .into_robot();
        let start = JointStiffness::nominal(&DVector::from_element(robot.dof(), 1e4));
        let fit = PostureFit {
            q: DVector::from_vec(vec![0.3, 1.2, -0.9]),
            ..Default::default()
        };
        let err = identify_with_play(&robot, &[fit], &start).err().unwrap();
        assert!(err.to_string().contains("unloading step"), "{err}");
    }
}
