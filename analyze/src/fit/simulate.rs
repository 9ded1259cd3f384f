//! In-memory postures for the fit's calibration tests: a linear compliance under a load protocol, with
//! the noise a real rig has (AR(1) tracker and F/T noise), sampled as a rig samples it (F/T at 1 kHz,
//! tracker at 250 Hz) and segmented as the schedule says. No MCAP, so hundreds of postures stay fast.

use nalgebra::{DMatrix, DVector, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::segment::{Aligned, Plateau, PostureSegment, Span};

/// Wrench samples per tracker sample (1 kHz against 250 Hz).
pub(crate) const WRENCH_PER_TRACKER: usize = 4;

/// The noise of one simulated rig.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Noise {
    /// Tracker noise, stationary standard deviation per axis (m).
    pub(crate) tracker_sd_m: f64,
    /// Force noise, stationary standard deviation per axis (N).
    pub(crate) force_sd_n: f64,
    /// AR(1) coefficient per tracker sample (4 ms); the F/T noise has the same correlation time.
    pub(crate) phi: f64,
    /// Play on each task axis's displacement (m), a stand-in for joint friction: the displacement stays
    /// within this distance of the elastic one and moves only when pushed to the edge.
    pub(crate) play_m: f64,
}

impl Noise {
    /// The default rig's noise (5 µm tracker, 0.05 N F/T) with AR(1) coefficient `phi` and a play.
    pub(crate) fn rig(phi: f64, play_m: f64) -> Self {
        Self {
            tracker_sd_m: 5e-6,
            force_sd_n: 0.05,
            phi,
            play_m,
        }
    }
}

/// The schedule of one posture, in tracker samples.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Schedule {
    /// Zero plateau.
    pub(crate) zero: usize,
    /// Each ramp.
    pub(crate) ramp: usize,
    /// Each hold.
    pub(crate) hold: usize,
}

impl Default for Schedule {
    /// The default trial: 1 s zero plateaus, 0.5 s ramps, 2 s holds at 250 Hz.
    fn default() -> Self {
        Self {
            zero: 250,
            ramp: 125,
            hold: 500,
        }
    }
}

/// A stationary AR(1) sequence with standard deviation `sd`, coefficient `phi` per sample.
struct Ar1 {
    value: f64,
    phi: f64,
    innovation: Normal<f64>,
}

impl Ar1 {
    fn new(rng: &mut ChaCha8Rng, phi: f64, sd: f64) -> Self {
        let unit = Normal::new(0.0, 1.0).unwrap_or_else(|_| unreachable!());
        Self {
            value: unit.sample(rng) * sd,
            phi,
            innovation: Normal::new(0.0, sd * (1.0 - phi * phi).sqrt()).unwrap_or(unit),
        }
    }

    fn next(&mut self, rng: &mut ChaCha8Rng) -> f64 {
        self.value = self.phi * self.value + self.innovation.sample(rng);
        self.value
    }
}

/// One posture: displacement C·F (m) of the applied loads (N, base frame, x y z), measured with noise.
/// Returns the aligned samples and the segment with the holds, windows and settled zero plateaus.
pub(crate) fn posture(
    c_m_per_n: &DMatrix<f64>,
    components: &[usize],
    loads_n: &[Vector3<f64>],
    schedule: Schedule,
    noise: Noise,
    seed: u64,
) -> (Aligned, PostureSegment) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let phi_wrench = noise.phi.max(0.0).powf(1.0 / WRENCH_PER_TRACKER as f64);
    let mut tracker: Vec<Ar1> = (0..3)
        .map(|_| Ar1::new(&mut rng, noise.phi, noise.tracker_sd_m))
        .collect();
    let mut force: Vec<Ar1> = (0..3)
        .map(|_| Ar1::new(&mut rng, phi_wrench, noise.force_sd_n))
        .collect();
    // Applied force per tracker sample, and the plateaus in tracker samples.
    let mut applied: Vec<Vector3<f64>> = vec![Vector3::zeros(); schedule.zero];
    let mut spans = Vec::new();
    for load in loads_n {
        let window_start = applied.len();
        applied.extend((1..=schedule.ramp).map(|k| load * (k as f64 / (schedule.ramp + 1) as f64)));
        let hold_start = applied.len();
        applied.extend(std::iter::repeat_n(*load, schedule.hold));
        let hold_end = applied.len();
        applied.extend(
            (1..=schedule.ramp)
                .rev()
                .map(|k| load * (k as f64 / (schedule.ramp + 1) as f64)),
        );
        let window_end = applied.len();
        applied.extend(std::iter::repeat_n(Vector3::zeros(), schedule.zero));
        spans.push((window_start, hold_start, hold_end, window_end));
    }
    let wpt = WRENCH_PER_TRACKER;
    let n = applied.len() * wpt;
    let x0 = Vector3::new(0.5, 0.1, 0.3);
    let c3 = {
        let mut c3 = nalgebra::Matrix3::zeros();
        for (i, &ci) in components.iter().enumerate() {
            for (j, &cj) in components.iter().enumerate() {
                c3[(ci, cj)] = c_m_per_n[(i, j)];
            }
        }
        c3
    };
    let mut position_m = Vec::with_capacity(n);
    let mut force_n = Vec::with_capacity(n);
    let mut tracker_t_ns = Vec::with_capacity(n);
    let mut t_ns = Vec::with_capacity(n);
    let mut played = Vector3::<f64>::zeros();
    for (k, f) in applied.iter().enumerate() {
        let elastic = c3 * f;
        played =
            Vector3::from_fn(|a, _| played[a].clamp(elastic[a] - noise.play_m, elastic[a] + noise.play_m));
        let x = x0 + played + Vector3::from_fn(|a, _| tracker[a].next(&mut rng));
        for w in 0..wpt {
            let i = k * wpt + w;
            t_ns.push(i as i64 * 1_000_000);
            tracker_t_ns.push((k * wpt) as i64 * 1_000_000);
            position_m.push(x);
            force_n.push(f + Vector3::from_fn(|a, _| force[a].next(&mut rng)));
        }
    }
    // Zero plateaus settled as segmentation settles them: 10 % trimmed from each end.
    let zero = |from: usize| {
        let trim = schedule.zero / 10;
        Span {
            start: (from + trim) * wpt,
            end: (from + schedule.zero - trim) * wpt,
        }
    };
    let plateaus = spans
        .iter()
        .enumerate()
        .map(|(k, &(w0, h0, h1, w1))| Plateau {
            label: format!("load {k}"),
            span: Span {
                start: h0 * wpt,
                end: h1 * wpt,
            },
            window: Span {
                start: w0 * wpt,
                end: w1 * wpt,
            },
            zero_before: zero(w0 - schedule.zero),
            zero_after: Some(zero(w1)),
        })
        .collect();
    let aligned = Aligned {
        t_ns,
        force_n,
        position_m,
        tracker_t_ns,
        q_rad: vec![vec![0.3; n]],
    };
    let segment = PostureSegment {
        index: 0,
        q_rad: DVector::from_element(1, 0.3),
        plateaus,
    };
    (aligned, segment)
}
