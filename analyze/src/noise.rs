//! The uncertainty of plateau means under noise that is correlated in time.
//!
//! Trackers filter their output and F/T sensors low-pass theirs, so consecutive samples are not
//! independent: the mean of n samples of an AR(1) process with coefficient φ has the variance of about
//! n(1−φ)/(1+φ) independent ones. The noise of each task axis is modelled as one stationary AR(1)
//! process per posture. Its coefficient and variance are estimated from the residuals of every plateau
//! of the posture pooled, with the bias of demeaning each short plateau corrected (a plateau of a few
//! correlation times would otherwise look far less correlated than it is).

use nalgebra::{DMatrix, DVector};

/// Largest coefficient believed: beyond it the plateaus are too short to tell noise from drift.
const PHI_MAX: f64 = 0.999;

/// The noise model of one posture: per task axis, AR(1) coefficient and stationary variance, and the
/// correlation between axes.
#[derive(Debug, Clone, PartialEq)]
pub struct NoiseModel {
    /// AR(1) coefficient per axis (per sample of the series it was estimated on).
    pub phi: DVector<f64>,
    /// Stationary variance per axis.
    pub variance: DVector<f64>,
    /// Correlation matrix between axes.
    pub correlation: DMatrix<f64>,
}

/// n·Var(mean of n samples)/σ² of a stationary AR(1) process: 1 for white noise, ≈ (1+φ)/(1−φ) for
/// n ≫ 1/(1−φ).
pub fn variance_factor(n: usize, phi: f64) -> f64 {
    if n <= 1 {
        return 1.0;
    }
    let nf = n as f64;
    if (1.0 - phi).abs() < 1e-12 {
        return nf;
    }
    // 1 + 2 Σ_{k=1}^{n−1} (1 − k/n) φᵏ in closed form.
    let sum = phi / (1.0 - phi) - phi * (1.0 - phi.powi(n as i32)) / (nf * (1.0 - phi).powi(2));
    (1.0 + 2.0 * sum).max(1.0 / nf)
}

impl NoiseModel {
    /// Estimates the model from residual series, one per plateau, each its m-vectors in time order,
    /// one after another, for a task of one to three axes. `None` when there are too few samples to
    /// say anything.
    pub fn estimate(series: &[Vec<f64>], m: usize) -> Option<Self> {
        let samples = |s: &[f64]| s.len() / m.max(1);
        let used: Vec<&Vec<f64>> = series.iter().filter(|s| m > 0 && samples(s) >= 3).collect();
        let total: usize = used.iter().map(|s| samples(s)).sum();
        let segments = used.len();
        if segments == 0 || total < 4 * segments + m {
            return None;
        }
        let Sums {
            lag0,
            lag1,
            spread,
            cross,
        } = match m {
            1 => Sums::of::<1>(&used),
            2 => Sums::of::<2>(&used),
            3 => Sums::of::<3>(&used),
            _ => return None,
        };
        let mut phi = DVector::zeros(m);
        let mut variance = DVector::zeros(m);
        for axis in 0..m {
            let (lag0, lag1) = (lag0[axis], lag1[axis]);
            if lag0 <= 0.0 {
                continue;
            }
            // Demeaning each of S segments of N samples in all biases the lag-1 estimate by about
            // −S(1+3φ)/N (Kendall); solve for the φ that would give the estimate seen.
            let share = segments as f64 / total as f64;
            let raw = lag1 / lag0;
            let corrected = ((raw + share) / (1.0 - 3.0 * share)).clamp(-PHI_MAX, PHI_MAX);
            // Demeaning also removed each segment's own mean-variance from its spread.
            let kept: f64 = used
                .iter()
                .map(|s| (samples(s) as f64 - variance_factor(samples(s), corrected)).max(1.0))
                .sum();
            phi[axis] = corrected;
            variance[axis] = lag0 / kept;
        }
        let mut correlation = DMatrix::identity(m, m);
        for i in 0..m {
            for j in (i + 1)..m {
                let (sij, sii, sjj) = (cross[i * m + j], spread[i], spread[j]);
                let r = if sii > 0.0 && sjj > 0.0 {
                    (sij / (sii * sjj).sqrt()).clamp(-1.0, 1.0)
                } else {
                    0.0
                };
                correlation[(i, j)] = r;
                correlation[(j, i)] = r;
            }
        }
        Some(Self {
            phi,
            variance,
            correlation,
        })
    }

    /// Covariance (m×m) of the mean of `n` consecutive samples.
    pub fn mean_covariance(&self, n: usize) -> DMatrix<f64> {
        let m = self.phi.len();
        let sd = DVector::from_fn(m, |a, _| {
            (self.variance[a] * variance_factor(n, self.phi[a]) / n.max(1) as f64).sqrt()
        });
        DMatrix::from_fn(m, m, |i, j| self.correlation[(i, j)] * sd[i] * sd[j])
    }

    /// Independent samples that `n` correlated ones are worth, averaged over the axes.
    pub fn effective_samples(&self, n: usize) -> f64 {
        let m = self.phi.len().max(1) as f64;
        self.phi
            .iter()
            .map(|&phi| n as f64 / variance_factor(n, phi))
            .sum::<f64>()
            / m
    }
}

