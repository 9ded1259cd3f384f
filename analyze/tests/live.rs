//! The live view's numbers are the file's: the samples of a synthetic trial, pushed into a live
//! session one by one as a rig would send them, give the postures `analyze fit` gives on the
//! recording of the same samples.

mod common;

use std::time::{Duration, Instant};

use common::{keep, trial_file};
use nullstiff_analyze::analysis::{AnalysisOptions, fit_file};
use nullstiff_analyze::fit::PostureFit;
use nullstiff_analyze::live::session::{LiveEvent, Session, SessionOptions};
use nullstiff_analyze::segment::SegmentOptions;
use nullstiff_datasets::{RobotDescription, Sample, Trial, TrialConfig};
use nullstiff_schemas::ros::{AnyMessage, ToRos};
use serde_json::Value;

/// Largest relative difference between two JSON trees of numbers (structure must match).
fn max_rel_diff(a: &Value, b: &Value, path: &str) -> f64 {
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            (x - y).abs() / x.abs().max(y.abs()).max(1e-300)
        }
        (Value::Array(x), Value::Array(y)) => {
            assert_eq!(x.len(), y.len(), "{path}: lengths differ");
            x.iter()
                .zip(y)
                .enumerate()
                .map(|(i, (x, y))| max_rel_diff(x, y, &format!("{path}[{i}]")))
                .fold(0.0, f64::max)
        }
        (Value::Object(x), Value::Object(y)) => {
            assert_eq!(
                x.keys().collect::<Vec<_>>(),
                y.keys().collect::<Vec<_>>(),
                "{path}: fields differ"
            );
            x.iter()
                .map(|(k, v)| max_rel_diff(v, &y[k], &format!("{path}.{k}")))
                .fold(0.0, f64::max)
        }
        (x, y) => {
            assert_eq!(x, y, "{path}");
            0.0
        }
    }
}

fn assert_same_fits(live: &[PostureFit], file: &[PostureFit]) {
    assert_eq!(live.len(), file.len(), "posture counts differ");
    for (l, f) in live.iter().zip(file) {
        assert_eq!(l.index, f.index);
        assert_eq!(l.samples, f.samples, "posture {}: samples", l.index);
        let diff = max_rel_diff(
            &serde_json::to_value(l).unwrap(),
            &serde_json::to_value(f).unwrap(),
            &format!("posture {}", l.index),
        );
        assert!(diff <= 1e-9, "posture {}: relative difference {diff:e}", l.index);
    }
}

/// Pushes the trial's samples (events only if `events`) into a session, in arrival order, with
/// arrival instants at the samples' log times.
fn feed(session: &mut Session, trial: &Trial, events: bool) -> Vec<LiveEvent> {
    let t0 = Instant::now();
    let mut first_log = None;
    let mut out = Vec::new();
    let mut last = t0;
    for item in trial.samples() {
        let (log, sample) = item.unwrap();
        let first = *first_log.get_or_insert(log);
        last = t0 + Duration::from_nanos(log - first);
        let message = match sample {
            Sample::JointState(s) => AnyMessage::JointState(s.to_ros().unwrap()),
            Sample::Wrench(s) => AnyMessage::Wrench(s.to_ros().unwrap()),
            Sample::TcpPose(s) => AnyMessage::TcpPose(s.to_ros().unwrap()),
            Sample::Event(_) if !events => continue,
            Sample::Event(s) => AnyMessage::Event(s.to_ros().unwrap()),
        };
        session.push(message, log, last);
        session.tick(last);
        out.extend(session.drain_events());
    }
    session.finish(last + Duration::from_millis(1));
    out.extend(session.drain_events());
    out
}

fn session(robot: &str, target_rel_ci: Option<f64>) -> Session {
    Session::new(SessionOptions {
        robot: RobotDescription::read(robot).unwrap().robot().clone(),
        segment: SegmentOptions::default(),
        kxd: None,
        target_rel_ci,
        name: "live:test".into(),
        verify_from: None,
    })
    .unwrap()
}

fn fitted(events: &[LiveEvent]) -> Vec<PostureFit> {
    events
        .iter()
        .filter_map(|e| match e {
            LiveEvent::PostureFitted(p) => Some(p.fit.clone()),
            _ => None,
        })
        .collect()
}

