//! Sample report inputs for the tests: synthetic trials built from the model (postures on one TCP
//! point's self-motion, ground truth, "measured" values with a fixed perturbation), committed as JSON
//! fixtures so that the tests do not depend on the model's optimiser. Regenerate them with
//! `cargo test -p nullstiff-reports --test report -- --ignored regenerate_fixtures`.
#![allow(dead_code, unreachable_pub)]

use std::path::PathBuf;

use nalgebra::{DMatrix, DVector, dvector};
use nullstiff_model::{
    Criterion, JointStiffnessChoice, Robot, SelfMotionOptions, StiffnessMap, optimize_self_motion,
    self_motion_coordinate, tcp_stiffness, trace_self_motion,
};
use nullstiff_reports::{RecorderRow, ReportInput};
use nullstiff_schemas::results::{
    ComparedPosture, Comparison, CriterionOptimum, Identifiability, IdentificationModel, JointStiffness,
    LoadPoint, Optimum, PostureFit, StiffnessOrigin,
};
use nullstiff_schemas::ros::TopicStats;

/// Text that must come out escaped everywhere.
pub const HOSTILE: &str = "<script>alert(1)</script>";
/// Ampersand and quotes.
pub const QUOTES: &str = "Tom & \"Jerry's\" rig";

pub const PRESETS: [&str; 2] = ["sia10f-planar", "mrr-r1"];

pub fn fixture_path(preset: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("tests/fixtures/{preset}-report-input.json"))
}

/// The committed fixture of a preset.
pub fn fixture(preset: &str) -> (ReportInput, Robot) {
    let text = std::fs::read_to_string(fixture_path(preset)).unwrap();
    (
        serde_json::from_str(&text).unwrap(),
        Robot::preset(preset).unwrap(),
    )
}

/// A fresh output folder under the test target's temp dir.
pub fn out_dir(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// The figures a report of each preset must have.
pub fn expected_figures(preset: &str) -> Vec<&'static str> {
    let mut names = vec![
        "robot",
        "force-displacement",
        "kx-comparison",
        "joint-stiffness",
        "cost-landscape",
    ];
    if preset == "mrr-r1" {
        names.extend(["potential-field", "stiffness-map", "fig9-nullspace-trajectory"]);
    }
    names
}

