//! A trial that runs itself: `analyze plan` → `acquire run` driving the simulated controller
//! (`datasets publish --ros2 --controller`, which applies each load the run asks for) over real DDS on
//! loopback, while `acquire ros2` bridges its topics and `acquire record` records → `analyze compare
//! --identify`. And the run's safety stops: joint names that do not match, Ctrl-C/SIGTERM during a
//! move, joint states that stop arriving. And `--rmw cyclonedds` against a controller on Cyclone DDS
//! (its Python binding) that serves the action as rmw_cyclonedds maps it.
//!
//! Each test has its own ROS 2 domain, `ROS_LOCALHOST_ONLY=1` and the static peer 127.0.0.1, as the
//! bridge's tests do.

use std::path::Path;
use std::time::Duration;

use anyhow::{Context, Result, ensure};
use nullstiff_e2e::{Proc, bin, messages_by_topic, rig, start_recorder};

const WATCHDOG: Duration = Duration::from_secs(240);
const ENV: [(&str, &str); 1] = [("ROS_LOCALHOST_ONLY", "1")];
const ROBOT: &str = "sia10f-planar";
const CONTROLLER: &str = "/arm_controller";
/// A desired TCP stiffness the planar arm's self-motion can approach (N/m).
const KXD: &str = "200000,100000";

/// `analyze plan` of two postures with short holds into `dir/plan.toml`.
fn plan(dir: &Path) -> Result<std::path::PathBuf> {
    plan_of(
        dir,
        &[
            "--loads", "x+,y+", "--hold-s", "1.2", "--ramp-s", "0.3", "--zero-s", "0.8",
        ],
    )
}

