//! The `analyze` command line: parses the flags, turns them into the library's options, and calls the
//! command. Only the binary uses it; the library knows no clap type.

use std::io::Write;
use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};
use nalgebra::DVector;
use nullstiff_analyze::analysis::{AnalysisOptions, VerifySource};
use nullstiff_analyze::commands::{
    self, BatchOptions, CompareOptions, FitOptions, OptimizeOptions, OutputOptions, Overrides, ReportOptions,
    parse_kxd,
};
use nullstiff_analyze::live::{self, LiveOptions, LiveOutput};
use nullstiff_analyze::paper::{self, PaperOptions};
use nullstiff_analyze::plan::{self, GivenTiming, PlanCriterion, PlanOptions};
use nullstiff_analyze::predict::{self, PredictOptions};
use nullstiff_analyze::read::TopicMap;
use nullstiff_analyze::robot::{RobotSpec, parse_numbers};
use nullstiff_analyze::segment::SegmentOptions;
use nullstiff_analyze::{AnalyzeError, Result, report};
use nullstiff_model::StiffnessMap;

/// Analyse stiffness trials and the stiffness model.
#[derive(Debug, Parser)]
#[command(
    name = "analyze",
    version,
    about,
    after_help = "Exit status: 0 on success, 1 on a data or runtime error (unreadable file, failed fit, ...), \
                  2 on a usage error (bad or missing arguments)."
)]
pub(crate) struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub(crate) command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub(crate) enum Command {
    /// Per-posture TCP stiffness Kx of recordings.
    Fit(FitArgs),
    /// Measured Kx against the model's prediction; identified joint stiffness; null-space optimum.
    Compare(CompareArgs),
    /// The model's TCP stiffness Kx at a posture.
    Predict(PredictArgs),
    /// The null-space optimum posture for a desired Kxd.
    Optimize(OptimizeArgs),
    /// The postures and loads that identify the joint stiffness best, against an even spread.
    Plan(PlanArgs),
    /// One summary table over many files: one row per (file, posture).
    Batch(BatchArgs),
    /// Reproduce the seed paper's MRR-R1 study: Fig. 8a, 8b and 9, and the convergence steps.
    Paper(PaperArgs),
    /// A validation report: self-contained HTML, figures as SVG and PNG, a Markdown summary.
    Report(ReportArgs),
    /// Kx at the rig while the trial runs, beside `acquire record`: a terminal UI, plain lines when
    /// stdout is not a terminal, or one JSON object per event.
    Live(LiveArgs),
}

/// `analyze live`.
#[derive(Debug, Args)]
pub(crate) struct LiveArgs {
    /// Rig namespace of the services (`nullstiff/<rig>/...`), as given to `acquire record`.
    #[arg(long)]
    pub(crate) rig: String,
    /// Robot preset (mrr-r1, sia10f-planar, sia10f) or robot file.
    #[arg(long)]
    pub(crate) robot: Option<String>,
    /// The tip link of a bare URDF `--robot` with several leaf links.
    #[arg(long, value_name = "LINK", requires = "robot")]
    pub(crate) tip: Option<String>,
    /// Analysis configuration (TOML): `robot`, `kxd`.
    #[arg(long)]
    pub(crate) config: Option<PathBuf>,
    /// Desired TCP stiffness for the null-space optimum: `k1,k2` or rows `a,b;c,d` (N/m).
    #[arg(long)]
    pub(crate) kxd: Option<String>,
    /// Warn when a hold is too short or too noisy for a 95 % interval this narrow (0.01: ±1 %).
    #[arg(long)]
    pub(crate) target_rel_ci: Option<f64>,
    /// One JSON object per event (posture fitted, warning, identification updated), for scripts.
    #[arg(long)]
    pub(crate) json: bool,
    /// Stop when the rig's trial is over (its publishers are gone).
    #[arg(long)]
    pub(crate) once: bool,
    /// Stop after this many seconds.
    #[arg(long)]
    pub(crate) duration: Option<f64>,
    /// Postures from this index on measure the null-space optimum for `--kxd`: each is verified
    /// against the identification from the postures before it (as `acquire run --verify-kxd` runs it).
    #[arg(long, value_name = "POSTURE", requires = "kxd")]
    pub(crate) verify_from: Option<usize>,
    /// Segmentation.
    #[command(flatten)]
    pub(crate) segment: SegmentArgs,
}

