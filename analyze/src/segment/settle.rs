//! Only settled samples. A real arm is a position servo: after a force ramp it is still moving towards
//! its new equilibrium when the force has reached its plateau, and a hold (or a zero plateau) that
//! starts there is biased by the transient. So each hold and zero plateau is tested for a transient
//! in its TCP displacement against the posture's own tracker noise, and used only from where none is
//! left.
//!
//! - **The series.** Per distinct tracker sample, the position less a rough secant compliance times
//!   the force interpolated to its stamp (`Settler::residual`): what stays of the displacement once it
//!   is taken to follow the force at once, so that a hold's last 3 % of ramp and any ripple of the
//!   force are not transients.
//! - **The test.** For each candidate start s, each base axis and each decay time τ of a grid from
//!   2 ms to 0.2 s, the generalised least-squares fit of `a + b·k + A·exp(−k/τ)` to the series from s
//!   on, under the posture's AR(1) noise ([`NoiseModel`], estimated on the second halves of its
//!   plateaus; Prais–Winsten, exact for AR(1)). The linear term keeps a slow drift of the tracker out
//!   of A; a mode slower than a sixth of the plateau looks like drift to it. The statistic is the
//!   largest |A/SE(A)| over axes and τ.
//! - **The rule.** A plateau whose statistic at its first sample is below [`Z_DETECT`] has no transient
//!   the data can show, and is used whole: a trial without transients keeps its plateaus, and its
//!   results, exactly. Otherwise the transient lasts to the first start from which the statistic
//!   stays below [`Z_STOP`] for 0.1 s of starts (an under-damped mode's phase can hide it from one),
//!   and [`GUARD`] decay times of the τ that fitted it best are dropped beyond it. At most
//!   half a plateau is dropped; one still moving there is used from its middle, with a warning. The
//!   end of a hold whose start showed a transient is tested the same way, backwards: there the
//!   unloading ramp has begun (the hold ends at 97 % of the force) and the servo lags it again.
//! - **What is left.** A transient below the stopping threshold, decayed over the guard, still biases
//!   the mean by at most `Z_STOP · SE(A) · exp(−guard/τ) · mean(exp(−k/τ))`. That bound is added to
//!   the variance of the plateau's mean ([`Settling::drift_m`], a standard deviation per axis), not
//!   fitted as a decay term, which would widen every interval for a transient that is mostly gone.
//!   Plateaus used whole get none.

use nalgebra::{Matrix3, Vector3};

use super::{Aligned, Span};
use crate::noise::NoiseModel;

/// The statistic above which a plateau's first samples hold a transient. Its 21 tests (3 axes, 7 decay
/// times, correlated) give a false alarm on pure AR(1) noise on fewer than one plateau in 5000.
pub const Z_DETECT: f64 = 4.5;

/// The statistic below which a transient found is over.
pub const Z_STOP: f64 = 3.0;

/// Decay times dropped beyond the end of a transient found.
pub const GUARD: f64 = 3.0;

/// A transient is over once no start within this time shows it (s): about a servo mode's period.
const STOP_WINDOW_S: f64 = 0.1;

/// The decay times tested (s): servo modes from the stiffest and lightest joint to the softest.
const TAU_S: [f64; 7] = [0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2];

/// A decay time is tested only on series at least this many times longer.
const TAU_SPAN: f64 = 6.0;

/// Plateaus of fewer tracker samples are used as they are.
const MIN_SAMPLES: usize = 16;

/// The noise floor of the test, relative to the largest displacement of the posture: noise-free
/// data are tested against it, so that rounding does not count as a transient.
const FLOOR_RELATIVE: f64 = 3e-4;

/// The noise floor in absolute terms (m).
const FLOOR_M: f64 = 1e-9;

/// How one hold or zero plateau settled.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Settling {
    /// From the plateau's start (a hold's first sample at 97 % of its force, a zero window's first
    /// sample) to its first sample used (s).
    pub after_s: f64,
    /// The standard deviation a transient left after that may add to the plateau's mean, per base
    /// axis (m); zero for a plateau used whole.
    pub drift_m: Vector3<f64>,
    /// Whether the transient ended within the plateau's first half.
    pub settled: bool,
}

impl Settling {
    /// A plateau used from row `start` without a test, its plateau begun at row `from`.
    pub(super) fn untested(a: &Aligned, from: usize, start: usize) -> Self {
        Self {
            after_s: seconds(a, from, start),
            drift_m: Vector3::zeros(),
            settled: true,
        }
    }
}

