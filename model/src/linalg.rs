//! The Moore–Penrose inverse by SVD (damped near singularities), the null-space projector and basis.

use nalgebra::{DMatrix, DVector, SymmetricEigen};

use crate::error::{ModelError, Result};

/// How the pseudo-inverse treats small singular values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PinvOptions {
    /// Singular values below `rank_tolerance · σ_max` do not count towards the rank.
    pub rank_tolerance: f64,
    /// Below this smallest singular value (m/rad for a position task) damping starts.
    pub damping_threshold: f64,
    /// Damping λ at an exact singularity (same unit as σ); it grows smoothly as σ_min falls below the
    /// threshold: λ² = (1 − (σ_min/threshold)²) · λ_max² (Nakamura's selective form).
    pub max_damping: f64,
}

impl Default for PinvOptions {
    fn default() -> Self {
        Self {
            rank_tolerance: 1e-10,
            damping_threshold: 1e-3,
            max_damping: 1e-2,
        }
    }
}

/// J⁺ with what it took to get it.
#[derive(Debug, Clone)]
pub struct Pinv {
    /// The (possibly damped) pseudo-inverse, n×m.
    pub matrix: DMatrix<f64>,
    /// Numerical rank of J.
    pub rank: usize,
    /// Smallest singular value of J (of the min(m, n) that exist).
    pub sigma_min: f64,
    /// Largest singular value of J.
    pub sigma_max: f64,
    /// The damping λ applied (0 away from singularities).
    pub damping: f64,
}

impl Pinv {
    /// Condition number σ_max/σ_min (infinite at a singularity).
    pub fn condition(&self) -> f64 {
        if self.sigma_min > 0.0 {
            self.sigma_max / self.sigma_min
        } else {
            f64::INFINITY
        }
    }
}

fn check_jacobian(j: &DMatrix<f64>) -> Result<(usize, usize)> {
    crate::error::check_finite("Jacobian", j.iter())?;
    let (m, n) = j.shape();
    if m == 0 || n == 0 {
        return Err(ModelError::DimensionMismatch {
            what: "Jacobian",
            expected: 1,
            found: 0,
        });
    }
    Ok((m, n))
}

/// Above this condition number the pseudo-inverse takes the full SVD instead of the eigendecomposition
/// of J Jᵀ. Forming J Jᵀ squares the condition number, so the eigen path's J⁺ and P = I − J⁺J carry
/// errors of about cond²·ε (ε = 2.2e-16), against cond·ε for the SVD: at 50 that is 5.6e-13, two
/// orders below the 1e-10 to which P must be idempotent; at 1e3 (σ_min just above the damping
/// threshold) it would be 2.2e-10, which broke idempotence. Well-conditioned postures, where the
/// optimiser spends its steps, stay on the fast path.
const EIGEN_PATH_CONDITION_LIMIT: f64 = 50.0;

/// The pseudo-inverse J⁺ = V Σ⁺ Uᵀ, with Σ⁺ = σ/(σ² + λ²) so it stays bounded near singularities.
///
/// For a wide J (m ≤ n) away from singularities the singular values and left singular vectors come
/// from the small m×m eigendecomposition J Jᵀ = U Σ² Uᵀ, and J⁺ = Jᵀ U Σ⁻² Uᵀ: the same matrix as the
/// SVD's at a fraction of its cost. Otherwise (condition above 50, or damping active) the full SVD of J
/// is used.
pub fn pinv(j: &DMatrix<f64>, opts: &PinvOptions) -> Result<Pinv> {
    let (m, n) = check_jacobian(j)?;
    if m <= n
        && let Some(fast) = pinv_by_eigen(j, opts)
    {
        return Ok(fast);
    }
    pinv_by_svd(j, opts)
}

