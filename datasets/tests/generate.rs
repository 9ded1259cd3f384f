//! Generated trials, read back through the generic mcap reader and the schemas decoders.

use nullstiff_schemas::viewer::{ROBOT_DESCRIPTION_TOPIC, TF_STATIC_TOPIC, TF_TOPIC};
use std::collections::BTreeMap;
use std::io::Cursor;

use nalgebra::{DMatrix, DVector, Vector3};
use nullstiff_datasets::{ProtocolPreset, RobotDescription, Trial, TrialConfig, write::write_trial};
use nullstiff_model::{LoadDesign, StiffnessMap, invert_spd, loaded_compliance, tcp_stiffness};
use nullstiff_schemas::file::decode_message;
use nullstiff_schemas::metadata::{GROUND_TRUTH_RECORD, GroundTruth};
use nullstiff_schemas::ros::AnyMessage;

fn generate(robot: &str, config: TrialConfig) -> (Trial, Vec<u8>) {
    let source = RobotDescription::read(robot).unwrap();
    let trial = Trial::plan(source.robot().clone(), config).unwrap();
    let (_, cursor) = write_trial(&trial, &source, Cursor::new(Vec::new()), || {}).unwrap();
    (trial, cursor.into_inner())
}

struct Decoded {
    /// (stamp ns, position) of every TCP pose.
    poses: Vec<(u64, Vector3<f64>)>,
    /// (stamp ns, posture, label, force) of every event.
    events: Vec<(u64, i32, String, [f64; 3])>,
    counts: BTreeMap<String, u64>,
    truth: GroundTruth,
    attachments: Vec<String>,
}

fn decode(bytes: &[u8]) -> Decoded {
    let mut d = Decoded {
        poses: vec![],
        events: vec![],
        counts: BTreeMap::new(),
        truth: GroundTruth::default(),
        attachments: vec![],
    };
    for message in mcap::MessageStream::new(bytes).unwrap() {
        let message = message.unwrap();
        *d.counts.entry(message.channel.topic.clone()).or_default() += 1;
        // The viewer topics have no role; `schemas::viewer` tests them.
        if [ROBOT_DESCRIPTION_TOPIC, TF_STATIC_TOPIC, TF_TOPIC].contains(&message.channel.topic.as_str()) {
            continue;
        }
        match decode_message(&message).unwrap() {
            AnyMessage::TcpPose(p) => {
                let v = &p.pose.position;
                d.poses
                    .push((p.header.stamp.to_ns().unwrap(), Vector3::new(v.x, v.y, v.z)));
            }
            AnyMessage::Event(e) => {
                let f = &e.commanded_force;
                d.events.push((
                    e.header.stamp.to_ns().unwrap(),
                    e.posture_index,
                    e.load_step,
                    [f.x, f.y, f.z],
                ));
            }
            _ => {}
        }
    }
    let summary = mcap::Summary::read(bytes).unwrap().unwrap();
    for index in &summary.metadata_indexes {
        let meta = mcap::read::metadata(bytes, index).unwrap();
        if meta.name == GROUND_TRUTH_RECORD {
            d.truth = GroundTruth::from_map(&meta.metadata).unwrap();
        }
    }
    d.attachments = summary
        .attachment_indexes
        .iter()
        .map(|a| a.name.clone())
        .collect();
    d
}

/// Mean tracked position over [from, to) (ns).
fn mean_position(d: &Decoded, from: u64, to: u64) -> Vector3<f64> {
    let sel: Vec<_> = d
        .poses
        .iter()
        .filter(|(t, _)| *t >= from && *t < to)
        .map(|(_, p)| *p)
        .collect();
    assert!(!sel.is_empty(), "no poses in [{from}, {to})");
    sel.iter().sum::<Vector3<f64>>() / sel.len() as f64
}

/// Per hold: (posture, force, displacement relative to the zero plateau before the load).
fn holds(d: &Decoded, config: &TrialConfig) -> Vec<(usize, [f64; 3], Vector3<f64>)> {
    let ns = |s: f64| (s * 1e9) as u64;
    let p = &config.protocol;
    let mut out = vec![];
    for (i, (t, posture, label, force)) in d.events.iter().enumerate() {
        if label == "zero" || label == "move" {
            continue;
        }
        let zero_start = d.events[i - 1].0;
        let reference = mean_position(d, zero_start + ns(p.zero_s * 0.2), *t);
        let loaded = mean_position(d, t + ns(p.ramp_s + 0.1 * p.hold_s), t + ns(p.ramp_s + p.hold_s));
        out.push((*posture as usize, *force, loaded - reference));
    }
    out
}