/// How a load's hold and the zero plateaus around it settled.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PlateauSettling {
    /// The hold.
    pub hold: Settling,
    /// The zero plateau before the load.
    pub zero_before: Settling,
    /// The zero plateau after it (default without one).
    pub zero_after: Settling,
}

/// One load of a posture as settling sees it: its hold and the zero plateaus around it.
pub(super) struct Load {
    pub(super) hold: Span,
    pub(super) zero_before: Span,
    pub(super) zero_after: Option<Span>,
}

/// The settling test of one posture: its aligned samples, the rough secant compliance of each load and
/// of the posture, and the noise of the residual series.
pub(super) struct Settler<'a> {
    a: &'a Aligned,
    /// Per load, a compliance that gives that load's own mean displacement (base frame, m/N).
    load_c: Vec<Matrix3<f64>>,
    /// The posture's least-squares secant compliance over its loads.
    c: Matrix3<f64>,
    /// Per base axis: AR(1) coefficient and stationary variance (floored).
    noise: Option<[(f64, f64); 3]>,
}

/// A residual series: each distinct tracker sample's first wrench row and residual (m, base frame).
struct Series {
    rows: Vec<usize>,
    values: Vec<[f64; 3]>,
}

/// The mean position and force over the wrench rows of `span`.
fn means(a: &Aligned, span: Span) -> (Vector3<f64>, Vector3<f64>) {
    let n = span.len().max(1) as f64;
    let x: Vector3<f64> = a.position_m[span.start..span.end].iter().sum();
    let f: Vector3<f64> = a.force_n[span.start..span.end].iter().sum();
    (x / n, f / n)
}

impl<'a> Settler<'a> {
    /// The test for the posture of `loads` on the samples `a`, its noise estimated on the second halves
    /// of `spans` (every hold and zero plateau of the posture, as candidates).
    pub(super) fn new(a: &'a Aligned, loads: &[Load], spans: &[Span]) -> Self {
        let steps: Vec<(Vector3<f64>, Vector3<f64>)> = loads
            .iter()
            .map(|l| {
                let (x, f) = means(a, l.hold);
                let (x0, f0) = means(a, l.zero_before);
                let (x0, f0) = match l.zero_after {
                    Some(after) => {
                        let (x1, f1) = means(a, after);
                        ((x0 + x1) / 2.0, (f0 + f1) / 2.0)
                    }
                    None => (x0, f0),
                };
                (x - x0, f - f0)
            })
            .collect();
        let mut xf = Matrix3::zeros();
        let mut ff = Matrix3::zeros();
        for (dx, df) in &steps {
            xf += dx * df.transpose();
            ff += df * df.transpose();
        }
        // Directions pushed with less than a tenth of the largest load are not loaded.
        let largest = ff.symmetric_eigenvalues().max().max(0.0);
        let c = ff
            .svd(true, true)
            .pseudo_inverse(1e-2 * largest + f64::MIN_POSITIVE)
            .map_or_else(|_| Matrix3::zeros(), |inverse| xf * inverse);
        // Each load's own secant along its force: C plus the rank-one correction that gives its mean.
        let load_c = steps
            .iter()
            .map(|(dx, df)| {
                let norm2 = df.norm_squared();
                if norm2 > 0.0 {
                    c + (dx - c * df) * df.transpose() / norm2
                } else {
                    c
                }
            })
            .collect();
        let largest_m = steps.iter().map(|(dx, _)| dx.amax()).fold(0.0, f64::max);
        let mut settler = Self {
            a,
            load_c,
            c,
            noise: None,
        };
        let halves: Vec<Vec<f64>> = spans
            .iter()
            .map(|&s| {
                let series = settler.residual(s, None);
                let half = series.values.len() / 2;
                series.values[half..].iter().flatten().copied().collect()
            })
            .collect();
        let floor = (FLOOR_RELATIVE * largest_m).max(FLOOR_M);
        settler.noise = NoiseModel::estimate(&halves, 3).map(|model| {
            std::array::from_fn(|axis| {
                let phi = model.phi[axis].clamp(0.0, 0.99);
                (phi, model.variance[axis].max(floor * floor))
            })
        });
        settler
    }