#[test]
fn live_postures_equal_the_files_fit_with_trial_events() {
    let config = TrialConfig {
        postures: 3,
        ..TrialConfig::default()
    };
    let (path, trial) = trial_file("live-events", "sia10f-planar", config, keep);
    let (file, _) = fit_file(&path, &AnalysisOptions::default()).unwrap();
    assert_eq!(file.segmentation, "events");
    let mut live = session("sia10f-planar", None);
    let events = feed(&mut live, &trial, true);
    assert_same_fits(&fitted(&events), &file.postures);
    assert!(live.postures().iter().all(|p| p.segmentation == "events"));
    // From the second posture on, the model is compared and the joint stiffness identified.
    let identified: Vec<usize> = events
        .iter()
        .filter_map(|e| match e {
            LiveEvent::IdentificationUpdated(id) => Some(id.postures),
            _ => None,
        })
        .collect();
    assert_eq!(identified, [1, 2, 3]);
    let last = live.identification().unwrap();
    assert_eq!(last.comparison.postures.len(), 3);
    assert!(last.comparison.joint_stiffness.identifiability.is_some());
    assert!(!last.upcoming.is_empty());
    std::fs::remove_file(path).ok();
}

#[test]
fn live_postures_equal_the_files_fit_without_trial_events() {
    let config = TrialConfig {
        postures: 3,
        ..TrialConfig::default()
    };
    let no_events = |s: Sample| (!matches!(s, Sample::Event(_))).then_some(s);
    let (path, trial) = trial_file("live-automatic", "sia10f-planar", config, no_events);
    let (file, _) = fit_file(&path, &AnalysisOptions::default()).unwrap();
    assert_eq!(file.segmentation, "automatic");
    assert_eq!(file.postures.len(), 3);
    let mut live = session("sia10f-planar", None);
    let events = feed(&mut live, &trial, false);
    assert_same_fits(&fitted(&events), &file.postures);
    assert!(live.postures().iter().all(|p| p.segmentation == "automatic"));
    std::fs::remove_file(path).ok();
}

/// Issue 31, item 7: a soft arm at 80 N, whose link-side joints move by 0.025 rad under load. The
/// session learns the posture tolerance from the deflections as the loads come, as the file's
/// segmentation does from all of them, and gives the file's postures.
#[test]
fn issue_31_live_postures_of_a_soft_arm_at_80_n_equal_the_files_fit() {
    let mut config = TrialConfig {
        postures: 3,
        joint_stiffness_nm_per_rad: Some(vec![2.5e3, 1.5e3, 1.0e3]),
        ..TrialConfig::default()
    };
    config.protocol.force_n = 80.0;
    config.sensors.encoder_side = nullstiff_datasets::EncoderSide::Link;
    let no_events = |s: Sample| (!matches!(s, Sample::Event(_))).then_some(s);
    let (path, trial) = trial_file("live-soft", "sia10f-planar", config, no_events);
    let (file, _) = fit_file(&path, &AnalysisOptions::default()).unwrap();
    assert_eq!(file.postures.len(), 3);
    let mut live = session("sia10f-planar", None);
    let events = feed(&mut live, &trial, false);
    assert_same_fits(&fitted(&events), &file.postures);
    std::fs::remove_file(path).ok();
}

#[test]
fn a_hold_too_noisy_for_the_target_interval_is_named_when_the_load_ends() {
    let config = TrialConfig {
        postures: 1,
        ..TrialConfig::default()
    };
    let (path, trial) = trial_file("live-target", "sia10f-planar", config, keep);
    // ±0.01 % cannot be reached by a default hold; ±50 % always is.
    let mut strict = session("sia10f-planar", Some(1e-4));
    let warnings: Vec<String> = feed(&mut strict, &trial, true)
        .into_iter()
        .filter_map(|e| match e {
            LiveEvent::Warning { message, .. } => Some(message),
            _ => None,
        })
        .collect();
    let holds: Vec<&String> = warnings.iter().filter(|w| w.contains("the hold gives")).collect();
    assert_eq!(holds.len(), trial.loads().len(), "{warnings:#?}");
    assert!(holds[0].starts_with("posture 0 "), "{}", holds[0]);
    assert!(holds[0].contains("longer"), "{}", holds[0]);
    assert!(
        warnings.iter().any(|w| w.contains("interval of Kx")),
        "{warnings:#?}"
    );
    let mut loose = session("sia10f-planar", Some(0.5));
    let loose_warnings = feed(&mut loose, &trial, true)
        .into_iter()
        .filter(|e| matches!(e, LiveEvent::Warning { message, .. } if message.contains("target")))
        .count();
    assert_eq!(loose_warnings, 0);
    std::fs::remove_file(path).ok();
}

