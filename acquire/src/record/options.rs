//! What and how `acquire record` records: the options of its receive and write sides, the config
//! file, and the command-line values that override it.
//!
//! [`RecordOptions::from_config`] is the one place where a config file and the command line become a
//! recording: flags override the file, the file overrides the defaults of [`RecordOptions::new`].

use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::time::Duration;

use nullstiff_schemas::Role;
use nullstiff_schemas::file::Compression;
use nullstiff_schemas::metadata::TrialMetadata;
use nullstiff_schemas::service::{ServiceSettings, nominal_rate_hz};
use nullstiff_schemas::viewer::{Drawing, Frames};
use serde::Deserialize;

use crate::error::{AcquireError, Result, io_error};
use crate::seconds;
use nullstiff_model::{DescriptionFile, RobotDescription, RobotSpec};

/// How the status is shown while recording.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum StatusMode {
    /// One line, redrawn on a terminal, appended otherwise (stderr).
    #[default]
    Text,
    /// One JSON object per line (stderr), for scripts and tests.
    Json,
    /// Nothing until the final summary.
    Off,
}

/// What the receive thread needs.
#[derive(Debug, Clone)]
pub struct ReceiveOptions {
    /// Rig namespace (`nullstiff/<rig>/...`).
    pub rig: String,
    /// Publishing rates the rig declared (Hz); roles not in it run at their nominal rate. They size
    /// the subscriber buffers and the default queue for a 2 s stall.
    pub rates: BTreeMap<Role, f64>,
    /// How long a full queue holds samples back in iceoryx2 before they are dropped (and counted).
    pub max_queue_wait: Duration,
}

impl ReceiveOptions {
    /// The rate a role's publisher runs at: declared, else nominal.
    pub fn rate_hz(&self, role: Role) -> f64 {
        self.rates
            .get(&role)
            .copied()
            .unwrap_or_else(|| nominal_rate_hz(role))
    }
}

/// How the write thread writes.
#[derive(Debug, Clone)]
pub struct SinkOptions {
    /// Output MCAP file (with splitting, the name the parts are derived from).
    pub out: PathBuf,
    /// Stop when the files together reach this many bytes.
    pub max_size_bytes: Option<u64>,
    /// Start a new file every this many bytes.
    pub split_size_bytes: Option<u64>,
    /// Close the chunk, write stats and sync at least this often.
    pub flush_interval: Duration,
    /// Chunk compression.
    pub compression: Option<Compression>,
    /// Threads that compress chunks while the write thread fills the next (default 1); 0 compresses
    /// on the write thread.
    pub compression_threads: u32,
    /// Target uncompressed chunk size (bytes).
    pub chunk_size_bytes: u64,
    /// `fdatasync` at every flush.
    pub fsync: bool,
    /// Replace existing output files; without it an existing output (or part) is an error.
    pub force: bool,
    /// Trial metadata for every file.
    pub trial: TrialMetadata,
    /// Robot description files for every file.
    pub robot: Vec<DescriptionFile>,
    /// The robot's viewer topics (`/robot_description`, `/tf_static`, `/tf`) for every file, when a
    /// robot is given.
    pub frames: Option<Frames>,
}

/// What and how to record: the receive side, the write side, and what the calling thread watches.
#[derive(Debug, Clone)]
pub struct RecordOptions {
    /// Live roles to record; both sides list their topics in this order.
    pub roles: Vec<Role>,
    /// The receive thread's options.
    pub receive: ReceiveOptions,
    /// The write thread's options.
    pub sink: SinkOptions,
    /// Stop after this long.
    pub duration: Option<Duration>,
    /// Messages the receive→write queue holds (`None`: 2 s at the roles' rates).
    pub queue_capacity: Option<usize>,
    /// Status display.
    pub status: StatusMode,
    /// Time between status lines.
    pub status_interval: Duration,
    /// Serve the rig live to Foxglove on this address (`--foxglove`).
    pub foxglove: Option<SocketAddr>,
}

