//! The `acquire` command line: clap parses it into the arguments below, which become the library's
//! options; the library does the rest, writing its reports to the writer it is given.

use std::io::Write;
use std::path::PathBuf;

use clap::{Parser, Subcommand, ValueEnum};
use nullstiff_acquire::mark::{MarkOptions, mark};
use nullstiff_acquire::netft::{
    Backoff, CalibrationSource, NetFtOptions, RDT_PORT, TareOptions, resolve_host, run_gateway, tare,
};
use nullstiff_acquire::record::options::{parse_key_value, parse_rate, parse_size};
use nullstiff_acquire::record::{RecordFlags, RecordOptions, StatusMode, record};
use nullstiff_acquire::recover::recover;
use nullstiff_acquire::ros2::joints::JointMapping;
use nullstiff_acquire::ros2::{QosChoice, Ros2Flags, Ros2Options, parse_qos, run_bridge};
use nullstiff_acquire::run::{LoadAdvance, RunOptions, TrajectoryInput, run_plan};
use nullstiff_acquire::stop::StopFlag;
use nullstiff_acquire::{AcquireError, Result, seconds};
use nullstiff_model::RobotSpec;
use nullstiff_schemas::Role;
use nullstiff_schemas::dds::{Discovery, parse_peer};
use nullstiff_schemas::file::Compression;

/// Records a rig's iceoryx2 services into MCAP files, marks trial events, salvages broken recordings.
#[derive(Debug, Parser)]
#[command(
    name = "acquire",
    version,
    about,
    after_help = "Exit status: 0 success, 1 data or runtime error, 2 usage error."
)]
pub(crate) struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub(crate) command: Command,
}

/// Chunk compression on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum CompressionArg {
    /// zstd (the default).
    Zstd,
    /// lz4.
    Lz4,
    /// None.
    None,
}

impl From<CompressionArg> for Option<Compression> {
    fn from(arg: CompressionArg) -> Self {
        match arg {
            CompressionArg::Zstd => Some(Compression::Zstd),
            CompressionArg::Lz4 => Some(Compression::Lz4),
            CompressionArg::None => None,
        }
    }
}

/// How the status is shown while recording, on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum StatusArg {
    /// One line, redrawn on a terminal, appended otherwise (stderr).
    Text,
    /// One JSON object per line (stderr), for scripts and tests.
    Json,
    /// Nothing until the final summary.
    Off,
}

impl From<StatusArg> for StatusMode {
    fn from(arg: StatusArg) -> Self {
        match arg {
            StatusArg::Text => Self::Text,
            StatusArg::Json => Self::Json,
            StatusArg::Off => Self::Off,
        }
    }
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub(crate) enum Command {
    /// Record until Ctrl-C, SIGTERM, the duration or the size limit.
    Record(Box<RecordArgs>),
    /// Publish a trial event into a running recording.
    Mark(MarkArgs),
    /// Stream an ATI Net F/T (or Axia) sensor's RDT data onto the rig's wrench service.
    Netft(Box<NetFtArgs>),
    /// Bridge a ROS 2 rig's topics (DDS/RTPS, no ROS installation) onto the rig's services.
    ///
    /// Joint states (sensor_msgs/JointState), the wrench (geometry_msgs/WrenchStamped), the TCP pose
    /// (geometry_msgs/PoseStamped, or one transform of /tf with --tf) and trial events
    /// (nullstiff_msgs/TrialEvent) go to nullstiff/<rig>/<role>, where `acquire record` records them.
    /// ROS_DOMAIN_ID, ROS_LOCALHOST_ONLY, ROS_AUTOMATIC_DISCOVERY_RANGE and ROS_STATIC_PEERS are
    /// honoured as ROS 2 does.
    Ros2(Box<Ros2Args>),
    /// Ask a running `acquire netft` to tare from its next samples; prints the bias.
    ///
    /// The gateway's tare service has no authentication: any local process that can open the rig's
    /// iceoryx2 services can tare it. iceoryx2 0.10 offers no per-service access rights; its shared
    /// memory is owner-only, so that means processes of the gateway's user and root. Run the gateway
    /// under a dedicated user where others must not re-zero it. The rate the gateway reports must be
    /// within 0.1 to 100000 Hz, or the tare is cancelled.
    Tare(TareArgs),
    /// Drive the robot through a plan over ROS 2 (`analyze plan --out`): FollowJointTrajectory goals
    /// along the self-motion, trial events for the recorder, a prompt for each load.
    ///
    /// Nothing is sent before the robot's joint names and every planned point are checked against the
    /// plan's robot. Ctrl-C or SIGTERM cancels the running goal. A rejected or aborted goal, a joint out
    /// of tolerance or joint states that stop arriving stop the run (exit 1) with an event saying why.
    Run(Box<RunArgs>),
    /// Salvage a truncated or damaged recording into a valid, indexed file.
    Recover {
        /// The broken recording.
        input: PathBuf,
        /// The file to write (not the input; an existing file only with --force).
        output: PathBuf,
        /// Replace OUTPUT if it exists.
        #[arg(long)]
        force: bool,
        /// Print the report as JSON.
        #[arg(long)]
        json: bool,
    },
}

/// How `acquire run` moves on from a load.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum LoadsArg {
    /// When the operator presses Enter.
    Enter,
    /// After the plan's ramps and the hold (`--hold-s`, else the plan's).
    Timed,
    /// When the live analysis (`analyze live`, started by the run) has seen the hold and the zero
    /// plateau after it.
    Live,
}