fn compliance(truth: &GroundTruth, posture: usize) -> DMatrix<f64> {
    let rows = &truth.postures[posture].kx_n_per_m;
    let kx = DMatrix::from_fn(rows.len(), rows.len(), |r, c| rows[r][c]);
    invert_spd(&kx, "Kx").unwrap()
}

fn task_part(v: &Vector3<f64>, m: usize) -> DVector<f64> {
    DVector::from_iterator(m, v.iter().copied().take(m))
}

#[test]
fn files_decode_with_the_schema_decoders_and_carry_ground_truth() {
    let config = TrialConfig::default();
    let (trial, bytes) = generate("sia10f-planar", config);
    let d = decode(&bytes);
    let r = &trial.config().rates;
    let seconds = trial.duration_ns() as f64 * 1e-9;
    assert_eq!(d.counts["/wrench"], (seconds * r.wrench_hz) as u64);
    assert_eq!(d.counts["/joint_states"], (seconds * r.joint_state_hz) as u64);
    assert_eq!(d.counts["/tcp_pose"], d.poses.len() as u64);
    // One event per posture start and per load ramp and return: 4 postures × (1 + 2·4) + 3 moves.
    assert_eq!(d.events.len(), 4 * 9 + 3);
    assert_eq!(d.truth.postures.len(), 4);
    assert_eq!(
        d.truth.joint_stiffness_nm_per_rad,
        vec![40000.0, 25000.0, 12000.0]
    );
    assert!(
        d.attachments.iter().any(|a| a.ends_with("sia10f-planar.toml")),
        "{:?}",
        d.attachments
    );
    // The postures share one TCP point and are well-conditioned, distinct, and spread.
    let robot = trial.robot();
    let p0 = robot.kinematics(&trial.postures()[0]).unwrap().tcp_position_m();
    for q in trial.postures() {
        approx::assert_relative_eq!(robot.kinematics(q).unwrap().tcp_position_m(), p0, epsilon = 1e-9);
    }
    assert!((&trial.postures()[0] - &trial.postures()[3]).norm() > 0.5);
}

#[test]
fn noise_free_displacement_over_force_matches_the_true_compliance() {
    // At a small load the nonlinear equilibrium is linear to well below 1e-6.
    let mut config = TrialConfig::default().ideal();
    config.protocol.force_n = 0.01;
    let (_, bytes) = generate("sia10f-planar", config.clone());
    let d = decode(&bytes);
    let holds = holds(&d, &config);
    assert_eq!(holds.len(), 16);
    for (posture, force, dx) in holds {
        let c = compliance(&d.truth, posture);
        let f = task_part(&Vector3::from(force), 2);
        let predicted = &c * &f;
        let measured = task_part(&dx, 2);
        let error = (&measured - &predicted).norm() / predicted.norm();
        assert!(
            error < 1e-6,
            "posture {posture}, F {force:?}: relative error {error:e}"
        );
    }
}

#[test]
fn loads_of_4_and_40_newton_differ_by_the_cct_correction() {
    let run = |force_n: f64| {
        let mut config = TrialConfig::default().ideal();
        config.protocol.force_n = force_n;
        let (trial, bytes) = generate("sia10f-planar", config.clone());
        (trial, holds(&decode(&bytes), &config))
    };
    let (trial, small) = run(4.0);
    let (_, large) = run(40.0);
    let robot = trial.robot();
    let k = robot.nominal_joint_stiffness.clone().unwrap();
    for ((posture, f4, dx4), (_, f40, dx40)) in small.iter().zip(&large) {
        let q = &trial.postures()[*posture];
        let c = nullstiff_model::series_compliance(&robot.kinematics(q).unwrap().jacobian(), &k).unwrap();
        let secant = |f: &[f64; 3], dx: &Vector3<f64>| {
            let fv = task_part(&Vector3::from(*f), 2);
            (task_part(dx, 2), &c * &fv, fv)
        };
        let (m4, lin4, _) = secant(f4, dx4);
        let (m40, lin40, fv40) = secant(f40, dx40);
        // The deviation from linearity grows with the load: ten times the force, ten times the
        // relative deviation.
        let dev4 = (&m4 - &lin4).norm() / lin4.norm();
        let dev40 = (&m40 - &lin40).norm() / lin40.norm();
        assert!(
            dev40 > 5.0 * dev4 && dev40 > 1e-5,
            "deviations {dev4:e} at 4 N, {dev40:e} at 40 N"
        );
        // And the CCT predicts it: the secant compliance is half-way to the loaded tangent one.
        let q_loaded = trial.loaded_posture(q, *f40).unwrap();
        let state = robot.kinematics(&q_loaded).unwrap();
        let cct = loaded_compliance(&state, &k, &fv40).unwrap();
        let predicted = &lin40 + (&cct * &fv40 - &lin40) * 0.5;
        let residual = (&m40 - &predicted).norm();
        assert!(
            residual < 0.1 * (&m40 - &lin40).norm(),
            "CCT leaves {residual:e} of {:e}",
            (&m40 - &lin40).norm()
        );
    }
    // Kx at 40 N is within the CCT correction of the truth (sanity on the sign convention).
    let kx = tcp_stiffness(
        &robot.kinematics(&trial.postures()[0]).unwrap().jacobian(),
        &k,
        StiffnessMap::SeriesCompliance,
    )
    .unwrap();
    assert!(kx[(0, 0)] > 0.0);
}

