//! The `analyze` command line.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

/// Analyse stiffness trials and the stiffness model.
#[derive(Debug, Parser)]
#[command(name = "analyze", version, about)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Per-posture TCP stiffness Kx of recordings.
    Fit(FitArgs),
    /// Measured Kx against the model's prediction; identified joint stiffness; null-space optimum.
    Compare(CompareArgs),
    /// The model's TCP stiffness Kx at a posture.
    Predict(PredictArgs),
    /// The null-space optimum posture for a desired Kxd.
    Optimize(OptimizeArgs),
    /// One summary table over many files: one row per (file, posture).
    Batch(BatchArgs),
    /// Reproduce the seed paper's MRR-R1 study: Fig. 8a, 8b and 9, and the convergence steps.
    Paper(PaperArgs),
    /// A validation report: self-contained HTML, figures as SVG and PNG, a Markdown summary.
    Report(ReportArgs),
}

/// Reading and segmentation options shared by the commands that read files.
#[derive(Debug, Args, Clone)]
pub struct InputArgs {
    /// Recordings (MCAP).
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// Map a role to a topic: ROLE=NAME (roles: joint_state, wrench, tcp_pose, tcp_displacement, events).
    #[arg(long = "topic", value_name = "ROLE=NAME")]
    pub topics: Vec<String>,
    /// Analysis configuration (TOML): `robot`, `[topics]`, `kxd`, `joint_stiffness`.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Robot preset or robot file; overrides the robot the file describes.
    #[arg(long)]
    pub robot: Option<String>,
    /// Segment automatically even when the file has trial events.
    #[arg(long)]
    pub ignore_events: bool,
    /// Automatic segmentation: joint speed (rad per sample) above which the robot moves.
    #[arg(long)]
    pub motion_threshold: Option<f64>,
    /// Automatic segmentation: stationary clusters closer than this (rad) are one posture.
    #[arg(long)]
    pub posture_tolerance: Option<f64>,
}

/// Output selection.
#[derive(Debug, Args, Clone)]
pub struct OutputArgs {
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Also write the per-posture table as CSV.
    #[arg(long)]
    pub csv: Option<PathBuf>,
    /// Also write the per-posture table as Parquet.
    #[arg(long)]
    pub parquet: Option<PathBuf>,
}

/// `analyze fit`.
#[derive(Debug, Args)]
pub struct FitArgs {
    /// Input.
    #[command(flatten)]
    pub input: InputArgs,
    /// Output.
    #[command(flatten)]
    pub output: OutputArgs,
}

/// `analyze compare`.
#[derive(Debug, Args)]
pub struct CompareArgs {
    /// Input.
    #[command(flatten)]
    pub input: InputArgs,
    /// Identify the joint stiffness from all postures instead of using the nominal one.
    #[arg(long)]
    pub identify: bool,
    /// Joint stiffness, comma separated (N·m/rad), instead of the robot's nominal one.
    #[arg(long)]
    pub joint_stiffness: Option<String>,
    /// Desired TCP stiffness for the null-space optimum: `k1,k2` (diagonal) or rows `a,b;c,d` (N/m).
    #[arg(long)]
    pub kxd: Option<String>,
    /// Output.
    #[command(flatten)]
    pub output: OutputArgs,
}

/// `analyze paper`.
#[derive(Debug, Args)]
pub struct PaperArgs {
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
    /// Folder for the figures.
    #[arg(long, default_value = "reports/paper-mrr-r1")]
    pub out: PathBuf,
}

/// `analyze report`.
#[derive(Debug, Args)]
pub struct ReportArgs {
    /// Input.
    #[command(flatten)]
    pub input: InputArgs,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Insist on identifying the joint stiffness (by default it falls back to the nominal one when the
    /// postures cannot identify it).
    #[arg(long)]
    pub identify: bool,
    /// Desired TCP stiffness for the optimum: `k1,k2` or rows `a,b;c,d` (N/m); default: the mean measured Kx.
    #[arg(long)]
    pub kxd: Option<String>,
}

/// `analyze predict`.
#[derive(Debug, Args)]
pub struct PredictArgs {
    /// Robot preset (mrr-r1, sia10f-planar, sia10f) or robot file (TOML).
    #[arg(long)]
    pub robot: String,
    /// Joint coordinates, comma separated (rad).
    #[arg(long, allow_hyphen_values = true)]
    pub q: String,
    /// Diagonal joint stiffness, comma separated (N·m/rad); the robot's nominal one when omitted.
    #[arg(long)]
    pub joint_stiffness: Option<String>,
    /// Task coordinates, e.g. `xy` or `xyz`; the robot's own when omitted.
    #[arg(long)]
    pub task: Option<String>,
    /// Map from joint to TCP stiffness.
    #[arg(long, value_enum, default_value = "series-compliance")]
    pub map: MapArg,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

/// `analyze optimize`.
#[derive(Debug, Args)]
pub struct OptimizeArgs {
    /// Robot preset or robot file.
    #[arg(long)]
    pub robot: String,
    /// Desired TCP stiffness: `k1,k2` (diagonal) or rows `a,b;c,d` (N/m).
    #[arg(long)]
    pub kxd: String,
    /// Start posture, comma separated (rad); its TCP point fixes the self-motion manifold.
    #[arg(long, allow_hyphen_values = true)]
    pub q0: String,
    /// Joint stiffness for the mismatch criterion (N·m/rad); the nominal one when omitted.
    #[arg(long)]
    pub joint_stiffness: Option<String>,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

/// `analyze batch`.
#[derive(Debug, Args)]
pub struct BatchArgs {
    /// Files or glob patterns.
    #[arg(required = true)]
    pub patterns: Vec<String>,
    /// Output table: `.parquet` or `.csv`.
    #[arg(long)]
    pub out: PathBuf,
    /// Map a role to a topic: ROLE=NAME.
    #[arg(long = "topic", value_name = "ROLE=NAME")]
    pub topics: Vec<String>,
    /// Robot preset or robot file for every file.
    #[arg(long)]
    pub robot: Option<String>,
}

/// `--map` values.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum MapArg {
    /// Cx = J K⁻¹ Jᵀ, Kx = Cx⁻¹ (physical).
    SeriesCompliance,
    /// Kx = J⁺ᵀ K J⁺ (the paper's eq. 17).
    PseudoInverseCongruence,
}
