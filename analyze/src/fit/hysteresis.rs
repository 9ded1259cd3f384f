//! Hysteresis of a load from its ramps, and what causes it: joint friction (a play on each joint's deflection) and backlash
//! make the loading ramp lag the elastic line and the unloading ramp lead it by the same amount once the
//! joints slide, so the two ramps run parallel, a loop width apart, and their mid-line is the elastic
//! response. The middle half of the load is used: near zero and near the hold the joints stick.

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

use super::TaskAxes;
use super::noise::{NoiseModel, variance_factor};
use crate::segment::{Aligned, Span};
use nullstiff_schemas::results::HysteresisCause;

/// The shares of the load over which the loading and the unloading ramp are compared: the later half
/// of each. A joint sticks at the start of a ramp until its frictionless deflection has moved by up
/// to twice its play, which for a joint carrying little of the load is much of the ramp; late in the
/// ramp every joint that will slide has.
const LOADING: (f64, f64) = (0.45, 0.95);
const UNLOADING: (f64, f64) = (0.05, 0.55);

/// Fewest samples of each ramp inside the middle of the load.
const MIN_SAMPLES: usize = 5;

/// The distinct tracker samples of a span, each with the mean force of the wrench samples matched to
/// it (m and N, task coordinates), m values each, one sample after another: a posture has millions.
pub(super) struct TrackerSamples {
    m: usize,
    x_m: Vec<f64>,
    f_n: Vec<f64>,
}

impl TrackerSamples {
    pub(super) fn len(&self) -> usize {
        self.x_m.len() / self.m.max(1)
    }

    /// Each sample's position and force.
    pub(super) fn iter(&self) -> impl Iterator<Item = (&[f64], &[f64])> {
        let m = self.m.max(1);
        self.x_m.chunks_exact(m).zip(self.f_n.chunks_exact(m))
    }

    /// Each sample's position less `c` (m × m) times its force, m values a sample, one sample after
    /// another. C f is summed as nalgebra's product sums it: the first column's term, then each next
    /// one's added to it.
    pub(super) fn residuals(&self, c: &DMatrix<f64>) -> Vec<f64> {
        match self.m {
            1 => self.residuals_of::<1>(c),
            2 => self.residuals_of::<2>(c),
            3 => self.residuals_of::<3>(c),
            _ => Vec::new(),
        }
    }

    /// [`TrackerSamples::residuals`] of a task of `M` axes: `M` a constant, so that C and the sums
    /// stay in registers.
    fn residuals_of<const M: usize>(&self, c: &DMatrix<f64>) -> Vec<f64> {
        let c: [[f64; M]; M] = std::array::from_fn(|i| std::array::from_fn(|j| c[(i, j)]));
        let (x_m, f_n) = (self.x_m.as_chunks::<M>().0, self.f_n.as_chunks::<M>().0);
        let mut out = Vec::with_capacity(x_m.len() * M);
        for (x, f) in x_m.iter().zip(f_n) {
            for (x, c) in x.iter().zip(&c) {
                let mut cf = c[0] * f[0];
                for (c, f) in c.iter().zip(f).skip(1) {
                    cf += c * f;
                }
                out.push(x - cf);
            }
        }
        out
    }
}

/// The [`TrackerSamples`] of `span`.
pub(super) fn tracker_samples(a: &Aligned, span: Span, axes: TaskAxes<'_>) -> TrackerSamples {
    match axes.dim() {
        1 => tracker_samples_of::<1>(a, span, axes),
        2 => tracker_samples_of::<2>(a, span, axes),
        3 => tracker_samples_of::<3>(a, span, axes),
        m => TrackerSamples {
            m,
            x_m: Vec::new(),
            f_n: Vec::new(),
        },
    }
}

/// [`tracker_samples`] of a task of `M` axes: `M` a constant, so that the sums stay in registers.
fn tracker_samples_of<const M: usize>(a: &Aligned, span: Span, axes: TaskAxes<'_>) -> TrackerSamples {
    let axes: [usize; M] = std::array::from_fn(|c| axes.0[c]);
    let end = span.end.min(a.t_ns.len());
    let start = span.start.min(end);
    // Consecutive wrench samples matched to one tracker stamp are that tracker sample.
    let stamps = &a.tracker_t_ns[start..end];
    let runs = || stamps.chunk_by(|x, y| x == y);
    // Counted as the stamps that differ from the one before, a compare the compiler vectorises,
    // where counting the runs walked them one by one.
    let samples = usize::from(!stamps.is_empty()) + stamps.windows(2).filter(|w| w[0] != w[1]).count();
    let mut out = TrackerSamples {
        m: M,
        x_m: Vec::with_capacity(samples * M),
        f_n: Vec::with_capacity(samples * M),
    };
    let mut i = start;
    for run in runs() {
        let mut f = [0.0; M];
        for force in &a.force_n[i..i + run.len()] {
            for (f, &c) in f.iter_mut().zip(&axes) {
                *f += force[c];
            }
        }
        let n = run.len() as f64;
        out.f_n.extend(f.iter().map(|v| v / n));
        out.x_m.extend(axes.iter().map(|&c| a.position_m[i][c]));
        i += run.len();
    }
    out
}