#[test]
fn same_seed_same_bytes_other_seed_other_noise() {
    let (_, a) = generate(
        "mrr-r1",
        TrialConfig {
            postures: 2,
            ..TrialConfig::default()
        },
    );
    let (_, b) = generate(
        "mrr-r1",
        TrialConfig {
            postures: 2,
            ..TrialConfig::default()
        },
    );
    let (_, c) = generate(
        "mrr-r1",
        TrialConfig {
            postures: 2,
            seed: 2,
            ..TrialConfig::default()
        },
    );
    assert!(a == b, "same seed must give the same bytes");
    assert!(!a.is_empty());
    let (da, dc) = (decode(&a), decode(&c));
    assert_eq!(
        da.counts, dc.counts,
        "the seed changes the noise, not the protocol"
    );
    let differing = da.poses.iter().zip(&dc.poses).filter(|(x, y)| x.1 != y.1).count();
    assert!(
        differing > da.poses.len() / 2,
        "only {differing} of {} poses differ",
        da.poses.len()
    );
}

#[test]
fn the_7dof_preset_loads_along_z_too() {
    let mut config = TrialConfig {
        postures: 2,
        ..TrialConfig::default()
    };
    config.protocol.hold_s = 0.5;
    let (trial, bytes) = generate("sia10f", config);
    let labels: Vec<&str> = trial.loads().iter().map(|l| l.label.as_str()).collect();
    assert_eq!(labels, ["x+", "x-", "y+", "y-", "z+", "z-"]);
    let d = decode(&bytes);
    assert!(d.events.iter().any(|e| e.2 == "z-" && e.3[2] == -40.0));
    assert_eq!(d.truth.postures[0].kx_n_per_m.len(), 3);
}

#[test]
fn bad_configuration_is_refused_with_the_cause() {
    assert!(
        TrialConfig::from_toml("postures = \"four\"")
            .unwrap_err()
            .to_string()
            .contains("postures")
    );
    let mut config = TrialConfig::default();
    config.protocol.hold_s = 0.0;
    let robot = RobotDescription::read("mrr-r1").unwrap().into_robot();
    assert!(
        Trial::plan(robot.clone(), config)
            .unwrap_err()
            .to_string()
            .contains("protocol.hold_s")
    );
    let too_many = TrialConfig {
        postures: 5000,
        ..TrialConfig::default()
    };
    let err = Trial::plan(robot, too_many).unwrap_err().to_string();
    assert!(err.contains("well-conditioned"), "{err}");
    assert!(
        RobotDescription::read("ur5")
            .unwrap_err()
            .to_string()
            .contains("known presets")
    );
}

#[test]
fn committed_samples_regenerate_bit_for_bit() {
    // The README promises `datasets samples` reproduces the committed files exactly.
    let (name, robot, postures, seed) = nullstiff_datasets::write::SAMPLES[0];
    let source = RobotDescription::read(robot).unwrap();
    let config = TrialConfig {
        postures,
        seed,
        ..nullstiff_datasets::write::sample_config()
    };
    let trial = Trial::plan(source.robot().clone(), config).unwrap();
    let (_, cursor) = write_trial(&trial, &source, Cursor::new(Vec::new()), || {}).unwrap();
    let committed = std::fs::read(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("samples")
            .join(name),
    )
    .unwrap();
    assert!(
        cursor.into_inner() == committed,
        "samples/{name} differs from its regeneration"
    );
}

