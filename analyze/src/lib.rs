//! Offline analysis of stiffness trials. So far: the model's prediction at a posture (`analyze predict`)
//! and the reproduction of the seed paper's MRR-R1 study (`analyze paper`).
//!
//! Main items: [`cli::Cli`] (the command line), [`run`] (executes a parsed command),
//! [`paper::PaperSummary`] and [`predict::Prediction`] (the results, serialisable as JSON).
//!
//! ```
//! let summary = nullstiff_analyze::paper::summarize()?;
//! assert!(summary.stiffness_reached_at < summary.position_reached_at);
//! # Ok::<(), nullstiff_analyze::AnalyzeError>(())
//! ```
#![warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

pub mod cli;
mod error;
pub mod paper;
pub mod predict;
pub mod robot;

pub use error::{AnalyzeError, Result};

use std::io::Write;

/// Runs one parsed command, writing its human or JSON output to `out`.
pub fn run(cli: cli::Cli, out: &mut dyn Write) -> Result<()> {
    match cli.command {
        cli::Command::Paper(args) => paper::run(&args, out),
        cli::Command::Predict(args) => predict::run(&args, out),
    }
}
