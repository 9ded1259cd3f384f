//! The `acquire` command line.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicUsize;
use std::time::Duration;

use clap::{Parser, Subcommand, ValueEnum};
use nullstiff_schemas::Role;
use nullstiff_schemas::file::Compression;
use serde::Deserialize;

use crate::error::{AcquireError, Result, io_error};
use crate::mark::{MarkOptions, mark};
use crate::netft::{Backoff, Calibration, CalibrationSource, NetFtOptions, resolve_host, run_gateway};
use crate::record::{RecordOptions, StatusMode, install_signal_handlers, record};
use crate::recover::recover;
use crate::tare::{TareOptions, tare};

/// Records a rig's iceoryx2 services into MCAP files, marks trial events, salvages broken recordings.
#[derive(Debug, Parser)]
#[command(name = "acquire", version, about)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Chunk compression on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum CompressionArg {
    /// zstd (the default).
    Zstd,
    /// lz4.
    Lz4,
    /// None.
    None,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Record until Ctrl-C, SIGTERM, the duration or the size limit.
    Record(Box<RecordArgs>),
    /// Publish a trial event into a running recording.
    Mark(MarkArgs),
    /// Stream an ATI Net F/T (or Axia) sensor's RDT data onto the rig's wrench service.
    Netft(Box<NetFtArgs>),
    /// Ask a running `acquire netft` to tare from its next samples; prints the bias.
    Tare(TareArgs),
    /// Salvage a truncated or damaged recording into a valid, indexed file.
    Recover {
        /// The broken recording.
        input: PathBuf,
        /// The file to write.
        output: PathBuf,
        /// Print the report as JSON.
        #[arg(long)]
        json: bool,
    },
}

/// `acquire record`.
#[derive(Debug, clap::Args)]
pub struct RecordArgs {
    /// Output MCAP file.
    #[arg(long)]
    pub out: PathBuf,
    /// Rig namespace of the services (default: the config file's, else `sim`).
    #[arg(long)]
    pub rig: Option<String>,
    /// Stop after this many seconds.
    #[arg(long)]
    pub duration: Option<f64>,
    /// Roles to record, comma-separated (default: joint_state,wrench,tcp_pose,tcp_displacement,events).
    #[arg(long, value_delimiter = ',')]
    pub topics: Option<Vec<Role>>,
    /// Robot preset (mrr-r1, sia10f-planar, sia10f) or robot file (TOML); attached to the file.
    #[arg(long)]
    pub robot: Option<String>,
    /// Who runs the trial.
    #[arg(long)]
    pub operator: Option<String>,
    /// Free text about the trial.
    #[arg(long)]
    pub notes: Option<String>,
    /// Date of the trial (default: now, UTC, ISO 8601).
    #[arg(long)]
    pub date: Option<String>,
    /// Further trial metadata, KEY=VALUE (repeatable).
    #[arg(long = "meta", value_parser = parse_key_value)]
    pub meta: Vec<(String, String)>,
    /// Config file (TOML: rig, operator, robot, notes, date, topics, [rates], [metadata]); flags override
    /// it.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Stop when the recording reaches this size (bytes; suffixes K, M, G, KiB, MiB, GiB).
    #[arg(long, value_parser = parse_size)]
    pub max_size: Option<u64>,
    /// Start a new file (`<name>_000.mcap`, `_001`, ...) whenever one reaches this size.
    #[arg(long, value_parser = parse_size)]
    pub split_size: Option<u64>,
    /// Seconds between flushes (chunk closed, stats written, data synced); a crash loses at most this.
    #[arg(long, default_value_t = 1.0)]
    pub flush_interval: f64,
    /// Publishing rate of a role, ROLE=HZ (repeatable or comma-separated; e.g. wrench=7000). Sizes the
    /// subscriber buffers and the queue for a 2 s stall; roles not given run at their nominal rates
    /// (wrench 7 kHz, joint_state, tcp_pose, tcp_displacement 1 kHz, events 10 Hz).
    #[arg(long = "rate", value_delimiter = ',', value_parser = parse_rate)]
    pub rates: Vec<(Role, f64)>,
    /// Messages the receive→write queue holds (default: 2 s at the topics' rates).
    #[arg(long)]
    pub queue_capacity: Option<usize>,
    /// Seconds a full queue holds samples back in iceoryx2 before dropping (and counting) them.
    #[arg(long, default_value_t = 1.0)]
    pub queue_wait: f64,
    /// Status display on stderr.
    #[arg(long, value_enum, default_value_t = StatusMode::Text)]
    pub status: StatusMode,
    /// Seconds between status lines.
    #[arg(long, default_value_t = 1.0)]
    pub status_interval: f64,
    /// Chunk compression.
    #[arg(long, value_enum, default_value_t = CompressionArg::Zstd)]
    pub compression: CompressionArg,
    /// zstd worker threads (0: compress on the write thread, the cheapest per message).
    #[arg(long, default_value_t = 0)]
    pub compression_threads: u32,
    /// Target uncompressed chunk size.
    #[arg(long, value_parser = parse_size, default_value = "1MiB")]
    pub chunk_size: u64,
    /// Do not fdatasync at flushes (faster; a power loss may then lose more than one interval).
    #[arg(long)]
    pub no_fsync: bool,
    /// Print the final summary as JSON on stdout.
    #[arg(long)]
    pub json: bool,
}

