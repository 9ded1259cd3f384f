//! The settling test on postures of a position servo (`simulate::Servo`) under white and AR(1) tracker
//! noise, by Monte Carlo: Kx against the static truth and the coverage of its 95 % intervals, with the
//! test and with the spans segmentation used before it.

use nalgebra::{DMatrix, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::fit_posture;
use super::simulate::{self, Noise, Schedule, Servo};
use crate::segment::{MeanJoints, Span, posture_of_samples, unsettled_posture_of_samples};

/// ±40 N along x and y.
fn loads() -> Vec<Vector3<f64>> {
    vec![
        Vector3::new(40.0, 0.0, 0.0),
        Vector3::new(-40.0, 0.0, 0.0),
        Vector3::new(0.0, 40.0, 0.0),
        Vector3::new(0.0, -40.0, 0.0),
    ]
}

/// A planar Kx of 20–60 kN/m principal stiffnesses at a random angle.
fn random_kx(rng: &mut ChaCha8Rng) -> DMatrix<f64> {
    let (k1, k2, angle) = (
        2e4 + 4e4 * rng.random::<f64>(),
        2e4 + 4e4 * rng.random::<f64>(),
        std::f64::consts::PI * rng.random::<f64>(),
    );
    let r = nalgebra::Matrix2::new(angle.cos(), -angle.sin(), angle.sin(), angle.cos());
    let k = r * nalgebra::Matrix2::new(k1, 0.0, 0.0, k2) * r.transpose();
    DMatrix::from_fn(2, 2, |i, j| k[(i, j)])
}

#[derive(Debug)]
struct Outcome {
    /// Mean error of Kx's diagonal (x, y, z) over the postures, relative.
    bias: [f64; 3],
    /// RMS of the diagonal's relative errors.
    rms: f64,
    /// Mean relative 95 % half-width of the diagonal (for the figures printed).
    #[allow(dead_code)]
    half_width: f64,
    /// Share of all elements' 95 % intervals that hold the truth.
    coverage: f64,
    /// Mean time the holds were used from after their force plateau began (s).
    settled_after_s: f64,
}

/// The fits of many postures against their truths, summed for an [`Outcome`].
#[derive(Default)]
struct Tally {
    postures: usize,
    bias: [f64; 3],
    squares: f64,
    widths: f64,
    diagonal: usize,
    hits: usize,
    elements: usize,
    after_s: f64,
    holds: usize,
}

impl Tally {
    fn add(&mut self, fit: &super::PostureFit, kx: &DMatrix<f64>) {
        self.postures += 1;
        for i in 0..kx.nrows() {
            for j in i..kx.ncols() {
                let t = kx[(i, j)];
                if i == j {
                    let e = (fit.kx[(i, i)] - t) / t;
                    self.bias[i.min(2)] += e;
                    self.squares += e * e;
                    self.widths += (fit.kx_ci95_high[(i, i)] - fit.kx[(i, i)]) / t;
                    self.diagonal += 1;
                }
                self.hits += usize::from(fit.kx_ci95_low[(i, j)] <= t && t <= fit.kx_ci95_high[(i, j)]);
                self.elements += 1;
            }
        }
        for l in &fit.loads {
            self.after_s += l.settled_after_s;
            self.holds += 1;
        }
    }

    fn outcome(&self) -> Outcome {
        Outcome {
            bias: self.bias.map(|b| b / self.postures as f64),
            rms: (self.squares / self.diagonal as f64).sqrt(),
            half_width: self.widths / self.diagonal as f64,
            coverage: self.hits as f64 / self.elements as f64,
            settled_after_s: self.after_s / self.holds as f64,
        }
    }
}

fn monte_carlo(noise: Noise, postures: usize, settle: bool) -> Outcome {
    let mut rng = ChaCha8Rng::seed_from_u64(31);
    let mut tally = Tally::default();
    for seed in 0..postures as u64 {
        let kx = random_kx(&mut rng);
        let servo = Servo::random(&mut rng, seed % 2 == 0);
        let c = kx.clone().try_inverse().unwrap();
        let (a, _) = simulate::posture_with_servo(
            &c,
            &[0, 1],
            &loads(),
            Schedule::default(),
            noise,
            Some(servo),
            seed,
        );
        let all = Span {
            start: 0,
            end: a.t_ns.len(),
        };
        let segment = match settle {
            true => posture_of_samples(0, &a, all, MeanJoints::Aligned),
            false => unsettled_posture_of_samples(&a, all),
        }
        .unwrap()
        .unwrap();
        assert_eq!(segment.plateaus.len(), 4);
        tally.add(&fit_posture(&a, &segment, &[0, 1]).unwrap(), &kx);
    }
    tally.outcome()
}

/// Issue 31, item 3: with 0.5 s ramps a servo is still settling when the force reaches its plateau,
/// and holds and zero plateaus used from there bias Kx stiff, beyond its intervals under white noise.
/// Used from where the settling test finds the transient over, Kx is within 5e-4 of the static truth
/// and its 95 % intervals cover it.
fn settled_samples_give_the_static_kx(noise: Noise) -> Outcome {
    let (old, new) = (monte_carlo(noise, 150, false), monte_carlo(noise, 150, true));
    eprintln!(
        "AR(1) φ = {}: spans without the test {old:?}; with it {new:?}",
        noise.phi
    );
    for (axis, name) in ["x", "y"].iter().enumerate() {
        assert!(
            new.bias[axis].abs() < 5e-4,
            "Kx {name}{name} is {:.2e} off the static truth, relative",
            new.bias[axis]
        );
        // Without the test it is stiff by more than that.
        assert!(old.bias[axis] > 5e-4, "{old:?}");
    }
    assert!(
        new.coverage >= 0.90,
        "the 95 % intervals cover {:.1} %",
        100.0 * new.coverage
    );
    assert!(new.settled_after_s > 0.05, "{new:?}");
    old
}

#[test]
fn issue_31_settled_samples_give_the_static_kx_under_white_noise() {
    let old = settled_samples_give_the_static_kx(Noise::rig(0.0, 0.0));
    // White noise leaves the intervals too narrow for the bias of the spans without the test.
    assert!(old.coverage < 0.90, "{old:?}");
}

#[test]
fn issue_31_settled_samples_give_the_static_kx_under_ar1_noise() {
    settled_samples_give_the_static_kx(Noise::rig(0.95, 0.0));
}

/// Kx of every posture of `dynamic-iiwa14` trials (the 7-DOF arm's joint position servos on its
/// rigid-body dynamics, ±30 N, 0.5 s ramps, 2 s holds) against the ground truth's static tangent,
/// segmented by the trial events with and without the settling test.
fn dynamic_iiwa14(
    tracker: Option<(f64, f64)>,
    zeta: f64,
    seeds: std::ops::RangeInclusive<u64>,
) -> [Outcome; 2] {
    use nullstiff_datasets::{RobotDescription, Trial, TrialOverrides, TrialPreset, write::write_trial};

    use crate::read::{TopicMap, align, read_bytes, trial_events};
    use crate::segment::{event_postures, posture_of_events, unsettled_posture_of_events};

    let preset = TrialPreset::named("dynamic-iiwa14").unwrap();
    let source = RobotDescription::read(preset.robot).unwrap();
    let mut tallies = [Tally::default(), Tally::default()];
    for seed in seeds {
        let overrides = TrialOverrides {
            seed: Some(seed),
            ..TrialOverrides::default()
        };
        let mut config = preset.config(&overrides).unwrap();
        match tracker {
            Some((sd, phi)) => {
                config.sensors.tracker_noise_m = sd;
                config.sensors.tracker_noise_ar1 = phi;
            }
            None => config = config.ideal(),
        }
        if let Some(d) = &mut config.dynamics {
            d.damping_ratio = Some(vec![zeta]);
        }
        let trial = Trial::plan(source.robot().clone(), config).unwrap();
        let (_, file) = write_trial(&trial, &source, std::io::Cursor::new(Vec::new()), || {}).unwrap();
        let rec = read_bytes(&file.into_inner(), "dynamic", &TopicMap::default()).unwrap();
        let robot = source.robot();
        let components = super::task_components(robot).unwrap();
        let (a, _) = align(&rec, robot).unwrap();
        let truth = rec.extras.ground_truth().unwrap().unwrap();
        let events = trial_events(&rec).unwrap().unwrap();
        let end = a.t_ns.last().unwrap() + 1;
        for (index, windows) in event_postures(&events.t_ns, &events.postures, &events.labels, end) {
            let rows = &truth.postures[index].kx_n_per_m;
            let kx = DMatrix::from_fn(rows.len(), rows.len(), |i, j| rows[i][j]);
            for (settle, tally) in tallies.iter_mut().enumerate() {
                let segment = match settle {
                    1 => posture_of_events(index, &windows, &a, MeanJoints::Aligned),
                    _ => unsettled_posture_of_events(index, &windows, &a),
                }
                .unwrap();
                tally.add(&fit_posture(&a, &segment, &components).unwrap(), &kx);
            }
        }
    }
    tallies.map(|t| t.outcome())
}

/// The reference rigs' damping (ζ = 1.5, the preset's 0.5 rings and averages out): the servo lags a
/// 0.5 s ramp by more and settles slower.
const RIG_ZETA: f64 = 1.5;

/// Issue 31, end to end: `dynamic-iiwa14` without noise. Without the settling test Kx's diagonal is
/// stiff by 5e-4 to 1e-3, as on the issue's rigs; with it, within 5e-4 of the static truth.
#[test]
fn issue_31_dynamic_iiwa14_settled_kx_is_the_static_truth_without_noise() {
    let [old, new] = dynamic_iiwa14(None, RIG_ZETA, 1..=2);
    eprintln!("dynamic-iiwa14, no noise: spans without the test {old:?}; with it {new:?}");
    assert!(new.bias.iter().all(|b| b.abs() < 5e-4), "{new:?}");
    assert!(old.bias.iter().any(|&b| b > 5e-4), "{old:?}");
}

/// `dynamic-iiwa14` under the preset's tracker noise (5 µm), white or AR(1): the intervals cover the
/// static truth, and the mean error is within 5e-4, or within three of its Monte-Carlo standard errors
/// where eight postures' noise leaves that wider (it does: the procedure's own bias is the noise-free
/// test's).
fn dynamic_iiwa14_is_covered(phi: f64) {
    let [old, new] = dynamic_iiwa14(Some((5e-6, phi)), RIG_ZETA, 1..=2);
    eprintln!("dynamic-iiwa14, AR(1) φ = {phi}: spans without the test {old:?}; with it {new:?}");
    let allowed = (3.0 * new.rms / 8f64.sqrt()).max(5e-4);
    assert!(new.bias.iter().all(|b| b.abs() < allowed), "{new:?}");
    assert!(new.coverage >= 0.90, "{new:?}");
}

#[test]
fn issue_31_dynamic_iiwa14_settled_kx_is_covered_under_white_noise() {
    dynamic_iiwa14_is_covered(0.0);
}

#[test]
fn issue_31_dynamic_iiwa14_settled_kx_is_covered_under_ar1_noise() {
    dynamic_iiwa14_is_covered(0.95);
}