impl RecordOptions {
    /// Defaults: every live role, 1 s flushes, zstd chunks of 1 MiB, fsync, no limits.
    pub fn new(out: impl Into<PathBuf>, rig: impl Into<String>) -> Self {
        let rig = rig.into();
        Self {
            roles: Role::LIVE.to_vec(),
            sink: SinkOptions {
                out: out.into(),
                max_size_bytes: None,
                split_size_bytes: None,
                flush_interval: Duration::from_secs(1),
                compression: Some(Compression::Zstd),
                compression_threads: 1,
                chunk_size_bytes: 1 << 20,
                fsync: true,
                force: false,
                trial: TrialMetadata {
                    rig: rig.clone(),
                    ..TrialMetadata::default()
                },
                robot: Vec::new(),
                frames: None,
            },
            receive: ReceiveOptions {
                rig,
                rates: BTreeMap::new(),
                max_queue_wait: Duration::from_secs(1),
            },
            duration: None,
            queue_capacity: None,
            status: StatusMode::Text,
            status_interval: Duration::from_secs(1),
            foxglove: None,
        }
    }

    /// The rig namespace.
    pub fn rig(&self) -> &str {
        &self.receive.rig
    }

    /// The rate a role's publisher runs at: declared, else nominal.
    pub fn rate_hz(&self, role: Role) -> f64 {
        self.receive.rate_hz(role)
    }

    /// The queue capacity in messages: as set, or the subscribers' stall budget of every role.
    pub fn effective_queue_capacity(&self) -> usize {
        self.queue_capacity.unwrap_or_else(|| {
            self.roles
                .iter()
                .map(|r| ServiceSettings::for_role_at(*r, self.rate_hz(*r)).subscriber_max_buffer_size)
                .sum()
        })
    }

