//! The design of a load-plateau fit, one for every consumer: `analyze` fits measured plateaus with it,
//! `datasets` gives the ground truth it would find, and the CCT prediction applies it to the model's
//! equilibrium displacements.
//!
//! For loads F_k (task coordinates) with displacements Δx_k, each referenced to its own zero plateaus:
//!
//! Δx_k = C F_k + Σ_a e_a (F_k,a / F̄_a)²
//!
//! with C symmetric (the compliance) and one even-order displacement e_a for each task direction `a`
//! that is loaded both ways (F̄_a is the mean load magnitude along it). With ± loads, e_a is half the
//! sum of the displacements at +F and −F: the loaded (CCT, geometric) part that a linear compliance
//! cannot produce, and C is the tangent at zero load to second order. A direction loaded one way only
//! has no e_a: C is then the secant at the applied load, the even-order part included.

use nalgebra::{DMatrix, DVector};

/// A load counts as along a direction when that component carries at least this share of its magnitude.
const DOMINANT_SHARE: f64 = 0.7;

/// Singular values below this fraction of the largest make a design rank-deficient.
const RANK_TOLERANCE: f64 = 1e-9;

/// Whether `force` (of dimension `m`) is a load along task coordinate `a`.
fn is_along(force: &DVector<f64>, a: usize, m: usize) -> bool {
    force.len() == m && force.norm() > 0.0 && force[a].abs() >= DOMINANT_SHARE * force.norm()
}

/// The unknowns of a load set's fit and how each load's rows are built.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadDesign {
    m: usize,
    /// Task coordinates loaded both ways, with the mean load magnitude along each (N).
    two_sided: Vec<(usize, f64)>,
}

impl LoadDesign {
    /// Task coordinates that some load of `forces` is along (carries at least 70 % of its magnitude).
    pub fn loaded_directions(forces: &[DVector<f64>]) -> Vec<usize> {
        let m = forces.first().map_or(0, |f| f.len());
        (0..m)
            .filter(|&a| forces.iter().any(|f| is_along(f, a, m)))
            .collect()
    }

    /// The design of `forces` (task coordinates, N); directions loaded both ways get an even-order term.
    pub fn new(forces: &[DVector<f64>]) -> Self {
        let m = forces.first().map_or(0, |f| f.len());
        let mut two_sided = Vec::new();
        for a in 0..m {
            let along: Vec<f64> = forces
                .iter()
                .filter(|f| is_along(f, a, m))
                .map(|f| f[a])
                .collect();
            if along.iter().any(|&v| v > 0.0) && along.iter().any(|&v| v < 0.0) {
                let mean = along.iter().map(|v| v.abs()).sum::<f64>() / along.len() as f64;
                two_sided.push((a, mean));
            }
        }
        let design = Self { m, two_sided };
        // A spanning set whose even-order terms leave the design rank-deficient is fitted as secants.
        if design.has_full_rank(forces) {
            design
        } else {
            Self::secant(m)
        }
    }

    /// The design without even-order terms: C is the secant at the applied loads.
    pub fn secant(m: usize) -> Self {
        Self {
            m,
            two_sided: Vec::new(),
        }
    }

    /// Task dimension.
    pub fn dim(&self) -> usize {
        self.m
    }

    /// Number of unique compliance entries, m(m+1)/2.
    pub fn compliance_unknowns(&self) -> usize {
        self.m * (self.m + 1) / 2
    }

    /// All unknowns: C's upper triangle, then each e_a.
    pub fn unknowns(&self) -> usize {
        self.compliance_unknowns() + self.m * self.two_sided.len()
    }

    /// Task coordinates with an even-order term and the load magnitude it is scaled to (N).
    pub fn two_sided(&self) -> &[(usize, f64)] {
        &self.two_sided
    }

    /// Index of C(i, j) among the unknowns (row-major upper triangle).
    pub fn compliance_index(&self, i: usize, j: usize) -> usize {
        let (i, j) = if i <= j { (i, j) } else { (j, i) };
        i * self.m - i * (i + 1) / 2 + j
    }

    /// The m rows (one per task coordinate of Δx) that one load contributes.
    pub fn rows(&self, force: &DVector<f64>) -> DMatrix<f64> {
        let mut rows = DMatrix::zeros(self.m, self.unknowns());
        self.rows_into(force, &mut rows);
        rows
    }

    /// [`LoadDesign::rows`] into `rows` (m × unknowns), which is overwritten: a per-sample caller
    /// allocates nothing.
    pub fn rows_into(&self, force: &DVector<f64>, rows: &mut DMatrix<f64>) {
        let m = self.m;
        let u = self.compliance_unknowns();
        rows.fill(0.0);
        for axis in 0..m {
            for b in 0..m {
                rows[(axis, self.compliance_index(axis, b))] += force[b];
            }
            for (k, &(a, scale)) in self.two_sided.iter().enumerate() {
                rows[(axis, u + k * m + axis)] = (force[a] / scale).powi(2);
            }
        }
    }