/// `analyze plan` of two postures with `loads_and_timing` into `dir/plan.toml`.
fn plan_of(dir: &Path, loads_and_timing: &[&str]) -> Result<std::path::PathBuf> {
    let path = dir.join("plan.toml");
    let out = std::process::Command::new(bin("analyze")?)
        .args(["plan", "--robot", ROBOT, "--at", "0.55,0.25", "--postures", "2"])
        .args(loads_and_timing)
        .arg("--out")
        .arg(&path)
        .output()?;
    ensure!(
        out.status.success(),
        "plan: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    Ok(path)
}

/// The simulated controller, started when it says so.
fn start_controller(rig: &str, domain: u16, plan: &Path, extra: &[&str]) -> Result<Proc> {
    let (domain, plan) = (domain.to_string(), plan.to_string_lossy().into_owned());
    let mut args = vec![
        "publish",
        "--robot",
        ROBOT,
        "--plan",
        &plan,
        "--rig",
        rig,
        "--ros2",
        "--domain-id",
        &domain,
        "--peer",
        "127.0.0.1",
    ];
    if !extra.contains(&"--motoros2") {
        args.extend(["--controller", CONTROLLER]);
    }
    args.extend_from_slice(extra);
    let mut proc = Proc::spawn_with_env(&bin("datasets")?, &args, &ENV)?;
    proc.wait_line(Duration::from_secs(60), |l| {
        l.starts_with("simulated controller:")
    })?;
    Ok(proc)
}

/// `acquire ros2` of the simulated rig's topics onto its services, started when it says so.
fn start_bridge(rig: &str, domain: u16) -> Result<Proc> {
    let domain = domain.to_string();
    let args = [
        "ros2",
        "--rig",
        rig,
        "--robot",
        ROBOT,
        "--domain-id",
        &domain,
        "--peer",
        "127.0.0.1",
    ];
    let mut bridge = Proc::spawn_with_env(&bin("acquire")?, &args, &ENV)?;
    bridge.wait_line(Duration::from_secs(60), |l| l.starts_with("ros2: ROS 2 domain"))?;
    Ok(bridge)
}

/// `acquire run` of the plan, with timed loads unless `extra` says otherwise.
fn start_run(rig: &str, domain: u16, plan: &Path, extra: &[&str]) -> Result<Proc> {
    let (domain, plan) = (domain.to_string(), plan.to_string_lossy().into_owned());
    let mut args = vec![
        "run",
        &plan,
        "--rig",
        rig,
        "--domain-id",
        &domain,
        "--peer",
        "127.0.0.1",
        // Two cores shared with the rest of the suite: a second of silence is not yet a dead driver.
        "--stale-s",
        "3",
    ];
    if !extra.contains(&"--max-speed") {
        args.extend(["--max-speed", "1.0"]);
    }
    if !extra.contains(&"--motoros2") && !extra.contains(&"--controller") {
        args.extend(["--controller", CONTROLLER]);
    }
    if !extra.contains(&"--loads") {
        args.extend(["--loads", "timed"]);
    }
    args.extend_from_slice(extra);
    Proc::spawn_with_env(&bin("acquire")?, &args, &ENV)
}

#[test]
fn a_planned_trial_runs_itself_over_ros2_and_its_recording_identifies_the_joints() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let (rig, domain) = (rig("closed-loop"), 71);
    let plan = plan(dir.path())?;
    let controller = start_controller(&rig, domain, &plan, &[])?;
    let bridge = start_bridge(&rig, domain)?;
    let out = dir.path().join("run.mcap");
    let recorder = start_recorder(&out, &rig, &["--robot", ROBOT])?;
    let run = start_run(&rig, domain, &plan, &[])?;
    let (status, stdout, stderr) = run.wait(WATCHDOG)?;
    ensure!(status.success(), "run failed:\n{stdout}\n{}", stderr.join("\n"));
    ensure!(stdout.contains("ran 2 postures with 4 loads"), "{stdout}");
    // The last zero plateau is over when the run ends; the bridge forwards what is in flight.
    std::thread::sleep(Duration::from_millis(500));
    recorder.signal("INT")?;
    let (status, _, stderr) = recorder.wait(WATCHDOG)?;
    ensure!(status.success(), "record failed:\n{}", stderr.join("\n"));

    // The optimum for Kxd, planned from the trial's identification, driven to and measured.
    let verify_plan = dir.path().join("verify.toml");
    let planned = std::process::Command::new(bin("analyze")?)
        .args(["plan", "--robot", ROBOT, "--optimum-of"])
        .arg(&out)
        .args([
            "--kxd", KXD, "--loads", "x+,y+", "--hold-s", "1.2", "--ramp-s", "0.3", "--zero-s", "0.8",
        ])
        .arg("--out")
        .arg(&verify_plan)
        .output()?;
    ensure!(
        planned.status.success(),
        "{}",
        String::from_utf8_lossy(&planned.stderr)
    );
    let verify_out = dir.path().join("verify.mcap");
    let recorder = start_recorder(&verify_out, &rig, &["--robot", ROBOT])?;
    let (status, stdout, stderr) = start_run(&rig, domain, &verify_plan, &[])?.wait(WATCHDOG)?;
    ensure!(
        status.success(),
        "verify run failed:\n{stdout}\n{}",
        stderr.join("\n")
    );
    std::thread::sleep(Duration::from_millis(500));
    recorder.signal("INT")?;
    let (status, _, stderr) = recorder.wait(WATCHDOG)?;
    ensure!(status.success(), "record failed:\n{}", stderr.join("\n"));
    bridge.signal("INT")?;
    controller.signal("TERM")?;
    let (_, _, controller_log) = controller.wait(WATCHDOG)?;
    ensure!(
        controller_log
            .iter()
            .filter(|l| l.starts_with("following a goal"))
            .count()
            == 3,
        "{}",
        controller_log.join("\n")
    );

    let bytes = std::fs::read(&out)?;
    let events = messages_by_topic(&bytes)?
        .remove("/trial/events")
        .context("no events recorded")?;
    let moves = events
        .iter()
        .filter(|m| String::from_utf8_lossy(&m.data).contains("self-motion to posture"))
        .count();
    ensure!(moves == 2, "{moves} move events");

    let compared = std::process::Command::new(bin("analyze")?)
        .args(["compare", "--robot", ROBOT, "--identify", "--json"])
        .arg(&out)
        .output()?;
    ensure!(
        compared.status.success(),
        "compare: {}",
        String::from_utf8_lossy(&compared.stderr)
    );
    let json: serde_json::Value = serde_json::from_slice(&compared.stdout)?;
    let postures = json["postures"].as_array().context("postures")?;
    ensure!(postures.len() == 2, "{} postures found", postures.len());
    let plan_text = std::fs::read_to_string(&plan)?;
    let planned = nullstiff_schemas::plan::Plan::parse(&plan_text).map_err(anyhow::Error::msg)?;
    for (fit, want) in postures.iter().zip(&planned.postures) {
        let q: Vec<f64> = serde_json::from_value(fit["q"].clone())?;
        let off = q
            .iter()
            .zip(&want.q)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        // The joints read on the link side deflect under load: within a milliradian of the plan.
        ensure!(
            off < 1e-3,
            "posture {q:?} is {off} rad from the plan's {:?}",
            want.q
        );
    }
    // The simulated arm has the preset's nominal joint stiffness.
    let nominal = nullstiff_model::Robot::preset(ROBOT)?
        .nominal_joint_stiffness
        .context("nominal stiffness")?;
    let identified: Vec<f64> = serde_json::from_value(json["joint_stiffness"]["values"].clone())?;
    for (k, truth) in identified.iter().zip(nominal.iter()) {
        ensure!(
            (k / truth - 1.0).abs() < 0.02,
            "identified {identified:?}, nominal {nominal:?}"
        );
    }

    // The target: the Kx measured at the optimum within 1 % of its prediction.
    let verified = std::process::Command::new(bin("analyze")?)
        .args([
            "compare",
            "--robot",
            ROBOT,
            "--identify",
            "--json",
            "--kxd",
            KXD,
            "--verify",
        ])
        .arg(&verify_out)
        .arg(&out)
        .output()?;
    ensure!(
        verified.status.success(),
        "{}",
        String::from_utf8_lossy(&verified.stderr)
    );
    let json: serde_json::Value = serde_json::from_slice(&verified.stdout)?;
    let v = &json["optimum"]["verified"];
    eprintln!("verified optimum: {v}");
    let error = v["error_rel"].as_f64().context("error_rel")?;
    ensure!(
        error < 0.01,
        "measured {} against predicted {}: {error}",
        v["kx_measured"],
        v["kx_predicted"]
    );
    ensure!(v["distance_rad"].as_f64().is_some_and(|d| d < 1e-3), "{v}");
    // The identification's postures alone: the verify recording is not among them.
    ensure!(json["postures"].as_array().map(Vec::len) == Some(2), "{json}");
    let report_dir = dir.path().join("report");
    let report = std::process::Command::new(bin("analyze")?)
        .args(["report", "--robot", ROBOT, "--kxd", KXD, "--verify"])
        .arg(&verify_out)
        .arg("--out")
        .arg(&report_dir)
        .arg(&out)
        .output()?;
    ensure!(
        report.status.success(),
        "{}",
        String::from_utf8_lossy(&report.stderr)
    );
    let html = std::fs::read_to_string(report_dir.join("report.html"))?;
    ensure!(html.contains("Verified optimum"), "no Verified optimum section");
    Ok(())
}