/// `acquire run`.
#[derive(Debug, clap::Args)]
pub(crate) struct RunArgs {
    /// The plan file (`analyze plan --out plan.toml`).
    pub(crate) plan: PathBuf,
    /// Rig namespace of the events service.
    #[arg(long, default_value = "sim")]
    pub(crate) rig: String,
    /// The joint trajectory controller: its `<CONTROLLER>/follow_joint_trajectory` action (default
    /// /joint_trajectory_controller, ros2_control's).
    #[arg(long, conflicts_with = "motoros2")]
    pub(crate) controller: Option<String>,
    /// The robot is a Yaskawa under MotoROS2: `/start_traj_mode` first, then its
    /// `/follow_joint_trajectory` action.
    #[arg(long)]
    pub(crate) motoros2: bool,
    /// Send each move as `trajectory_msgs/JointTrajectory` on the controller's `<CONTROLLER>/joint_trajectory`
    /// topic instead of the action; a move is over when the joints have settled at its end.
    #[arg(long, conflicts_with = "motoros2")]
    pub(crate) topic_only: bool,
    /// How the controller's requests and replies travel: fastdds or cyclonedds (its rmw).
    #[arg(long, default_value = "fastdds", value_parser = str::parse::<nullstiff_schemas::dds::RequestReply>)]
    pub(crate) rmw: nullstiff_schemas::dds::RequestReply,
    /// The driver's joint-state topic.
    #[arg(long, default_value = "/joint_states")]
    pub(crate) joint_states: String,
    /// DRIVER_NAME=ROBOT_NAME, as for `acquire ros2`.
    #[arg(long = "joint-map", value_name = "FROM=TO")]
    pub(crate) joint_map: Vec<String>,
    /// How each load ends: on Enter, or timed.
    #[arg(long, value_enum, default_value = "enter")]
    pub(crate) loads: LoadsArg,
    /// After the plan, identify the joint stiffness live, move to the null-space optimum for this
    /// desired TCP stiffness (`k1,k2` or rows `a,b;c,d`, N/m) and measure it there.
    #[arg(long, value_name = "KXD")]
    pub(crate) verify_kxd: Option<String>,
    /// The hold of a timed load (s; default: the plan's).
    #[arg(long)]
    pub(crate) hold_s: Option<f64>,
    /// Fastest joint speed of a move (rad/s).
    #[arg(long, default_value_t = 0.2)]
    pub(crate) max_speed: f64,
    /// How far a held joint may be from the planned posture (rad).
    #[arg(long, default_value_t = 0.05)]
    pub(crate) tolerance: f64,
    /// Joint states older than this many seconds stop the run.
    #[arg(long, default_value_t = 1.0)]
    pub(crate) stale_s: f64,
    /// Static unicast peer (this host's addresses).
    #[arg(long = "peer", value_name = "ADDR")]
    pub(crate) peers: Vec<String>,
    /// ROS 2 domain id (default: ROS_DOMAIN_ID, else 0).
    #[arg(long)]
    pub(crate) domain_id: Option<u16>,
}

