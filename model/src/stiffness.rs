//! Stiffness maps between joint and task space, the loaded (CCT) correction and the static equilibrium.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::error::{ModelError, Result, check_finite, check_len};
use crate::kinematics::KinematicState;
use crate::linalg::{PinvOptions, pinv};
use crate::robot::{Robot, check_joint_stiffness};

/// Largest condition number accepted when a compliance or stiffness matrix is inverted.
pub const CONDITION_LIMIT: f64 = 1e12;

/// How a diagonal joint stiffness becomes a TCP stiffness.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum StiffnessMap {
    /// Physical: rigid links, elastic joints, small deflection, no load. Cx = J K⁻¹ Jᵀ, Kx = Cx⁻¹.
    #[default]
    SeriesCompliance,
    /// The paper's eq. 17 (its Fig. 8b): Kx = J⁺ᵀ K J⁺. Equals series compliance only when n = m.
    PseudoInverseCongruence,
}

impl StiffnessMap {
    /// Name used in reports and JSON.
    pub fn name(self) -> &'static str {
        match self {
            Self::SeriesCompliance => "series-compliance",
            Self::PseudoInverseCongruence => "pseudo-inverse-congruence",
        }
    }
}

/// The congruent transform Kq = Jᵀ Kx J (eq. 8): the joint stiffness a TCP stiffness Kx requires.
pub fn congruent_joint_stiffness(j: &DMatrix<f64>, kx: &DMatrix<f64>) -> Result<DMatrix<f64>> {
    check_len("Kx rows", j.nrows(), kx.nrows())?;
    check_len("Kx columns", j.nrows(), kx.ncols())?;
    Ok(j.transpose() * kx * j)
}

/// TCP compliance Cx = J diag(1/k) Jᵀ (m/N) of a diagonal joint stiffness, by series compliance.
pub fn series_compliance(j: &DMatrix<f64>, k_joint: &DVector<f64>) -> Result<DMatrix<f64>> {
    check_joint_stiffness(k_joint, j.ncols())?;
    let mut jc = j.clone();
    for (mut col, &k) in jc.column_iter_mut().zip(k_joint.iter()) {
        col /= k;
    }
    Ok(jc * j.transpose())
}

/// TCP stiffness (N/m) from a diagonal joint stiffness with the named map.
pub fn tcp_stiffness(j: &DMatrix<f64>, k_joint: &DVector<f64>, map: StiffnessMap) -> Result<DMatrix<f64>> {
    match map {
        StiffnessMap::SeriesCompliance => {
            invert_spd(&series_compliance(j, k_joint)?, "TCP compliance J K⁻¹ Jᵀ")
        }
        StiffnessMap::PseudoInverseCongruence => {
            // A zero joint stiffness is admissible here (no inverse of K is taken): it is what
            // diag(Jᵀ Kxd J) gives wherever a Jacobian column vanishes.
            check_len("joint stiffness", j.ncols(), k_joint.len())?;
            if let Some((index, &value)) = k_joint
                .iter()
                .enumerate()
                .find(|(_, v)| !(v.is_finite() && **v >= 0.0))
            {
                return Err(ModelError::NonPositiveStiffness { index, value });
            }
            // The map is a definition, not a control step: use the exact Moore–Penrose inverse.
            let jp = pinv(
                j,
                &PinvOptions {
                    max_damping: 0.0,
                    ..PinvOptions::default()
                },
            )?
            .matrix;
            Ok(jp.transpose() * DMatrix::from_diagonal(k_joint) * jp)
        }
    }
}

