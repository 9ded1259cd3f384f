//! In-memory postures for the fit's calibration tests: a linear compliance under a load protocol, with
//! the noise a real rig has (AR(1) tracker and F/T noise), sampled as a rig samples it (F/T at 1 kHz,
//! tracker at 250 Hz) and segmented as the schedule says, or by segmentation itself. The arm follows
//! the force at once, or through a position servo's mode ([`Servo`]) that is still settling when a
//! hold begins. No MCAP, so hundreds of postures stay fast.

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

/// A position servo's response to the force: one mode of natural frequency `omega_rad_s` and damping
/// ratio `zeta`, so that the displacement is C·y with ÿ = ω²(F − y) − 2ζω ẏ. After a ramp it lags the
/// static C·F by about 2ζ/ω of the ramp's time and decays towards it like exp(−ζωt) (under-damped) or
/// with the slow pole ω(ζ − √(ζ²−1)) (over-damped).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Servo {
    /// Natural frequency (rad/s).
    pub(crate) omega_rad_s: f64,
    /// Damping ratio.
    pub(crate) zeta: f64,
}

impl Servo {
    /// A mode of 6–16 Hz, under-damped (ζ 0.3–0.7) or over-damped (ζ 1.2–2), as position servos have.
    pub(crate) fn random(rng: &mut impl rand::RngExt, under: bool) -> Self {
        let zeta = match under {
            true => 0.3 + 0.4 * rng.random::<f64>(),
            false => 1.2 + 0.8 * rng.random::<f64>(),
        };
        Self {
            omega_rad_s: 40.0 + 60.0 * rng.random::<f64>(),
            zeta,
        }
    }

    /// One step of `dt_s` of the mode, by RK4, with the force held.
    fn step(&self, y: &mut Vector3<f64>, v: &mut Vector3<f64>, f: &Vector3<f64>, dt_s: f64) {
        let (w, z) = (self.omega_rad_s, self.zeta);
        let accel = |y: &Vector3<f64>, v: &Vector3<f64>| (f - y) * (w * w) - v * (2.0 * z * w);
        let (k1y, k1v) = (*v, accel(y, v));
        let (y2, v2) = (*y + k1y * (dt_s / 2.0), *v + k1v * (dt_s / 2.0));
        let (k2y, k2v) = (v2, accel(&y2, &v2));
        let (y3, v3) = (*y + k2y * (dt_s / 2.0), *v + k2v * (dt_s / 2.0));
        let (k3y, k3v) = (v3, accel(&y3, &v3));
        let (y4, v4) = (*y + k3y * dt_s, *v + k3v * dt_s);
        let (k4y, k4v) = (v4, accel(&y4, &v4));
        *y += (k1y + k2y * 2.0 + k3y * 2.0 + k4y) * (dt_s / 6.0);
        *v += (k1v + k2v * 2.0 + k3v * 2.0 + k4v) * (dt_s / 6.0);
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
    posture_with_servo(c_m_per_n, components, loads_n, schedule, noise, None, seed)
}

/// [`posture`] of an arm whose displacement follows the force through `servo` (quasi-static
/// without): the segment's holds start where the force reaches its plateau, its zero plateaus 10 %
/// into theirs, as segmentation without a settling test found them.
pub(crate) fn posture_with_servo(
    c_m_per_n: &DMatrix<f64>,
    components: &[usize],
    loads_n: &[Vector3<f64>],
    schedule: Schedule,
    noise: Noise,
    servo: Option<Servo>,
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
    // The servo's filtered force and its rate, integrated at the wrench rate (1 ms) with the applied
    // force interpolated between tracker samples.
    let (mut y, mut v) = (Vector3::<f64>::zeros(), Vector3::<f64>::zeros());
    for (k, f) in applied.iter().enumerate() {
        // The displacement at this tracker sample's instant; then on to the next one.
        let effective = match servo {
            Some(servo) => {
                let now = y;
                let next = applied.get(k + 1).unwrap_or(f);
                for w in 0..wpt {
                    let held = f + (next - f) * (w as f64 / wpt as f64);
                    servo.step(&mut y, &mut v, &held, 1e-3);
                }
                now
            }
            None => *f,
        };
        let elastic = c3 * effective;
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
            settling: Default::default(),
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
        warnings: Vec::new(),
    };
    (aligned, segment)
}