impl RunArgs {
    fn options(&self) -> Result<RunOptions> {
        let peers = self
            .peers
            .iter()
            .map(|p| parse_peer(p).map_err(|e| AcquireError::Config(format!("--peer {e}"))))
            .collect::<Result<Vec<_>>>()?;
        let discovery = Discovery::from_env(|v| std::env::var(v).ok(), self.domain_id, peers)?;
        let controller = match (&self.controller, self.motoros2) {
            (_, true) => "",
            (Some(c), false) => c.as_str(),
            (None, false) => "/joint_trajectory_controller",
        };
        let input = TrajectoryInput::of_controller(controller, self.topic_only);
        let mut opts = RunOptions::new(&self.plan, &self.rig, input, discovery);
        opts.request_reply = self.rmw;
        opts.motoros2 = self.motoros2;
        opts.joint_states_topic.clone_from(&self.joint_states);
        opts.joint_renames = JointMapping::parse_renames(&self.joint_map)?;
        let positive = |flag: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(v)
            } else {
                Err(AcquireError::Config(format!(
                    "--{flag} {v}: must be a positive number"
                )))
            }
        };
        opts.loads = match self.loads {
            LoadsArg::Enter => LoadAdvance::Enter,
            LoadsArg::Live => LoadAdvance::Live,
            LoadsArg::Timed => LoadAdvance::Timed {
                hold_s: self.hold_s.map(|h| positive("hold-s", h)).transpose()?,
            },
        };
        if let Some(kxd) = &self.verify_kxd {
            let numbers = kxd.split([',', ';']).map(|v| v.trim().parse::<f64>());
            if kxd.trim().is_empty()
                || numbers
                    .into_iter()
                    .any(|v| !v.is_ok_and(|v| v.is_finite() && v >= 0.0))
            {
                return Err(AcquireError::Config(format!(
                    "--verify-kxd {kxd}: stiffnesses in N/m expected, `k1,k2` or rows `a,b;c,d`"
                )));
            }
            opts.verify_kxd = Some(kxd.clone());
        }
        opts.max_speed_rad_per_s = positive("max-speed", self.max_speed)?;
        opts.tolerance_rad = positive("tolerance", self.tolerance)?;
        opts.stale_after = seconds("stale-s", positive("stale-s", self.stale_s)?)?;
        Ok(opts)
    }
}

