//! The secondary task: the off-diagonal cost u(q) (eq. 19) with its analytic gradient, the stiffness
//! mismatch criterion, and the paper's null-space integration scheme (eqs. 14–22).

use nalgebra::{DMatrix, DVector};
use serde::Serialize;

use crate::error::{ModelError, Result, check_len};
use crate::kinematics::KinematicState;
use crate::linalg::{PinvOptions, null_projector, pinv};
use crate::robot::Robot;
use crate::stiffness::{StiffnessMap, tcp_stiffness};

/// u(q) = ‖off-diagonal elements of Jᵀ Kxd J‖₂, each unordered pair (i < j) counted once, which is
/// exactly the paper's eq. 34 for MRR-R1: u = kx |J₁₁ J₁₂|.
pub fn offdiag_cost(j: &DMatrix<f64>, kxd: &DMatrix<f64>) -> f64 {
    let kq = j.transpose() * kxd * j;
    let n = kq.nrows();
    let mut sum = 0.0;
    for c in 0..n {
        for r in 0..c {
            sum += kq[(r, c)] * kq[(r, c)];
        }
    }
    sum.sqrt()
}

/// u(q) and its analytic gradient ∇u (eq. 20), from ∂J/∂q_k.
///
/// With M = offdiag(Jᵀ Kxd J) and B = Kxd J M, ∂u/∂q_k = ⟨B, ∂J/∂q_k⟩_F / u, so the gradient costs one
/// pass over the n² Jacobian column derivatives. At u = 0 (a cusp) the zero vector is returned.
pub fn offdiag_cost_gradient(state: &KinematicState, kxd: &DMatrix<f64>) -> Result<(f64, DVector<f64>)> {
    let m = state.task_dim();
    check_len("Kxd rows", m, kxd.nrows())?;
    check_len("Kxd columns", m, kxd.ncols())?;
    let j = state.jacobian();
    let mut kq = j.transpose() * kxd * &j;
    kq.fill_diagonal(0.0);
    let n = state.dof();
    let u = (kq.norm_squared() * 0.5).sqrt();
    let mut grad = DVector::zeros(n);
    if u == 0.0 {
        return Ok((u, grad));
    }
    let b = kxd * &j * &kq;
    // Expand B to the six geometric rows, then use a·(b×c) = b·(c×a) on the two cases of
    // ∂J_i/∂q_k (see `geometric_column_derivative`):
    //   k < i:            B_i·(ω_k × J_i)       = ω_k · (J_i × B_i)   → suffix sums over i > k;
    //   k ≥ i, i revolute: B_vi·(z_i × v_k)      = v_k · (B_vi × z_i)  → prefix sums over i ≤ k.
    let rows = state.task_rows();
    let jg = &state.geometric_jacobian;
    let v3 = |c: usize, o: usize| nalgebra::Vector3::new(jg[(o, c)], jg[(o + 1, c)], jg[(o + 2, c)]);
    let mut b6 = nalgebra::Matrix6xX::<f64>::zeros(n);
    for (r, &row) in rows.iter().enumerate() {
        for i in 0..n {
            b6[(row, i)] = b[(r, i)];
        }
    }
    let bv = |i: usize| nalgebra::Vector3::new(b6[(0, i)], b6[(1, i)], b6[(2, i)]);
    let bw = |i: usize| nalgebra::Vector3::new(b6[(3, i)], b6[(4, i)], b6[(5, i)]);
    let mut suffix = nalgebra::Vector3::zeros();
    let mut after = vec![nalgebra::Vector3::zeros(); n];
    for i in (0..n).rev() {
        after[i] = suffix;
        suffix += v3(i, 0).cross(&bv(i)) + v3(i, 3).cross(&bw(i));
    }
    let mut prefix = nalgebra::Vector3::zeros();
    for k in 0..n {
        if state.is_revolute(k) {
            prefix += bv(k).cross(&state.joint_axes[k]);
        }
        let rotation = if state.is_revolute(k) {
            state.joint_axes[k].dot(&after[k])
        } else {
            0.0
        };
        grad[k] = (rotation + v3(k, 0).dot(&prefix)) / u;
    }
    Ok((u, grad))
}

