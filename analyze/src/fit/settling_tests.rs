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

/// A servo mode of 6–16 Hz, under-damped (ζ 0.3–0.7) or over-damped (ζ 1.2–2).
fn random_servo(rng: &mut ChaCha8Rng, under: bool) -> Servo {
    let zeta = match under {
        true => 0.3 + 0.4 * rng.random::<f64>(),
        false => 1.2 + 0.8 * rng.random::<f64>(),
    };
    Servo {
        omega_rad_s: 40.0 + 60.0 * rng.random::<f64>(),
        zeta,
    }
}

#[derive(Debug)]
struct Outcome {
    /// Mean error of Kx's elements xx, xy, yy over the postures, relative to √(Kii Kjj).
    bias: [f64; 3],
    /// Share of the elements' 95 % intervals that hold the truth.
    coverage: f64,
    /// Mean time the holds were used from after their force plateau began (s).
    settled_after_s: f64,
}

fn monte_carlo(noise: Noise, postures: usize, settle: bool) -> Outcome {
    monte_carlo_with(noise, postures, settle, |rng, seed| {
        Some(random_servo(rng, seed % 2 == 0))
    })
}

fn monte_carlo_with(
    noise: Noise,
    postures: usize,
    settle: bool,
    servo_of: impl Fn(&mut ChaCha8Rng, u64) -> Option<Servo>,
) -> Outcome {
    let mut rng = ChaCha8Rng::seed_from_u64(31);
    let (mut sum, mut hits, mut total, mut after, mut holds) = ([0.0; 3], 0usize, 0usize, 0.0, 0usize);
    for seed in 0..postures as u64 {
        let kx = random_kx(&mut rng);
        let servo = servo_of(&mut rng, seed);
        let c = kx.clone().try_inverse().unwrap();
        let (a, _) =
            simulate::posture_with_servo(&c, &[0, 1], &loads(), Schedule::default(), noise, servo, seed);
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
        let fit = fit_posture(&a, &segment, &[0, 1]).unwrap();
        for (k, (i, j)) in [(0, 0), (0, 1), (1, 1)].into_iter().enumerate() {
            let t = kx[(i, j)];
            sum[k] += (fit.kx[(i, j)] - t) / (kx[(i, i)] * kx[(j, j)]).sqrt();
            hits += usize::from(fit.kx_ci95_low[(i, j)] <= t && t <= fit.kx_ci95_high[(i, j)]);
            total += 1;
        }
        for l in &fit.loads {
            after += l.settled_after_s;
            holds += 1;
        }
    }
    Outcome {
        bias: sum.map(|s| s / postures as f64),
        coverage: hits as f64 / total as f64,
        settled_after_s: after / holds as f64,
    }
}

/// Issue 31, item 3: with 0.5 s ramps a servo is still settling when the force reaches its plateau,
/// and holds and zero plateaus used from there bias Kx stiff, beyond its intervals under white noise.
/// Used from where the settling test finds the transient over, Kx is within 5e-4 of the static truth
/// and its 95 % intervals cover it.
fn settled_samples_give_the_static_kx(noise: Noise) {
    let (old, new) = (monte_carlo(noise, 150, false), monte_carlo(noise, 150, true));
    eprintln!(
        "AR(1) φ = {}: spans without the test {old:?}; with it {new:?}",
        noise.phi
    );
    for (k, element) in ["xx", "xy", "yy"].iter().enumerate() {
        assert!(
            new.bias[k].abs() < 5e-4,
            "Kx {element} is {:.2e} off the static truth, relative",
            new.bias[k]
        );
    }
    assert!(
        new.coverage >= 0.90,
        "the 95 % intervals cover {:.1} %",
        100.0 * new.coverage
    );
    // Without the test the diagonal is stiff by more than that.
    assert!(old.bias[0] > 5e-4 && old.bias[2] > 5e-4, "{old:?}");
    assert!(new.settled_after_s > 0.05, "{new:?}");
}

#[test]
fn issue_31_settled_samples_give_the_static_kx_under_white_noise() {
    let noise = Noise::rig(0.0, 0.0);
    settled_samples_give_the_static_kx(noise);
    // White noise leaves the intervals too narrow for the bias of the spans without the test.
    assert!(monte_carlo(noise, 150, false).coverage < 0.90);
}

#[test]
fn issue_31_settled_samples_give_the_static_kx_under_ar1_noise() {
    settled_samples_give_the_static_kx(Noise::rig(0.95, 0.0));
}