/// `acquire record`.
#[derive(Debug, clap::Args)]
pub(crate) struct RecordArgs {
    /// Output MCAP file.
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// Rig namespace of the services (default: the config file's, else `sim`).
    #[arg(long)]
    pub(crate) rig: Option<String>,
    /// Stop after this many seconds.
    #[arg(long)]
    pub(crate) duration: Option<f64>,
    /// Roles to record, comma-separated (default: joint_state,wrench,tcp_pose,tcp_displacement,events).
    #[arg(long, value_delimiter = ',')]
    pub(crate) topics: Option<Vec<Role>>,
    /// Robot preset (mrr-r1, sia10f-planar, sia10f) or robot file (TOML); attached to the file.
    #[arg(long)]
    pub(crate) robot: Option<String>,
    /// The tip link of a bare URDF `--robot` with several leaf links.
    #[arg(long, value_name = "LINK", requires = "robot")]
    pub(crate) tip: Option<String>,
    /// Who runs the trial.
    #[arg(long)]
    pub(crate) operator: Option<String>,
    /// Free text about the trial.
    #[arg(long)]
    pub(crate) notes: Option<String>,
    /// Date of the trial (default: now, UTC, ISO 8601).
    #[arg(long)]
    pub(crate) date: Option<String>,
    /// Further trial metadata, KEY=VALUE (repeatable).
    #[arg(long = "meta", value_parser = parse_key_value)]
    pub(crate) meta: Vec<(String, String)>,
    /// Config file (TOML: rig, operator, robot, tip_link, notes, date, topics, [rates], [metadata]);
    /// flags override it.
    #[arg(long)]
    pub(crate) config: Option<PathBuf>,
    /// Stop when the recording reaches this size (bytes; suffixes K, M, G, KiB, MiB, GiB).
    #[arg(long, value_parser = parse_size)]
    pub(crate) max_size: Option<u64>,
    /// Start a new file (`<name>_000.mcap`, `_001`, ...) whenever one reaches this size.
    #[arg(long, value_parser = parse_size)]
    pub(crate) split_size: Option<u64>,
    /// Seconds between flushes (chunk closed, stats written, data synced); a crash loses at most this.
    #[arg(long, default_value_t = 1.0)]
    pub(crate) flush_interval: f64,
    /// Publishing rate of a role, ROLE=HZ (repeatable or comma-separated; e.g. wrench=7000). Sizes the
    /// subscriber buffers and the queue for a 2 s stall; roles not given run at their nominal rates
    /// (wrench 7 kHz, joint_state, tcp_pose, tcp_displacement 1 kHz, events 10 Hz).
    #[arg(long = "rate", value_delimiter = ',', value_parser = parse_rate)]
    pub(crate) rates: Vec<(Role, f64)>,
    /// Messages the receive→write queue holds (default: 2 s at the topics' rates).
    #[arg(long)]
    pub(crate) queue_capacity: Option<usize>,
    /// Seconds a full queue holds samples back in iceoryx2 before dropping (and counting) them.
    #[arg(long, default_value_t = 1.0)]
    pub(crate) queue_wait: f64,
    /// Status display on stderr.
    #[arg(long, value_enum, default_value_t = StatusArg::Text)]
    pub(crate) status: StatusArg,
    /// Seconds between status lines.
    #[arg(long, default_value_t = 1.0)]
    pub(crate) status_interval: f64,
    /// Chunk compression.
    #[arg(long, value_enum, default_value_t = CompressionArg::Zstd)]
    pub(crate) compression: CompressionArg,
    /// Threads that compress chunks while the write thread fills the next (0: compress on the write
    /// thread).
    #[arg(long, default_value_t = 1)]
    pub(crate) compression_threads: u32,
    /// Target uncompressed chunk size.
    #[arg(long, value_parser = parse_size, default_value = "1MiB")]
    pub(crate) chunk_size: u64,
    /// Do not fdatasync at flushes (faster; a power loss may then lose more than one interval).
    #[arg(long)]
    pub(crate) no_fsync: bool,
    /// Replace the output (and split parts) if they exist; without it an existing file is an error
    /// and stays as it is.
    #[arg(long)]
    pub(crate) force: bool,
    /// Rate of `/tf` from the joint states and of the measured TCP frame (Hz; 0: every sample). With
    /// a robot, the file also gets `/robot_description` and `/tf_static`, for Foxglove and Rerun.
    #[arg(long = "tf-rate", value_name = "HZ", default_value_t = nullstiff_schemas::viewer::DEFAULT_TF_RATE_HZ)]
    pub(crate) tf_rate_hz: f64,
    /// Serve the rig live to the Foxglove app on HOST:PORT (e.g. 127.0.0.1:8765; in Foxglove: Open
    /// connection, ws://HOST:PORT): every recorded topic, the stats and the robot. A slow client
    /// loses only its own messages, counted in the status line; the file is the same.
    #[arg(long, value_name = "HOST:PORT")]
    pub(crate) foxglove: Option<String>,
    /// Print the final summary as JSON on stdout.
    #[arg(long)]
    pub(crate) json: bool,
}

/// `acquire mark`.
#[derive(Debug, clap::Args)]
pub(crate) struct MarkArgs {
    /// Rig namespace of the recording.
    #[arg(long, default_value = "sim")]
    pub(crate) rig: String,
    /// Null-space posture index (-1: none).
    #[arg(long, default_value_t = -1, allow_negative_numbers = true)]
    pub(crate) posture: i32,
    /// Load-step label, e.g. `step_3`.
    #[arg(long, default_value = "")]
    pub(crate) load_step: String,
    /// Commanded TCP force (N), x,y,z.
    #[arg(
        long,
        value_delimiter = ',',
        allow_negative_numbers = true,
        default_value = "0,0,0"
    )]
    pub(crate) force: Vec<f64>,
    /// Frame of the force.
    #[arg(long, default_value = "base_link")]
    pub(crate) frame: String,
    /// Free text.
    #[arg(long, default_value = "")]
    pub(crate) note: String,
    /// Seconds to wait for a recorder.
    #[arg(long, default_value_t = 5.0)]
    pub(crate) wait: f64,
}