/// Builds the sample input of a preset from the model.
pub fn build_sample(preset: &str) -> ReportInput {
    let robot = Robot::preset(preset).unwrap();
    let m = robot.task().dim();
    let nominal = robot.nominal_joint_stiffness.clone().unwrap();
    let truth = nominal.component_mul(&DVector::from_fn(nominal.len(), |i, _| [1.12, 0.9, 1.05][i % 3]));
    let q0 = match preset {
        "mrr-r1" => dvector![0.4, 1.3],
        _ => dvector![0.3, 1.2, -0.9],
    };
    // Four postures spread along the self-motion of q0's TCP point, as in the paper's experiment.
    let curve = trace_self_motion(&robot, &q0, &SelfMotionOptions::default()).unwrap();
    let picks = [0.0, 0.2, 0.45, 0.7].map(|f| ((curve.points.len() - 1) as f64 * f) as usize);
    let start = curve.points.iter().position(|p| p.arc_rad == 0.0).unwrap();
    let mut postures = Vec::new();
    for (index, &k) in std::iter::once(&start).chain(picks[1..].iter()).enumerate() {
        let q = DVector::from_column_slice(&curve.points[k].q);
        let j = robot.kinematics(&q).unwrap().jacobian();
        let kx_true = tcp_stiffness(&j, &truth, StiffnessMap::SeriesCompliance).unwrap();
        let predicted = tcp_stiffness(&j, &nominal, StiffnessMap::SeriesCompliance).unwrap();
        // A fixed, posture-dependent "measurement error" of a few per cent.
        let noise = DMatrix::from_fn(m, m, |r, c| {
            1.0 + 0.03 * ((index * 7 + r * 3 + c * 5) as f64).sin()
        });
        let mut kx = kx_true.component_mul(&noise);
        kx = (&kx + kx.transpose()) * 0.5;
        let stderr = kx.map(|v| 0.015 * v.abs() + 20.0);
        let compliance = kx.clone().try_inverse().unwrap();
        let mut loads = Vec::new();
        for a in 0..m {
            for sign in [1.0, -1.0] {
                for level in [20.0, 40.0] {
                    let mut f = DVector::zeros(m);
                    f[a] = sign * level;
                    let x = &compliance * &f;
                    let name = ["x", "y", "z"][a];
                    loads.push(LoadPoint {
                        label: format!("{name}{}{level}", if sign > 0.0 { "+" } else { "-" }),
                        force_n: f,
                        displacement_m: x,
                        samples: 500,
                        ..LoadPoint::default()
                    });
                }
            }
        }
        let rel = |a: &DMatrix<f64>, b: &DMatrix<f64>| (a - b).norm() / b.norm();
        let z95 = 1.959_963_984_540_054;
        postures.push(ComparedPosture {
            file: "/data/trials/2025-01-02/trial-001.mcap".into(),
            fit: PostureFit {
                index,
                q: q.clone(),
                kx_ci95_low: &kx - &stderr * z95,
                kx_ci95_high: &kx + &stderr * z95,
                compliance_stderr: compliance.map(|c| 0.015 * c.abs()),
                compliance_m_per_n: compliance,
                kx_stderr: stderr,
                samples: 500 * loads.len(),
                r2: 0.9991 - 0.0002 * index as f64,
                residual_rms_m: 2.0e-6,
                load_condition: 1.0,
                loads,
                kx: kx.clone(),
                effective_samples: 120.0,
                ..PostureFit::default()
            },
            // Left out of the identification, a posture is predicted a little worse than in-sample.
            error_rel_loo: Some(rel(
                &kx,
                &(&predicted * (1.0 + 0.02 * (index as f64 + 1.0).cos())),
            )),
            kx_predicted_loo: Some(&predicted * (1.0 + 0.02 * (index as f64 + 1.0).cos())),
            kx_predicted_cct: &predicted * 1.01,
            error_rel: rel(&kx, &predicted),
            error_rel_cct: rel(&kx, &(&predicted * 1.01)),
            kx_predicted: predicted,
            error_rel_true: Some(rel(&kx, &kx_true)),
            kx_true: Some(kx_true),
            self_motion_coordinate: self_motion_coordinate(&robot, &q).unwrap(),
        });
    }
    let kxd = postures
        .iter()
        .map(|p| p.fit.kx.clone())
        .fold(DMatrix::zeros(m, m), |a, k| a + k)
        / postures.len() as f64;
    let criteria = [
        Criterion::OffDiagonal { kxd: kxd.clone() },
        Criterion::Mismatch {
            kxd: kxd.clone(),
            joint_stiffness: JointStiffnessChoice::Given(nominal.clone()),
            map: StiffnessMap::SeriesCompliance,
        },
    ];
    let optima = criteria
        .iter()
        .map(|c| {
            let o = optimize_self_motion(&robot, &q0, c, &SelfMotionOptions::default()).unwrap();
            let q = DVector::from_column_slice(&o.q);
            let j = robot.kinematics(&q).unwrap().jacobian();
            CriterionOptimum {
                criterion: c.name().into(),
                self_motion_coordinate: self_motion_coordinate(&robot, &q).unwrap(),
                q,
                value: o.value,
                start_value: o.start_value,
                kx_predicted: tcp_stiffness(&j, &nominal, StiffnessMap::SeriesCompliance).unwrap(),
                // Every 4th point keeps the fixture small; the curve stays smooth at 0.04 rad.
                curve: o.curve.map(|c| c.into_iter().step_by(4).collect()),
            }
        })
        .collect();
    let file = "/data/trials/2025-01-02/trial-001.mcap".to_string();
    ReportInput {
        title: format!("Stiffness validation: {preset} (4 postures) {QUOTES}"),
        files: vec![file.clone()],
        trial_metadata: vec![vec![
            ("date".into(), "2025-01-02T10:11:12Z".into()),
            ("operator".into(), QUOTES.into()),
            ("notes".into(), format!("synthetic trial {HOSTILE}")),
            ("robot_preset".into(), preset.into()),
        ]],
        recorder: vec![
            RecorderRow {
                file: file.clone(),
                stats: TopicStats {
                    topic: "wrench".into(),
                    received: 12000,
                    sequence_gaps: 0,
                    dropped: 0,
                    flagged: 0,
                    out_of_order: 0,
                },
            },
            RecorderRow {
                file: file.clone(),
                stats: TopicStats {
                    topic: format!("tcp_pose {HOSTILE}"),
                    received: 11998,
                    sequence_gaps: 1,
                    dropped: 2,
                    flagged: 3,
                    out_of_order: 1,
                },
            },
        ],
        joint_names: robot.joints().iter().map(|j| j.name.clone()).collect(),
        nominal_joint_stiffness: Some(nominal.clone()),
        true_joint_stiffness: Some(truth),
        recording_topics: None,
        comparison: Comparison {
            postures,
            joint_stiffness: JointStiffness {
                values: nominal.iter().map(|&v| Some(v * 1.02)).collect(),
                stderr: nominal.iter().map(|&v| Some(v * 0.03)).collect(),
                source: StiffnessOrigin::Identified,
                identifiability: Some(Identifiability {
                    rank: robot.dof(),
                    condition: 4.2,
                    relative_stderr: vec![0.03 / 1.02; robot.dof()],
                    poorly_observed: Vec::new(),
                    model: IdentificationModel::Loaded,
                    play_rad: Vec::new(),
                }),
                at_bound: Vec::new(),
                compliance_covariance: None,
            },
            optimum: Some(Optimum {
                kxd,
                optima,
                verified: None,
            }),
            robot: preset.into(),
            task: robot.task().name(),
            warnings: vec![format!(
                "{file}: posture 2 plateau x+40 is short {HOSTILE} & more"
            )],
        },
    }
}
