//! `scripts/check-features`, the CI guard that keeps `./run test` from compiling the demo's packages
//! again: it passes on this workspace, and fails on a small workspace whose dev-dependency turns on a
//! feature of a package the demo builds, naming the package, the feature and the path that adds it.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use anyhow::{Context, Result, ensure};

fn script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/check-features")
}

fn check(workspace: &Path) -> Result<Output> {
    Command::new("python3")
        .arg(script())
        .arg(workspace)
        .env("CARGO_NET_OFFLINE", "true")
        .output()
        .context("running scripts/check-features (python3 is needed)")
}

fn write(path: &Path, text: &str) -> Result<()> {
    std::fs::create_dir_all(path.parent().context("no parent")?)?;
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}

/// A workspace whose demo builds `app` → `shared`, and whose `tool` has `shared` as a
/// dev-dependency with `dev_features`.
fn workspace(dir: &Path, dev_features: &str) -> Result<()> {
    write(
        &dir.join("Cargo.toml"),
        "[workspace]\nresolver = \"3\"\nmembers = [\"app\", \"tool\", \"shared\"]\n",
    )?;
    write(
        &dir.join("run"),
        "#!/usr/bin/env bash\ndemo_packages=(-p app)\ncargo build --release \"${demo_packages[@]}\"\n",
    )?;
    let dev = format!("[dev-dependencies]\nshared = {{ path = \"../shared\", features = [{dev_features}] }}");
    let crates = [
        ("shared", "[features]\nextra = []", "src/lib.rs", ""),
        (
            "app",
            "[dependencies]\nshared = { path = \"../shared\" }",
            "src/main.rs",
            "fn main() {}\n",
        ),
        ("tool", dev.as_str(), "src/lib.rs", ""),
    ];
    for (name, tail, source, code) in crates {
        let manifest =
            format!("[package]\nname = \"{name}\"\nversion = \"0.1.0\"\nedition = \"2024\"\n\n{tail}\n");
        write(&dir.join(name).join("Cargo.toml"), &manifest)?;
        write(&dir.join(name).join(source), code)?;
    }
    Ok(())
}

/// The guard's stdout and stderr, for a failure message.
fn text(out: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

#[test]
fn the_test_build_compiles_the_demos_packages_with_the_demos_features() -> Result<()> {
    let out = check(&Path::new(env!("CARGO_MANIFEST_DIR")).join(".."))?;
    ensure!(out.status.success(), "{}", text(&out));
    Ok(())
}

#[test]
fn a_dev_dependency_that_adds_a_feature_to_a_demo_package_fails_the_guard() -> Result<()> {
    let dir = tempfile::tempdir()?;
    workspace(dir.path(), "\"extra\"")?;
    let out = check(dir.path())?;
    let stdout = String::from_utf8_lossy(&out.stdout);
    ensure!(out.status.code() == Some(1), "guard passed: {}", text(&out));
    ensure!(
        stdout.contains("shared v0.1.0 (target)"),
        "package not named: {stdout}"
    );
    ensure!(
        stdout.contains("+extra from: tool v0.1.0"),
        "feature or path not named: {stdout}"
    );
    ensure!(
        stdout.contains("[dev-dependency] → shared feature \"extra\""),
        "{stdout}"
    );

    // The same dev-dependency without the feature changes nothing the demo builds.
    workspace(dir.path(), "")?;
    let out = check(dir.path())?;
    ensure!(out.status.success(), "{}", text(&out));
    Ok(())
}