/// Reading and segmentation options shared by the commands that read files.
#[derive(Debug, Args, Clone)]
pub(crate) struct InputArgs {
    /// Recordings (MCAP).
    #[arg(required = true)]
    pub(crate) files: Vec<PathBuf>,
    /// Map a role to a topic: ROLE=NAME (roles: joint_state, wrench, tcp_pose, tcp_displacement, events).
    #[arg(long = "topic", value_name = "ROLE=NAME")]
    pub(crate) topics: Vec<String>,
    /// Analysis configuration (TOML): `robot`, `[topics]`, `kxd`, `joint_stiffness`.
    #[arg(long)]
    pub(crate) config: Option<PathBuf>,
    /// Robot preset or robot file; overrides the robot the file describes.
    #[arg(long)]
    pub(crate) robot: Option<String>,
    /// The tip link of a bare URDF `--robot` with several leaf links.
    #[arg(long, value_name = "LINK", requires = "robot")]
    pub(crate) tip: Option<String>,
    /// Segmentation.
    #[command(flatten)]
    pub(crate) segment: SegmentArgs,
}

/// Segmentation thresholds, for a file and live alike.
#[derive(Debug, Args, Clone)]
pub(crate) struct SegmentArgs {
    /// Segment automatically even when there are trial events.
    #[arg(long)]
    pub(crate) ignore_events: bool,
    /// Automatic segmentation: joint speed (rad per sample) above which the robot moves.
    #[arg(long)]
    pub(crate) motion_threshold: Option<f64>,
    /// Automatic segmentation: stationary clusters closer than this (rad) are one posture [default:
    /// twice the largest joint deflection under load in the data, at least 0.01].
    #[arg(long)]
    pub(crate) posture_tolerance: Option<f64>,
}

impl From<&SegmentArgs> for SegmentOptions {
    fn from(a: &SegmentArgs) -> Self {
        Self {
            motion_threshold_rad: a.motion_threshold,
            posture_tolerance_rad: a.posture_tolerance,
            ignore_events: a.ignore_events,
        }
    }
}

/// Output selection.
#[derive(Debug, Args, Clone)]
pub(crate) struct OutputArgs {
    /// Print JSON instead of a table.
    #[arg(long)]
    pub(crate) json: bool,
    /// Also write the per-posture table as CSV.
    #[arg(long)]
    pub(crate) csv: Option<PathBuf>,
    /// Also write the per-posture table as Parquet.
    #[arg(long)]
    pub(crate) parquet: Option<PathBuf>,
}

/// `analyze fit`.
#[derive(Debug, Args)]
pub(crate) struct FitArgs {
    /// Input.
    #[command(flatten)]
    pub(crate) input: InputArgs,
    /// Output.
    #[command(flatten)]
    pub(crate) output: OutputArgs,
}

/// `analyze compare`.
#[derive(Debug, Args)]
pub(crate) struct CompareArgs {
    /// Input.
    #[command(flatten)]
    pub(crate) input: InputArgs,
    /// Identify the joint stiffness from all postures instead of using the nominal one.
    #[arg(long)]
    pub(crate) identify: bool,
    /// Joint stiffness, comma separated (N·m/rad), instead of the robot's nominal one.
    #[arg(long)]
    pub(crate) joint_stiffness: Option<String>,
    /// Desired TCP stiffness for the null-space optimum: `k1,k2` (diagonal) or rows `a,b;c,d` (N/m).
    #[arg(long)]
    pub(crate) kxd: Option<String>,
    /// A recording made at the optimum (`acquire run` of `analyze plan --optimum-of`): its measured
    /// Kx against the prediction there, each with its interval.
    #[arg(long, value_name = "FILE", requires = "kxd", conflicts_with = "verify_from")]
    pub(crate) verify: Option<PathBuf>,
    /// The postures from this index on were measured at the optimum (`acquire run --verify-kxd` after
    /// N planned postures): they are verified, not identified from.
    #[arg(long, value_name = "N", requires = "kxd")]
    pub(crate) verify_from: Option<usize>,
    /// Output.
    #[command(flatten)]
    pub(crate) output: OutputArgs,
}

