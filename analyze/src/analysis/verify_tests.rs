//! The verified optimum's promises, by Monte Carlo on a rig whose arm settles like a position servo
//! (`simulate::Servo`, under- and over-damped) under white and AR(1) tracker and F/T noise: joints
//! identified from four postures, the optimum for a Kxd found from them, then measured there.

use nalgebra::{DMatrix, DVector, Vector3, dmatrix};
use nullstiff_model::{Robot, series_compliance};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::{optimum, verify_fit};
use crate::compare::identify;
use crate::fit::simulate::{self, Noise, Schedule, Servo};
use crate::fit::{PostureFit, Z95, fit_posture};
use crate::segment::{MeanJoints, Span, posture_of_samples};

/// Identification postures of the sia10f-planar, spread over its workspace.
const POSTURES: [[f64; 3]; 4] = [
    [0.3, 1.2, -0.9],
    [0.5, 0.8, 0.4],
    [-0.2, 1.5, 1.0],
    [0.9, -0.7, 0.6],
];

/// Trials per noise model. The elements of one trial's Kx err together, so that 60 trials leave the
/// coverage a Monte-Carlo standard error of about 3 points (a first run of 60 read 89 % where 300 of
/// the same kind read 95 %); 300 bring it to about 1.3.
const TRIALS: u64 = 300;

/// ±40 N along x and y.
fn loads() -> Vec<Vector3<f64>> {
    [40.0, -40.0]
        .into_iter()
        .flat_map(|f| [Vector3::new(f, 0.0, 0.0), Vector3::new(0.0, f, 0.0)])
        .collect()
}

/// The fit of one posture `q` of an arm of joint stiffness `k`, its displacement following the force
/// through a servo mode of 6–16 Hz, under- or over-damped; segmented with the settling test.
fn measured(robot: &Robot, q: &DVector<f64>, k: &DVector<f64>, noise: Noise, seed: u64) -> PostureFit {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let servo = Servo::random(&mut rng, seed.is_multiple_of(2));
    let c = series_compliance(&robot.kinematics(q).unwrap().jacobian(), k).unwrap();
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
    let segment = posture_of_samples(0, &a, all, MeanJoints::Aligned)
        .unwrap()
        .unwrap();
    let mut fit = fit_posture(&a, &segment, &[0, 1]).unwrap();
    fit.q = q.clone();
    fit
}

#[derive(Debug, Default)]
struct Tally {
    /// Elements whose predicted interval holds the true Kx at the optimum.
    predicted_hits: usize,
    /// Elements whose measured interval holds it.
    measured_hits: usize,
    /// Elements where measured and predicted agree within their combined interval.
    agree_hits: usize,
    elements: usize,
    /// Trials whose verdict was "the prediction is within the intervals".
    within: usize,
    trials: usize,
    /// Sum of squared relative errors of the predicted diagonal, and of its relative half-widths.
    squares: f64,
    widths: f64,
    diagonal: usize,
}

fn monte_carlo(noise: Noise, trials: u64) -> Tally {
    let robot = Robot::preset("sia10f-planar").unwrap();
    let k_true = robot.nominal_joint_stiffness.clone().unwrap();
    let kxd = dmatrix![2.0e5, 0.0; 0.0, 1.0e5];
    let mut tally = Tally::default();
    for trial in 0..trials {
        let fits: Vec<PostureFit> = POSTURES
            .iter()
            .enumerate()
            .map(|(index, q)| {
                let mut fit = measured(
                    &robot,
                    &DVector::from_column_slice(q),
                    &k_true,
                    noise,
                    trial * 10 + index as u64,
                );
                fit.index = index;
                fit
            })
            .collect();
        let (joint_stiffness, _) = identify(&robot, &fits).unwrap();
        let optimum = optimum(&robot, &fits[0].q, &kxd, &joint_stiffness.finite_stiffness()).unwrap();
        let q = optimum
            .optima
            .iter()
            .find(|o| o.criterion == "mismatch")
            .unwrap()
            .q
            .clone();
        let comparison = nullstiff_schemas::results::Comparison {
            postures: Vec::new(),
            joint_stiffness,
            optimum: Some(optimum),
            robot: robot.name.clone(),
            task: robot.task().name(),
            warnings: Vec::new(),
        };
        let at_optimum = measured(&robot, &q, &k_true, noise, trial * 10 + 8 + trial % 2);
        let v = verify_fit(&robot, &comparison, &at_optimum, "monte-carlo").unwrap();
        let truth: DMatrix<f64> = series_compliance(&robot.kinematics(&q).unwrap().jacobian(), &k_true)
            .unwrap()
            .try_inverse()
            .unwrap();
        for i in 0..2 {
            for j in i..2 {
                let (p, m, t) = (v.kx_predicted[(i, j)], v.kx_measured[(i, j)], truth[(i, j)]);
                let (sp, sm) = (v.kx_predicted_stderr[(i, j)], v.kx_measured_stderr[(i, j)]);
                tally.predicted_hits += usize::from((p - t).abs() <= Z95 * sp);
                tally.measured_hits += usize::from((m - t).abs() <= Z95 * sm);
                tally.agree_hits += usize::from((m - p).abs() <= Z95 * sp.hypot(sm));
                tally.elements += 1;
                if i == j {
                    tally.squares += ((p - t) / t).powi(2);
                    tally.widths += Z95 * sp / t;
                    tally.diagonal += 1;
                }
            }
        }
        tally.within += usize::from(v.prediction_within_interval);
        tally.trials += 1;
    }
    tally
}

/// Every interval the verification prints holds its 95 % promise on a settling arm: the prediction's
/// (propagated from the identification) and the measurement's hold the true Kx at the optimum, and
/// the two agree within their combined interval. The prediction's half-width is also no wider than
/// three times its RMS error, so that the coverage is not bought with loose intervals.
fn verified_optimum_keeps_its_promises(phi: f64) {
    let t = monte_carlo(Noise::rig(phi, 0.0), TRIALS);
    let share = |hits: usize| hits as f64 / t.elements as f64;
    let ratio = (t.widths / t.diagonal as f64) / (t.squares / t.diagonal as f64).sqrt();
    eprintln!(
        "φ = {phi}: predicted {:.1} %, measured {:.1} %, agree {:.1} %, verdict within {}/{}, half-width {ratio:.2}× the RMS error",
        100.0 * share(t.predicted_hits),
        100.0 * share(t.measured_hits),
        100.0 * share(t.agree_hits),
        t.within,
        t.trials
    );
    for (what, hits) in [
        ("predicted", t.predicted_hits),
        ("measured", t.measured_hits),
        ("agreement", t.agree_hits),
    ] {
        assert!(
            share(hits) >= 0.90,
            "φ = {phi}: {what} intervals cover {:.1} %: {t:?}",
            100.0 * share(hits)
        );
    }
    // Three elements must all agree: at 95 % each, at least about 85 % of the trials.
    assert!(t.within as f64 >= 0.8 * t.trials as f64, "{t:?}");
    assert!(
        (1.0..=3.0).contains(&ratio),
        "φ = {phi}: half-width {ratio:.2}× the RMS error"
    );
}

#[test]
fn issue_32_verified_optimum_intervals_hold_on_a_settling_arm_under_white_noise() {
    verified_optimum_keeps_its_promises(0.0);
}

#[test]
fn issue_32_verified_optimum_intervals_hold_on_a_settling_arm_under_ar1_noise() {
    verified_optimum_keeps_its_promises(0.95);
}