#[test]
fn a_run_sends_nothing_to_unknown_joints_and_stops_with_exit_1_on_a_rejected_goal_a_signal_or_silent_joints()
-> Result<()> {
    let dir = tempfile::tempdir()?;
    let (rig, domain) = (rig("closed-loop-safety"), 72);
    let plan = plan(dir.path())?;
    // A simulated MotoROS2: `group_1/joint_1`, … are not the robot's names, and goals are taken only
    // in trajectory mode.
    let controller = start_controller(&rig, domain, &plan, &["--joint-prefix", "group_1/", "--motoros2"])?;
    let (status, _, stderr) = start_run(&rig, domain, &plan, &["--motoros2"])?.wait(WATCHDOG)?;
    ensure!(status.code() == Some(1), "{status}: {}", stderr.join("\n"));
    ensure!(
        stderr.iter().any(|l| l.contains("joint names do not match")),
        "{}",
        stderr.join("\n")
    );

    let robot = nullstiff_model::Robot::preset(ROBOT)?;
    let map = robot
        .joints()
        .iter()
        .map(|j| format!("group_1/{0}={0}", j.name))
        .collect::<Vec<_>>()
        .join(",");
    // The same action without trajectory mode: MotoROS2 rejects the goal, and the run stops.
    let (status, _, stderr) =
        start_run(&rig, domain, &plan, &["--controller", "/", "--joint-map", &map])?.wait(WATCHDOG)?;
    ensure!(status.code() == Some(1), "{status}: {}", stderr.join("\n"));
    ensure!(
        stderr.iter().any(|l| l.contains("rejected the goal")),
        "{}",
        stderr.join("\n")
    );

    // SIGTERM while the arm moves to the second posture: the goal is cancelled.
    let mut run = start_run(&rig, domain, &plan, &["--motoros2", "--joint-map", &map])?;
    run.wait_line(WATCHDOG, |l| l.starts_with("posture 1: moving"))?;
    std::thread::sleep(Duration::from_millis(300));
    run.signal("TERM")?;
    let (status, _, stderr) = run.wait(WATCHDOG)?;
    ensure!(status.code() == Some(1), "{status}: {}", stderr.join("\n"));
    ensure!(
        stderr.iter().any(|l| l.contains("stopped by sigterm")),
        "{}",
        stderr.join("\n")
    );

    // The driver dies during a load: the run stops within its staleness limit.
    let mut run = start_run(
        &rig,
        domain,
        &plan,
        &["--motoros2", "--joint-map", &map, "--hold-s", "30"],
    )?;
    run.wait_line(WATCHDOG, |l| l.contains("apply +40 N along x"))?;
    controller.signal("KILL")?;
    let (_, _, controller_log) = controller.wait(WATCHDOG)?;
    let started = std::time::Instant::now();
    let (status, _, stderr) = run.wait(Duration::from_secs(20))?;
    ensure!(status.code() == Some(1), "{status}: {}", stderr.join("\n"));
    ensure!(
        stderr.iter().any(|l| l.contains("stopped arriving")),
        "{}",
        stderr.join("\n")
    );
    ensure!(
        started.elapsed() < Duration::from_secs(12),
        "stopped after {:?}",
        started.elapsed()
    );
    // Two runs moved; the first, with the wrong names, sent nothing. The second's cancel was taken.
    // MotoROS2 was put in trajectory mode by the two runs that moved, not by the one that sent nothing.
    let modes = controller_log
        .iter()
        .filter(|l| l.contains("trajectory mode started"))
        .count();
    ensure!(
        modes == 2,
        "{modes} trajectory modes:\n{}",
        controller_log.join("\n")
    );
    let goals = controller_log
        .iter()
        .filter(|l| l.starts_with("following a goal"))
        .count();
    ensure!(goals == 3, "{goals} goals:\n{}", controller_log.join("\n"));
    ensure!(
        controller_log.iter().any(|l| l.contains("cancelled the goal")),
        "{}",
        controller_log.join("\n")
    );
    Ok(())
}