/// `analyze paper`.
#[derive(Debug, Args)]
pub(crate) struct PaperArgs {
    /// Print JSON instead of text.
    #[arg(long)]
    pub(crate) json: bool,
    /// Folder for the figures.
    #[arg(long, default_value = paper::DEFAULT_OUT)]
    pub(crate) out: PathBuf,
}

/// `analyze report`.
#[derive(Debug, Args)]
pub(crate) struct ReportArgs {
    /// Input.
    #[command(flatten)]
    pub(crate) input: InputArgs,
    /// Output folder (a report already in it is replaced only with --force).
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// Replace a report that is already in the output folder.
    #[arg(long)]
    pub(crate) force: bool,
    /// Insist on identifying the joint stiffness (by default it falls back to the nominal one when the
    /// postures cannot identify it).
    #[arg(long)]
    pub(crate) identify: bool,
    /// Desired TCP stiffness for the optimum: `k1,k2` or rows `a,b;c,d` (N/m); default: the mean measured Kx.
    #[arg(long)]
    pub(crate) kxd: Option<String>,
    /// A recording made at the optimum: the report's "Verified optimum" section.
    #[arg(long, value_name = "FILE", requires = "kxd", conflicts_with = "verify_from")]
    pub(crate) verify: Option<PathBuf>,
    /// The postures from this index on were measured at the optimum (`acquire run --verify-kxd`).
    #[arg(long, value_name = "N", requires = "kxd")]
    pub(crate) verify_from: Option<usize>,
}

/// `analyze predict`.
#[derive(Debug, Args)]
pub(crate) struct PredictArgs {
    /// Robot preset (mrr-r1, sia10f-planar, sia10f) or robot file (TOML).
    #[arg(long)]
    pub(crate) robot: String,
    /// The tip link of a bare URDF `--robot` with several leaf links.
    #[arg(long, value_name = "LINK", requires = "robot")]
    pub(crate) tip: Option<String>,
    /// Joint coordinates, comma separated (rad).
    #[arg(long, allow_hyphen_values = true)]
    pub(crate) q: String,
    /// Diagonal joint stiffness, comma separated (N·m/rad); the robot's nominal one when omitted.
    #[arg(long)]
    pub(crate) joint_stiffness: Option<String>,
    /// Task coordinates, e.g. `xy` or `xyz`; the robot's own when omitted.
    #[arg(long)]
    pub(crate) task: Option<String>,
    /// Map from joint to TCP stiffness.
    #[arg(long, value_enum, default_value = "series-compliance")]
    pub(crate) map: MapArg,
    /// Print JSON instead of text.
    #[arg(long)]
    pub(crate) json: bool,
}

