//! The one-command demo: simulated rig → recorder → analysis → report, as separate processes.

use std::path::PathBuf;
use std::process::Command;

use nullstiff_datasets::{RobotDescription, Trial, TrialConfig};

#[test]
fn the_demo_pipeline_produces_a_report_whose_numbers_match_the_ground_truth() {
    let bin = nullstiff_e2e::bin("analyze")
        .unwrap()
        .parent()
        .unwrap()
        .to_path_buf();
    for b in ["datasets", "acquire"] {
        nullstiff_e2e::bin(b).unwrap();
    }
    let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("demo-{}", std::process::id()));
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scripts/demo");
    let status = Command::new("bash")
        .arg(&script)
        .env("BIN", &bin)
        .env("OUT", &out)
        .env("SPEED", "50")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&status.stdout);
    assert!(
        status.status.success(),
        "demo failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&status.stderr)
    );
    assert!(
        stdout.contains("report: ") && stdout.contains("report.html"),
        "{stdout}"
    );
    assert!(out.join("report/report.html").exists());
    // The recorder lost nothing, and the report carries its statistics.
    let report_text = std::fs::read_to_string(out.join("report/report.json")).unwrap();
    let report: serde_json::Value = serde_json::from_str(&report_text).unwrap();
    let recorder = report["recorder"].as_array().unwrap();
    assert!(recorder.len() >= 4, "recorder statistics per topic: {recorder:?}");
    for row in recorder {
        assert_eq!(row["gaps"], 0, "{row}");
        assert_eq!(row["dropped"], 0, "{row}");
    }
    // The report's numbers against the trial's ground truth (the same plan `datasets publish` ran).
    let source = RobotDescription::read("sia10f-planar").unwrap();
    let truth = Trial::plan(source.robot().clone(), TrialConfig::default())
        .unwrap()
        .ground_truth()
        .unwrap();
    let postures = report["postures"].as_array().unwrap();
    assert_eq!(postures.len(), truth.postures.len());
    for (p, t) in postures.iter().zip(&truth.postures) {
        let kx: Vec<Vec<f64>> = serde_json::from_value(p["kx"].clone()).unwrap();
        let e = nullstiff_e2e::relative_error(&kx, &t.kx_n_per_m);
        assert!(
            e < 0.01,
            "posture {}: Kx {:.3} % off the truth",
            t.index,
            100.0 * e
        );
    }
    let identified: Vec<Option<f64>> =
        serde_json::from_value(report["joint_stiffness"]["values"].clone()).unwrap();
    for (k, t) in identified.iter().zip(&truth.joint_stiffness_nm_per_rad) {
        assert!((k.unwrap() - t).abs() / t < 0.02, "joint stiffness {k:?} vs {t}");
    }
}
