//! Non-negative least squares, min ‖A x − b‖₂ subject to x ≥ 0, by the active-set algorithm of Lawson
//! & Hanson (Solving Least Squares Problems, 1974, ch. 23, algorithm NNLS).
//!
//! The Rust `nnls` crate works on ndarray; the joint compliances are a handful of unknowns in nalgebra,
//! so the algorithm is kept here rather than bringing a second array library into the analysis.

use nalgebra::{DMatrix, DVector};

/// Singular values below this fraction of the largest are dropped in the passive-set subproblems.
const SUBPROBLEM_RANK_TOLERANCE: f64 = 1e-12;

/// The solution of an NNLS problem.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Nnls {
    /// The minimiser, every entry ≥ 0.
    pub(crate) x: DVector<f64>,
    /// Whether each variable is free (passive set P); the others are held at the bound 0.
    pub(crate) passive: Vec<bool>,
    /// Outer iterations (variables brought into P) used.
    pub(crate) iterations: usize,
}

/// Why NNLS stopped without a solution.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub(crate) enum NnlsError {
    /// A, b or their shapes do not form a problem.
    #[error(
        "the least-squares system is malformed: A is {rows}×{cols}, b has {len} entries, or a value is not finite"
    )]
    Malformed {
        /// Rows of A.
        rows: usize,
        /// Columns of A.
        cols: usize,
        /// Entries of b.
        len: usize,
    },
    /// The iteration cap (3n, as in Lawson & Hanson's code) was reached.
    #[error("non-negative least squares did not converge in {iterations} iterations")]
    NotConverged {
        /// Iterations used.
        iterations: usize,
    },
}

/// Solves min ‖A x − b‖₂ subject to x ≥ 0.
///
/// Columns of A are scaled to unit norm and b to unit norm first (the constraint x ≥ 0 is invariant
/// under positive scaling), so that the tolerances below are relative whatever the units of the problem.
pub(crate) fn nnls(a: &DMatrix<f64>, b: &DVector<f64>) -> Result<Nnls, NnlsError> {
    let (rows, n) = a.shape();
    if b.len() != rows || a.iter().chain(b.iter()).any(|v| !v.is_finite()) {
        return Err(NnlsError::Malformed {
            rows,
            cols: n,
            len: b.len(),
        });
    }
    let norms: Vec<f64> = a.column_iter().map(|c| c.norm()).collect();
    let b_norm = b.norm();
    if n == 0 || b_norm == 0.0 {
        return Ok(Nnls {
            x: DVector::zeros(n),
            passive: vec![false; n],
            iterations: 0,
        });
    }
    // A zero column can never enter P (its gradient is 0): it stays at the bound.
    let scaled = DMatrix::from_fn(
        rows,
        n,
        |r, c| {
            if norms[c] > 0.0 { a[(r, c)] / norms[c] } else { 0.0 }
        },
    );
    let b = b / b_norm;
    // MATLAB's lsqnonneg tolerance: 10 ε ‖A‖₁ max(m, n), here with unit columns.
    let tol = 10.0 * f64::EPSILON * rows.max(n) as f64 * one_norm(&scaled).max(1.0);
    let max_iterations = 3 * n;

    let mut passive = vec![false; n];
    let mut x = DVector::zeros(n);
    let mut iterations = 0;
    loop {
        let mut w = scaled.transpose() * (&b - &scaled * &x);
        // Step 3–6: bring in the most promising variable; a variable whose unconstrained value in P
        // comes out ≤ 0 (round-off on a nearly dependent column) is skipped for this step, as in
        // Lawson & Hanson's code, lest the algorithm cycle.
        let mut z = loop {
            let Some(t) = (0..n)
                .filter(|&j| !passive[j] && norms[j] > 0.0 && w[j] > tol)
                .max_by(|&i, &j| w[i].total_cmp(&w[j]))
            else {
                return Ok(Nnls {
                    x: unscale(&x, &norms, b_norm),
                    passive,
                    iterations,
                });
            };
            if iterations == max_iterations {
                return Err(NnlsError::NotConverged { iterations });
            }
            iterations += 1;
            passive[t] = true;
            let z = passive_solution(&scaled, &b, &passive);
            if z[t] > 0.0 {
                break z;
            }
            passive[t] = false;
            w[t] = 0.0;
        };
        // Steps 7–11: step back towards x until every variable of P is positive.
        while let Some(alpha) = (0..n)
            .filter(|&j| passive[j] && z[j] <= 0.0)
            .map(|j| x[j] / (x[j] - z[j]))
            .min_by(f64::total_cmp)
        {
            let step = (&z - &x) * alpha;
            x += step;
            for j in 0..n {
                if passive[j] && x[j] <= tol {
                    passive[j] = false;
                    x[j] = 0.0;
                }
            }
            z = passive_solution(&scaled, &b, &passive);
        }
        x = z;
    }
}

/// The least-squares solution over the passive columns, zero elsewhere.
fn passive_solution(a: &DMatrix<f64>, b: &DVector<f64>, passive: &[bool]) -> DVector<f64> {
    let cols: Vec<usize> = (0..passive.len()).filter(|&j| passive[j]).collect();
    let mut z = DVector::zeros(passive.len());
    if cols.is_empty() {
        return z;
    }
    let sub = DMatrix::from_fn(a.nrows(), cols.len(), |r, k| a[(r, cols[k])]);
    let svd = sub.svd(true, true);
    let eps = SUBPROBLEM_RANK_TOLERANCE * svd.singular_values.max();
    // U and Vᵀ were requested, so the solve cannot fail; a zero vector keeps every entry at the bound.
    let s = svd.solve(b, eps).unwrap_or_else(|_| DVector::zeros(cols.len()));
    for (k, &j) in cols.iter().enumerate() {
        z[j] = s[k];
    }
    z
}