    /// The prediction `rows(force) * theta` of the unknowns `theta`, for force after force: C and the
    /// even-order terms are taken out of `theta` once. The per-sample prediction of a fit.
    pub fn prediction(&self, theta: &DVector<f64>) -> Prediction {
        let (m, u) = (self.m, self.compliance_unknowns());
        Prediction {
            m,
            compliance: (0..m * m)
                .map(|k| theta[self.compliance_index(k / m, k % m)])
                .collect(),
            even: self.two_sided.clone(),
            even_m: (0..m * self.two_sided.len()).map(|k| theta[u + k]).collect(),
        }
    }

    /// The stacked design of a load set, m rows per load.
    pub fn matrix(&self, forces: &[DVector<f64>]) -> DMatrix<f64> {
        let m = self.m;
        let mut a = DMatrix::zeros(m * forces.len(), self.unknowns());
        for (k, f) in forces.iter().enumerate() {
            a.view_mut((k * m, 0), (m, self.unknowns()))
                .copy_from(&self.rows(f));
        }
        a
    }

    /// Whether the stacked design of `forces` determines every unknown.
    pub fn has_full_rank(&self, forces: &[DVector<f64>]) -> bool {
        // nalgebra refuses the SVD of an empty matrix: no loads determine nothing.
        if forces.is_empty()
            || self.m == 0
            || forces.iter().any(|f| f.len() != self.m)
            || forces.len() * self.m < self.unknowns()
        {
            return false;
        }
        let sv = self.matrix(forces).singular_values();
        let max = sv.max();
        max > 0.0 && sv.min() > RANK_TOLERANCE * max
    }

    /// C from the unknowns.
    pub fn compliance(&self, theta: &DVector<f64>) -> DMatrix<f64> {
        DMatrix::from_fn(self.m, self.m, |i, j| theta[self.compliance_index(i, j)])
    }

    /// The even-order displacement e_a of each two-sided direction: (coordinate, magnitude N, e_a m).
    pub fn even_order(&self, theta: &DVector<f64>) -> Vec<(usize, f64, DVector<f64>)> {
        let u = self.compliance_unknowns();
        self.two_sided
            .iter()
            .enumerate()
            .map(|(k, &(a, scale))| (a, scale, theta.rows(u + k * self.m, self.m).into_owned()))
            .collect()
    }

    /// Unweighted least squares of exact (noise-free) displacements, e.g. a model's equilibrium
    /// displacements at the applied loads; `None` when the design does not determine the unknowns.
    pub fn fit(&self, forces: &[DVector<f64>], displacements: &[DVector<f64>]) -> Option<DVector<f64>> {
        if forces.len() != displacements.len() || !self.has_full_rank(forces) {
            return None;
        }
        let a = self.matrix(forces);
        let y = DVector::from_iterator(
            self.m * displacements.len(),
            displacements.iter().flat_map(|d| d.iter().copied()),
        );
        a.svd(true, true).solve(&y, RANK_TOLERANCE).ok()
    }
}

/// [`LoadDesign::prediction`]: the displacement a fit's unknowns predict for a force.
#[derive(Debug, Clone, PartialEq)]
pub struct Prediction {
    m: usize,
    /// C, row-major (m × m).
    compliance: Vec<f64>,
    /// The even-order directions and their load magnitudes (N), as [`LoadDesign::two_sided`].
    even: Vec<(usize, f64)>,
    /// Each even-order displacement e_k (m values each, m).
    even_m: Vec<f64>,
}