/// Where the joint stiffness of the mismatch criterion comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum JointStiffnessChoice {
    /// K_j = diag(Jᵀ Kxd J) at each posture: what monoarticular actuators can realise of the requirement.
    RequiredDiagonal,
    /// A fixed diagonal joint stiffness (N·m/rad), e.g. the robot's nominal or identified one.
    Given(DVector<f64>),
}

/// A criterion the self-motion optimiser minimises.
#[derive(Debug, Clone, PartialEq)]
pub enum Criterion {
    /// The paper's u(q): the norm of the off-diagonal elements of Jᵀ Kxd J.
    OffDiagonal {
        /// Desired TCP stiffness Kxd (N/m), m×m.
        kxd: DMatrix<f64>,
    },
    /// ‖Kx,achieved(q) − Kxd‖_F / ‖Kxd‖_F.
    Mismatch {
        /// Desired TCP stiffness Kxd (N/m), m×m.
        kxd: DMatrix<f64>,
        /// Joint stiffness behind Kx,achieved.
        joint_stiffness: JointStiffnessChoice,
        /// Map from joint to TCP stiffness.
        map: StiffnessMap,
    },
}

impl Criterion {
    /// Short name for reports and JSON.
    pub fn name(&self) -> &'static str {
        match self {
            Self::OffDiagonal { .. } => "offdiag",
            Self::Mismatch { .. } => "mismatch",
        }
    }

    /// The desired TCP stiffness.
    pub fn kxd(&self) -> &DMatrix<f64> {
        match self {
            Self::OffDiagonal { kxd } | Self::Mismatch { kxd, .. } => kxd,
        }
    }

    /// The criterion at a posture.
    pub fn value(&self, state: &KinematicState) -> Result<f64> {
        let j = state.jacobian();
        match self {
            Self::OffDiagonal { kxd } => {
                check_len("Kxd rows", j.nrows(), kxd.nrows())?;
                Ok(offdiag_cost(&j, kxd))
            }
            Self::Mismatch {
                kxd,
                joint_stiffness,
                map,
            } => {
                let kx = achieved_stiffness(&j, kxd, joint_stiffness, *map)?;
                Ok((kx - kxd).norm() / kxd.norm())
            }
        }
    }

    /// The criterion and its gradient: analytic for u(q), central differences (step 1e-6 rad) for the
    /// mismatch, whose map through an inverse has no cheap closed form.
    pub fn value_gradient(&self, robot: &Robot, q: &DVector<f64>) -> Result<(f64, DVector<f64>)> {
        let state = robot.kinematics(q)?;
        match self {
            Self::OffDiagonal { kxd } => offdiag_cost_gradient(&state, kxd),
            Self::Mismatch { .. } => {
                let value = self.value(&state)?;
                let h = 1e-6;
                let mut grad = DVector::zeros(q.len());
                let mut qh = q.clone();
                for k in 0..q.len() {
                    qh[k] = q[k] + h;
                    let up = self.value(&robot.kinematics_unchecked(&qh))?;
                    qh[k] = q[k] - h;
                    let down = self.value(&robot.kinematics_unchecked(&qh))?;
                    qh[k] = q[k];
                    grad[k] = (up - down) / (2.0 * h);
                }
                Ok((value, grad))
            }
        }
    }
}

/// Kx,achieved at a posture: the TCP stiffness that `choice` of joint stiffness gives through `map`.
pub fn achieved_stiffness(
    j: &DMatrix<f64>,
    kxd: &DMatrix<f64>,
    choice: &JointStiffnessChoice,
    map: StiffnessMap,
) -> Result<DMatrix<f64>> {
    check_len("Kxd rows", j.nrows(), kxd.nrows())?;
    let k_joint = match choice {
        JointStiffnessChoice::RequiredDiagonal => (j.transpose() * kxd * j).diagonal(),
        JointStiffnessChoice::Given(k) => k.clone(),
    };
    tcp_stiffness(j, &k_joint, map)
}