/// `analyze plan`.
#[derive(Debug, Args)]
pub(crate) struct PlanArgs {
    /// Robot preset or robot file.
    #[arg(long)]
    pub(crate) robot: String,
    /// The tip link of a bare URDF `--robot` with several leaf links.
    #[arg(long, value_name = "LINK")]
    pub(crate) tip: Option<String>,
    /// The TCP point, `x,y` or `x,y,z` (m, base frame); the start posture's when omitted.
    #[arg(long, allow_hyphen_values = true)]
    pub(crate) at: Option<String>,
    /// Plan one posture instead: the null-space optimum for `--kxd`, with the joint stiffness
    /// identified from these recordings, on the self-motion of their first posture (repeatable).
    #[arg(long, value_name = "FILE", requires = "kxd")]
    pub(crate) optimum_of: Vec<PathBuf>,
    /// Desired TCP stiffness of `--optimum-of`: `k1,k2` (diagonal) or rows `a,b;c,d` (N/m).
    #[arg(long)]
    pub(crate) kxd: Option<String>,
    /// TOML file with `q = [...]` (rad): the start posture, whose TCP orientation the plan keeps.
    #[arg(long, value_name = "FILE")]
    pub(crate) orientation_from: Option<PathBuf>,
    /// Postures to plan.
    #[arg(long, default_value_t = 3)]
    pub(crate) postures: usize,
    /// Loads at every posture, comma separated: x+, x-, y+, y-, z+, z-.
    #[arg(long, default_value = "x+,x-,y+,y-", allow_hyphen_values = true)]
    pub(crate) loads: String,
    /// Load magnitude (N) [default: --like's, else 40].
    #[arg(long)]
    pub(crate) force: Option<f64>,
    /// What the postures are chosen for.
    #[arg(long, value_enum, default_value = "d-optimal")]
    pub(crate) criterion: CriterionArg,
    /// Estimate the noise and timing (and the load magnitude) from a previous recording, read as
    /// `analyze fit` reads it: the tracker's noise, AR(1) and rate, the hold, ramp and zero plateau.
    /// Flags given beside it win.
    #[arg(long, value_name = "FILE")]
    pub(crate) like: Option<PathBuf>,
    /// `--like`: map a role to a topic: ROLE=NAME (roles: joint_state, wrench, tcp_pose,
    /// tcp_displacement, events).
    #[arg(long = "topic", value_name = "ROLE=NAME", requires = "like")]
    pub(crate) topics: Vec<String>,
    /// `--like`: segmentation.
    #[command(flatten)]
    pub(crate) segment: SegmentArgs,
    /// Hold per load (s) [default: --like's, else 2].
    #[arg(long)]
    pub(crate) hold_s: Option<f64>,
    /// Each ramp (s) [default: --like's, else 0.5].
    #[arg(long)]
    pub(crate) ramp_s: Option<f64>,
    /// Each zero plateau (s) [default: --like's, else 1].
    #[arg(long)]
    pub(crate) zero_s: Option<f64>,
    /// Tracker rate (Hz) [default: --like's, else 250].
    #[arg(long)]
    pub(crate) tracker_hz: Option<f64>,
    /// Tracker noise, standard deviation per axis (m) [default: --like's, else 5e-6].
    #[arg(long)]
    pub(crate) tracker_noise: Option<f64>,
    /// AR(1) coefficient of the tracker noise per sample [default: --like's, else 0].
    #[arg(long)]
    pub(crate) tracker_ar1: Option<f64>,
    /// Smallest joint-space distance between two planned postures (rad).
    #[arg(long, default_value_t = 0.2)]
    pub(crate) min_separation: f64,
    /// Joint stiffness the errors are predicted for (N·m/rad); the robot's nominal one when omitted.
    #[arg(long)]
    pub(crate) joint_stiffness: Option<String>,
    /// Write the plan (TOML) for `datasets generate --plan` and `acquire run`.
    #[arg(long)]
    pub(crate) out: Option<PathBuf>,
    /// Print JSON instead of text.
    #[arg(long)]
    pub(crate) json: bool,
}

/// `--criterion`.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub(crate) enum CriterionArg {
    /// The largest determinant of the joint compliances' information matrix.
    DOptimal,
    /// The smallest average variance of the predicted Kx along the self-motion.
    IOptimal,
}

/// `analyze optimize`.
#[derive(Debug, Args)]
pub(crate) struct OptimizeArgs {
    /// Robot preset or robot file.
    #[arg(long)]
    pub(crate) robot: String,
    /// The tip link of a bare URDF `--robot` with several leaf links.
    #[arg(long, value_name = "LINK", requires = "robot")]
    pub(crate) tip: Option<String>,
    /// Desired TCP stiffness: `k1,k2` (diagonal) or rows `a,b;c,d` (N/m).
    #[arg(long)]
    pub(crate) kxd: String,
    /// Start posture, comma separated (rad); its TCP point fixes the self-motion manifold.
    #[arg(long, allow_hyphen_values = true)]
    pub q0: String,
    /// Joint stiffness for the mismatch criterion (N·m/rad); the nominal one when omitted.
    #[arg(long)]
    pub(crate) joint_stiffness: Option<String>,
    /// Print JSON instead of text.
    #[arg(long)]
    pub(crate) json: bool,
}