/// `acquire mark`.
#[derive(Debug, clap::Args)]
pub struct MarkArgs {
    /// Rig namespace of the recording.
    #[arg(long, default_value = "sim")]
    pub rig: String,
    /// Null-space posture index (-1: none).
    #[arg(long, default_value_t = -1, allow_negative_numbers = true)]
    pub posture: i32,
    /// Load-step label, e.g. `step_3`.
    #[arg(long, default_value = "")]
    pub load_step: String,
    /// Commanded TCP force (N), x,y,z.
    #[arg(
        long,
        value_delimiter = ',',
        allow_negative_numbers = true,
        default_value = "0,0,0"
    )]
    pub force: Vec<f64>,
    /// Frame of the force.
    #[arg(long, default_value = "base_link")]
    pub frame: String,
    /// Free text.
    #[arg(long, default_value = "")]
    pub note: String,
    /// Seconds to wait for a recorder.
    #[arg(long, default_value_t = 5.0)]
    pub wait: f64,
}

/// `acquire netft`.
#[derive(Debug, clap::Args)]
pub struct NetFtArgs {
    /// The sensor's address (the gateway sends to it only).
    #[arg(long)]
    pub host: String,
    /// The sensor's RDT UDP port.
    #[arg(long, default_value_t = crate::netft::RDT_PORT)]
    pub port: u16,
    /// Nominal record rate (Hz) of the sensor, to size the gap of a silence. It also sets the
    /// deadline of `acquire tare` (`--wait` plus its samples at this rate): give the real rate.
    #[arg(long, default_value_t = 1000.0)]
    pub rate: f64,
    /// Counts per N (default: read from the sensor's netftapi2.xml).
    #[arg(long, requires = "counts_per_torque")]
    pub counts_per_force: Option<f64>,
    /// Counts per N·m (default: read from the sensor's netftapi2.xml).
    #[arg(long, requires = "counts_per_force")]
    pub counts_per_torque: Option<f64>,
    /// HTTP port of the sensor's web server, for netftapi2.xml.
    #[arg(long, default_value_t = 80)]
    pub http_port: u16,
    /// Frame the wrench is expressed in.
    #[arg(long, default_value = "ft_sensor")]
    pub frame: String,
    /// Rig namespace of the services.
    #[arg(long, default_value = "sim")]
    pub rig: String,
    /// Buffered streaming (several records per datagram) instead of real-time.
    #[arg(long)]
    pub buffered: bool,
    /// Tare at start: subtract the mean of this many samples (0: none); recorded as a trial event.
    /// `acquire tare` tares again while the gateway runs.
    #[arg(long, default_value_t = 0)]
    pub tare: usize,
    /// Stop after this many seconds.
    #[arg(long)]
    pub duration: Option<f64>,
    /// Seconds of silence after which the gateway reconnects.
    #[arg(long, default_value_t = 1.0)]
    pub timeout: f64,
    /// Seconds before the first reconnect attempt after a timeout; doubles per attempt.
    #[arg(long, default_value_t = 0.2)]
    pub backoff: f64,
    /// Longest wait between reconnect attempts (seconds).
    #[arg(long, default_value_t = 5.0)]
    pub max_backoff: f64,
    /// Seconds between status lines.
    #[arg(long, default_value_t = 1.0)]
    pub status_interval: f64,
    /// Print the final counters as JSON on stdout.
    #[arg(long)]
    pub json: bool,
}