/// Settings of the paper's integration scheme.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SchemeOptions {
    /// Δx per step is `gain · (x_d − x(q_k))`.
    pub gain: f64,
    /// Global multiplier β of the adaptive scale α = β ‖ΔqP‖ / ‖ΔqN‖ (eq. 22).
    pub beta: f64,
    /// Maximum number of steps.
    pub max_steps: usize,
    /// The position task counts as reached within this distance (m).
    pub position_tolerance_m: f64,
    /// The stiffness counts as reached when ‖Kx − Kxd‖_F/‖Kxd‖_F is below this.
    pub stiffness_tolerance: f64,
    /// Pseudo-inverse settings.
    pub pinv: PinvOptions,
}

impl Default for SchemeOptions {
    fn default() -> Self {
        Self {
            gain: 0.025,
            beta: 1.0,
            max_steps: 1000,
            position_tolerance_m: 1e-4,
            stiffness_tolerance: 1e-3,
            pinv: PinvOptions::default(),
        }
    }
}

/// One step of the scheme, as recorded in the trajectory.
#[derive(Debug, Clone, Serialize)]
pub struct SchemeStep {
    /// Step index k (0 is the start).
    pub step: usize,
    /// Joint coordinates q_k (rad).
    pub q: Vec<f64>,
    /// Task coordinates x(q_k).
    pub x: Vec<f64>,
    /// Cost u(q_k).
    pub cost: f64,
    /// Kx from K_j = diag(Jᵀ Kxd J) by the paper's pseudo-inverse congruence (its Fig. 9b), row-major.
    pub kx_pseudo_inverse: Vec<Vec<f64>>,
    /// Kx from the same K_j by series compliance, row-major.
    pub kx_series: Vec<Vec<f64>>,
    /// Relative mismatch ‖Kx_pinv − Kxd‖_F / ‖Kxd‖_F.
    pub stiffness_mismatch: f64,
    /// Position error ‖x_d − x‖ (m).
    pub position_error_m: f64,
    /// The adaptive scale α used for this step (0 at the last point).
    pub alpha: f64,
}

/// The whole trajectory of the scheme, with the convergence steps.
#[derive(Debug, Clone, Serialize)]
pub struct SchemeTrajectory {
    /// Every step from the start.
    pub steps: Vec<SchemeStep>,
    /// First step from which the stiffness stays within tolerance to the end, if any.
    pub stiffness_reached_at: Option<usize>,
    /// First step from which the position stays within tolerance to the end, if any.
    pub position_reached_at: Option<usize>,
}

/// The quantities of one null-space step (the benchmarked kernel).
#[derive(Debug, Clone)]
pub struct NullSpaceStep {
    /// Particular solution ΔqP = J⁺ Δx.
    pub dq_particular: DVector<f64>,
    /// Homogeneous solution ΔqN = P(−∇u).
    pub dq_null: DVector<f64>,
    /// α = β ‖ΔqP‖/‖ΔqN‖ (0 when ΔqN vanishes).
    pub alpha: f64,
    /// u at the current posture.
    pub cost: f64,
}

impl NullSpaceStep {
    /// Δq = ΔqP + α ΔqN (eq. 21).
    pub fn dq(&self) -> DVector<f64> {
        &self.dq_particular + &self.dq_null * self.alpha
    }
}

/// One step of eqs. 14–22 at a posture: J, J⁺, P = I − J⁺J, analytic ∇u, ΔqP, ΔqN and α.
pub fn null_space_step(
    state: &KinematicState,
    dx: &DVector<f64>,
    kxd: &DMatrix<f64>,
    beta: f64,
    pinv_opts: &PinvOptions,
) -> Result<NullSpaceStep> {
    let (cost, grad) = offdiag_cost_gradient(state, kxd)?;
    combine_step(state, dx, cost, &grad, beta, pinv_opts)
}

/// The same step with the gradient from central finite differences of u (for comparison only).
pub fn null_space_step_fd(
    robot: &Robot,
    q: &DVector<f64>,
    dx: &DVector<f64>,
    kxd: &DMatrix<f64>,
    beta: f64,
    pinv_opts: &PinvOptions,
) -> Result<NullSpaceStep> {
    let state = robot.kinematics(q)?;
    let cost = offdiag_cost(&state.jacobian(), kxd);
    let h = 1e-7;
    let mut grad = DVector::zeros(q.len());
    let mut qh = q.clone();
    for k in 0..q.len() {
        qh[k] = q[k] + h;
        let up = offdiag_cost(&robot.kinematics_unchecked(&qh).jacobian(), kxd);
        qh[k] = q[k] - h;
        let down = offdiag_cost(&robot.kinematics_unchecked(&qh).jacobian(), kxd);
        qh[k] = q[k];
        grad[k] = (up - down) / (2.0 * h);
    }
    combine_step(&state, dx, cost, &grad, beta, pinv_opts)
}