/// Inverts a symmetric positive-definite matrix, refusing ill-conditioned ones.
pub fn invert_spd(a: &DMatrix<f64>, what: &'static str) -> Result<DMatrix<f64>> {
    check_finite(what, a.iter())?;
    let condition = condition_number(a);
    if condition.is_nan() || condition > CONDITION_LIMIT {
        return Err(ModelError::IllConditioned {
            what,
            condition,
            limit: CONDITION_LIMIT,
        });
    }
    let sym = (a + a.transpose()) * 0.5;
    match sym.clone().cholesky() {
        Some(c) => Ok(c.inverse()),
        None => Err(ModelError::IllConditioned {
            what,
            condition: f64::INFINITY,
            limit: CONDITION_LIMIT,
        }),
    }
}

/// 2-norm condition number σ_max/σ_min (infinite when singular).
pub fn condition_number(a: &DMatrix<f64>) -> f64 {
    let s = a.singular_values();
    let (max, min) = (s.max(), s.min());
    if min > 0.0 { max / min } else { f64::INFINITY }
}

/// The geometric stiffness K_g = ∂(J(q)ᵀ F)/∂q (n×n) of a constant task-space force F (N, N·m).
///
/// (K_g)_{ik} = Σ_a F_a ∂J_{ai}/∂q_k. It is symmetric for the position rows of a conservative load.
pub fn geometric_stiffness(state: &KinematicState, force: &DVector<f64>) -> Result<DMatrix<f64>> {
    check_len("task force", state.task_dim(), force.len())?;
    let n = state.dof();
    let rows = state.task_rows();
    Ok(DMatrix::from_fn(n, n, |i, k| {
        let d = state.geometric_column_derivative(i, k);
        rows.iter().zip(force.iter()).map(|(&r, &f)| f * d[r]).sum()
    }))
}

/// The loaded TCP compliance of the conservative congruence transformation (Chen & Kao 2000):
/// Cx = J (K_j − K_g)⁻¹ Jᵀ, evaluated at the loaded posture `state` under force `force`.
pub fn loaded_compliance(
    state: &KinematicState,
    k_joint: &DVector<f64>,
    force: &DVector<f64>,
) -> Result<DMatrix<f64>> {
    check_joint_stiffness(k_joint, state.dof())?;
    let kg = geometric_stiffness(state, force)?;
    let k_eff = DMatrix::from_diagonal(k_joint) - kg;
    through_joints(&state.jacobian(), k_eff, "loaded joint stiffness K − K_g")
}

/// J K_eff⁻¹ Jᵀ for a joint stiffness K_eff that must be well conditioned (named `what` if not).
fn through_joints(j: &DMatrix<f64>, k_eff: DMatrix<f64>, what: &'static str) -> Result<DMatrix<f64>> {
    let condition = condition_number(&k_eff);
    let Some(inv) = k_eff.try_inverse().filter(|_| condition <= CONDITION_LIMIT) else {
        return Err(ModelError::IllConditioned {
            what,
            condition,
            limit: CONDITION_LIMIT,
        });
    };
    Ok(j * inv * j.transpose())
}

/// The arm's TCP stiffness at rest at `q`, with gravity's own stiffness when the robot has link
/// inertials: Kx = (J (K + ∂g/∂q)⁻¹ Jᵀ)⁻¹. Without inertials it is series compliance itself, computed
/// as [`tcp_stiffness`] computes it.
pub fn rest_stiffness(robot: &Robot, q: &DVector<f64>, k_joint: &DVector<f64>) -> Result<DMatrix<f64>> {
    let j = robot.kinematics(q)?.jacobian();
    if !robot.has_inertials() {
        return tcp_stiffness(&j, k_joint, StiffnessMap::SeriesCompliance);
    }
    check_joint_stiffness(k_joint, robot.dof())?;
    let k_eff = DMatrix::from_diagonal(k_joint) + robot.gravity_stiffness(q)?;
    let c = through_joints(&j, k_eff, "joint stiffness with gravity's, K + ∂g/∂q")?;
    invert_spd(&c, "TCP compliance with gravity")
}