/// `analyze batch`.
#[derive(Debug, Args)]
pub(crate) struct BatchArgs {
    /// Files or glob patterns.
    #[arg(required = true)]
    pub(crate) patterns: Vec<String>,
    /// Output table: `.parquet` or `.csv`.
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// Map a role to a topic: ROLE=NAME.
    #[arg(long = "topic", value_name = "ROLE=NAME")]
    pub(crate) topics: Vec<String>,
    /// Robot preset or robot file for every file.
    #[arg(long)]
    pub(crate) robot: Option<String>,
    /// The tip link of a bare URDF `--robot` with several leaf links.
    #[arg(long, value_name = "LINK", requires = "robot")]
    pub(crate) tip: Option<String>,
}

/// `--map` values.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub(crate) enum MapArg {
    /// Cx = J K⁻¹ Jᵀ, Kx = Cx⁻¹ (physical).
    SeriesCompliance,
    /// Kx = J⁺ᵀ K J⁺ (the paper's eq. 17).
    PseudoInverseCongruence,
}

impl From<MapArg> for StiffnessMap {
    fn from(m: MapArg) -> Self {
        match m {
            MapArg::SeriesCompliance => Self::SeriesCompliance,
            MapArg::PseudoInverseCongruence => Self::PseudoInverseCongruence,
        }
    }
}

fn vector(flag: &'static str, text: &str) -> Result<DVector<f64>> {
    parse_numbers(flag, text).map(DVector::from_vec)
}

fn optional_vector(flag: &'static str, text: Option<&str>) -> Result<Option<DVector<f64>>> {
    text.map(|t| vector(flag, t)).transpose()
}

impl InputArgs {
    fn overrides(&self, joint_stiffness: Option<&str>, kxd: Option<&str>) -> Result<Overrides> {
        Ok(Overrides {
            topics: TopicMap::parse(&self.topics)?,
            robot: RobotSpec::given(self.robot.clone(), self.tip.clone()),
            joint_stiffness: optional_vector("--joint-stiffness", joint_stiffness)?,
            kxd: kxd.map(parse_kxd).transpose()?,
            segment: (&self.segment).into(),
        })
    }
}

impl From<OutputArgs> for OutputOptions {
    fn from(o: OutputArgs) -> Self {
        Self {
            json: o.json,
            csv: o.csv,
            parquet: o.parquet,
        }
    }
}