#[test]
fn a_fit_of_noise_free_plateaus_returns_the_secant_truth_of_each_protocol() {
    for preset in [ProtocolPreset::Paper, ProtocolPreset::Asymmetric] {
        let mut config = TrialConfig::default().ideal();
        config.protocol.preset = preset;
        let (_, bytes) = generate("sia10f-planar", config.clone());
        let d = decode(&bytes);
        assert_eq!(d.truth.protocol.as_ref().unwrap().preset, preset.name());
        let holds = holds(&d, &config);
        for (posture, truth) in d.truth.postures.iter().enumerate() {
            let (forces, dx): (Vec<_>, Vec<_>) = holds
                .iter()
                .filter(|h| h.0 == posture)
                .map(|(_, f, dx)| (task_part(&Vector3::from(*f), 2), task_part(dx, 2)))
                .unzip();
            let design = LoadDesign::new(&forces);
            let theta = design.fit(&forces, &dx).unwrap();
            let kx_fit = invert_spd(&design.compliance(&theta), "C").unwrap();
            let rows = truth.kx_secant_n_per_m.as_ref().unwrap();
            let kx_truth = DMatrix::from_fn(2, 2, |r, c| rows[r][c]);
            let error = (&kx_fit - &kx_truth).norm() / kx_truth.norm();
            assert!(error < 1e-6, "{}, posture {posture}: {error:e}", preset.name());
        }
    }
}

#[test]
fn a_dynamic_preset_from_the_binary_lags_after_each_ramp_and_settles_onto_the_static_truth() {
    let path = std::env::temp_dir().join(format!("nullstiff-dynamic-{}.mcap", std::process::id()));
    let output = std::process::Command::new(env!("CARGO_BIN_EXE_datasets"))
        .args([
            "generate",
            "--preset",
            "dynamic-iiwa14-paper",
            "--postures",
            "1",
            "--ideal",
        ])
        .arg("--out")
        .arg(&path)
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let bytes = std::fs::read(&path).unwrap();
    std::fs::remove_file(&path).unwrap();
    let d = decode(&bytes);
    let dynamics = d
        .truth
        .dynamics
        .as_ref()
        .expect("a dynamic trial's truth has its servo model");
    assert_eq!(dynamics.damping_nms_per_rad.len(), 1);
    assert_eq!(dynamics.damping_nms_per_rad[0].len(), 7);
    assert!(dynamics.damping_nms_per_rad[0].iter().all(|&d| d > 0.0));
    assert_eq!(dynamics.damping_ratio, vec![0.5; 7]);
    assert!(dynamics.step_s > 0.0 && dynamics.step_s <= dynamics.shortest_period_s / 20.0);
    assert!(dynamics.servo.contains("position servo"), "{}", dynamics.servo);
    let protocol = d.truth.protocol.as_ref().unwrap();
    assert!(protocol.physics.contains("servos"), "{}", protocol.physics);
    assert!(
        d.attachments.iter().any(|a| a.ends_with("iiwa14.urdf")),
        "{:?}",
        d.attachments
    );

    // Settled, the holds are the static equilibrium: the paper's loads fit to its secant truth.
    let overrides = nullstiff_datasets::TrialOverrides {
        postures: Some(1),
        ideal: true,
        ..Default::default()
    };
    let config = nullstiff_datasets::TrialPreset::named("dynamic-iiwa14-paper")
        .unwrap()
        .config(&overrides)
        .unwrap();
    let holds = holds(&d, &config);
    assert_eq!(holds.len(), 3);
    let (forces, dx): (Vec<_>, Vec<_>) = holds
        .iter()
        .map(|(_, f, dx)| (task_part(&Vector3::from(*f), 3), task_part(dx, 3)))
        .unzip();
    let design = LoadDesign::new(&forces);
    let kx_fit = invert_spd(&design.compliance(&design.fit(&forces, &dx).unwrap()), "C").unwrap();
    let rows = d.truth.postures[0].kx_secant_n_per_m.as_ref().unwrap();
    let kx_truth = DMatrix::from_fn(3, 3, |r, c| rows[r][c]);
    let error = (&kx_fit - &kx_truth).norm() / kx_truth.norm();
    assert!(error < 1e-6, "settled Kx is {error:e} off the static secant");
    // Each hold's first sample is short of the settled displacement: the servos lag the ramp.
    let p = &config.protocol;
    let ns = |s: f64| (s * 1e9) as u64;
    let loads = d
        .events
        .iter()
        .enumerate()
        .filter(|(_, e)| e.2 != "zero" && e.2 != "move");
    for ((i, (t, _, label, _)), (_, _, settled)) in loads.zip(&holds) {
        let reference = mean_position(&d, d.events[i - 1].0 + ns(0.2 * p.zero_s), *t);
        let start = mean_position(&d, t + ns(p.ramp_s), t + ns(p.ramp_s + 0.001)) - reference;
        let short = 1.0 - start.dot(settled) / settled.norm_squared();
        assert!(
            (0.005..0.05).contains(&short),
            "{label}: the hold starts {short:.4} short"
        );
    }
}