/// `acquire netft`.
#[derive(Debug, clap::Args)]
pub(crate) struct NetFtArgs {
    /// The sensor's address (the gateway sends to it only).
    #[arg(long)]
    pub(crate) host: String,
    /// The sensor's RDT UDP port.
    #[arg(long, default_value_t = RDT_PORT)]
    pub(crate) port: u16,
    /// Nominal record rate (Hz) of the sensor, to size the gap of a silence. It also sets the
    /// deadline of `acquire tare` (`--wait` plus its samples at this rate): give the real rate.
    #[arg(long, default_value_t = 1000.0)]
    pub(crate) rate: f64,
    /// Counts per N (default: read from the sensor's netftapi2.xml).
    #[arg(long, requires = "counts_per_torque")]
    pub(crate) counts_per_force: Option<f64>,
    /// Counts per N·m (default: read from the sensor's netftapi2.xml).
    #[arg(long, requires = "counts_per_force")]
    pub(crate) counts_per_torque: Option<f64>,
    /// HTTP port of the sensor's web server, for netftapi2.xml.
    #[arg(long, default_value_t = 80)]
    pub(crate) http_port: u16,
    /// Frame the wrench is expressed in.
    #[arg(long, default_value = "ft_sensor")]
    pub(crate) frame: String,
    /// Rig namespace of the services.
    #[arg(long, default_value = "sim")]
    pub(crate) rig: String,
    /// Buffered streaming (several records per datagram) instead of real-time.
    #[arg(long)]
    pub(crate) buffered: bool,
    /// Tare at start: subtract the mean of this many samples (0: none); recorded as a trial event.
    /// `acquire tare` tares again while the gateway runs.
    #[arg(long, default_value_t = 0)]
    pub(crate) tare: usize,
    /// Stop after this many seconds.
    #[arg(long)]
    pub(crate) duration: Option<f64>,
    /// Seconds of silence after which the gateway reconnects.
    #[arg(long, default_value_t = 1.0)]
    pub(crate) timeout: f64,
    /// Seconds before the first reconnect attempt after a timeout; doubles per attempt.
    #[arg(long, default_value_t = 0.2)]
    pub(crate) backoff: f64,
    /// Longest wait between reconnect attempts (seconds).
    #[arg(long, default_value_t = 5.0)]
    pub(crate) max_backoff: f64,
    /// Seconds between status lines.
    #[arg(long, default_value_t = 1.0)]
    pub(crate) status_interval: f64,
    /// Print the final counters as JSON on stdout.
    #[arg(long)]
    pub(crate) json: bool,
}

/// `acquire ros2`.
#[derive(Debug, clap::Args)]
pub(crate) struct Ros2Args {
    /// Rig namespace of the services (default: the config file's, else `sim`).
    #[arg(long)]
    pub(crate) rig: Option<String>,
    /// ROLE=NAME: bridge a role from a ROS 2 topic, e.g. `wrench=/ft/wrench` (repeatable; default:
    /// joint_state, wrench, tcp_pose and events on /joint_states, /wrench, /tcp_pose, /trial/events).
    #[arg(long = "topic", value_name = "ROLE=NAME")]
    pub(crate) topics: Vec<String>,
    /// PARENT:CHILD: the TCP pose is this transform of a tf2_msgs/TFMessage topic (tcp_pose=/tf by
    /// default).
    #[arg(long, value_name = "PARENT:CHILD")]
    pub(crate) tf: Option<String>,
    /// Robot preset or robot file whose joint names the joint states are mapped onto.
    #[arg(long)]
    pub(crate) robot: Option<String>,
    /// The tip link of a bare URDF `--robot` with several leaf links.
    #[arg(long, value_name = "LINK", requires = "robot")]
    pub(crate) tip: Option<String>,
    /// DRIVER_NAME=ROBOT_NAME, comma-separated or repeated, e.g. `group_1/joint_1=joint_1`;
    /// `NAME=-` drops a joint the robot does not have.
    #[arg(long = "joint-map", value_name = "FROM=TO")]
    pub(crate) joint_map: Vec<String>,
    /// Reader reliability: what the publishers offer (auto), best-effort or reliable.
    #[arg(long, value_parser = parse_qos)]
    pub(crate) qos: Option<QosChoice>,
    /// Static unicast peer for networks without multicast (repeatable; this host's addresses).
    #[arg(long = "peer", value_name = "ADDR")]
    pub(crate) peers: Vec<String>,
    /// ROS 2 domain id (default: ROS_DOMAIN_ID, else 0).
    #[arg(long)]
    pub(crate) domain_id: Option<u16>,
    /// TOML file with rig, robot, tip_link, qos, peers, domain_id, tf, [topics] and [joint_map].
    #[arg(long)]
    pub(crate) config: Option<PathBuf>,
    /// Stop after this many seconds.
    #[arg(long)]
    pub(crate) duration: Option<f64>,
    /// Status display on stderr.
    #[arg(long, value_enum, default_value_t = StatusArg::Text)]
    pub(crate) status: StatusArg,
    /// Seconds between status lines.
    #[arg(long, default_value_t = 1.0)]
    pub(crate) status_interval: f64,
    /// Print the final counters as JSON on stdout.
    #[arg(long)]
    pub(crate) json: bool,
}

