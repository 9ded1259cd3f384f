//! The `datasets` command line.

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use clap::{Args, Parser, Subcommand};
use nullstiff_model::RobotDescription;

use crate::config::TrialConfig;
use crate::error::{Result, io_error};
use crate::publish::{PublishOptions, publish};
use crate::trial::Trial;
use crate::write::generate_file;

/// Synthetic stiffness trials from the model, with ground truth.
#[derive(Debug, Parser)]
#[command(name = "datasets", version, about)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Write a synthetic trial to an MCAP file.
    Generate {
        /// The trial.
        #[command(flatten)]
        trial: TrialArgs,
        /// Output MCAP file.
        #[arg(long)]
        out: PathBuf,
    },
    /// Publish a synthetic trial live on iceoryx2, as a simulated rig.
    Publish {
        /// The trial.
        #[command(flatten)]
        trial: TrialArgs,
        /// Rig namespace of the services.
        #[arg(long, default_value = "sim")]
        rig: String,
        /// Time scale: 1 real time, 10 ten times faster, 0 as fast as subscribers take it.
        #[arg(long, default_value_t = 1.0)]
        speed: f64,
        /// Wait up to this many seconds for a subscriber on every service before starting.
        #[arg(long, default_value_t = 0.0)]
        wait_for_subscribers: f64,
        /// Simulate a driver restart after this many seconds of trial time: the publishers close,
        /// `--restart-pause` of trial time is skipped (lost), new publishers continue the numbering.
        #[arg(long)]
        restart_after: Option<f64>,
        /// Seconds of trial time a restart skips.
        #[arg(long, default_value_t = 1.0)]
        restart_pause: f64,
    },
    /// Regenerate the committed sample trials into a folder.
    Samples {
        /// Output folder.
        #[arg(long, default_value = "datasets/samples")]
        out_dir: PathBuf,
    },
}

/// What defines a trial.
#[derive(Debug, Args)]
pub struct TrialArgs {
    /// Robot preset (mrr-r1, sia10f-planar, sia10f) or robot file (TOML).
    #[arg(long, default_value = "sia10f-planar")]
    pub robot: String,
    /// Trial configuration (TOML); flags override it.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Number of null-space postures.
    #[arg(long)]
    pub postures: Option<usize>,
    /// Seed of the noise.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Load magnitude of the default protocol (N).
    #[arg(long)]
    pub force: Option<f64>,
    /// No sensor noise and perfect clocks.
    #[arg(long)]
    pub ideal: bool,
}

impl TrialArgs {
    /// Plans the trial these arguments describe.
    pub fn plan(&self) -> Result<(Trial, RobotDescription)> {
        let source = RobotDescription::read(&self.robot)?;
        let mut config = match &self.config {
            Some(path) => TrialConfig::from_toml(&std::fs::read_to_string(path).map_err(io_error(path))?)?,
            None => TrialConfig::default(),
        };
        if let Some(n) = self.postures {
            config.postures = n;
        }
        if let Some(s) = self.seed {
            config.seed = s;
        }
        if let Some(f) = self.force {
            config.protocol.force_n = f;
        }
        if self.ideal {
            config = config.ideal();
        }
        Ok((Trial::plan(source.robot().clone(), config)?, source))
    }
}

/// The committed samples: (file name, robot, postures, seed), with [`sample_config`].
pub const SAMPLES: [(&str, &str, usize, u64); 3] = [
    ("mrr-r1.mcap", "mrr-r1", 3, 1),
    ("sia10f-planar.mcap", "sia10f-planar", 4, 1),
    ("sia10f.mcap", "sia10f", 3, 1),
];

/// The compact protocol of the committed samples: the default noise and clocks, shorter plateaus and
/// lower rates, so that the samples stay small.
pub fn sample_config() -> TrialConfig {
    let mut c = TrialConfig::default();
    c.protocol.ramp_s = 0.25;
    c.protocol.hold_s = 1.0;
    c.protocol.zero_s = 0.5;
    c.protocol.move_s = 1.0;
    c.rates.wrench_hz = 500.0;
    c.rates.joint_state_hz = 100.0;
    c.rates.tracker_hz = 100.0;
    c
}

/// Runs one command; progress and summaries go to stderr/stdout.
pub fn run(cli: Cli, stop: &AtomicBool) -> Result<()> {
    match cli.command {
        Command::Generate { trial, out } => {
            let (trial, source) = trial.plan()?;
            let written = generate_file(
                &trial,
                &source,
                &out,
                std::io::IsTerminal::is_terminal(&std::io::stderr()),
            )?;
            println!("wrote {}: {written}", out.display());
        }
        Command::Publish {
            trial,
            rig,
            speed,
            wait_for_subscribers,
            restart_after,
            restart_pause,
        } => {
            let (trial, _) = trial.plan()?;
            let opts = PublishOptions {
                rig: rig.clone(),
                speed,
                wait_for_subscribers: Duration::from_secs_f64(wait_for_subscribers.max(0.0)),
                restart_after: restart_after.map(|s| Duration::from_secs_f64(s.max(0.0))),
                restart_pause: Duration::from_secs_f64(restart_pause.max(0.0)),
            };
            eprintln!(
                "publishing {:.1} s of trial on nullstiff/{rig}/* at speed {speed}",
                trial.duration_ns() as f64 * 1e-9
            );
            let written = publish(&trial, &opts, stop)?;
            println!("published: {written}");
        }
        Command::Samples { out_dir } => {
            std::fs::create_dir_all(&out_dir).map_err(io_error(&out_dir))?;
            for (name, robot, postures, seed) in SAMPLES {
                let source = RobotDescription::read(robot)?;
                let config = TrialConfig {
                    postures,
                    seed,
                    ..sample_config()
                };
                let trial = Trial::plan(source.robot().clone(), config)?;
                let path = out_dir.join(name);
                let written = generate_file(&trial, &source, &path, false)?;
                println!("wrote {}: {written}", path.display());
            }
        }
    }
    Ok(())
}
