//! The `analyze` binary as a user runs it.

use std::process::Command;

fn analyze(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_analyze"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

#[test]
fn paper_prints_our_steps_beside_the_papers() {
    let (ok, stdout, _) = analyze(&["paper"]);
    assert!(ok);
    assert!(
        stdout.contains("kx = kxd at step") && stdout.contains("241") && stdout.contains("359"),
        "{stdout}"
    );
    let (ok, json, _) = analyze(&["paper", "--json"]);
    assert!(ok);
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert!(v["stiffness_reached_at"].as_u64().unwrap() < v["position_reached_at"].as_u64().unwrap());
    approx::assert_relative_eq!(
        v["kx_final_series_n_per_m"].as_f64().unwrap(),
        500.0,
        max_relative = 1e-6
    );
}

#[test]
fn predict_gives_the_documented_json_shape() {
    let (ok, json, err) = analyze(&[
        "predict",
        "--robot",
        "sia10f-planar",
        "--q",
        "0.3,1.2,-0.9",
        "--joint-stiffness",
        "4e4,2.5e4,1.2e4",
        "--json",
    ]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    let kx = v["kx"].as_array().unwrap();
    assert_eq!(kx.len(), 2);
    let (k01, k10) = (kx[0][1].as_f64().unwrap(), kx[1][0].as_f64().unwrap());
    approx::assert_relative_eq!(k01, k10, max_relative = 1e-9);
    assert!(kx[0][0].as_f64().unwrap() > 0.0 && kx[1][1].as_f64().unwrap() > 0.0);
}

#[test]
fn bad_input_names_the_cause() {
    let (ok, _, err) = analyze(&["predict", "--robot", "ur5", "--q", "0,0"]);
    assert!(!ok);
    assert!(
        err.contains("unknown robot preset `ur5`") && err.contains("sia10f-planar"),
        "{err}"
    );
    let (ok, _, err) = analyze(&["predict", "--robot", "sia10f-planar", "--q", "0,1"]);
    assert!(!ok);
    assert!(err.contains("expected 3 values, got 2"), "{err}");
    let (ok, _, err) = analyze(&["predict", "--robot", "sia10f-planar", "--q", "0,zero,1"]);
    assert!(!ok);
    assert!(err.contains("--q"), "{err}");
    let (ok, _, err) = analyze(&["predict", "--robot", "sia10f-planar", "--q", "0,0,0"]);
    assert!(!ok);
    assert!(err.contains("ill-conditioned"), "{err}");
    let (ok, _, err) = analyze(&["predict", "--robot", "/nonexistent/arm.toml", "--q", "0"]);
    assert!(!ok);
    assert!(
        err.contains("`/nonexistent/arm.toml`") && err.contains("No such file"),
        "{err}"
    );
}