#[test]
fn a_plan_outside_the_joint_limits_is_refused_before_any_connection() -> Result<()> {
    let dir = tempfile::tempdir()?;
    // The SIA10F's URDF has limits (the planar chain's joints have none).
    let robot = nullstiff_model::Robot::preset("sia10f")?;
    let mut beyond = vec![0.0; robot.dof()];
    beyond[1] = robot.joints()[1].upper + 0.1;
    let plan = nullstiff_schemas::plan::Plan {
        robot: "sia10f".into(),
        tip_link: None,
        criterion: nullstiff_schemas::plan::PlanCriterion::DOptimal,
        loads: Vec::new(),
        postures: [vec![0.0; robot.dof()], beyond]
            .into_iter()
            .map(|q| nullstiff_schemas::plan::PlannedPosture { q, coordinate: 0.0 })
            .collect(),
        timing: nullstiff_schemas::plan::PlanTiming {
            hold_s: 1.0,
            ramp_s: 1.0,
            zero_s: 1.0,
            tracker_hz: 250.0,
            tracker_noise_m: 5e-6,
            tracker_noise_ar1: 0.0,
        },
    };
    let path = dir.path().join("plan.toml");
    std::fs::write(&path, toml::to_string(&plan)?)?;
    let (status, _, stderr) = start_run(&rig("closed-loop-limits"), 73, &path, &[])?.wait(WATCHDOG)?;
    ensure!(status.code() == Some(1), "{status}: {}", stderr.join("\n"));
    let all = stderr.join("\n");
    ensure!(
        all.contains("posture 1 of the plan") && all.contains("nothing was sent"),
        "{all}"
    );
    Ok(())
}

