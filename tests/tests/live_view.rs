//! `analyze live` beside `acquire record` on a simulated rig at lab rate (three processes over
//! iceoryx2): the recorder loses nothing, and the live postures are the ones `analyze fit` gives on
//! the recording.

use std::time::Duration;

use anyhow::{Context, Result, ensure};
use nullstiff_e2e::{Proc, bin, rig, start_publisher, start_recorder};
use serde_json::Value;

const WATCHDOG: Duration = Duration::from_secs(120);

/// Largest relative difference between the numbers of two JSON trees of the same shape.
fn max_rel_diff(a: &Value, b: &Value, path: &str) -> Result<f64> {
    Ok(match (a, b) {
        (Value::Number(x), Value::Number(y)) => {
            let (x, y) = (x.as_f64().context("number")?, y.as_f64().context("number")?);
            (x - y).abs() / x.abs().max(y.abs()).max(1e-300)
        }
        (Value::Array(x), Value::Array(y)) => {
            ensure!(
                x.len() == y.len(),
                "{path}: {} against {} entries",
                x.len(),
                y.len()
            );
            let mut worst: f64 = 0.0;
            for (i, (x, y)) in x.iter().zip(y).enumerate() {
                worst = worst.max(max_rel_diff(x, y, &format!("{path}[{i}]"))?);
            }
            worst
        }
        (Value::Object(x), Value::Object(y)) => {
            let mut worst: f64 = 0.0;
            for (k, v) in x {
                let other = y
                    .get(k)
                    .with_context(|| format!("{path}.{k} only in the live result"))?;
                worst = worst.max(max_rel_diff(v, other, &format!("{path}.{k}"))?);
            }
            worst
        }
        (x, y) => {
            ensure!(x == y, "{path}: {x} against {y}");
            0.0
        }
    })
}

#[test]
fn live_postures_beside_the_recorder_equal_the_fit_of_its_recording_and_nothing_is_lost() -> Result<()> {
    let rig = rig("live");
    let dir = tempfile::tempdir()?;
    let out = dir.path().join("trial.mcap");
    let recorder = start_recorder(&out, &rig, &["--robot", "mrr-r1", "--status-interval", "0.5"])?;
    let mut live = Proc::spawn(
        &bin("analyze")?,
        &["live", "--rig", &rig, "--robot", "mrr-r1", "--json", "--once"],
    )?;
    live.wait_line(WATCHDOG, |l| l.starts_with("watching nullstiff/"))?;
    // At lab rate (speed 1): the publisher paces the samples as a rig would.
    let publisher = start_publisher(&rig, 2, 1.0, &[])?;
    let (status, published, stderr) = publisher.wait(WATCHDOG)?;
    ensure!(status.success(), "publish failed:\n{}", stderr.join("\n"));
    let (status, lines, stderr) = live.wait(WATCHDOG)?;
    ensure!(status.success(), "analyze live failed:\n{}", stderr.join("\n"));
    std::thread::sleep(Duration::from_millis(500));
    recorder.signal("INT")?;
    let (status, summary, stderr) = recorder.wait(WATCHDOG)?;
    ensure!(status.success(), "record failed:\n{}", stderr.join("\n"));
    ensure!(
        summary.contains("0 samples lost"),
        "the recorder lost samples beside the live view:\n{summary}\n{published}"
    );

    let events: Vec<Value> = lines
        .lines()
        .map(serde_json::from_str)
        .collect::<std::result::Result<_, _>>()
        .context("every line of --json is one JSON object")?;
    let kind = |e: &Value| e["event"].as_str().unwrap_or_default().to_string();
    let fitted: Vec<&Value> = events.iter().filter(|e| kind(e) == "posture_fitted").collect();
    ensure!(
        fitted.len() == 2,
        "postures fitted live: {}\n{lines}",
        fitted.len()
    );
    ensure!(
        events.iter().any(|e| kind(e) == "identification_updated"),
        "no identification update:\n{lines}"
    );
    let stopped = events.last().context("no output")?;
    ensure!(kind(stopped) == "stopped", "last line: {stopped}");
    for stream in stopped["streams"].as_array().context("streams")? {
        ensure!(stream["gaps"] == 0, "the live view lost samples: {stream}");
    }

    let fit = std::process::Command::new(bin("analyze")?)
        .args(["fit", "--json"])
        .arg(&out)
        .output()?;
    ensure!(
        fit.status.success(),
        "analyze fit: {}",
        String::from_utf8_lossy(&fit.stderr)
    );
    let offline: Value = serde_json::from_slice(&fit.stdout)?;
    let postures = offline["postures"].as_array().context("postures")?;
    ensure!(postures.len() == 2, "{} postures in the file", postures.len());
    for (live, file) in fitted.iter().zip(postures) {
        let mut file = file.clone();
        if let Some(o) = file.as_object_mut() {
            o.remove("file");
        }
        let mut live = (*live).clone();
        if let Some(o) = live.as_object_mut() {
            for extra in [
                "event",
                "posture_warnings",
                "segmentation",
                "closed_at_ns",
                "latency_ms",
            ] {
                o.remove(extra);
            }
        }
        let diff = max_rel_diff(&live, &file, &format!("posture {}", file["index"]))?;
        ensure!(
            diff <= 1e-9,
            "posture {}: live and file differ by {diff:e}",
            file["index"]
        );
        ensure!(
            live.as_object().map(|o| o.len()) == file.as_object().map(|o| o.len()),
            "the live result has other fields than the file's"
        );
    }
    Ok(())
}