    /// The residual series of `span`: the position less the compliance of load `load` (the posture's
    /// without one) times the force.
    fn residual(&self, span: Span, load: Option<usize>) -> Series {
        let a = self.a;
        let c = load.and_then(|k| self.load_c.get(k)).unwrap_or(&self.c);
        let mut series = Series {
            rows: Vec::new(),
            values: Vec::new(),
        };
        let mut i = span.start;
        while i < span.end {
            let stamp = a.tracker_t_ns[i];
            let mut j = i;
            while j < span.end && a.tracker_t_ns[j] == stamp {
                j += 1;
            }
            let r = a.position_m[i] - c * force_at(a, stamp);
            series.rows.push(i);
            series.values.push([r[0], r[1], r[2]]);
            i = j;
        }
        series
    }

    /// Settles `span` (a hold of load `load`, or a zero plateau) whose plateau began at row `from`:
    /// the test runs from the span's start and moves it later only; a hold's end, where the unloading
    /// ramp has begun and the servo lags it again, is tested the same way backwards from its last
    /// sample and moved earlier only. Returns the span used.
    pub(super) fn settle(&self, span: Span, from: usize, load: Option<usize>) -> (Span, Settling) {
        let whole = Settling::untested(self.a, from, span.start);
        let Some(noise) = &self.noise else {
            return (span, whole);
        };
        let series = self.residual(span, load);
        let n = series.values.len();
        if n < MIN_SAMPLES {
            return (span, whole);
        }
        let dt_s = seconds(self.a, series.rows[0], series.rows[n - 1]) / (n - 1) as f64;
        let head = cut(&series.values, noise, dt_s);
        let start = head.map_or(0, |c| c.samples);
        // The servo that lags the unloading ramp's start lagged the loading ramp's end the more (its
        // lag had built over the whole ramp): a hold's end is tested only where its start showed a
        // transient. Friction sticking at the unloading ramp's start is a play in force, not a decay
        // in time, and stays out of it.
        let tail = match (load, head) {
            (Some(_), Some(_)) => {
                let reversed: Vec<[f64; 3]> = series.values[start..].iter().rev().copied().collect();
                cut(&reversed, noise, dt_s)
            }
            _ => None,
        };
        if head.is_none() {
            return (span, whole);
        }
        let end = tail.map_or(span.end, |c| series.rows[n - c.samples]);
        let row = series.rows[start];
        let drift = |c: Option<Cut>| c.map_or(Vector3::zeros(), |c| c.drift_m);
        let (d0, d1) = (drift(head), drift(tail));
        (
            Span { start: row, end },
            Settling {
                after_s: seconds(self.a, from, row),
                // The two ends' transients are independent bounds: their variances add.
                drift_m: Vector3::from_fn(|axis, _| d0[axis].hypot(d1[axis])),
                settled: head.is_none_or(|c| c.settled) && tail.is_none_or(|c| c.settled),
            },
        )
    }
}

/// Where a transient at the start of a series ends ([`cut`]).
#[derive(Debug, Clone, Copy)]
struct Cut {
    /// Samples dropped from the start.
    samples: usize,
    /// Whether it ended within the first half.
    settled: bool,
    /// The bound of what is left of it on the mean of the rest, per axis (m, a standard deviation).
    drift_m: Vector3<f64>,
}