#[test]
fn a_controller_that_takes_trajectories_on_its_topic_is_driven_through_the_plan_and_held_on_sigterm()
-> Result<()> {
    let dir = tempfile::tempdir()?;
    let (rig, domain) = (rig("closed-loop-topic"), 77);
    let plan = plan_of(
        dir.path(),
        &[
            "--loads", "x+,y+", "--hold-s", "0.3", "--ramp-s", "0.1", "--zero-s", "0.3",
        ],
    )?;
    let controller = start_controller(&rig, domain, &plan, &[])?;
    let short = ["--topic-only"];
    let (status, stdout, stderr) = start_run(&rig, domain, &plan, &short)?.wait(WATCHDOG)?;
    ensure!(status.success(), "run failed:\n{stdout}\n{}", stderr.join("\n"));
    ensure!(stdout.contains("ran 2 postures with 4 loads"), "{stdout}");

    // SIGTERM while the arm moves back to the first posture: an empty trajectory holds it.
    let mut run = start_run(&rig, domain, &plan, &short)?;
    run.wait_line(WATCHDOG, |l| l.starts_with("posture 0: moving"))?;
    std::thread::sleep(Duration::from_millis(200));
    run.signal("TERM")?;
    let (status, _, stderr) = run.wait(WATCHDOG)?;
    ensure!(status.code() == Some(1), "{status}: {}", stderr.join("\n"));
    controller.signal("INT")?;
    let (_, _, log) = controller.wait(WATCHDOG)?;
    let count = |prefix: &str| log.iter().filter(|l| l.starts_with(prefix)).count();
    // One trajectory per move of the first run (the first, from where the arm stands, included) and
    // one of the second; no action goal.
    ensure!(
        count("following a trajectory of") == 3 && count("following a goal") == 0,
        "{}",
        log.join("\n")
    );
    ensure!(count("an empty trajectory: holding") == 1, "{}", log.join("\n"));
    Ok(())
}