/// Standard errors beyond which a loop or a set is taken as there.
const SIGNIFICANT_SE: f64 = 3.0;

/// The share of the hold's displacement below which a loop or a set is taken as none at all, so that
/// noise-free data (standard errors of zero) do not call rounding a loop.
const NEGLIGIBLE_FRACTION: f64 = 1e-3;

/// A play (friction or backlash) of radius ρ traces a loop 2ρ wide and leaves a set of ρ: half its
/// width. A set below this share of the loop is not a play's.
const PLAY_SET_SHARE: f64 = 0.2;

/// A loop whose set is surely below this share of its width has closed, whether or not the noise
/// can see the set: what is left is a slow mode's last settling, a quarter of the smallest set a play
/// would leave.
const CLOSED_SET_SHARE: f64 = 0.05;

/// The cause of a load's hysteresis its loop and set support. A play leaves a set of half its loop
/// after unloading; a rate-dependent loop (damping, a servo still catching up with the ramp) closes
/// once the arm has settled. Where the set's interval admits both, or there is no zero plateau after
/// the load to measure it on, the data cannot tell them apart.
pub(super) fn cause_of(
    set_m: Option<(f64, f64)>,
    loop_width_m: f64,
    loop_width_stderr_m: f64,
    hold_m: f64,
) -> HysteresisCause {
    let floor = NEGLIGIBLE_FRACTION * hold_m;
    let width = loop_width_m.abs();
    if width <= (SIGNIFICANT_SE * loop_width_stderr_m).max(floor) {
        return HysteresisCause::NoLoop;
    }
    let Some((set, set_se)) = set_m else {
        return HysteresisCause::Undecided;
    };
    let play_set = PLAY_SET_SHARE * width;
    let set_is_there = set.abs() > (SIGNIFICANT_SE * set_se).max(floor);
    // A play lags both ways: the unloading ramp runs above the loading one, and the joint stays
    // deflected the way the load pushed it. A loop or set of the other sign (a tracker that leads the
    // force, a drift) is no play.
    if set_is_there && set >= play_set && loop_width_m > 0.0 {
        HysteresisCause::FrictionOrBacklash
    } else if set.abs() + 2.0 * set_se < play_set
        && (!set_is_there || set.abs() + 2.0 * set_se < CLOSED_SET_SHARE * width)
    {
        HysteresisCause::RateDependent
    } else {
        HysteresisCause::Undecided
    }
}

/// The loop of one load as measured on its ramps.
pub(super) struct RampLoop {
    /// Unit vector of the load's force.
    pub unit: DVector<f64>,
    /// Unit vector of the hold's displacement.
    pub direction: DVector<f64>,
    /// Gap between the unloading and the loading ramp at equal force, along `direction` (m).
    pub loop_width_m: f64,
    /// Variance of `loop_width_m` (m²).
    pub loop_width_variance: f64,
    /// Slope of the mid-line, displacement per newton along `unit` (m/N): C·unit.
    pub slope: DVector<f64>,
    /// Variance of each slope component (m²/N²).
    pub slope_variance: DVector<f64>,
}