impl Prediction {
    /// The displacement for `force` (task coordinates; `M` is the design's dimension), summed as the
    /// matrix product `rows(force) * theta` sums it, column by column, over the entries of each row
    /// that are not zero: C(axis, b) for each b (their unknowns come in that order), then each
    /// even-order term. `M` is a constant so that the sums stay in registers: with the dimension
    /// known only at run time they went through memory, a store and a load for every term.
    #[inline]
    pub fn predict<const M: usize>(&self, force: &[f64; M]) -> [f64; M] {
        debug_assert_eq!(self.m, M);
        let mut out = [0.0; M];
        for (out, c) in out.iter_mut().zip(self.compliance.as_chunks::<M>().0) {
            let mut sum = 0.0;
            for (f, c) in force.iter().zip(c) {
                sum += f * c;
            }
            *out = sum;
        }
        // Each even-order term added to every axis in turn: each axis still sums its terms in the
        // product's order, and the term's weight is worked out once, not once per axis.
        for (&(a, scale), e) in self.even.iter().zip(self.even_m.as_chunks::<M>().0) {
            let weight = (force[a] / scale).powi(2);
            for (out, e) in out.iter_mut().zip(e) {
                *out += weight * e;
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::{dmatrix, dvector};

    use super::*;

    fn c_true() -> DMatrix<f64> {
        dmatrix![2e-5, 3e-6; 3e-6, 5e-5]
    }

    #[test]
    fn a_prediction_without_the_matrix_is_the_matrix_products_to_the_bit() {
        // Planar, both directions both ways; spatial, x both ways and y, z one way.
        let planar = vec![
            dvector![40.0, 0.0],
            dvector![-20.0, 0.0],
            dvector![0.0, 30.0],
            dvector![0.0, -35.0],
        ];
        let spatial = vec![
            dvector![40.0, 0.0, 0.0],
            dvector![-40.0, 0.0, 0.0],
            dvector![0.0, 40.0, 0.0],
            dvector![0.0, 0.0, 40.0],
        ];
        /// The prediction against the product, for loads on the design's `M` axes.
        fn check<const M: usize>(forces: &[DVector<f64>], two_sided: usize) {
            let design = LoadDesign::new(forces);
            assert_eq!((design.dim(), design.two_sided().len()), (M, two_sided));
            let theta = DVector::from_fn(design.unknowns(), |i, _| 1e-5 * (i as f64 + 0.37).sin());
            let prediction = design.prediction(&theta);
            for k in 0..200 {
                let x = k as f64;
                let f = DVector::from_fn(M, |c, _| 37.3 * (0.11 * x + c as f64).cos() + 0.3 * c as f64);
                let out = prediction.predict::<M>(&std::array::from_fn(|c| f[c]));
                let product = design.rows(&f) * &theta;
                for axis in 0..M {
                    assert_eq!(
                        out[axis].to_bits(),
                        product[axis].to_bits(),
                        "m {M}, sample {k}, axis {axis}"
                    );
                }
            }
        }
        check::<2>(&planar, 2);
        check::<3>(&spatial, 1);
    }

    #[test]
    fn the_papers_one_sided_protocol_is_a_secant_design_that_recovers_c() {
        let forces = [dvector![40.0, 0.0], dvector![0.0, 40.0]];
        let design = LoadDesign::new(&forces);
        assert!(design.two_sided().is_empty());
        assert_eq!(design.unknowns(), 3);
        let c = c_true();
        let dx: Vec<DVector<f64>> = forces.iter().map(|f| &c * f).collect();
        let theta = design.fit(&forces, &dx).unwrap();
        assert!((design.compliance(&theta) - c).norm() < 1e-18);
    }

    #[test]
    fn loads_both_ways_separate_the_even_order_part_even_when_asymmetric() {
        // x both ways (+40, −20), y one way.
        let forces = [dvector![40.0, 0.0], dvector![-20.0, 0.0], dvector![0.0, 30.0]];
        let design = LoadDesign::new(&forces);
        assert_eq!(design.two_sided(), &[(0, 30.0)]);
        let c = c_true();
        let e = dvector![4e-6, -1e-6];
        let dx: Vec<DVector<f64>> = forces
            .iter()
            .map(|f| &c * f + &e * (f[0] / 30.0).powi(2))
            .collect();
        let theta = design.fit(&forces, &dx).unwrap();
        assert!((design.compliance(&theta) - &c).norm() < 1e-15);
        let even = design.even_order(&theta);
        assert_eq!(even.len(), 1);
        assert!((&even[0].2 - &e).norm() < 1e-15, "{}", even[0].2);
    }

    #[test]
    fn a_set_that_does_not_span_the_task_has_no_full_rank_design() {
        let forces = [dvector![40.0, 0.0], dvector![-40.0, 0.0]];
        assert!(!LoadDesign::new(&forces).has_full_rank(&forces));
        assert!(
            LoadDesign::new(&forces)
                .fit(&forces, &[dvector![1.0, 0.0], dvector![-1.0, 0.0]])
                .is_none()
        );
    }

    #[test]
    fn no_loads_make_no_design_and_no_panic() {
        let design = LoadDesign::new(&[]);
        assert!(!design.has_full_rank(&[]));
        assert!(design.fit(&[], &[]).is_none());
    }

    #[test]
    fn rows_put_each_force_under_its_compliance_entry() {
        let design = LoadDesign::secant(2);
        let rows = design.rows(&dvector![3.0, 5.0]);
        // Δx_x = C_xx F_x + C_xy F_y; Δx_y = C_xy F_x + C_yy F_y.
        assert_eq!(rows, dmatrix![3.0, 5.0, 0.0; 0.0, 3.0, 5.0]);
    }
}
