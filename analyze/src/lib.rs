//! Offline analysis of stiffness trials: recordings (ours or rosbag2 MCAP) are read into polars frames
//! per topic, aligned onto the wrench timeline, segmented into postures and load plateaus, and fitted for
//! Kx per posture; the model predicts Kx at the same postures, identifies the joint stiffness from all
//! of them, and finds the null-space optimum.
//!
//! Main items: [`read::read_recording`] (one pass, one frame per role), [`segment::align`] and
//! [`segment::segment`], [`fit::fit_posture`], [`compare::identify`], [`analysis::fit_file`] and
//! [`analysis::compare_files`] (the whole pipeline), [`cli::Cli`] and [`run`].
//!
//! ```
//! let summary = nullstiff_analyze::paper::summarize()?;
//! assert!(summary.stiffness_reached_at < summary.position_reached_at);
//! # Ok::<(), nullstiff_analyze::AnalyzeError>(())
//! ```
#![warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

pub mod analysis;
pub mod cli;
pub mod columns;
pub mod commands;
pub mod compare;
mod error;
pub mod fit;
pub mod paper;
pub mod predict;
pub mod read;
pub mod report;
pub mod robot;
pub mod segment;
pub mod topic;

pub use error::{AnalyzeError, Result};

use std::io::Write;

/// Runs one parsed command, writing its human or JSON output to `out`.
pub fn run(cli: cli::Cli, out: &mut dyn Write) -> Result<()> {
    match cli.command {
        cli::Command::Fit(args) => commands::fit(&args, out),
        cli::Command::Compare(args) => commands::compare(&args, out),
        cli::Command::Predict(args) => predict::run(&args, out),
        cli::Command::Optimize(args) => commands::optimize(&args, out),
        cli::Command::Batch(args) => commands::batch(&args, out),
        cli::Command::Paper(args) => paper::run(&args, out),
        cli::Command::Report(args) => report::run(&args, out),
    }
}
