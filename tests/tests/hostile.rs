//! Crafted files that once crashed or hung a reader (tests/hostile, written by make.py there): every
//! command that reads them stops with exit status 1 and a message that names the file and the cause,
//! never a panic, an abort or a hang, and writes nothing over what exists.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use anyhow::{Context, Result, ensure};
use nullstiff_e2e::bin;

fn hostile_files() -> Result<Vec<PathBuf>> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("hostile");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .with_context(|| dir.display().to_string())?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    files.sort();
    ensure!(files.len() >= 4, "the crafted files are in {}", dir.display());
    Ok(files)
}

fn run(program: &str, args: &[&str]) -> Result<Output> {
    Ok(Command::new(bin(program)?).args(args).output()?)
}

/// Exit status 1, no panic, and stderr that names `file`.
fn ensure_clear_failure(what: &str, out: &Output, file: &Path) -> Result<()> {
    let stderr = String::from_utf8_lossy(&out.stderr);
    let name = file.file_name().unwrap_or_default().to_string_lossy();
    ensure!(
        out.status.code() == Some(1),
        "{what}: {:?}, stderr: {stderr}",
        out.status
    );
    ensure!(!stderr.contains("panicked"), "{what} panicked: {stderr}");
    ensure!(
        stderr.contains(name.as_ref()),
        "{what} does not name {name}: {stderr}"
    );
    Ok(())
}

#[test]
fn every_crafted_file_is_refused_with_exit_1_by_every_reader() -> Result<()> {
    let tmp = tempfile::tempdir()?;
    for file in hostile_files()? {
        let path = file.to_string_lossy();
        ensure_clear_failure(
            &format!("analyze fit {path}"),
            &run("analyze", &["fit", &path])?,
            &file,
        )?;
        let out = tmp.path().join("recovered.mcap");
        ensure_clear_failure(
            &format!("acquire recover {path}"),
            &run("acquire", &["recover", &path, &out.to_string_lossy()])?,
            &file,
        )?;
        ensure!(!out.exists(), "a failed recovery left {}", out.display());
    }
    Ok(())
}

#[test]
fn batch_keeps_going_past_every_crafted_file() -> Result<()> {
    let tmp = tempfile::tempdir()?;
    let table = tmp.path().join("batch.csv");
    let sample = Path::new(env!("CARGO_MANIFEST_DIR")).join("../datasets/samples/mrr-r1.mcap");
    let files = hostile_files()?;
    let mut args: Vec<String> = vec!["batch".into(), sample.to_string_lossy().into()];
    args.extend(files.iter().map(|f| f.to_string_lossy().into_owned()));
    args.extend(["--out".into(), table.to_string_lossy().into_owned()]);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let out = run("analyze", &args)?;
    let stdout = String::from_utf8_lossy(&out.stdout);
    ensure!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    ensure!(stdout.starts_with("1 files,"), "{stdout}");
    for file in &files {
        let name = file.file_name().unwrap_or_default().to_string_lossy();
        ensure!(
            stdout.contains(&format!("{name}: ")),
            "{name} not reported: {stdout}"
        );
    }
    Ok(())
}

#[test]
fn nothing_that_exists_is_overwritten_without_force() -> Result<()> {
    let tmp = tempfile::tempdir()?;
    let sample = Path::new(env!("CARGO_MANIFEST_DIR")).join("../datasets/samples/mrr-r1.mcap");
    let sample = sample.to_string_lossy();
    let existing = tmp.path().join("existing.mcap");
    std::fs::write(&existing, b"an earlier recording")?;
    let existing_s = existing.to_string_lossy();

    let out = run("acquire", &["recover", &sample, &existing_s])?;
    ensure_clear_failure("recover over an existing file", &out, &existing)?;
    ensure!(std::fs::read(&existing)? == b"an earlier recording");
    let out = run("acquire", &["recover", &existing_s, &existing_s, "--force"])?;
    ensure_clear_failure("recover in place", &out, &existing)?;
    ensure!(std::fs::read(&existing)? == b"an earlier recording");

    let report = tmp.path().join("report");
    let report_s = report.to_string_lossy();
    let first = run("analyze", &["report", &sample, "--out", &report_s])?;
    ensure!(
        first.status.success(),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    let html = std::fs::read(report.join("report.html"))?;
    let again = run("analyze", &["report", &sample, "--out", &report_s])?;
    ensure_clear_failure(
        "a second report into the same folder",
        &again,
        &report.join("report.html"),
    )?;
    ensure!(std::fs::read(report.join("report.html"))? == html);
    let forced = run("analyze", &["report", &sample, "--out", &report_s, "--force"])?;
    ensure!(
        forced.status.success(),
        "{}",
        String::from_utf8_lossy(&forced.stderr)
    );
    Ok(())
}