impl Ros2Args {
    /// The bridge these arguments (and their config file) describe.
    fn options(&self) -> Result<Ros2Options> {
        Ros2Options::from_config(
            self.config.as_deref(),
            Ros2Flags {
                rig: self.rig.clone(),
                topics: self.topics.clone(),
                tf: self.tf.clone(),
                robot: RobotSpec::given(self.robot.clone(), self.tip.clone()),
                joint_map: self.joint_map.clone(),
                qos: self.qos,
                peers: self.peers.clone(),
                domain_id: self.domain_id,
                duration_s: self.duration,
                status: self.status.into(),
                status_interval_s: self.status_interval,
            },
        )
    }
}

/// `acquire tare`.
#[derive(Debug, clap::Args)]
pub(crate) struct TareArgs {
    /// Rig namespace of the gateway.
    #[arg(long, default_value = "sim")]
    pub(crate) rig: String,
    /// Samples to average.
    #[arg(long, default_value_t = 100)]
    pub(crate) samples: u32,
    /// Seconds to wait for a gateway to answer (the tare itself may take its samples' time on top).
    #[arg(long, default_value_t = 5.0)]
    pub(crate) wait: f64,
    /// Print the bias as JSON on stdout.
    #[arg(long)]
    pub(crate) json: bool,
}

impl NetFtArgs {
    /// The gateway these arguments describe.
    fn options(&self) -> Result<NetFtOptions> {
        Ok(NetFtOptions {
            host: resolve_host(&self.host)?,
            port: self.port,
            rig: self.rig.clone(),
            rate_hz: self.rate,
            calibration: CalibrationSource::from_flags(
                self.counts_per_force,
                self.counts_per_torque,
                self.http_port,
            )?,
            frame_id: self.frame.clone(),
            buffered: self.buffered,
            tare_samples: self.tare,
            duration: self.duration.map(|d| seconds("duration", d)).transpose()?,
            timeout: seconds("timeout", self.timeout)?,
            backoff: Backoff {
                initial: seconds("backoff", self.backoff)?,
                max: seconds("max-backoff", self.max_backoff)?,
            },
            status_interval: seconds("status-interval", self.status_interval)?,
        })
    }
}

impl RecordArgs {
    /// What the flags say, for [`RecordOptions::from_config`].
    fn flags(&self) -> RecordFlags {
        RecordFlags {
            out: self.out.clone(),
            rig: self.rig.clone(),
            duration_s: self.duration,
            topics: self.topics.clone(),
            robot: RobotSpec::given(self.robot.clone(), self.tip.clone()),
            operator: self.operator.clone(),
            notes: self.notes.clone(),
            date: self.date.clone(),
            meta: self.meta.clone(),
            max_size_bytes: self.max_size,
            split_size_bytes: self.split_size,
            flush_interval_s: self.flush_interval,
            rates: self.rates.clone(),
            queue_capacity: self.queue_capacity,
            queue_wait_s: self.queue_wait,
            status: self.status.into(),
            status_interval_s: self.status_interval,
            compression: self.compression.into(),
            compression_threads: self.compression_threads,
            chunk_size_bytes: self.chunk_size,
            fsync: !self.no_fsync,
            force: self.force,
            tf_rate_hz: self.tf_rate_hz,
            foxglove: self.foxglove.clone(),
        }
    }

