//! Offline analysis of stiffness trials: recordings (ours or rosbag2 MCAP) are read into polars frames
//! per topic, aligned onto the wrench timeline, segmented into postures and load plateaus, and fitted for
//! Kx per posture; the model predicts Kx at the same postures, identifies the joint stiffness from all
//! of them, and finds the null-space optimum.
//!
//! Main items: [`read::read_recording`] (one pass, one frame per role), [`read::align`] and
//! [`read::segment`], [`fit::fit_posture`], [`compare::identify`], [`analysis::fit_file`] and
//! [`analysis::compare_files`] (the whole pipeline). The results are the shared types of
//! [`nullstiff_schemas::results`]. Each command is a function taking its options struct
//! ([`commands::FitOptions`], [`commands::CompareOptions`], [`predict::PredictOptions`],
//! [`commands::OptimizeOptions`], [`commands::BatchOptions`], [`commands::ReportOptions`],
//! [`paper::PaperOptions`]) and a writer; the `analyze` binary only parses its flags into them.
//!
//! ```
//! let summary = nullstiff_analyze::paper::summarize()?;
//! assert!(summary.stiffness_reached_at < summary.position_reached_at);
//! # Ok::<(), nullstiff_analyze::AnalyzeError>(())
//! ```
#![warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

pub mod analysis;
pub mod columns;
pub mod commands;
pub mod compare;
mod error;
pub mod fit;
pub mod live;
pub mod noise;
pub mod paper;
pub mod plan;
pub mod predict;
pub mod read;
pub mod report;
pub mod robot;
pub mod segment;
pub mod topic;

pub use error::{AnalyzeError, Result};