/// Tolerances of the equilibrium solver.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EquilibriumOptions {
    /// Stop when ‖K(q − q₀) − JᵀF‖∞ falls below this (N·m), or below the round-off floor
    /// 4ε·max(kᵢ(|q₀ᵢ| + 1)) when that is larger.
    pub tolerance_nm: f64,
    /// Give up after this many Newton iterations.
    pub max_iterations: usize,
}

impl Default for EquilibriumOptions {
    fn default() -> Self {
        Self {
            tolerance_nm: 1e-11,
            max_iterations: 50,
        }
    }
}

/// The loaded posture and how the solver got there.
#[derive(Debug, Clone)]
pub struct Equilibrium {
    /// The loaded joint coordinates q.
    pub q: DVector<f64>,
    /// Newton iterations used.
    pub iterations: usize,
    /// Final residual ‖K(q − q₀) − J(q)ᵀF‖∞ (N·m).
    pub residual_nm: f64,
}

/// The exact static equilibrium K (q − q₀) = J(q)ᵀ F of elastic joints under a constant TCP force, by
/// Newton's method on the tangent stiffness K − K_g. This is the ground truth of synthetic trials.
///
/// For a robot with link inertials, gravity acts too: q₀ is the arm's rest posture without the force,
/// already sagged under its own weight, and the equilibrium is K (q − q₀) + g(q) − g(q₀) = J(q)ᵀ F,
/// with the tangent K + ∂g/∂q − K_g.
pub fn static_equilibrium(
    robot: &Robot,
    q0: &DVector<f64>,
    k_joint: &DVector<f64>,
    force: &DVector<f64>,
    opts: &EquilibriumOptions,
) -> Result<Equilibrium> {
    robot.check_q(q0)?;
    check_joint_stiffness(k_joint, robot.dof())?;
    check_len("task force", robot.task().dim(), force.len())?;
    check_finite("task force", force.iter())?;
    let gravity = robot.has_inertials();
    let g0 = if gravity {
        robot.gravity_torques(q0)?
    } else {
        DVector::zeros(q0.len())
    };
    let residual_at = |q: &DVector<f64>| -> Result<(KinematicState, DVector<f64>)> {
        let state = robot.kinematics_unchecked(q);
        let mut r = k_joint.component_mul(&(q - q0)) - state.jacobian().transpose() * force;
        if gravity {
            r += robot.gravity_torques(q)? - &g0;
        }
        Ok((state, r))
    };
    // K(q − q₀) cannot be resolved below the round-off of q itself.
    let floor = 4.0
        * f64::EPSILON
        * k_joint
            .iter()
            .zip(q0.iter())
            .map(|(k, q)| k * (q.abs() + 1.0))
            .fold(0.0, f64::max);
    let tolerance = opts.tolerance_nm.max(floor);
    let mut q = q0.clone();
    let (mut state, mut r) = residual_at(&q)?;
    for iteration in 0..=opts.max_iterations {
        let norm = r.amax();
        if norm <= tolerance {
            return Ok(Equilibrium {
                q,
                iterations: iteration,
                residual_nm: norm,
            });
        }
        if iteration == opts.max_iterations {
            break;
        }
        let mut tangent = DMatrix::from_diagonal(k_joint) - geometric_stiffness(&state, force)?;
        if gravity {
            tangent += robot.gravity_stiffness(&q)?;
        }
        let Some(step) = tangent.lu().solve(&(-&r)) else {
            return Err(ModelError::EquilibriumNotConverged {
                iterations: iteration,
                residual_nm: norm,
            });
        };
        // Backtrack if the full step makes things worse (large loads near buckling).
        let mut t = 1.0;
        loop {
            let candidate = &q + &step * t;
            let (s, rc) = residual_at(&candidate)?;
            if rc.amax() < norm || t < 1e-6 {
                q = candidate;
                state = s;
                r = rc;
                break;
            }
            t *= 0.5;
        }
    }
    Err(ModelError::EquilibriumNotConverged {
        iterations: opts.max_iterations,
        residual_nm: r.amax(),
    })
}
