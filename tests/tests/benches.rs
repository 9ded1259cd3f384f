//! The recorder benchmark (`acquire/benches/record.sh`) once, with a tiny ladder and durations, so
//! that it cannot rot: it must finish and print its summary. Its figures are not asserted here: the
//! machine is shared, and speed targets live in the bench.

use std::path::Path;
use std::process::Command;

use anyhow::{Context, Result, ensure};
use nullstiff_e2e::bin;

#[test]
fn the_recorder_bench_runs_to_its_summary() -> Result<()> {
    let acquire = bin("acquire")?;
    // target/release/acquire → target: the bench's CARGO_TARGET_DIR, whose release/examples
    // `cargo test` has built.
    let target = acquire
        .parent()
        .and_then(Path::parent)
        .context("no target folder")?;
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../acquire/benches/record.sh");
    let out = Command::new("bash")
        .arg(&script)
        .env("CARGO_TARGET_DIR", target)
        .env("NO_BUILD", "1")
        .env("RUNS", "1")
        .env("LADDER", "1 2")
        .env("SECONDS_PUB", "1")
        .env("RAW_MESSAGES", "20000")
        .env("LAB_SECONDS", "1")
        .output()?;
    let stdout = String::from_utf8_lossy(&out.stdout);
    ensure!(
        out.status.success(),
        "{}: {}\n{stdout}\n{}",
        script.display(),
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    let last: Vec<&str> = stdout.lines().rev().take(5).collect();
    let number_after = |prefix: &str| -> Result<f64> {
        let line = last
            .iter()
            .find(|l| l.starts_with(prefix))
            .with_context(|| format!("no {prefix:?} line:\n{stdout}"))?;
        line[prefix.len()..]
            .split_whitespace()
            .next()
            .and_then(|v| v.parse().ok())
            .with_context(|| format!("no number in {line:?}"))
    };
    ensure!(number_after("raw writer median:")? > 0.0, "{stdout}");
    // The lowest step (9 kHz for 1 s) is loss-free on any machine the suite runs on.
    ensure!(number_after("recorder loss-free median:")? > 0.0, "{stdout}");
    ensure!(number_after("ratio recorder/raw writer:")? > 0.0, "{stdout}");
    ensure!(number_after("recorder CPU at lab median:")? > 0.0, "{stdout}");
    ensure!(last.iter().any(|l| l.starts_with("machine: ")), "{stdout}");
    Ok(())
}