/// `acquire tare`.
#[derive(Debug, clap::Args)]
pub struct TareArgs {
    /// Rig namespace of the gateway.
    #[arg(long, default_value = "sim")]
    pub rig: String,
    /// Samples to average.
    #[arg(long, default_value_t = 100)]
    pub samples: u32,
    /// Seconds to wait for a gateway to answer (the tare itself may take its samples' time on top).
    #[arg(long, default_value_t = 5.0)]
    pub wait: f64,
    /// Print the bias as JSON on stdout.
    #[arg(long)]
    pub json: bool,
}

impl NetFtArgs {
    /// The gateway these arguments describe.
    pub fn options(&self) -> Result<NetFtOptions> {
        let calibration = match (self.counts_per_force, self.counts_per_torque) {
            (Some(f), Some(t)) => CalibrationSource::Fixed(Calibration::new(f, t)?),
            _ => CalibrationSource::Http { port: self.http_port },
        };
        if !(self.rate.is_finite() && self.rate > 0.0) {
            return Err(AcquireError::Config(format!(
                "--rate {}: must be positive",
                self.rate
            )));
        }
        let timeout = seconds("timeout", self.timeout)?;
        let status_interval = seconds("status-interval", self.status_interval)?;
        if timeout.is_zero() || status_interval.is_zero() {
            return Err(AcquireError::Config(
                "--timeout and --status-interval must be above 0".into(),
            ));
        }
        Ok(NetFtOptions {
            host: resolve_host(&self.host)?,
            port: self.port,
            rig: self.rig.clone(),
            rate_hz: self.rate,
            calibration,
            frame_id: self.frame.clone(),
            buffered: self.buffered,
            tare_samples: self.tare,
            duration: self.duration.map(|d| seconds("duration", d)).transpose()?,
            timeout,
            backoff: Backoff {
                initial: seconds("backoff", self.backoff)?,
                max: seconds("max-backoff", self.max_backoff)?,
            },
            status_interval,
        })
    }
}

/// The config file of `acquire record --config`.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecordConfig {
    /// Rig namespace.
    pub rig: Option<String>,
    /// Operator.
    pub operator: Option<String>,
    /// Robot preset or file.
    pub robot: Option<String>,
    /// Notes.
    pub notes: Option<String>,
    /// Date.
    pub date: Option<String>,
    /// Roles to record.
    pub topics: Option<Vec<String>>,
    /// Publishing rates per role (Hz).
    #[serde(default)]
    pub rates: BTreeMap<String, f64>,
    /// Further trial metadata.
    #[serde(default)]
    pub metadata: BTreeMap<String, String>,
}

fn parse_key_value(s: &str) -> std::result::Result<(String, String), String> {
    s.split_once('=')
        .map(|(k, v)| (k.trim().to_owned(), v.to_owned()))
        .filter(|(k, _)| !k.is_empty())
        .ok_or_else(|| format!("expected KEY=VALUE, got {s:?}"))
}