    /// The recording these arguments (and their config file) describe.
    fn options(&self) -> Result<RecordOptions> {
        RecordOptions::from_config(self.config.as_deref(), self.flags())
    }
}

/// Runs one command, its report written to `out`; `record` and `netft` stop on SIGINT/SIGTERM.
pub(crate) fn run(cli: Cli, out: &mut dyn Write) -> Result<()> {
    // iceoryx2 warns about running without a config file; keep its errors, honour IOX2_LOG_LEVEL.
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    let printed = match cli.command {
        Command::Record(args) => {
            let opts = args.options()?;
            let stop = StopFlag::new();
            stop.stop_on_signals()?;
            record(&opts, &stop)?.print(out, args.json)
        }
        Command::Mark(args) => {
            let force: [f64; 3] = args
                .force
                .as_slice()
                .try_into()
                .map_err(|_| AcquireError::Config("--force takes x,y,z".into()))?;
            mark(&MarkOptions {
                rig: args.rig,
                posture_index: args.posture,
                load_step: args.load_step,
                commanded_force_n: force,
                frame_id: args.frame,
                note: args.note,
                wait: seconds("wait", args.wait)?,
            })?
            .print(out)
        }
        Command::Netft(args) => {
            let opts = args.options()?;
            let stop = StopFlag::new();
            stop.stop_on_signals()?;
            run_gateway(&opts, &stop)?.print(out, args.json)
        }
        Command::Ros2(args) => {
            let opts = args.options()?;
            let stop = StopFlag::new();
            stop.stop_on_signals()?;
            run_bridge(&opts, &stop)?.print(out, args.json)
        }
        Command::Tare(args) => tare(&TareOptions {
            rig: args.rig,
            samples: args.samples,
            wait: seconds("wait", args.wait)?,
        })?
        .print(out, args.json),
        Command::Run(args) => {
            let opts = args.options()?;
            let stop = StopFlag::new();
            stop.stop_on_signals()?;
            run_plan(&opts, &stop)?.print(out)
        }
        Command::Recover {
            input,
            output,
            force,
            json,
        } => recover(&input, &output, force)?.print(out, &input, &output, json),
    };
    printed.map_err(|source| AcquireError::Io {
        operation: "write",
        path: "standard output".into(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The arguments of `acquire record --out x.mcap ARGS...`.
    fn record_args(args: &[&str]) -> RecordArgs {
        let cli = Cli::parse_from(["acquire", "record", "--out", "x.mcap"].iter().chain(args));
        let Command::Record(args) = cli.command else {
            panic!("record expected")
        };
        *args
    }

    #[test]
    fn the_flags_defaults_are_the_librarys() {
        // Compared as text: the compression type has no PartialEq.
        assert_eq!(
            format!("{:?}", record_args(&[]).flags()),
            format!("{:?}", RecordFlags::new("x.mcap"))
        );
    }

    #[test]
    fn each_flag_reaches_its_field() {
        // How flags and the config file combine is tested with `RecordOptions::from_config`.
        let flags = record_args(&[
            "--operator",
            "bob",
            "--robot",
            "mrr-r1",
            "--meta",
            "load_cell=ATI",
            "--rate",
            "wrench=7000",
        ])
        .flags();
        let mut expected = RecordFlags::new("x.mcap");
        expected.operator = Some("bob".into());
        expected.robot = Some("mrr-r1".into());
        expected.meta = vec![("load_cell".into(), "ATI".into())];
        expected.rates = vec![(Role::Wrench, 7000.0)];
        assert_eq!(format!("{flags:?}"), format!("{expected:?}"));
    }

    #[test]
    fn a_bad_rate_on_the_command_line_is_a_usage_error() {
        let err =
            Cli::try_parse_from(["acquire", "record", "--out", "x.mcap", "--rate", "gripper=1"]).unwrap_err();
        assert_eq!(err.exit_code(), 2);
    }

    #[test]
    fn help_states_the_exit_status() {
        use clap::CommandFactory;
        let help = Cli::command().render_long_help().to_string();
        assert!(
            help.contains("Exit status: 0 success, 1 data or runtime error, 2 usage error."),
            "{help}"
        );
    }
}
