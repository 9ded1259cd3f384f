//! The `analyze` command line.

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
    /// Reproduce the seed paper's MRR-R1 null-space simulation (its Fig. 9) and print the convergence steps.
    Paper(PaperArgs),
    /// The model's TCP stiffness Kx at a posture.
    Predict(PredictArgs),
}

/// `analyze paper`.
#[derive(Debug, Args)]
pub struct PaperArgs {
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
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

/// `--map` values.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum MapArg {
    /// Cx = J K⁻¹ Jᵀ, Kx = Cx⁻¹ (physical).
    SeriesCompliance,
    /// Kx = J⁺ᵀ K J⁺ (the paper's eq. 17).
    PseudoInverseCongruence,
}