fn parse_rate(s: &str) -> std::result::Result<(Role, f64), String> {
    let (role, hz) = parse_key_value(s)?;
    let role: Role = role.parse().map_err(|e| format!("{e}"))?;
    let hz = hz
        .trim()
        .parse::<f64>()
        .map_err(|_| format!("not a rate in Hz: {hz:?}"))?;
    check_rate(role, hz).map(|hz| (role, hz))
}

fn check_rate(role: Role, hz: f64) -> std::result::Result<f64, String> {
    if !role.is_live() {
        Err(format!(
            "{role} is written by the recorder itself; it has no rate to declare"
        ))
    } else if hz.is_finite() && hz > 0.0 {
        Ok(hz)
    } else {
        Err(format!("rate of {role}: {hz} Hz; give a positive rate"))
    }
}

/// Parses `1000`, `64K`, `500MB`, `2GiB` into bytes (K/M/G are powers of 1000, KiB/MiB/GiB of 1024).
pub fn parse_size(s: &str) -> std::result::Result<u64, String> {
    let s = s.trim();
    let split = s
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(s.len());
    let (number, unit) = s.split_at(split);
    let value: f64 = number.parse().map_err(|_| format!("not a size: {s:?}"))?;
    let scale: f64 = match unit.trim().to_ascii_lowercase().as_str() {
        "" | "b" => 1.0,
        "k" | "kb" => 1e3,
        "m" | "mb" => 1e6,
        "g" | "gb" => 1e9,
        "kib" => 1024.0,
        "mib" => 1024.0 * 1024.0,
        "gib" => 1024.0 * 1024.0 * 1024.0,
        _ => return Err(format!("unknown size unit in {s:?} (use K, M, G, KiB, MiB, GiB)")),
    };
    Ok((value * scale).round() as u64)
}

fn seconds(name: &str, s: f64) -> Result<Duration> {
    Duration::try_from_secs_f64(s)
        .map_err(|_| AcquireError::Config(format!("--{name} {s}: not a duration in seconds")))
}

/// Now as an ISO 8601 UTC date-time, `2025-03-01T12:34:56Z`.
pub fn utc_now_iso8601() -> String {
    let ns = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0);
    nullstiff_schemas::metadata::iso8601(ns)
}

impl RecordArgs {
    /// The recording these arguments (and their config file) describe.
    pub fn options(&self) -> Result<RecordOptions> {
        let config = match &self.config {
            Some(path) => {
                let text = std::fs::read_to_string(path).map_err(io_error("read", path))?;
                toml::from_str::<RecordConfig>(&text)
                    .map_err(|e| AcquireError::Config(format!("{}: {e}", path.display())))?
            }
            None => RecordConfig::default(),
        };
        let rig = self.rig.clone().or(config.rig).unwrap_or_else(|| "sim".into());
        let mut opts = RecordOptions::new(&self.out, &rig);
        opts.roles = match (&self.topics, &config.topics) {
            (Some(roles), _) => roles.clone(),
            (None, Some(names)) => names
                .iter()
                .map(|n| n.parse::<Role>())
                .collect::<std::result::Result<_, _>>()?,
            (None, None) => Role::LIVE.to_vec(),
        };
        if let Some(role) = opts.roles.iter().find(|r| !r.is_live()) {
            return Err(AcquireError::Config(format!(
                "{role} is written by the recorder itself, not recorded from a service"
            )));
        }
        opts.roles.sort();
        opts.roles.dedup();
        opts.duration = self.duration.map(|d| seconds("duration", d)).transpose()?;
        opts.max_size_bytes = self.max_size;
        opts.split_size_bytes = self.split_size.filter(|&s| s > 0);
        opts.flush_interval = seconds("flush-interval", self.flush_interval)?;
        if opts.flush_interval.is_zero() || opts.flush_interval > Duration::from_secs(1) {
            return Err(AcquireError::Config(format!(
                "--flush-interval {}: must be above 0 and at most 1 s",
                self.flush_interval
            )));
        }
        for (name, &hz) in &config.rates {
            let in_file = |e: String| {
                let file = self.config.as_deref().unwrap_or(Path::new("config"));
                AcquireError::Config(format!("{}: [rates] {name}: {e}", file.display()))
            };
            let role: Role = name.parse().map_err(|e| in_file(format!("{e}")))?;
            opts.rates.insert(role, check_rate(role, hz).map_err(in_file)?);
        }
        opts.rates.extend(self.rates.iter().copied());
        opts.queue_capacity = self.queue_capacity;
        opts.max_queue_wait = seconds("queue-wait", self.queue_wait)?;
        opts.status = self.status;
        opts.status_interval = seconds("status-interval", self.status_interval)?;
        opts.compression = match self.compression {
            CompressionArg::Zstd => Some(Compression::Zstd),
            CompressionArg::Lz4 => Some(Compression::Lz4),
            CompressionArg::None => None,
        };
        opts.compression_threads = self.compression_threads;
        opts.chunk_size_bytes = self.chunk_size;
        opts.fsync = !self.no_fsync;

        let robot = self.robot.clone().or(config.robot);
        if let Some(spec) = &robot {
            opts.robot = nullstiff_model::RobotDescription::read(spec)?.files().to_vec();
        }
        let mut trial = opts.trial.clone();
        trial.extra = config.metadata;
        trial.extra.extend(self.meta.iter().cloned());
        trial.rig = rig;
        trial.operator = self.operator.clone().or(config.operator).unwrap_or_default();
        trial.robot_preset = robot.unwrap_or_default();
        trial.notes = self.notes.clone().or(config.notes).unwrap_or_default();
        trial.date = self.date.clone().or(config.date).unwrap_or_else(utc_now_iso8601);
        opts.trial = trial;
        Ok(opts)
    }
}