#[test]
fn one_run_advances_each_load_when_the_live_analysis_has_seen_it_then_measures_the_optimum_it_identifies()
-> Result<()> {
    let dir = tempfile::tempdir()?;
    let (rig, domain) = (rig("closed-loop-live"), 78);
    let plan = plan(dir.path())?;
    // The verdict below is a 95 % statement about one draw of the sensors' noise, and the simulated
    // controller draws the same noise in every run: its streams are seeded by the trial's seed and
    // indexed by the time since it started, and this test's timeline repeats to a tenth of a second.
    // So the seed decides the verdict, not the run. Seed 1's draw puts the zero plateaus at the
    // optimum ~0.8 µm high in y (2σ each), Kxy there 2.5–2.8σ off its prediction: a verdict at the
    // edge of its interval that the run's start-up jitter tips either way. Seed 2's draw is a
    // typical one.
    let controller = start_controller(&rig, domain, &plan, &["--seed", "2"])?;
    // `analyze live`, which the run starts, reads the rig's iceoryx2 services: the bridge fills them.
    let bridge = start_bridge(&rig, domain)?;
    let out = dir.path().join("run.mcap");
    let recorder = start_recorder(&out, &rig, &["--robot", ROBOT])?;
    let (status, stdout, stderr) =
        start_run(&rig, domain, &plan, &["--loads", "live", "--verify-kxd", KXD])?.wait(WATCHDOG)?;
    std::thread::sleep(Duration::from_millis(500));
    recorder.signal("INT")?;
    let (recorded, _, recorder_log) = recorder.wait(WATCHDOG)?;
    bridge.signal("INT")?;
    controller.signal("TERM")?;
    let (_, _, controller_log) = controller.wait(WATCHDOG)?;
    ensure!(status.success(), "run failed:\n{stdout}\n{}", stderr.join("\n"));
    // Every load advanced on the live analysis' word: one "released" per load, none timed out.
    let released = stderr
        .iter()
        .filter(|l| l.contains("hold it, then release it"))
        .count();
    ensure!(released == 6, "{released} live loads:\n{}", stderr.join("\n"));
    ensure!(stdout.contains("ran 3 postures with 6 loads"), "{stdout}");
    let goals = controller_log
        .iter()
        .filter(|l| l.starts_with("following a goal"))
        .count();
    ensure!(goals == 3, "{goals} goals:\n{}", controller_log.join("\n"));
    // The target: the Kx measured at the optimum within 1 % of its prediction.
    let line = stdout
        .lines()
        .find(|l| l.starts_with("optimum:"))
        .context("no optimum line")?;
    eprintln!("{line}");
    let apart: f64 = line
        .split(" % apart")
        .next()
        .and_then(|head| head.rsplit(' ').next())
        .context("no % apart")?
        .parse()?;
    ensure!(apart < 1.0, "{line}");
    ensure!(line.contains("the prediction within the intervals"), "{line}");

    // The recording, analysed afterwards: the optimum after the 2 planned postures, held out of the
    // identification and verified against it, as the run did live.
    ensure!(recorded.success(), "record failed:\n{}", recorder_log.join("\n"));
    let compared = std::process::Command::new(bin("analyze")?)
        .args(["compare", "--robot", ROBOT, "--identify", "--json", "--kxd", KXD])
        .args(["--verify-from", "2"])
        .arg(&out)
        .output()?;
    ensure!(
        compared.status.success(),
        "{}",
        String::from_utf8_lossy(&compared.stderr)
    );
    let json: serde_json::Value = serde_json::from_slice(&compared.stdout)?;
    ensure!(json["postures"].as_array().map(Vec::len) == Some(2), "{json}");
    let error = json["optimum"]["verified"]["error_rel"]
        .as_f64()
        .context("error_rel")?;
    ensure!(
        (100.0 * error - apart).abs() < 0.05,
        "offline {error}, live {apart} %"
    );
    Ok(())
}

/// The interop test's controller: a Cyclone DDS node (the Python binding, in the test venv) serving
/// the action as a ROS 2 node on rmw_cyclonedds does, each request and reply behind its request
/// header (`tests/cyclone/trajectory_server.py`), its arm starting at `q0`.
fn start_cyclone_controller(domain: u16, q0: &[f64]) -> Result<Proc> {
    let python = nullstiff_e2e::python::venv(Path::new(env!("CARGO_TARGET_TMPDIR")))?;
    let here = Path::new(env!("CARGO_MANIFEST_DIR")).join("cyclone");
    let uri = format!("file://{}", here.join("loopback.xml").display());
    let robot = nullstiff_model::Robot::preset(ROBOT)?;
    let names: Vec<&str> = robot.joints().iter().map(|j| j.name.as_str()).collect();
    let q0: Vec<String> = q0.iter().map(f64::to_string).collect();
    let mut proc = Proc::spawn_with_env(
        &python,
        &[
            &here.join("trajectory_server.py").to_string_lossy(),
            &domain.to_string(),
            CONTROLLER,
            &names.join(","),
            &q0.join(","),
        ],
        &[("CYCLONEDDS_URI", &uri)],
    )?;
    proc.wait_line(Duration::from_secs(60), |l| l.contains("serving"))?;
    Ok(proc)
}

