//! The `analyze` binary as a user runs it.

use std::process::Command;

fn output(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_analyze"))
        .args(args)
        .output()
        .unwrap()
}

fn analyze(args: &[&str]) -> (bool, String, String) {
    let out = output(args);
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

#[test]
fn paper_prints_our_steps_beside_the_papers() {
    let dir = format!("{}/paper-{}", env!("CARGO_TARGET_TMPDIR"), std::process::id());
    let (ok, stdout, _) = analyze(&["paper", "--out", &dir]);
    assert!(ok);
    assert!(
        stdout.contains("kx = kxd at step") && stdout.contains("241") && stdout.contains("359"),
        "{stdout}"
    );
    assert!(std::path::Path::new(&dir).join("README.md").exists(), "{stdout}");
    let (ok, json, _) = analyze(&["paper", "--json", "--out", &dir]);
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

fn sample(name: &str) -> String {
    format!("{}/../datasets/samples/{name}", env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn fit_and_compare_give_the_documented_json_shapes() {
    let file = sample("sia10f-planar.mcap");
    let (ok, json, err) = analyze(&["fit", &file, "--json"]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    let postures = v["postures"].as_array().unwrap();
    assert_eq!(postures.len(), 4);
    for (i, p) in postures.iter().enumerate() {
        assert_eq!(p["index"].as_u64().unwrap(), i as u64);
        assert_eq!(p["q"].as_array().unwrap().len(), 3);
        assert_eq!(p["kx"].as_array().unwrap().len(), 2);
        assert_eq!(p["kx_stderr"][1].as_array().unwrap().len(), 2);
        assert!(p["samples"].as_u64().unwrap() > 100);
        // The keys of issue 14: the loads used, what Kx is, the intervals' method, the effective
        // samples, the hysteresis per load with its cause, the elastic Kx only where friction makes it differ.
        assert_eq!(
            p["protocol"]["loads"],
            serde_json::json!(["x+", "x-", "y+", "y-"])
        );
        assert_eq!(p["protocol"]["sides"], "two-sided");
        assert!(p["protocol"]["kx_is"].as_str().unwrap().contains("tangent"));
        assert!(p["interval_method"].as_str().unwrap().contains("AR(1)"));
        let effective = p["effective_samples"].as_f64().unwrap();
        assert!(effective > 10.0 && effective <= p["samples"].as_f64().unwrap());
        let hysteresis = p["hysteresis"].as_array().unwrap();
        assert_eq!(hysteresis.len(), 4);
        for key in [
            "set_m",
            "set_stderr_m",
            "loop_width_m",
            "loop_width_stderr_m",
            "loop_fraction",
        ] {
            assert!(hysteresis[0][key].is_f64(), "{key}");
        }
        // No friction in this trial: no loop to explain, so no elastic Kx beside the secant.
        assert_eq!(hysteresis[0]["cause"], "no_loop");
        assert!(p["kx_elastic"].is_null() && p["kx_elastic_stderr"].is_null());
        assert_eq!(p["even_order"].as_array().unwrap().len(), 2);
        assert_eq!(p["file"], file.as_str());
    }
    assert!(v["warnings"].is_array());
    let (ok, json, err) = analyze(&["compare", &file, "--identify", "--kxd", "30000,20000", "--json"]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(v["joint_stiffness"]["source"], "identified");
    assert_eq!(v["joint_stiffness"]["values"].as_array().unwrap().len(), 3);
    assert_eq!(v["joint_stiffness"]["stderr"].as_array().unwrap().len(), 3);
    let p0 = &v["postures"][0];
    assert_eq!(p0["kx_predicted"].as_array().unwrap().len(), 2);
    assert!(p0["error_rel"].as_f64().unwrap() < 0.02);
    assert_eq!(v["optimum"]["optima"].as_array().unwrap().len(), 2);
    // The terminal table names the error columns.
    let (ok, table, _) = analyze(&["compare", &file]);
    assert!(
        ok && table.contains("err series") && table.contains("joint stiffness nominal"),
        "{table}"
    );
}

#[test]
fn optimize_and_batch_work_from_the_command_line() {
    let (ok, json, err) = analyze(&[
        "optimize",
        "--robot",
        "sia10f-planar",
        "--kxd",
        "30000,15000",
        "--q0",
        "0.2,1.1,0.9",
        "--json",
    ]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    let o = &v["optima"][0];
    assert_eq!(o["criterion"], "offdiag");
    assert!(o["value"].as_f64().unwrap() <= o["start_value"].as_f64().unwrap());
    let out = format!("{}/batch-{}.csv", env!("CARGO_TARGET_TMPDIR"), std::process::id());
    let pattern = sample("*.mcap");
    let bogus = format!("{}/not-a-trial.mcap", env!("CARGO_TARGET_TMPDIR"));
    std::fs::write(&bogus, b"garbage").unwrap();
    let (ok, stdout, err) = analyze(&["batch", &pattern, &bogus, "--out", &out]);
    assert!(ok, "{err}");
    assert!(
        stdout.contains("3 files, 10 postures")
            && stdout.contains("failed:")
            && stdout.contains("not-a-trial.mcap"),
        "{stdout}"
    );
    let csv = std::fs::read_to_string(&out).unwrap();
    assert_eq!(csv.lines().count(), 11, "header + one row per (file, posture)");
    assert!(csv.lines().next().unwrap().starts_with("file,posture,"));
    // Files are analysed in parallel; the rows keep the order they were given in.
    let mut files: Vec<&str> = csv.lines().skip(1).filter_map(|l| l.split(',').next()).collect();
    files.dedup();
    let names: Vec<&str> = files.iter().filter_map(|f| f.rsplit('/').next()).collect();
    assert_eq!(
        names,
        ["mrr-r1.mcap", "sia10f-planar.mcap", "sia10f.mcap"],
        "{csv}"
    );
}

#[test]
fn exit_status_is_0_on_success_1_on_a_data_error_2_on_a_usage_error() {
    let status = output;
    let help = status(&["--help"]);
    assert_eq!(help.status.code(), Some(0));
    let text = String::from_utf8_lossy(&help.stdout);
    assert!(
        text.contains("Exit status: 0") && text.contains("2 on a usage error"),
        "{text}"
    );
    assert_eq!(
        status(&["predict", "--robot", "ur5", "--q", "0,0"]).status.code(),
        Some(1)
    );
    assert_eq!(status(&["predict", "--q", "0,0"]).status.code(), Some(2));
    assert_eq!(status(&["no-such-command"]).status.code(), Some(2));
}

#[test]
fn live_refuses_what_it_cannot_work_with_before_it_subscribes() {
    let code = |args: &[&str]| {
        let out = output(args);
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    let robot = ["--robot", "sia10f-planar"];
    for (extra, named) in [
        (&[][..], "--robot"),
        (
            &[robot[0], robot[1], "--target-rel-ci", "5"][..],
            "--target-rel-ci 5",
        ),
        (&[robot[0], robot[1], "--kxd", "1,2,3"][..], "--kxd"),
    ] {
        let args: Vec<&str> = ["live", "--rig", "cli"]
            .into_iter()
            .chain(extra.iter().copied())
            .collect();
        let (status, err) = code(&args);
        assert_eq!(status, Some(1), "{args:?}: {err}");
        assert!(err.contains(named), "{args:?}: {err}");
    }
    let (status, _) = code(&["live", "--robot", "sia10f-planar"]);
    assert_eq!(status, Some(2), "--rig is required");
}

/// A bare URDF as `--robot`: with several leaf links the error lists them and asks for `--tip`;
/// with `--tip` the chain to that link is the robot.
#[test]
fn a_bare_urdf_with_several_leaves_takes_its_tip_from_the_flag() {
    let path = format!(
        "{}/two-leaves-{}.urdf",
        env!("CARGO_TARGET_TMPDIR"),
        std::process::id()
    );
    std::fs::write(
        &path,
        r#"<robot name="two">
            <link name="base"/><link name="a"/><link name="l1"/><link name="l2"/><link name="tool"/>
            <joint name="ja" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 1 0"/>
              <origin xyz="0 0 0.2"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
            <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
              <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
            <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><axis xyz="0 0 1"/>
              <origin xyz="0.4 0 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
            <joint name="j3" type="fixed"><parent link="l2"/><child link="tool"/><origin xyz="0.3 0 0"/></joint>
          </robot>"#,
    )
    .unwrap();
    let predict = |tip: Option<&str>| {
        let mut args = vec![
            "predict",
            "--robot",
            &path,
            "--task",
            "xy",
            "--q",
            "0.1,0.8",
            "--joint-stiffness",
            "100,100",
        ];
        if let Some(tip) = tip {
            args.extend(["--tip", tip]);
        }
        analyze(&args)
    };
    let (ok, _, err) = predict(None);
    assert!(
        !ok && err.contains("leaf links (a, tool)") && err.contains("--tip"),
        "{err}"
    );
    let (ok, stdout, err) = predict(Some("tool"));
    assert!(ok, "{err}");
    assert!(stdout.contains("Kx"), "{stdout}");
    let (ok, _, err) = predict(Some("c"));
    assert!(!ok && err.contains("`c`"), "{err}");
}

/// `analyze plan --json --out`: the keys labs script against, and a plan file that is never written
/// over; a bad load is a usage-free error (exit 1) that names it.
#[test]
fn plan_prints_its_postures_beside_the_even_spread_and_writes_the_plan_file() {
    let path = format!("{}/plan-{}.toml", env!("CARGO_TARGET_TMPDIR"), std::process::id());
    let _ = std::fs::remove_file(&path);
    let args = [
        "plan",
        "--robot",
        "sia10f-planar",
        "--postures",
        "3",
        "--loads",
        "x+,x-,y+,y-",
        "--json",
        "--out",
        &path,
    ];
    let (ok, stdout, err) = analyze(&args);
    assert!(ok, "{err}");
    let json: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(json["postures"].as_array().unwrap().len(), 3);
    assert_eq!(json["postures"][0]["q"].as_array().unwrap().len(), 3);
    assert!(json["postures"][0]["coordinate"].is_f64());
    assert_eq!(json["loads"].as_array().unwrap().len(), 4);
    assert_eq!(
        json["predicted"]["joint_relative_stderr"]
            .as_array()
            .unwrap()
            .len(),
        3
    );
    assert_eq!(json["baseline"]["postures"].as_array().unwrap().len(), 3);
    assert!(json["baseline"]["joint_relative_stderr"][2].is_f64());
    let plan = std::fs::read_to_string(&path).unwrap();
    assert!(
        plan.contains("criterion = \"d-optimal\"") && plan.contains("[[postures]]"),
        "{plan}"
    );
    let (ok, _, err) = analyze(&args);
    assert!(!ok && err.contains("exists already"), "{err}");
    assert_eq!(
        std::fs::read_to_string(&path).unwrap(),
        plan,
        "the plan file is unchanged"
    );
    let out = output(&["plan", "--robot", "sia10f-planar", "--loads", "q+"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("`q+`"));
}

#[test]
fn issue_32_plan_like_reads_a_recording_and_names_one_it_cannot_read() {
    let file = sample("sia10f-planar.mcap");
    let (ok, stdout, err) = analyze(&[
        "plan",
        "--robot",
        "sia10f-planar",
        "--postures",
        "2",
        "--like",
        &file,
        "--tracker-hz",
        "300",
        "--json",
    ]);
    assert!(ok, "{err}");
    let json: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(json["timing"]["tracker_hz"], 300.0);
    assert_eq!(
        json["timing_source"],
        format!("like:{file}; flags: tracker_hz"),
        "{json}"
    );
    assert!(json["timing"]["tracker_noise_m"].as_f64().unwrap() > 0.0);
    assert_eq!(json["like"]["file"], file.as_str());

    let (ok, _, err) = analyze(&["plan", "--robot", "sia10f-planar", "--like", "missing.mcap"]);
    assert!(!ok && err.contains("`missing.mcap`"), "{err}");
    assert_eq!(
        output(&["plan", "--robot", "sia10f-planar", "--like", "missing.mcap"])
            .status
            .code(),
        Some(1)
    );
    let garbage = format!(
        "{}/garbage-{}.mcap",
        env!("CARGO_TARGET_TMPDIR"),
        std::process::id()
    );
    std::fs::write(&garbage, b"\x89MCAP0\r\n not a recording at all \x00\xff\xfe").unwrap();
    let out = output(&["plan", "--robot", "sia10f-planar", "--like", &garbage]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains(&format!("`{garbage}`")) && !err.contains("panicked"),
        "{err}"
    );
    std::fs::remove_file(&garbage).unwrap();
}