/// Runs one parsed command, writing its human or JSON output to `out`.
pub(crate) fn run(cli: Cli, out: &mut dyn Write) -> Result<()> {
    match cli.command {
        Command::Fit(a) => {
            let overrides = a.input.overrides(None, None)?;
            let opts = FitOptions::from_config(
                a.input.files,
                a.input.config.as_deref(),
                &overrides,
                a.output.into(),
            )?;
            commands::fit(&opts, out)
        }
        Command::Compare(a) => {
            let overrides = a
                .input
                .overrides(a.joint_stiffness.as_deref(), a.kxd.as_deref())?;
            let mut opts = CompareOptions::from_config(
                a.input.files,
                a.input.config.as_deref(),
                &overrides,
                a.identify,
                a.output.into(),
            )?;
            opts.verify = verify_source(a.verify, a.verify_from);
            commands::compare(&opts, out)
        }
        Command::Plan(a) => {
            let mut opts = PlanOptions::new(RobotSpec {
                spec: a.robot,
                tip_link: a.tip.clone(),
            });
            opts.at_m = a.at.as_deref().map(|t| parse_numbers("--at", t)).transpose()?;
            opts.q0_rad = a.orientation_from.as_deref().map(plan::read_q0).transpose()?;
            opts.postures = a.postures;
            opts.loads = a.loads.split(',').map(|l| l.trim().to_string()).collect();
            opts.force_n = a.force;
            opts.criterion = match a.criterion {
                CriterionArg::DOptimal => PlanCriterion::DOptimal,
                CriterionArg::IOptimal => PlanCriterion::IOptimal,
            };
            opts.timing = GivenTiming {
                hold_s: a.hold_s,
                ramp_s: a.ramp_s,
                zero_s: a.zero_s,
                tracker_hz: a.tracker_hz,
                tracker_noise_m: a.tracker_noise,
                tracker_noise_ar1: a.tracker_ar1,
            };
            opts.like = a.like;
            opts.topics = TopicMap::parse(&a.topics)?;
            opts.segment = (&a.segment).into();
            opts.min_separation_rad = a.min_separation;
            opts.joint_stiffness = optional_vector("--joint-stiffness", a.joint_stiffness.as_deref())?;
            if let Some(kxd) = a.kxd.as_deref().filter(|_| !a.optimum_of.is_empty()) {
                let analysis = AnalysisOptions {
                    robot: Some(opts.robot.clone()),
                    ..AnalysisOptions::default()
                };
                let verify = plan::optimum_plan(&opts, &a.optimum_of, &analysis, &parse_kxd(kxd)?)?;
                let path = a
                    .out
                    .as_deref()
                    .ok_or_else(|| AnalyzeError::Config("--optimum-of writes a plan: give --out".into()))?;
                plan::write_plan(&verify, path)?;
                writeln!(
                    out,
                    "wrote {} (the optimum q = {:?})",
                    path.display(),
                    verify.postures[0].q
                )?;
                return Ok(());
            }
            plan::run(&opts, a.out.as_deref(), a.json, out)
        }
        Command::Predict(a) => {
            let opts = PredictOptions {
                q: vector("--q", &a.q)?,
                joint_stiffness: optional_vector("--joint-stiffness", a.joint_stiffness.as_deref())?,
                robot: RobotSpec {
                    spec: a.robot,
                    tip_link: a.tip,
                },
                task: a.task,
                map: a.map.into(),
                json: a.json,
            };
            predict::run(&opts, out)
        }
        Command::Optimize(a) => {
            let opts = OptimizeOptions {
                q0: vector("--q0", &a.q0)?,
                kxd: parse_kxd(&a.kxd)?,
                joint_stiffness: optional_vector("--joint-stiffness", a.joint_stiffness.as_deref())?,
                robot: RobotSpec {
                    spec: a.robot,
                    tip_link: a.tip,
                },
                json: a.json,
            };
            commands::optimize(&opts, out)
        }
        Command::Batch(a) => {
            let overrides = Overrides {
                topics: TopicMap::parse(&a.topics)?,
                robot: RobotSpec::given(a.robot, a.tip),
                ..Overrides::default()
            };
            commands::batch(
                &BatchOptions::from_config(a.patterns, None, &overrides, a.out)?,
                out,
            )
        }
        Command::Paper(a) => paper::run(
            &PaperOptions {
                json: a.json,
                out: a.out,
            },
            out,
        ),
        Command::Report(a) => {
            let overrides = a.input.overrides(None, a.kxd.as_deref())?;
            let mut opts = ReportOptions::from_config(
                a.input.files,
                a.input.config.as_deref(),
                &overrides,
                a.identify,
                a.out,
                a.force,
            )?;
            opts.verify = verify_source(a.verify, a.verify_from);
            report::run(&opts, out)
        }
        Command::Live(a) => {
            use std::io::IsTerminal;
            let overrides = Overrides {
                robot: RobotSpec::given(a.robot, a.tip),
                kxd: a.kxd.as_deref().map(parse_kxd).transpose()?,
                segment: (&a.segment).into(),
                ..Overrides::default()
            };
            let output = match (a.json, std::io::stdout().is_terminal()) {
                (true, _) => LiveOutput::Json,
                (false, true) => LiveOutput::Terminal,
                (false, false) => LiveOutput::Lines,
            };
            let duration = a
                .duration
                .map(|s| {
                    std::time::Duration::try_from_secs_f64(s).map_err(|_| {
                        nullstiff_analyze::AnalyzeError::Config(format!(
                            "--duration {s}: seconds ≥ 0 expected"
                        ))
                    })
                })
                .transpose()?;
            let mut opts = LiveOptions::from_config(
                a.rig,
                a.config.as_deref(),
                &overrides,
                a.target_rel_ci,
                output,
                a.once,
                duration,
            )?;
            opts.verify_from = a.verify_from;
            live::run(&opts, out)
        }
    }
}

/// `--verify FILE` or `--verify-from N` (clap lets one through at most).
fn verify_source(file: Option<PathBuf>, from: Option<usize>) -> Option<VerifySource> {
    file.map(VerifySource::File).or(from.map(VerifySource::From))
}