#[test]
fn a_cyclone_dds_controller_is_driven_with_rmw_cyclonedds_and_not_with_fastdds() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let (rig, domain) = (rig("closed-loop-cyclone"), 74);
    let plan = plan_of(
        dir.path(),
        &[
            "--loads", "x+", "--hold-s", "0.2", "--ramp-s", "0.1", "--zero-s", "0.2",
        ],
    )?;
    let planned =
        nullstiff_schemas::plan::Plan::parse(&std::fs::read_to_string(&plan)?).map_err(anyhow::Error::msg)?;
    // The arm starts a little off the first posture: the first goal moves it there.
    let q0: Vec<f64> = planned.postures[0].q.iter().map(|q| q + 0.05).collect();
    let cyclone = ["--rmw", "cyclonedds", "--max-speed", "3"];

    let controller = start_cyclone_controller(domain, &q0)?;
    // SIGTERM during the move to the second posture: the cancel's reply is matched to its request.
    let mut run = start_run(&rig, domain, &plan, &cyclone)?;
    run.wait_line(WATCHDOG, |l| l.starts_with("posture 1: moving"))?;
    std::thread::sleep(Duration::from_millis(300));
    run.signal("TERM")?;
    let (status, _, stderr) = run.wait(WATCHDOG)?;
    let all = stderr.join("\n");
    ensure!(
        status.code() == Some(1) && all.contains("stopped by sigterm"),
        "{status}: {all}"
    );
    ensure!(!all.contains("did not confirm the cancel"), "{all}");

    // The whole plan, from where the cancel left the arm.
    let started = std::time::Instant::now();
    let (status, stdout, stderr) = start_run(&rig, domain, &plan, &cyclone)?.wait(WATCHDOG)?;
    let ran = started.elapsed();
    ensure!(status.success(), "run failed:\n{stdout}\n{}", stderr.join("\n"));
    ensure!(stdout.contains("ran 2 postures with 2 loads"), "{stdout}");

    // The Fast DDS mapping finds the same topics, but its requests lack rmw_cyclonedds's request
    // header: no goal gets through.
    let started = std::time::Instant::now();
    let (status, _, stderr) = start_run(&rig, domain, &plan, &["--rmw", "fastdds"])?.wait(WATCHDOG)?;
    let failed_after = started.elapsed();
    ensure!(status.code() == Some(1), "{status}: {}", stderr.join("\n"));
    let all = stderr.join("\n");
    // Cyclone DDS drops the request, or its reply reaches us in a layout we cannot read.
    ensure!(
        (all.contains("did not answer the goal") || all.contains("cannot read")) && all.contains("--rmw"),
        "{all}"
    );
    ensure!(
        failed_after < Duration::from_secs(20),
        "failed after {failed_after:?}: {all}"
    );

    controller.signal("TERM")?;
    let (status, server_out, server_log) = controller.wait(WATCHDOG)?;
    eprintln!("cyclonedds run {ran:?}, fastdds run failed after {failed_after:?}");
    ensure!(status.success(), "{status}: {}", server_log.join("\n"));
    // One goal per posture of each run (the server takes only goals for its joints, with points), the
    // first run's second one cancelled; Cyclone DDS dropped the Fast DDS run's request.
    let goals: Vec<&str> = server_out.lines().filter(|l| l.starts_with("GOAL ")).collect();
    let cancels: Vec<&str> = server_out.lines().filter(|l| l.starts_with("CANCEL ")).collect();
    ensure!(
        goals.len() == 2 * planned.postures.len() && cancels == ["CANCEL 2"],
        "{goals:?}:\n{server_out}\n{}",
        server_log.join("\n")
    );
    // The arm ended at the last posture.
    let last = server_out
        .lines()
        .find_map(|l| l.strip_prefix("FINAL "))
        .context("no FINAL line")?;
    let q: Vec<f64> = last.split(',').map(str::parse).collect::<Result<_, _>>()?;
    let want = &planned.postures.last().context("no posture")?.q;
    let off = q.iter().zip(want).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    ensure!(
        q.len() == want.len() && off < 1e-6,
        "the arm is at {q:?}, {off} rad from {want:?}"
    );
    Ok(())
}