fn unscale(y: &DVector<f64>, norms: &[f64], b_norm: f64) -> DVector<f64> {
    DVector::from_iterator(
        y.len(),
        y.iter()
            .zip(norms)
            .map(|(&v, &s)| if s > 0.0 { v * b_norm / s } else { 0.0 }),
    )
}

fn one_norm(a: &DMatrix<f64>) -> f64 {
    a.column_iter()
        .map(|c| c.iter().map(|v| v.abs()).sum::<f64>())
        .fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use approx::assert_relative_eq;
    use nalgebra::{dmatrix, dvector};

    use super::*;

    /// The minimiser by enumeration: the least-squares solution of every subset of columns, kept when
    /// non-negative, the best of them. Exponential, but exact, for small n.
    fn brute_force(a: &DMatrix<f64>, b: &DVector<f64>) -> DVector<f64> {
        let n = a.ncols();
        let mut best = (b.norm_squared(), DVector::zeros(n));
        for mask in 1u32..(1 << n) {
            let passive: Vec<bool> = (0..n).map(|j| mask & (1 << j) != 0).collect();
            let z = passive_solution(a, b, &passive);
            if z.iter().all(|&v| v >= 0.0) {
                let r = (a * &z - b).norm_squared();
                if r < best.0 {
                    best = (r, z);
                }
            }
        }
        best.1
    }

    /// A deterministic pseudo-random stream in [−1, 1) (an LCG), so the tests need no generator crate.
    fn stream(seed: u64) -> impl FnMut() -> f64 {
        let mut s = seed;
        move || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 52) as f64 - 1.0
        }
    }

    #[test]
    fn an_interior_minimum_is_the_least_squares_solution() {
        let a = dmatrix![1.0, 0.0; 1.0, 1.0; 0.0, 2.0];
        let x_true = dvector![0.5, 2.0];
        let s = nnls(&a, &(&a * &x_true)).unwrap();
        assert_relative_eq!(s.x, x_true, max_relative = 1e-12);
        assert_eq!(s.passive, vec![true, true]);
    }

    #[test]
    #[allow(
        clippy::approx_constant,
        reason = "0.7071 is the documented example's data, not 1/√2"
    )]
    fn matlabs_lsqnonneg_example_holds_the_first_variable_at_the_bound() {
        // The example of MATLAB's lsqnonneg documentation: the unconstrained solution is
        // (−2.5627, 3.1108); the non-negative one (0, 0.6929).
        let a = dmatrix![
            0.0372, 0.2869;
            0.6861, 0.7071;
            0.6233, 0.6245;
            0.6344, 0.6170
        ];
        let b = dvector![0.8587, 0.1781, 0.0747, 0.8405];
        let s = nnls(&a, &b).unwrap();
        assert_eq!(s.x[0], 0.0);
        assert_relative_eq!(s.x[1], 0.6929, max_relative = 1e-4);
        assert_eq!(s.passive, vec![false, true]);
        // Karush–Kuhn–Tucker: zero gradient on P, gradient pointing into the bound on the rest.
        let w = a.transpose() * (&b - &a * &s.x);
        assert!(w[1].abs() < 1e-12, "{w}");
        assert!(w[0] < 0.0, "{w}");
    }

    #[test]
    fn a_negative_target_gives_the_bound_and_a_zero_column_stays_at_it() {
        let s = nnls(&DMatrix::identity(2, 2), &dvector![1.0, -1.0]).unwrap();
        assert_eq!(s.x, dvector![1.0, 0.0]);
        let a = dmatrix![1.0, 0.0; 2.0, 0.0];
        let s = nnls(&a, &dvector![1.0, 2.0]).unwrap();
        assert_relative_eq!(s.x[0], 1.0, max_relative = 1e-12);
        assert_eq!(s.x[1], 0.0);
        assert_eq!(s.passive, vec![true, false]);
    }

    #[test]
    fn random_problems_match_the_enumerated_minimiser() {
        let mut next = stream(14);
        let mut active_seen = 0;
        for _ in 0..300 {
            let (rows, n) = (6, 4);
            let a = DMatrix::from_fn(rows, n, |_, _| next());
            let b = DVector::from_fn(rows, |_, _| next());
            let s = nnls(&a, &b).unwrap();
            let truth = brute_force(&a, &b);
            assert!(
                (&s.x - &truth).norm() <= 1e-9 * truth.norm().max(1.0),
                "{} vs {truth}",
                s.x
            );
            assert!(s.x.iter().all(|&v| v >= 0.0));
            active_seen += s.passive.iter().filter(|p| !**p).count();
        }
        // The draws must exercise the constraints, or the test proves little.
        assert!(active_seen > 100, "{active_seen}");
    }

    #[test]
    fn badly_scaled_columns_are_solved_like_well_scaled_ones() {
        // Columns of 1e-9 and 1e3: the compliance-like scales of a weighted identification.
        let a = dmatrix![1e-9, 2e3; 3e-9, -1e3; -2e-9, 1e3];
        let x_true = dvector![4e8, 1e-3];
        let s = nnls(&a, &(&a * &x_true)).unwrap();
        assert_relative_eq!(s.x, x_true, max_relative = 1e-9);
    }

    #[test]
    fn malformed_input_is_an_error() {
        assert!(matches!(
            nnls(&DMatrix::identity(2, 2), &dvector![1.0]),
            Err(NnlsError::Malformed { .. })
        ));
        assert!(matches!(
            nnls(&DMatrix::identity(1, 1), &dvector![f64::NAN]),
            Err(NnlsError::Malformed { .. })
        ));
    }
}