fn combine_step(
    state: &KinematicState,
    dx: &DVector<f64>,
    cost: f64,
    grad: &DVector<f64>,
    beta: f64,
    pinv_opts: &PinvOptions,
) -> Result<NullSpaceStep> {
    check_len("task step Δx", state.task_dim(), dx.len())?;
    let j = state.jacobian();
    let jp = pinv(&j, pinv_opts)?.matrix;
    let dq_particular = &jp * dx;
    let dq_null = null_projector(&j, &jp) * (-grad);
    let null_norm = dq_null.norm();
    let alpha = if null_norm > 0.0 {
        beta * dq_particular.norm() / null_norm
    } else {
        0.0
    };
    Ok(NullSpaceStep {
        dq_particular,
        dq_null,
        alpha,
        cost,
    })
}

/// Integrates the paper's scheme q_{k+1} = q_k + ΔqP + α ΔqN from `q0` towards task coordinates `x_d`
/// while minimising u for `kxd`, returning the whole trajectory.
pub fn integrate_scheme(
    robot: &Robot,
    q0: &DVector<f64>,
    x_desired: &DVector<f64>,
    kxd: &DMatrix<f64>,
    opts: &SchemeOptions,
) -> Result<SchemeTrajectory> {
    robot.check_q(q0)?;
    check_len("desired task coordinates", robot.task().dim(), x_desired.len())?;
    if robot.redundancy() < 1 {
        return Err(ModelError::NoRedundancy {
            joints: robot.dof(),
            task_dims: robot.task().dim(),
        });
    }
    let kxd_norm = kxd.norm();
    let mut q = q0.clone();
    let mut steps = Vec::with_capacity(opts.max_steps + 1);
    for k in 0..=opts.max_steps {
        let state = robot.kinematics(&q)?;
        let j = state.jacobian();
        let error = state.task_error_to_coordinates(x_desired);
        let kx_pinv = achieved_stiffness(
            &j,
            kxd,
            &JointStiffnessChoice::RequiredDiagonal,
            StiffnessMap::PseudoInverseCongruence,
        )?;
        let kx_series = achieved_stiffness(
            &j,
            kxd,
            &JointStiffnessChoice::RequiredDiagonal,
            StiffnessMap::SeriesCompliance,
        )
        .unwrap_or_else(|_| DMatrix::from_element(kxd.nrows(), kxd.ncols(), f64::NAN));
        let mut record = SchemeStep {
            step: k,
            q: q.iter().copied().collect(),
            x: state.task_vector().iter().copied().collect(),
            cost: offdiag_cost(&j, kxd),
            stiffness_mismatch: (&kx_pinv - kxd).norm() / kxd_norm,
            kx_pseudo_inverse: rows(&kx_pinv),
            kx_series: rows(&kx_series),
            position_error_m: error.norm(),
            alpha: 0.0,
        };
        if k == opts.max_steps {
            steps.push(record);
            break;
        }
        let step = null_space_step(&state, &(error * opts.gain), kxd, opts.beta, &opts.pinv)?;
        record.alpha = step.alpha;
        steps.push(record);
        q += step.dq();
    }
    let reached = |ok: &dyn Fn(&SchemeStep) -> bool| -> Option<usize> {
        let last_bad = steps.iter().rposition(|s| !ok(s));
        match last_bad {
            None => Some(0),
            Some(i) if i + 1 < steps.len() => Some(i + 1),
            Some(_) => None,
        }
    };
    let stiffness_reached_at = reached(&|s| s.stiffness_mismatch < opts.stiffness_tolerance);
    let position_reached_at = reached(&|s| s.position_error_m < opts.position_tolerance_m);
    Ok(SchemeTrajectory {
        steps,
        stiffness_reached_at,
        position_reached_at,
    })
}

/// A matrix as row-major nested lists (the JSON convention of the project).
pub fn rows(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    m.row_iter().map(|r| r.iter().copied().collect()).collect()
}