    /// The recording a config file (TOML, [`RecordConfig`]) and the command line describe: `flags`
    /// override the file, which overrides the defaults. A robot is loaded (and checked) here, so a
    /// typo fails before anything records.
    pub fn from_config(config_file: Option<&Path>, flags: RecordFlags) -> Result<Self> {
        let config = match config_file {
            Some(path) => RecordConfig::load(path)?,
            None => RecordConfig::default(),
        };
        let rig = flags.rig.or(config.rig).unwrap_or_else(|| "sim".into());
        let mut opts = RecordOptions::new(&flags.out, &rig);
        opts.roles = match (flags.topics, &config.topics) {
            (Some(roles), _) => roles,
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
        opts.duration = flags.duration_s.map(|d| seconds("duration", d)).transpose()?;

        let sink = &mut opts.sink;
        sink.max_size_bytes = flags.max_size_bytes;
        sink.split_size_bytes = flags.split_size_bytes.filter(|&s| s > 0);
        sink.flush_interval = seconds("flush-interval", flags.flush_interval_s)?;
        if sink.flush_interval.is_zero() || sink.flush_interval > Duration::from_secs(1) {
            return Err(AcquireError::Config(format!(
                "--flush-interval {}: must be above 0 and at most 1 s",
                flags.flush_interval_s
            )));
        }
        sink.compression = flags.compression;
        sink.compression_threads = flags.compression_threads;
        sink.chunk_size_bytes = flags.chunk_size_bytes;
        sink.fsync = flags.fsync;
        sink.force = flags.force;

        let receive = &mut opts.receive;
        for (name, &hz) in &config.rates {
            let in_file = |e: String| AcquireError::ConfigFile {
                path: config_file.unwrap_or(Path::new("config")).to_path_buf(),
                message: format!("[rates] {name}: {e}"),
            };
            let role: Role = name.parse().map_err(|e| in_file(format!("{e}")))?;
            receive.rates.insert(role, check_rate(role, hz).map_err(in_file)?);
        }
        receive.rates.extend(flags.rates);
        receive.max_queue_wait = seconds("queue-wait", flags.queue_wait_s)?;
        opts.queue_capacity = flags.queue_capacity;
        opts.status = flags.status;
        opts.status_interval = seconds("status-interval", flags.status_interval_s)?;
        opts.foxglove = flags.foxglove.as_deref().map(parse_listen_address).transpose()?;

        let robot = flags
            .robot
            .or_else(|| RobotSpec::given(config.robot.clone(), config.tip_link.clone()));
        if !(flags.tf_rate_hz.is_finite() && flags.tf_rate_hz >= 0.0) {
            return Err(AcquireError::Config(format!(
                "--tf-rate {}: must be a rate in Hz (0: every joint state)",
                flags.tf_rate_hz
            )));
        }
        if let Some(spec) = &robot {
            let description = RobotDescription::read_spec(spec)?;
            let drawing = Drawing::of(&description)
                .map_err(|e| AcquireError::Config(format!("--robot {}: {e}", spec.spec)))?;
            opts.sink.frames = Some(Frames::new(drawing, flags.tf_rate_hz));
            opts.sink.robot = description.files().to_vec();
        }
        let trial = &mut opts.sink.trial;
        trial.extra = config.metadata;
        trial.extra.extend(flags.meta);
        trial.rig = rig;
        trial.operator = flags.operator.or(config.operator).unwrap_or_default();
        trial.robot_preset = robot.map(|r| r.spec).unwrap_or_default();
        trial.notes = flags.notes.or(config.notes).unwrap_or_default();
        trial.date = flags.date.or(config.date).unwrap_or_else(utc_now_iso8601);
        Ok(opts)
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
    /// The tip link of a bare URDF `robot` with several leaves.
    pub tip_link: Option<String>,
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

impl RecordConfig {
    /// Reads and parses a config file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(io_error("read", path))?;
        toml::from_str(&text).map_err(|e| AcquireError::ConfigFile {
            path: path.to_path_buf(),
            message: e.to_string(),
        })
    }
}

/// What the command line of `acquire record` says, before the config file fills in what it leaves
/// out (the `Option`s). Durations are still seconds, so that a bad one is reported with its flag.
#[derive(Debug, Clone)]
pub struct RecordFlags {
    /// Output MCAP file.
    pub out: PathBuf,
    /// Rig namespace.
    pub rig: Option<String>,
    /// Stop after this many seconds.
    pub duration_s: Option<f64>,
    /// Roles to record.
    pub topics: Option<Vec<Role>>,
    /// Robot preset, robot file or bare URDF, with its tip link.
    pub robot: Option<RobotSpec>,
    /// Who runs the trial.
    pub operator: Option<String>,
    /// Free text about the trial.
    pub notes: Option<String>,
    /// Date of the trial (default: now).
    pub date: Option<String>,
    /// Further trial metadata; over the file's `[metadata]`.
    pub meta: Vec<(String, String)>,
    /// Stop at this size (bytes).
    pub max_size_bytes: Option<u64>,
    /// Start a new file at this size (bytes; 0: never).
    pub split_size_bytes: Option<u64>,
    /// Seconds between flushes, above 0 and at most 1.
    pub flush_interval_s: f64,
    /// Publishing rates per role (Hz); over the file's `[rates]`.
    pub rates: Vec<(Role, f64)>,
    /// Messages the queue holds.
    pub queue_capacity: Option<usize>,
    /// Seconds a full queue holds samples back.
    pub queue_wait_s: f64,
    /// Status display.
    pub status: StatusMode,
    /// Seconds between status lines.
    pub status_interval_s: f64,
    /// Chunk compression.
    pub compression: Option<Compression>,
    /// Threads that compress chunks beside the write thread (0: on it).
    pub compression_threads: u32,
    /// Target uncompressed chunk size (bytes).
    pub chunk_size_bytes: u64,
    /// `fdatasync` at flushes.
    pub fsync: bool,
    /// Replace existing output files.
    pub force: bool,
    /// Rate of `/tf` from the joint states (Hz; 0: every joint state).
    pub tf_rate_hz: f64,
    /// Address (`HOST:PORT`) to serve the rig live to Foxglove on.
    pub foxglove: Option<String>,
}

impl RecordFlags {
    /// No flag but `--out`: the defaults of [`RecordOptions::new`].
    pub fn new(out: impl Into<PathBuf>) -> Self {
        let defaults = RecordOptions::new(out, "");
        Self {
            out: defaults.sink.out,
            rig: None,
            duration_s: None,
            topics: None,
            robot: None,
            operator: None,
            notes: None,
            date: None,
            meta: Vec::new(),
            max_size_bytes: None,
            split_size_bytes: None,
            flush_interval_s: defaults.sink.flush_interval.as_secs_f64(),
            rates: Vec::new(),
            queue_capacity: None,
            queue_wait_s: defaults.receive.max_queue_wait.as_secs_f64(),
            status: defaults.status,
            status_interval_s: defaults.status_interval.as_secs_f64(),
            compression: defaults.sink.compression,
            compression_threads: defaults.sink.compression_threads,
            chunk_size_bytes: defaults.sink.chunk_size_bytes,
            fsync: defaults.sink.fsync,
            force: defaults.sink.force,
            tf_rate_hz: nullstiff_schemas::viewer::DEFAULT_TF_RATE_HZ,
            foxglove: None,
        }
    }
}

/// The address of `--foxglove`: `IP:PORT`, or a host name that resolves (`localhost:8765`).
fn parse_listen_address(s: &str) -> Result<SocketAddr> {
    use std::net::ToSocketAddrs;
    let bad = |why: String| {
        AcquireError::Config(format!(
            "--foxglove {s:?}: {why}; give HOST:PORT, e.g. 127.0.0.1:8765"
        ))
    };
    if let Ok(addr) = s.parse::<SocketAddr>() {
        return Ok(addr);
    }
    s.to_socket_addrs()
        .map_err(|e| bad(e.to_string()))?
        .next()
        .ok_or_else(|| bad("the name resolves to no address".into()))
}

/// Parses `KEY=VALUE` (the key trimmed and not empty).
pub fn parse_key_value(s: &str) -> std::result::Result<(String, String), String> {
    s.split_once('=')
        .map(|(k, v)| (k.trim().to_owned(), v.to_owned()))
        .filter(|(k, _)| !k.is_empty())
        .ok_or_else(|| format!("expected KEY=VALUE, got {s:?}"))
}

/// Parses `ROLE=HZ`: a live role and its positive publishing rate.
pub fn parse_rate(s: &str) -> std::result::Result<(Role, f64), String> {
    let (role, hz) = parse_key_value(s)?;
    let role: Role = role.parse().map_err(|e| format!("{e}"))?;
    let hz = hz
        .trim()
        .parse::<f64>()
        .map_err(|_| format!("not a rate in Hz: {hz:?}"))?;
    check_rate(role, hz).map(|hz| (role, hz))
}

/// `hz` if `role` is live (has a publisher) and the rate is positive.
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

/// Now as an ISO 8601 UTC date-time, `2025-03-01T12:34:56Z`.
pub fn utc_now_iso8601() -> String {
    let ns = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0);
    nullstiff_schemas::metadata::iso8601(ns)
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
    fn the_foxglove_address_is_host_and_port() {
        let opts = |addr: &str| {
            let mut flags = RecordFlags::new("x.mcap");
            flags.foxglove = Some(addr.into());
            RecordOptions::from_config(None, flags)
        };
        assert_eq!(
            opts("127.0.0.1:8765").unwrap().foxglove,
            Some("127.0.0.1:8765".parse().unwrap())
        );
        assert!(opts("localhost:8765").unwrap().foxglove.is_some());
        for bad in ["127.0.0.1", "8765", "127.0.0.1:port", "127.0.0.1:99999", ""] {
            let err = opts(bad).unwrap_err();
            assert!(err.to_string().contains("--foxglove"), "{bad}: {err}");
        }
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
        let mut flags = RecordFlags::new("x.mcap");
        flags.operator = Some("bob".into());
        flags.robot = Some("mrr-r1".into());
        flags.meta = vec![("load_cell".into(), "ATI".into())];
        flags.rates = vec![(Role::Wrench, 7000.0)];
        let opts = RecordOptions::from_config(Some(&config), flags).unwrap();
        assert_eq!(opts.rig(), "lab1");
        assert_eq!(opts.roles, [Role::Wrench, Role::Events]);
        let trial = &opts.sink.trial;
        assert_eq!(trial.rig, "lab1");
        assert_eq!(trial.operator, "bob");
        assert_eq!(trial.robot_preset, "mrr-r1");
        assert_eq!(trial.extra["room"], "B12");
        assert_eq!(trial.extra["load_cell"], "ATI");
        assert_eq!(opts.sink.robot.len(), 1);
        assert_eq!(opts.rate_hz(Role::Wrench), 7000.0, "the flag overrides the file");
        assert_eq!(opts.rate_hz(Role::Events), 50.0);
        // 2 s at 7 kHz and at 50 Hz, each with the buffer margin.
        assert_eq!(opts.effective_queue_capacity(), 14_016 + 116);
    }

    /// A bare URDF with two leaves records with the config file's `tip_link`, and the files attached
    /// describe the chain to that link; without it the error names the leaves.
    #[test]
    fn a_bare_urdf_robot_records_with_its_tip_link() {
        let dir = tempfile::tempdir().unwrap();
        let urdf = dir.path().join("two.urdf");
        std::fs::write(
            &urdf,
            r#"<robot name="two">
                <link name="base"/><link name="a"/><link name="l1"/><link name="tool"/>
                <joint name="ja" type="revolute"><parent link="base"/><child link="a"/>
                  <axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
                <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
                  <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
                <joint name="j2" type="fixed"><parent link="l1"/><child link="tool"/>
                  <origin xyz="0.3 0 0"/></joint>
              </robot>"#,
        )
        .unwrap();
        let config = dir.path().join("rig.toml");
        let with_tip = |tip: &str| {
            std::fs::write(
                &config,
                format!("robot = {:?}\n{tip}", urdf.display().to_string()),
            )
            .unwrap();
            RecordOptions::from_config(Some(&config), RecordFlags::new("x.mcap"))
        };
        let err = with_tip("").unwrap_err().to_string();
        assert!(err.contains("leaf links (a, tool)"), "{err}");
        let opts = with_tip("tip_link = \"tool\"\n").unwrap();
        let attached = RobotDescription::from_files(opts.sink.robot.clone())
            .unwrap()
            .unwrap();
        let joints: Vec<_> = attached
            .robot()
            .joints()
            .iter()
            .map(|j| j.name.as_str())
            .collect();
        assert_eq!(joints, ["j1"]);
        // The flag overrides the file's tip.
        let mut flags = RecordFlags::new("x.mcap");
        flags.robot = RobotSpec::given(Some(urdf.display().to_string()), Some("a".into()));
        let opts = RecordOptions::from_config(None, flags).unwrap();
        let attached = RobotDescription::from_files(opts.sink.robot.clone())
            .unwrap()
            .unwrap();
        assert_eq!(attached.robot().joints()[0].name, "ja");
    }

    #[test]
    fn a_bad_rate_in_the_config_file_names_the_file_and_the_key() {
        let dir = tempfile::tempdir().unwrap();
        let config = dir.path().join("rig.toml");
        std::fs::write(&config, "[rates]\ngripper = 100.0\n").unwrap();
        let err = RecordOptions::from_config(Some(&config), RecordFlags::new("x.mcap")).unwrap_err();
        // A bad file is bad input (exit 1), not a usage error.
        assert!(!err.is_usage());
        let message = err.to_string();
        assert!(message.contains("rig.toml: [rates] gripper:"), "{message}");
    }

    #[test]
    fn without_flags_or_file_the_defaults_hold() {
        let opts = RecordOptions::from_config(None, RecordFlags::new("x.mcap")).unwrap();
        let defaults = RecordOptions::new("x.mcap", "sim");
        assert_eq!(opts.rig(), "sim");
        let mut live = Role::LIVE.to_vec();
        live.sort();
        assert_eq!(opts.roles, live);
        assert_eq!(opts.sink.flush_interval, defaults.sink.flush_interval);
        assert_eq!(opts.sink.chunk_size_bytes, defaults.sink.chunk_size_bytes);
        assert!(matches!(opts.sink.compression, Some(Compression::Zstd)));
        assert_eq!(opts.receive.max_queue_wait, defaults.receive.max_queue_wait);
        assert!(opts.sink.fsync && opts.sink.robot.is_empty() && opts.duration.is_none());
        assert_eq!(opts.sink.trial.date.len(), 20, "dated now");
    }

    #[test]
    fn flag_values_are_checked_and_topics_deduplicated() {
        let with = |change: fn(&mut RecordFlags)| {
            let mut flags = RecordFlags::new("x.mcap");
            change(&mut flags);
            RecordOptions::from_config(None, flags)
        };
        let err = with(|f| f.flush_interval_s = 2.0).unwrap_err().to_string();
        assert!(
            err.contains("--flush-interval 2: must be above 0 and at most 1 s"),
            "{err}"
        );
        assert!(with(|f| f.flush_interval_s = 0.0).is_err());
        let err = with(|f| f.duration_s = Some(-1.0)).unwrap_err().to_string();
        assert!(err.contains("--duration -1"), "{err}");
        assert!(with(|f| f.topics = Some(vec![Role::RecorderStats])).is_err());
        let opts = with(|f| {
            f.topics = Some(vec![Role::Events, Role::Wrench, Role::Events]);
            f.split_size_bytes = Some(0);
        })
        .unwrap();
        assert_eq!(opts.roles, [Role::Wrench, Role::Events]);
        assert_eq!(opts.sink.split_size_bytes, None, "0 does not split");
    }
}