/// The transient at the start of `values` (tracker samples `dt_s` apart, residuals per base axis) under
/// `noise` (per axis: AR(1) coefficient, stationary variance), if the test finds one (see the module).
fn cut(values: &[[f64; 3]], noise: &[(f64, f64); 3], dt_s: f64) -> Option<Cut> {
    let n = values.len();
    if n < MIN_SAMPLES {
        return None;
    }
    let last_start = n / 2;
    let taus: Vec<f64> = TAU_S
        .iter()
        .map(|t| t / dt_s.max(f64::MIN_POSITIVE))
        .filter(|&t| t.is_finite() && t * TAU_SPAN <= (n - last_start) as f64)
        .collect();
    if taus.is_empty() {
        return None;
    }
    let columns: [Vec<f64>; 3] = std::array::from_fn(|axis| values.iter().map(|v| v[axis]).collect());
    let fits_to = |last: usize| -> Vec<Vec<Vec<DecayFit>>> {
        columns
            .iter()
            .zip(noise)
            .map(|(y, &(phi, variance))| {
                taus.iter()
                    .map(|&tau| decay_fits(y, phi, variance, tau, last))
                    .collect()
            })
            .collect()
    };
    // Most plateaus have no transient: their first start alone is fitted.
    let first = fits_to(0);
    let detected = first.iter().flatten().any(|fits| fits[0].z() >= Z_DETECT);
    if !detected {
        return None;
    }
    let fits = fits_to(last_start);
    // The largest statistic at start s, and the decay time of it.
    let strongest = |s: usize| -> (f64, usize) {
        let mut best = (0.0, 0);
        for axis in &fits {
            for (k, tau) in axis.iter().enumerate() {
                let z = tau[s].z();
                if z > best.0 {
                    best = (z, k);
                }
            }
        }
        best
    };
    // Over once no start within the next STOP_WINDOW_S shows it: an oscillation's phase can hide it
    // from one start, not from a period of them.
    let window = (STOP_WINDOW_S / dt_s).ceil().max(1.0) as usize;
    let mut quiet = vec![0usize; last_start + 2];
    for s in (0..=last_start).rev() {
        quiet[s] = if strongest(s).0 < Z_STOP {
            quiet[s + 1] + 1
        } else {
            0
        };
    }
    let cut = match (1..=last_start).find(|&s| quiet[s] > window.min(last_start - s)) {
        Some(end) => {
            let k = strongest(end - 1).1;
            let start = (end + (GUARD * taus[k]).ceil() as usize).min(last_start);
            // The largest transient the test lets pass at `end`, decayed to `start`, as it biases the
            // mean from there.
            let decay = (-((start - end) as f64) / taus[k]).exp();
            Cut {
                samples: start,
                settled: true,
                drift_m: Vector3::from_fn(|axis, _| {
                    Z_STOP * fits[axis][k][end].stderr * decay * fits[axis][k][start].mean_decay
                }),
            }
        }
        None => {
            // Still moving at its middle: what the fit there says is left, with its uncertainty.
            let k = strongest(last_start).1;
            Cut {
                samples: last_start,
                settled: false,
                drift_m: Vector3::from_fn(|axis, _| {
                    let fit = &fits[axis][k][last_start];
                    (fit.amplitude.abs() + Z_STOP * fit.stderr) * fit.mean_decay
                }),
            }
        }
    };
    Some(cut)
}

/// The force at stamp `t_ns`, interpolated between the wrench samples either side: the mean of those
/// matched to a tracker sample would lag or lead it at a ramp's ends.
fn force_at(a: &Aligned, t_ns: i64) -> Vector3<f64> {
    let after = a.t_ns.partition_point(|&t| t < t_ns);
    match (after.checked_sub(1), a.t_ns.get(after)) {
        (_, Some(&t)) if t == t_ns => a.force_n[after],
        (Some(before), Some(&t)) => {
            let t0 = a.t_ns[before];
            let w = (t_ns - t0) as f64 / (t - t0).max(1) as f64;
            a.force_n[before] * (1.0 - w) + a.force_n[after] * w
        }
        (Some(before), None) => a.force_n[before],
        (None, _) => a.force_n.get(after).copied().unwrap_or_default(),
    }
}

/// Seconds from row `from` to row `to` of the aligned samples.
fn seconds(a: &Aligned, from: usize, to: usize) -> f64 {
    match (a.t_ns.get(from), a.t_ns.get(to)) {
        (Some(&f), Some(&t)) => t.saturating_sub(f) as f64 * 1e-9,
        _ => 0.0,
    }
}

/// The decay term of the fit from one start: its amplitude and standard error (m), and the mean of
/// `exp(−k/τ)` over the samples from that start (what an amplitude biases the mean by, per metre).
#[derive(Debug, Clone, Copy)]
struct DecayFit {
    amplitude: f64,
    stderr: f64,
    mean_decay: f64,
}

impl DecayFit {
    fn z(&self) -> f64 {
        if self.stderr > 0.0 {
            (self.amplitude / self.stderr).abs()
        } else {
            0.0
        }
    }
}