impl RampLoop {
    /// Fits y = a + b s + c h over both ramps' samples in the middle of the load, where s is the force
    /// along the load above the zero plateau before it, y the displacement from that plateau, and
    /// h = ±½ on the unloading and loading ramp: b is the mid-line's slope, c the loop's width.
    /// Both ramps are referred to the plateau before the load, so the set left after it shows in the
    /// loop and not in the slope. `None` when the ramps are too short or too fast to say.
    pub(super) fn measure(
        up: &TrackerSamples,
        down: &TrackerSamples,
        x_before_m: &DVector<f64>,
        f_before_n: &DVector<f64>,
        load: &nullstiff_schemas::results::LoadPoint,
        noise: Option<&NoiseModel>,
    ) -> Option<Self> {
        let magnitude = load.force_n.norm();
        let hold_m = load.displacement_m.norm();
        if magnitude <= 0.0 || hold_m <= 0.0 {
            return None;
        }
        let unit = &load.force_n / magnitude;
        let direction = &load.displacement_m / hold_m;

        let mut rows: Vec<(f64, f64, DVector<f64>)> = Vec::new();
        let mut counts = [0usize; 2];
        let mut df = DVector::zeros(unit.len());
        for (branch, ramp, h, (lo, hi)) in [(0, up, -0.5, LOADING), (1, down, 0.5, UNLOADING)] {
            let (lo, hi) = (lo * magnitude, hi * magnitude);
            for (x, f) in ramp.iter() {
                for (d, (f, before)) in df.iter_mut().zip(f.iter().zip(f_before_n.iter())) {
                    *d = f - before;
                }
                let s = df.dot(&unit);
                if (lo..=hi).contains(&s) {
                    rows.push((s, h, DVector::from_fn(x.len(), |c, _| x[c] - x_before_m[c])));
                    counts[branch] += 1;
                }
            }
        }
        if counts.iter().any(|&c| c < MIN_SAMPLES) {
            return None;
        }
        let mut xtx = Matrix3::<f64>::zeros();
        for (s, h, _) in &rows {
            let r = Vector3::new(1.0, *s, *h);
            xtx += r * r.transpose();
        }
        let inv = xtx.try_inverse()?;
        let m = unit.len();
        let mut slope = DVector::zeros(m);
        let mut slope_variance = DVector::zeros(m);
        let mut gap = DVector::zeros(m);
        let mut gap_variance = DVector::zeros(m);
        let n = rows.len();
        for axis in 0..m {
            let mut xty = Vector3::zeros();
            for (s, h, y) in &rows {
                xty += Vector3::new(1.0, *s, *h) * y[axis];
            }
            let beta = inv * xty;
            let rss: f64 = rows
                .iter()
                .map(|(s, h, y)| (y[axis] - beta[0] - beta[1] * s - beta[2] * h).powi(2))
                .sum();
            // Correlated noise carries fewer independent samples than the ramps have.
            let factor = noise.map_or(1.0, |model| variance_factor(n / 2, model.phi[axis]));
            slope[axis] = beta[1];
            gap[axis] = beta[2];
            // At least the noise the plateaus show: a ramp whose lines fit better than the sensor's noise
            // would otherwise outweigh the others by chance.
            let residual_variance = (rss / (n.saturating_sub(3).max(1)) as f64)
                .max(noise.map_or(0.0, |model| model.variance[axis]))
                * factor;
            slope_variance[axis] = residual_variance * inv[(1, 1)];
            gap_variance[axis] = residual_variance * inv[(2, 2)];
        }
        Some(Self {
            loop_width_m: gap.dot(&direction),
            // The axes' noise is taken as independent here: the width is a check, not an estimate.
            loop_width_variance: gap_variance.dot(&direction.component_mul(&direction)),
            unit,
            direction,
            slope,
            slope_variance,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_set_of_half_the_loop_is_a_play_and_a_closed_loop_is_rate_dependent() {
        let hold = 1e-3;
        // A play of 20 µm: a loop of 40 µm, a set of 20 µm, noise of 1 µm.
        assert_eq!(
            cause_of(Some((20e-6, 1e-6)), 40e-6, 2e-6, hold),
            HysteresisCause::FrictionOrBacklash
        );
        // The same loop closing after unloading.
        assert_eq!(
            cause_of(Some((0.5e-6, 1e-6)), 40e-6, 2e-6, hold),
            HysteresisCause::RateDependent
        );
        // A set within noise, whose interval still reaches a play's.
        assert_eq!(
            cause_of(Some((2e-6, 4e-6)), 40e-6, 2e-6, hold),
            HysteresisCause::Undecided
        );
        // A loop and a set of the wrong sign for a play: a tracker that leads the force, a drift.
        assert_eq!(
            cause_of(Some((-1.8e-6, 0.5e-6)), -5e-6, 1.5e-6, hold),
            HysteresisCause::Undecided
        );
        assert_eq!(
            cause_of(Some((-20e-6, 1e-6)), 40e-6, 2e-6, hold),
            HysteresisCause::Undecided
        );
        // A set above noise, below a play's but a tenth of the loop: a residue of either.
        assert_eq!(
            cause_of(Some((4e-6, 1e-6)), 40e-6, 2e-6, hold),
            HysteresisCause::Undecided
        );
        // A set above noise but surely under 5 % of the loop: the loop has closed.
        assert_eq!(
            cause_of(Some((1.6e-6, 0.5e-6)), 100e-6, 2e-6, hold),
            HysteresisCause::RateDependent
        );
        assert_eq!(cause_of(None, 40e-6, 2e-6, hold), HysteresisCause::Undecided);
        // A loop within its noise.
        assert_eq!(
            cause_of(Some((20e-6, 1e-6)), 5e-6, 2e-6, hold),
            HysteresisCause::NoLoop
        );
        // Noise-free data: rounding is no loop, an exact play is one.
        assert_eq!(
            cause_of(Some((0.0, 0.0)), 1e-12, 0.0, hold),
            HysteresisCause::NoLoop
        );
        assert_eq!(
            cause_of(Some((20e-6, 0.0)), 40e-6, 0.0, hold),
            HysteresisCause::FrictionOrBacklash
        );
    }
}
