//! The test suite's one Python venv, with the packages pinned in `tests/python-requirements.txt`,
//! made by `scripts/test-venv` under the build cache: once, so that the tests reach the registry only
//! when the pins change.

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, ensure};

/// The venv's `python` under `cache_dir` (`env!("CARGO_TARGET_TMPDIR")`, where `./run test` has
/// started making it while the tests compiled), made or remade if the pins changed.
pub fn venv(cache_dir: &Path) -> Result<PathBuf> {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/test-venv");
    let out = run(&script, &[&cache_dir.to_string_lossy()], "scripts/test-venv")?;
    let python = PathBuf::from(out.trim());
    ensure!(
        python.is_file(),
        "scripts/test-venv gave {}, which is no file",
        python.display()
    );
    Ok(python)
}

/// Runs `program args`, returning its stdout; the error says `what` failed, with both outputs.
pub fn run(program: &Path, args: &[&str], what: &str) -> Result<String> {
    let out = Command::new(program)
        .args(args)
        .output()
        .with_context(|| format!("{what}: cannot run {}", program.display()))?;
    ensure!(
        out.status.success(),
        "{what} failed ({}):\n{}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}