/// The fits of `a + b·k/n + A·λᵏ` (λ = exp(−1/τ), k counted from the start) to `y` from every start
/// s = 0 … `last_start`, by generalised least squares under AR(1) noise of coefficient `phi` and
/// stationary variance `variance`: the Prais–Winsten transform (the first sample scaled by √(1−φ²),
/// each later one less φ times the one before) makes the noise white, and the sums the fits need are
/// taken from the end backwards, so all starts cost one pass.
fn decay_fits(y: &[f64], phi: f64, variance: f64, tau: f64, last_start: usize) -> Vec<DecayFit> {
    let n = y.len();
    let centre = y.iter().sum::<f64>() / n as f64;
    let y: Vec<f64> = y.iter().map(|v| v - centre).collect();
    let c2 = 1.0 - phi * phi;
    let innovation = variance * c2;
    let lambda = (-1.0 / tau).exp();
    let nf = n as f64;
    // w_t = y_t − φ y_{t−1}, and from the end backwards, over t > s: Σ w_t, Σ t·w_t, Σ λ^{t−s−1} w_t.
    let mut out = vec![
        DecayFit {
            amplitude: 0.0,
            stderr: 0.0,
            mean_decay: 0.0,
        };
        last_start + 1
    ];
    let (mut w_sum, mut tw_sum, mut e_sum) = (0.0, 0.0, 0.0);
    for s in (0..n.saturating_sub(1)).rev() {
        let w = y[s + 1] - phi * y[s];
        w_sum += w;
        tw_sum += (s + 1) as f64 * w;
        e_sum = w + lambda * e_sum;
        if s > last_start {
            continue;
        }
        // The m = L − 1 transformed samples after the first, k = 1 … m.
        let m = (n - s - 1) as f64;
        let k1 = m * (m + 1.0) / 2.0;
        let k2 = m * (m + 1.0) * (2.0 * m + 1.0) / 6.0;
        let lm = lambda.powf(m);
        let e1 = (1.0 - lm) / (1.0 - lambda);
        let e2 = (1.0 - lm * lm) / (1.0 - lambda * lambda);
        let ek = (1.0 - (m + 1.0) * lm + m * lm * lambda) / (1.0 - lambda).powi(2);
        let (one, drop) = (1.0 - phi, lambda - phi);
        // Regressors after the first sample: 1 − φ; ((1 − φ)k + φ)/n; λ^{k−1}(λ − φ). The first
        // sample's: √(1−φ²) (1, 0, 1).
        let g11 = c2 + one * one * m;
        let g12 = one * (one * k1 + phi * m) / nf;
        let g22 = (one * one * k2 + 2.0 * phi * one * k1 + phi * phi * m) / (nf * nf);
        let g13 = c2 + one * drop * e1;
        let g23 = drop * (one * ek + phi * e1) / nf;
        let g33 = c2 + drop * drop * e2;
        let gram = Matrix3::new(g11, g12, g13, g12, g22, g23, g13, g23, g33);
        let k_w = tw_sum - s as f64 * w_sum;
        let b = Vector3::new(
            c2 * y[s] + one * w_sum,
            (one * k_w + phi * w_sum) / nf,
            c2 * y[s] + drop * e_sum,
        );
        let length = (n - s) as f64;
        let mean_decay = (1.0 - lambda.powf(length)) / ((1.0 - lambda) * length);
        out[s] = match gram.try_inverse() {
            Some(inverse) => DecayFit {
                amplitude: (inverse * b)[2],
                stderr: (innovation * inverse[(2, 2)]).max(0.0).sqrt(),
                mean_decay,
            },
            None => DecayFit {
                amplitude: 0.0,
                stderr: 0.0,
                mean_decay,
            },
        };
    }
    out
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    use super::*;

    /// The fit from each start, by building the transformed regressors and solving the normal
    /// equations directly.
    fn direct(y: &[f64], phi: f64, variance: f64, tau: f64, s: usize) -> (f64, f64) {
        let n = y.len();
        let lambda = (-1.0 / tau).exp();
        let c = (1.0 - phi * phi).sqrt();
        let x = |k: usize| Vector3::new(1.0, k as f64 / n as f64, lambda.powi(k as i32));
        let mut gram = Matrix3::zeros();
        let mut b = Vector3::zeros();
        for k in 0..n - s {
            let (row, value) = if k == 0 {
                (x(0) * c, y[s] * c)
            } else {
                (x(k) - x(k - 1) * phi, y[s + k] - phi * y[s + k - 1])
            };
            gram += row * row.transpose();
            b += row * value;
        }
        let inverse = gram.try_inverse().unwrap();
        (
            (inverse * b)[2],
            (variance * (1.0 - phi * phi) * inverse[(2, 2)]).sqrt(),
        )
    }

    /// One load at 1 kHz: a zero plateau of 1 s, then 2 s of 40 N along x, the displacement C·F plus
    /// `transient(t)` (m, t in s from the hold's start), with white tracker noise of 1 µm.
    fn one_load(transient: impl Fn(f64) -> f64) -> (Aligned, Span, Span) {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let noise = Normal::new(0.0, 1e-6).unwrap();
        let (zero, hold) = (1000usize, 2000usize);
        let t_ns: Vec<i64> = (0..(zero + hold) as i64).map(|k| k * 1_000_000).collect();
        let force_n: Vec<Vector3<f64>> = (0..zero + hold)
            .map(|k| Vector3::new(if k < zero { 0.0 } else { 40.0 }, 0.0, 0.0))
            .collect();
        let position_m = (0..zero + hold)
            .map(|k| {
                let static_m = 2.5e-8 * force_n[k][0];
                let t = (k as f64 - zero as f64) * 1e-3;
                let moving = if k < zero { 0.0 } else { transient(t) };
                let x = Vector3::new(0.5 + static_m + moving, 0.1, 0.2);
                x + Vector3::from_fn(|_, _| noise.sample(&mut rng))
            })
            .collect();
        let a = Aligned {
            tracker_t_ns: t_ns.clone(),
            t_ns,
            force_n,
            position_m,
            q_rad: Vec::new(),
        };
        (
            a,
            Span { start: 0, end: zero },
            Span {
                start: zero,
                end: zero + hold,
            },
        )
    }

    /// The hold's settling, the noise estimated on the zero plateau only: a hold still moving in its
    /// second half would pass its motion off as noise.
    fn settled(transient: impl Fn(f64) -> f64) -> Settling {
        let (a, zero, hold) = one_load(transient);
        let load = Load {
            hold,
            zero_before: zero,
            zero_after: None,
        };
        let settler = Settler::new(&a, &[load], &[zero]);
        let (span, settling) = settler.settle(hold, hold.start, Some(0));
        assert!(((span.start - hold.start) as f64 * 1e-3 - settling.after_s).abs() < 1e-9);
        // The end moves only for a transient there.
        assert!(span.end == hold.end || !settling.settled, "{span:?}");
        settling
    }

    #[test]
    fn a_transient_is_dropped_with_its_guard_and_a_plateau_without_one_is_kept_whole() {
        // None: used whole, nothing added to its variance.
        let none = settled(|_| 0.0);
        assert_eq!(
            (none.after_s, none.drift_m, none.settled),
            (0.0, Vector3::zeros(), true)
        );
        // 50 µm decaying in 40 ms.
        let decay = settled(|t| 5e-5 * (-t / 0.04).exp());
        assert!(
            decay.settled && decay.after_s > 0.15 && decay.after_s < 0.6,
            "{decay:?}"
        );
        assert!(decay.drift_m[0] > 0.0 && decay.drift_m[0] < 1e-7, "{decay:?}");
        // Under-damped: 50 µm at 8 Hz decaying in 60 ms; no phase of it stops the test early.
        let ringing = settled(|t| 5e-5 * (-t / 0.06).exp() * (50.0 * t).cos());
        assert!(ringing.settled && ringing.after_s > 0.2, "{ringing:?}");
    }

    #[test]
    fn a_hold_still_moving_at_its_middle_is_used_from_there_and_says_so() {
        // 0.1 mm creeping away with a time constant of 0.5 s: still 13 µm at the hold's middle.
        let creep = settled(|t| 1e-4 * (-t / 0.5).exp());
        assert!(!creep.settled, "{creep:?}");
        assert!((creep.after_s - 1.0).abs() < 2e-3, "{creep:?}");
        assert!(creep.drift_m[0] > 1e-7, "{creep:?}");
    }

    #[test]
    fn the_backward_sums_give_the_direct_fit_from_every_start() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let normal = Normal::new(0.0, 1e-6).unwrap();
        let y: Vec<f64> = (0..120)
            .map(|k| 0.3 + 4e-5 * (-(k as f64) / 6.0).exp() + 1e-8 * k as f64 + normal.sample(&mut rng))
            .collect();
        for (phi, tau) in [(0.0, 6.0), (0.9, 2.5), (0.95, 12.0)] {
            let fits = decay_fits(&y, phi, 1e-12, tau, 60);
            for s in [0, 1, 17, 60] {
                let (amplitude, stderr) = direct(&y, phi, 1e-12, tau, s);
                let off = (fits[s].amplitude - amplitude).abs();
                assert!(
                    off < 1e-6 * stderr,
                    "φ {phi} s {s}: {} vs {amplitude}",
                    fits[s].amplitude
                );
                assert!((fits[s].stderr / stderr - 1.0).abs() < 1e-6, "φ {phi} s {s}");
            }
        }
    }
}