/// The sums over the residual series that [`NoiseModel::estimate`] works from, per axis: lag-0 and
/// lag-1 products of each segment demeaned (summed per segment, then over them), squares, and the
/// products of each pair of axes (row-major, m × m, above the diagonal).
struct Sums {
    lag0: Vec<f64>,
    lag1: Vec<f64>,
    spread: Vec<f64>,
    cross: Vec<f64>,
}

impl Sums {
    /// One pass over the samples of a task of `M` axes, each segment demeaned on the fly; its mean
    /// summed as nalgebra sums vectors, from the first on. Each sum is added up in the order of the
    /// pass per axis (and per segment for the lags) that it replaces. `M` is a constant so that the
    /// sums stay in registers.
    fn of<const M: usize>(used: &[&Vec<f64>]) -> Self {
        let (mut lag0, mut lag1) = ([0.0; M], [0.0; M]);
        let (mut spread, mut cross) = ([0.0; M], [[0.0; M]; M]);
        let (mut centred, mut previous) = ([0.0; M], [0.0; M]);
        for s in used {
            let (values, _) = s.as_chunks::<M>();
            let Some((&first, rest)) = values.split_first() else {
                continue;
            };
            let mut mean = first;
            for v in rest {
                for (sum, x) in mean.iter_mut().zip(v) {
                    *sum += x;
                }
            }
            let n = values.len() as f64;
            mean.iter_mut().for_each(|sum| *sum /= n);
            // As `Iterator::sum` starts.
            let (mut segment_lag0, mut segment_lag1) = ([-0.0; M], [-0.0; M]);
            for (k, v) in values.iter().enumerate() {
                for (c, (x, mean)) in centred.iter_mut().zip(v.iter().zip(&mean)) {
                    *c = x - mean;
                }
                for axis in 0..M {
                    let x = centred[axis];
                    segment_lag0[axis] += x * x;
                    if k > 0 {
                        segment_lag1[axis] += previous[axis] * x;
                    }
                    spread[axis] += x * x;
                    for j in (axis + 1)..M {
                        cross[axis][j] += x * centred[j];
                    }
                }
                previous = centred;
            }
            for axis in 0..M {
                lag0[axis] += segment_lag0[axis];
                lag1[axis] += segment_lag1[axis];
            }
        }
        Self {
            lag0: lag0.to_vec(),
            lag1: lag1.to_vec(),
            spread: spread.to_vec(),
            cross: cross.iter().flatten().copied().collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    use super::*;

    fn ar1(rng: &mut ChaCha8Rng, n: usize, phi: f64, sd: f64) -> Vec<f64> {
        let normal = Normal::new(0.0, 1.0).unwrap_or_else(|_| unreachable!());
        let mut x = normal.sample(rng) * sd;
        (0..n)
            .map(|_| {
                x = phi * x + normal.sample(rng) * sd * (1.0 - phi * phi).sqrt();
                x
            })
            .collect()
    }

    #[test]
    fn the_variance_factor_is_one_for_white_noise_and_matches_the_sum_for_ar1() {
        assert!((variance_factor(100, 0.0) - 1.0).abs() < 1e-12);
        let (n, phi) = (50usize, 0.9f64);
        let direct = 1.0
            + 2.0
                * (1..n)
                    .map(|k| (1.0 - k as f64 / n as f64) * phi.powi(k as i32))
                    .sum::<f64>();
        assert!((variance_factor(n, phi) - direct).abs() < 1e-9);
        assert!((variance_factor(1_000_000, 0.98) - 1.98 / 0.02).abs() < 0.1);
    }

    #[test]
    fn short_demeaned_plateaus_give_back_the_coefficient_and_spread_of_the_process() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for phi in [0.0, 0.95, 0.98] {
            // Nine plateaus of 200 to 500 samples, as a posture of the paper's protocol has.
            let series: Vec<Vec<f64>> = (0..9)
                .map(|k| {
                    let n = if k % 2 == 0 { 200 } else { 500 };
                    let x = ar1(&mut rng, n, phi, 5e-6);
                    let y = ar1(&mut rng, n, phi, 5e-6);
                    x.iter().zip(&y).flat_map(|(a, b)| [*a, *b]).collect()
                })
                .collect();
            let model = NoiseModel::estimate(&series, 2).unwrap();
            for axis in 0..2 {
                // Within three standard errors of a lag-1 estimate from 3150 samples.
                let tolerance = 3.0 * ((1.0 - phi * phi) / 3150.0f64).sqrt() + 0.005;
                assert!(
                    (model.phi[axis] - phi).abs() < tolerance,
                    "φ {} for {phi}",
                    model.phi[axis]
                );
                let sd = model.variance[axis].sqrt();
                assert!((sd / 5e-6 - 1.0).abs() < 0.3, "sd {sd} for φ {phi}");
            }
            assert!(model.correlation[(0, 1)].abs() < 0.2);
        }
    }
}