/// The screen as text, one line per row.
fn screen_text(view: &nullstiff_analyze::live::view::View<'_>) -> String {
    use ratatui::Terminal;
    use ratatui::backend::TestBackend;
    let mut terminal = Terminal::new(TestBackend::new(120, 40)).unwrap();
    terminal
        .draw(|frame| nullstiff_analyze::live::view::draw(frame, view))
        .unwrap();
    let buffer = terminal.backend().buffer();
    let mut text = String::new();
    for y in 0..buffer.area.height {
        let row: String = (0..buffer.area.width)
            .map(|x| buffer[(x, y)].symbol().to_string())
            .collect();
        text.push_str(row.trim_end());
        text.push('\n');
    }
    text
}

/// Compares with `tests/snapshots/<name>.txt`; `NULLSTIFF_BLESS=1` writes it instead.
fn check_snapshot(name: &str, text: &str) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/snapshots")
        .join(format!("{name}.txt"));
    if std::env::var_os("NULLSTIFF_BLESS").is_some() {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, text).unwrap();
        return;
    }
    let want = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("{}: {e} (NULLSTIFF_BLESS=1 writes it)", path.display()));
    assert!(
        want == text,
        "the screen differs from {} (NULLSTIFF_BLESS=1 rewrites it):\n{text}",
        path.display()
    );
}

#[test]
fn the_screen_at_moments_of_a_trial_matches_its_snapshots() {
    use nullstiff_analyze::live::inputs::StreamHealth;
    use nullstiff_analyze::live::view::View;
    use nullstiff_schemas::Role;

    let config = TrialConfig {
        postures: 2,
        ..TrialConfig::default()
    };
    let source = RobotDescription::read("sia10f-planar").unwrap();
    let trial = Trial::plan(source.robot().clone(), config).unwrap();
    let mut live = session("sia10f-planar", Some(0.002));
    let health: Vec<StreamHealth> = [
        (Role::Wrench, 1000.0, 0),
        (Role::JointState, 500.0, 3),
        (Role::TcpPose, 250.0, 0),
    ]
    .into_iter()
    .map(|(role, rate, gaps)| {
        let mut h = StreamHealth::new(role);
        h.rate_hz = rate;
        h.gaps = gaps;
        h.received = 12_345;
        h.publishers = 1;
        h
    })
    .collect();
    let t0 = Instant::now();
    let mut warnings: Vec<String> = Vec::new();
    let mut samples = trial.samples().map(Result::unwrap).peekable();
    let first = samples.peek().unwrap().0;
    let mut run_until = |live: &mut Session, warnings: &mut Vec<String>, stop: &dyn Fn(&Session) -> bool| {
        for (log, sample) in samples.by_ref() {
            let at = t0 + Duration::from_nanos(log - first);
            let message = match sample {
                Sample::JointState(s) => AnyMessage::JointState(s.to_ros().unwrap()),
                Sample::Wrench(s) => AnyMessage::Wrench(s.to_ros().unwrap()),
                Sample::TcpPose(s) => AnyMessage::TcpPose(s.to_ros().unwrap()),
                Sample::Event(s) => AnyMessage::Event(s.to_ros().unwrap()),
            };
            live.push(message, log, at);
            live.tick(at);
            for e in live.drain_events() {
                if let LiveEvent::Warning { message, .. } = e {
                    warnings.push(message);
                }
            }
            if stop(live) {
                return;
            }
        }
        live.finish(Instant::now());
        for e in live.drain_events() {
            if let LiveEvent::Warning { message, .. } = e {
                warnings.push(message);
            }
        }
    };
    let view = |live: &Session, warnings: &[String], trial_over: bool| {
        screen_text(&View {
            rig: "lab1",
            session: live,
            health: &health,
            warnings,
            trial_over,
        })
    };
    // Halfway through the first load's hold: its traces, nothing fitted yet, the second load missing.
    run_until(&mut live, &mut warnings, &|s| s.traces().force.len() >= 1500);
    let during = view(&live, &warnings, false);
    assert!(during.contains("posture 0: load"), "{during}");
    assert!(during.contains("no "), "{during}");
    check_snapshot("live-first-load", &during);
    // The first posture fitted, the robot on its way to the second.
    run_until(&mut live, &mut warnings, &|s| !s.postures().is_empty());
    let fitted = view(&live, &warnings, false);
    assert!(fitted.contains("measured"), "{fitted}");
    check_snapshot("live-first-posture", &fitted);
    // The end of the trial: both postures, the model compared.
    run_until(&mut live, &mut warnings, &|_| false);
    let over = view(&live, &warnings, true);
    assert_eq!(live.postures().len(), 2);
    assert!(over.contains("trial over"), "{over}");
    assert!(over.contains("after 2 postures"), "{over}");
    check_snapshot("live-trial-over", &over);
}