fn pinv_by_eigen(j: &DMatrix<f64>, opts: &PinvOptions) -> Option<Pinv> {
    // Static sizes for the common task dimensions keep the m×m eigenproblem off the heap.
    let (lambdas, u): (Vec<f64>, DMatrix<f64>) = match j.nrows() {
        1 => (vec![j.norm_squared()], DMatrix::from_element(1, 1, 1.0)),
        2 => {
            let a = nalgebra::Matrix2::from_fn(|r, c| j.row(r).dot(&j.row(c)));
            let e = a.symmetric_eigen();
            (
                e.eigenvalues.iter().copied().collect(),
                DMatrix::from_column_slice(2, 2, e.eigenvectors.as_slice()),
            )
        }
        3 => {
            let a = nalgebra::Matrix3::from_fn(|r, c| j.row(r).dot(&j.row(c)));
            let e = a.symmetric_eigen();
            (
                e.eigenvalues.iter().copied().collect(),
                DMatrix::from_column_slice(3, 3, e.eigenvectors.as_slice()),
            )
        }
        _ => {
            let e = SymmetricEigen::new(j * j.transpose());
            (e.eigenvalues.iter().copied().collect(), e.eigenvectors)
        }
    };
    let lambda_max = lambdas.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let lambda_min = lambdas.iter().copied().fold(f64::INFINITY, f64::min);
    if lambda_min.is_nan() || lambda_min <= 0.0 {
        return None;
    }
    let (sigma_max, sigma_min) = (lambda_max.sqrt(), lambda_min.sqrt());
    if sigma_min < opts.damping_threshold || sigma_max / sigma_min > EIGEN_PATH_CONDITION_LIMIT {
        return None;
    }
    let mut inner = u.clone();
    for (mut col, &l) in inner.column_iter_mut().zip(lambdas.iter()) {
        col /= l;
    }
    let matrix = j.transpose() * (inner * u.transpose());
    Some(Pinv {
        matrix,
        rank: j.nrows(),
        sigma_min,
        sigma_max,
        damping: 0.0,
    })
}

/// The pseudo-inverse by the full SVD of J, damped near singularities (see [`PinvOptions`]).
pub fn pinv_by_svd(j: &DMatrix<f64>, opts: &PinvOptions) -> Result<Pinv> {
    let (m, n) = check_jacobian(j)?;
    let svd = j.clone().svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Err(ModelError::IllConditioned {
            what: "Jacobian SVD",
            condition: f64::INFINITY,
            limit: 0.0,
        });
    };
    let s = svd.singular_values;
    let sigma_max = s.max();
    let sigma_min = s.min();
    let rank = s
        .iter()
        .filter(|&&x| x > opts.rank_tolerance * sigma_max.max(f64::MIN_POSITIVE))
        .count();
    let lambda2 = if sigma_min < opts.damping_threshold {
        (1.0 - (sigma_min / opts.damping_threshold).powi(2)) * opts.max_damping.powi(2)
    } else {
        0.0
    };
    let mut matrix = DMatrix::zeros(n, m);
    for (k, &sk) in s.iter().enumerate() {
        let denom = sk * sk + lambda2;
        if denom <= 0.0 || sk <= opts.rank_tolerance * sigma_max && lambda2 == 0.0 {
            continue;
        }
        let w = sk / denom;
        // matrix += w · v_k u_kᵀ
        matrix.ger(w, &v_t.row(k).transpose(), &u.column(k), 1.0);
    }
    Ok(Pinv {
        matrix,
        rank,
        sigma_min,
        sigma_max,
        damping: lambda2.sqrt(),
    })
}

/// The complementary projector P = I − J⁺J onto the null space of J (eq. 15).
pub fn null_projector(j: &DMatrix<f64>, j_pinv: &DMatrix<f64>) -> DMatrix<f64> {
    let n = j.ncols();
    DMatrix::identity(n, n) - j_pinv * j
}

/// An orthonormal basis of N(J) as the columns of an n×(n − rank) matrix.
pub fn null_basis(j: &DMatrix<f64>, opts: &PinvOptions) -> Result<DMatrix<f64>> {
    let n = j.ncols();
    let undamped = PinvOptions {
        max_damping: 0.0,
        ..*opts
    };
    let p = null_projector(j, &pinv(j, &undamped)?.matrix);
    let eig = SymmetricEigen::new(p.clone());
    let mut cols: Vec<(f64, DVector<f64>)> = eig
        .eigenvalues
        .iter()
        .zip(eig.eigenvectors.column_iter())
        .map(|(&l, c)| (l, c.into_owned()))
        .collect();
    cols.retain(|(l, _)| *l > 0.5);
    cols.sort_by(|a, b| b.0.total_cmp(&a.0));
    let mut basis = DMatrix::zeros(n, cols.len());
    for (i, (_, c)) in cols.iter().enumerate() {
        basis.set_column(i, c);
    }
    Ok(basis)
}