/// Runs one command; `record` stops on SIGINT/SIGTERM.
pub fn run(cli: Cli) -> Result<()> {
    // iceoryx2 warns about running without a config file; keep its errors, honour IOX2_LOG_LEVEL.
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    match cli.command {
        Command::Record(args) => {
            let opts = args.options()?;
            let stop = Arc::new(AtomicUsize::new(0));
            install_signal_handlers(&stop)?;
            let report = record(&opts, stop)?;
            if args.json {
                let json = serde_json::json!({
                    "files": report.files,
                    "stop_reason": report.stop_reason,
                    "summary": report.snapshot,
                });
                println!("{json:#}");
            } else {
                let files: Vec<String> = report.files.iter().map(|p| p.display().to_string()).collect();
                println!("recorded {} (stopped: {})", files.join(", "), report.stop_reason);
                println!("{}", report.snapshot.summary_table());
            }
        }
        Command::Mark(args) => {
            let force: [f64; 3] = args
                .force
                .as_slice()
                .try_into()
                .map_err(|_| AcquireError::Config("--force takes x,y,z".into()))?;
            let report = mark(&MarkOptions {
                rig: args.rig,
                posture_index: args.posture,
                load_step: args.load_step,
                commanded_force_n: force,
                frame_id: args.frame,
                note: args.note,
                wait: seconds("wait", args.wait)?,
            })?;
            println!(
                "marked on {} at {} ns ({} recorder{})",
                report.service,
                report.stamp_ns,
                report.recipients,
                if report.recipients == 1 { "" } else { "s" }
            );
        }
        Command::Netft(args) => {
            let opts = args.options()?;
            let stop = Arc::new(AtomicUsize::new(0));
            install_signal_handlers(&stop)?;
            let stats = run_gateway(&opts, Arc::clone(&stop))?;
            let reason = crate::stop::reason(stop.load(std::sync::atomic::Ordering::Relaxed));
            if args.json {
                let json = serde_json::json!({ "stop_reason": reason, "stats": stats });
                println!("{json:#}");
            } else {
                println!("netft stopped ({reason}): {}", stats.status_line());
            }
        }
        Command::Tare(args) => {
            let report = tare(&TareOptions {
                rig: args.rig,
                samples: args.samples,
                wait: seconds("wait", args.wait)?,
            })?;
            if args.json {
                println!("{}", serde_json::to_string_pretty(&report).unwrap_or_default());
            } else {
                let (f, t) = (report.bias.force_n, report.bias.torque_nm);
                println!(
                    "tared on {} from {} samples: force {:.4} {:.4} {:.4} N, torque {:.5} {:.5} {:.5} N·m",
                    report.service, report.samples, f[0], f[1], f[2], t[0], t[1], t[2]
                );
            }
        }
        Command::Recover { input, output, json } => {
            let report = recover(&input, &output)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&report).unwrap_or_default());
            } else {
                println!(
                    "recovered {} into {}: {report}",
                    input.display(),
                    output.display()
                );
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_and_dates_parse() {
        assert_eq!(parse_size("1000").unwrap(), 1000);
        assert_eq!(parse_size("64K").unwrap(), 64_000);
        assert_eq!(parse_size("1MiB").unwrap(), 1 << 20);
        assert_eq!(parse_size("1.5 GB").unwrap(), 1_500_000_000);
        assert!(parse_size("12 parsecs").is_err());
        let date = utc_now_iso8601();
        assert_eq!(date.len(), 20, "{date}");
        assert!(date.starts_with("20"), "{date}");
    }

    #[test]
    fn flags_override_the_config_file() {
        let dir = tempfile::tempdir().unwrap();
        let config = dir.path().join("rig.toml");
        std::fs::write(
            &config,
            "rig = \"lab1\"\noperator = \"ada\"\ntopics = [\"wrench\", \"events\"]\n[rates]\nwrench = 2000.0\n\
             events = 50.0\n[metadata]\nroom = \"B12\"\n",
        )
        .unwrap();
        let opts = record_options(&[
            "--config",
            config.to_str().unwrap(),
            "--operator",
            "bob",
            "--robot",
            "mrr-r1",
            "--meta",
            "load_cell=ATI",
            "--rate",
            "wrench=7000",
        ])
        .unwrap();
        assert_eq!(opts.rig, "lab1");
        assert_eq!(opts.roles, [Role::Wrench, Role::Events]);
        assert_eq!(opts.trial.operator, "bob");
        assert_eq!(opts.trial.robot_preset, "mrr-r1");
        assert_eq!(opts.trial.extra["room"], "B12");
        assert_eq!(opts.trial.extra["load_cell"], "ATI");
        assert_eq!(opts.robot.len(), 1);
        assert_eq!(opts.rate_hz(Role::Wrench), 7000.0, "the flag overrides the file");
        assert_eq!(opts.rate_hz(Role::Events), 50.0);
        // 2 s at 7 kHz and at 50 Hz, each with the buffer margin.
        assert_eq!(opts.effective_queue_capacity(), 14_016 + 116);
    }

    /// The options of `acquire record --out x.mcap ARGS...`.
    fn record_options(args: &[&str]) -> Result<RecordOptions> {
        let cli = Cli::parse_from(["acquire", "record", "--out", "x.mcap"].iter().chain(args));
        let Command::Record(args) = cli.command else {
            panic!("record expected")
        };
        args.options()
    }

    #[test]
    fn a_bad_rate_in_the_config_file_names_the_file_and_the_key() {
        let dir = tempfile::tempdir().unwrap();
        let config = dir.path().join("rig.toml");
        std::fs::write(&config, "[rates]\ngripper = 100.0\n").unwrap();
        let message = record_options(&["--config", config.to_str().unwrap()])
            .unwrap_err()
            .to_string();
        assert!(message.contains("rig.toml: [rates] gripper:"), "{message}");
    }

    #[test]
    fn rates_must_name_a_role_and_be_positive() {
        assert_eq!(
            parse_rate("joint_state=4000").unwrap(),
            (Role::JointState, 4000.0)
        );
        for bad in [
            "wrench=0",
            "wrench=-5",
            "wrench=fast",
            "gripper=100",
            "wrench",
            "recorder_stats=1",
        ] {
            assert!(parse_rate(bad).is_err(), "{bad}");
        }
    }
}
