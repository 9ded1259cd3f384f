//! The `datasets` command line: parses the arguments and calls the library.

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use clap::{Args, Parser, Subcommand};
use nullstiff_model::RobotDescription;

use crate::config::{ProtocolPreset, TrialConfig, TrialOverrides, TrialPreset};
use crate::error::Result;
use crate::publish::controller::{ControllerOptions, serve_controller};
use crate::publish::ros2::{Ros2PublishOptions, publish_ros2};
use crate::publish::{PublishOptions, publish};
use crate::trial::Trial;
use crate::write::{generate_file, write_samples};
use nullstiff_schemas::dds::{Discovery, Reliability, RequestReply};

/// Synthetic stiffness trials from the model, with ground truth.
#[derive(Debug, Parser)]
#[command(
    name = "datasets",
    version,
    about,
    after_help = "Exit status: 0 success, 1 data or runtime error, 2 usage error"
)]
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
        #[arg(long, default_value_t = 1.0, value_parser = speed)]
        speed: f64,
        /// Wait up to this many seconds for a subscriber on every service before starting.
        #[arg(long, default_value = "0", value_parser = seconds)]
        wait_for_subscribers: Duration,
        /// Simulate a driver restart after this many seconds of trial time: the publishers close,
        /// `--restart-pause` of trial time is skipped (lost), new publishers continue the numbering.
        #[arg(long, value_parser = seconds)]
        restart_after: Option<Duration>,
        /// Seconds of trial time a restart skips.
        #[arg(long, default_value = "1", value_parser = seconds)]
        restart_pause: Duration,
        /// Publish as ROS 2 topics over DDS instead of on iceoryx2.
        #[command(flatten)]
        ros2: Box<Ros2Args>,
    },
    /// Regenerate the committed sample trials into a folder.
    Samples {
        /// Output folder.
        #[arg(long, default_value = "datasets/samples")]
        out_dir: PathBuf,
    },
}

/// The simulated rig as a ROS 2 rig (`datasets publish --ros2`).
#[derive(Debug, Clone, Args)]
pub struct Ros2Args {
    /// Publish the trial as ROS 2 topics (DDS/RTPS) with ROS 2 names and types, not on iceoryx2.
    #[arg(long)]
    pub ros2: bool,
    /// ROLE=NAME: the ROS 2 topic of a role (default: the nullstiff topic; /tf for the pose with --tf).
    #[arg(long = "topic", value_name = "ROLE=NAME", requires = "ros2")]
    pub topics: Vec<String>,
    /// Writer reliability: reliable, or best-effort as sensor drivers publish.
    #[arg(long, default_value = "reliable", value_parser = str::parse::<Reliability>, requires = "ros2")]
    pub qos: Reliability,
    /// PARENT:CHILD: publish the TCP pose as this transform in a tf2_msgs/TFMessage (as mocap does).
    #[arg(long, value_name = "PARENT:CHILD", requires = "ros2")]
    pub tf: Option<String>,
    /// Put this in front of each joint name, e.g. `group_1/` as MotoROS2 names them.
    #[arg(long, default_value = "", requires = "ros2")]
    pub joint_prefix: String,
    /// Send the joints in reverse order.
    #[arg(long, requires = "ros2")]
    pub reverse_joints: bool,
    /// Lose every N-th sample of each topic on purpose (addressed to no reader; best effort only).
    #[arg(long, value_name = "N", requires = "ros2")]
    pub drop_every: Option<u64>,
    /// Truncate every N-th wrench payload, as a sample of another layout would arrive.
    #[arg(long, value_name = "N", requires = "ros2")]
    pub corrupt_every: Option<u64>,
    /// Static unicast peer (this host's addresses), for networks without multicast.
    #[arg(long = "peer", value_name = "ADDR", requires = "ros2")]
    pub peers: Vec<String>,
    /// ROS 2 domain id (default: ROS_DOMAIN_ID, else 0).
    #[arg(long, requires = "ros2")]
    pub domain_id: Option<u16>,
    /// Be a robot under this joint trajectory controller: serve its
    /// `<CONTROLLER>/follow_joint_trajectory` action and move the arm along each goal, until stopped.
    #[arg(long, value_name = "CONTROLLER", requires = "ros2")]
    pub controller: Option<String>,
    /// Be a Yaskawa under MotoROS2: serve `/start_traj_mode` and `/follow_joint_trajectory`, and take
    /// goals only in trajectory mode (MotoROS2 names joints `group_1/joint_1`: see --joint-prefix).
    #[arg(long, requires = "ros2", conflicts_with = "controller")]
    pub motoros2: bool,
    /// How the controller's requests and replies travel: fastdds or cyclonedds.
    #[arg(long, default_value = "fastdds", value_parser = str::parse::<RequestReply>, requires = "ros2")]
    pub rmw: RequestReply,
    /// When the controller's arm is loaded: `on-request`, when a trial event on the rig's events
    /// service asks for a load (as `acquire run` does), or `never`.
    #[arg(long, default_value = "on-request", value_parser = ["on-request", "never"], requires = "ros2")]
    pub loads: String,
    /// The controller's joint speed limit (rad/s): faster goals are rejected.
    #[arg(long, default_value_t = 1.0, requires = "ros2")]
    pub max_speed: f64,
}

impl Ros2Args {
    /// The ROS 2 publishing options these flags describe (with the ROS 2 environment).
    pub fn options(&self) -> Result<Ros2PublishOptions> {
        let config = |e: String| crate::DatasetsError::Config(e);
        let peers = self
            .peers
            .iter()
            .map(|p| nullstiff_schemas::dds::parse_peer(p).map_err(|e| config(format!("--peer {e}"))))
            .collect::<Result<Vec<_>>>()?;
        let discovery = Discovery::from_env(|v| std::env::var(v).ok(), self.domain_id, peers)?;
        let mut options = Ros2PublishOptions::new(discovery);
        options.reliability = self.qos;
        for entry in &self.topics {
            let (role, topic) =
                nullstiff_schemas::parse_role_topic(entry).map_err(|e| config(format!("--topic {e}")))?;
            options.topics.insert(role, topic);
        }
        options.tf = self
            .tf
            .as_deref()
            .map(nullstiff_schemas::dds::parse_tf)
            .transpose()
            .map_err(config)?;
        options.joint_prefix.clone_from(&self.joint_prefix);
        options.reverse_joints = self.reverse_joints;
        options.drop_every = self.drop_every;
        options.corrupt_every = self.corrupt_every;
        Ok(options)
    }

    /// The simulated controller these flags ask for, if any.
    pub fn controller(&self) -> Option<ControllerOptions> {
        let controller = match (&self.controller, self.motoros2) {
            (_, true) => "",
            (Some(c), false) => c.trim_end_matches('/'),
            (None, false) => return None,
        };
        Some(ControllerOptions {
            motoros2: self.motoros2,
            action: format!("{controller}/follow_joint_trajectory"),
            request_reply: self.rmw,
            loads_on_request: self.loads == "on-request",
            max_speed_rad_per_s: self.max_speed,
        })
    }
}

/// A duration flag in seconds; negative values (and NaN) mean none.
fn seconds(text: &str) -> std::result::Result<Duration, String> {
    let s: f64 = text.parse().map_err(|e| format!("{e}"))?;
    Duration::try_from_secs_f64(s.max(0.0)).map_err(|e| format!("{e}"))
}

/// A `--speed` flag: 0, or a finite factor within what [`crate::publish::check_speed`] accepts.
fn speed(text: &str) -> std::result::Result<f64, String> {
    let speed: f64 = text.parse().map_err(|e| format!("{e}"))?;
    crate::publish::check_speed(speed).map_err(|e| e.to_string())?;
    Ok(speed)
}

/// A `--protocol` flag: one of the preset names.
fn protocol_preset(text: &str) -> std::result::Result<ProtocolPreset, String> {
    text.parse().map_err(|e: crate::DatasetsError| e.to_string())
}

/// A `--preset` flag: one of the trial preset names.
fn trial_preset(text: &str) -> std::result::Result<String, String> {
    TrialPreset::named(text)
        .map(|p| p.name.to_string())
        .map_err(|e| e.to_string())
}

/// The robot when neither `--robot` nor a trial preset names one.
const DEFAULT_ROBOT: &str = "sia10f-planar";

/// What defines a trial.
#[derive(Debug, Args)]
pub struct TrialArgs {
    /// Robot preset (mrr-r1, sia10f-planar, sia10f, iiwa14) or robot file (TOML or URDF); default
    /// sia10f-planar, or the trial preset's robot.
    #[arg(long)]
    pub robot: Option<String>,
    /// Trial configuration (TOML); flags override it.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// A committed trial configuration instead of --config: `dynamic-iiwa14` (the 7-DOF iiwa14's
    /// position servos with inertia, damping and gravity; ±30 N, 0.5 s ramps, 2 s holds) or
    /// `dynamic-iiwa14-paper` (the same with the paper's one-sided loads). Its robot unless --robot
    /// is given; flags override it.
    #[arg(long, value_parser = trial_preset, conflicts_with = "config")]
    pub preset: Option<String>,
    /// Number of null-space postures.
    #[arg(long)]
    pub postures: Option<usize>,
    /// Seed of the noise.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Load magnitude F of the protocol preset (N).
    #[arg(long)]
    pub force: Option<f64>,
    /// Load-set preset: `paper` (+F along each task axis, one-sided as in the paper's Fig. 11),
    /// `symmetric` (+F, −F along each) or `asymmetric` (+F, −F/2 along x and z, +F, −0.75 F along y);
    /// overrides `protocol.preset` of the configuration, and loads listed there still win.
    #[arg(long, value_parser = protocol_preset)]
    pub protocol: Option<ProtocolPreset>,
    /// No sensor noise and perfect clocks.
    #[arg(long)]
    pub ideal: bool,
    /// A plan (`analyze plan --out plan.toml`): its postures, loads and timing; its robot unless
    /// --robot is given.
    #[arg(long, conflicts_with_all = ["postures", "preset"])]
    pub plan: Option<PathBuf>,
}

impl TrialArgs {
    /// Plans the trial these arguments describe.
    pub fn plan(&self) -> Result<(Trial, RobotDescription)> {
        let overrides = TrialOverrides {
            postures: self.postures,
            seed: self.seed,
            force_n: self.force,
            protocol: self.protocol,
            ideal: self.ideal,
        };
        let (robot, mut config) = match &self.preset {
            Some(name) => {
                let preset = TrialPreset::named(name)?;
                (preset.robot.to_string(), preset.config(&overrides)?)
            }
            None => (
                DEFAULT_ROBOT.to_string(),
                TrialConfig::from_config(self.config.as_deref(), &overrides)?,
            ),
        };
        let robot = match &self.plan {
            Some(path) => {
                let plan = TrialConfig::read_plan(path)?;
                config = config.with_plan(&plan);
                plan.robot
            }
            None => robot,
        };
        let source = RobotDescription::read(self.robot.as_deref().unwrap_or(&robot))?;
        Ok((Trial::plan(source.robot().clone(), config)?, source))
    }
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
            ros2,
        } => {
            let (trial, _) = trial.plan()?;
            let opts = PublishOptions {
                rig,
                speed,
                wait_for_subscribers,
                restart_after,
                restart_pause,
            };
            let written = if let Some(controller) = ros2.controller() {
                let ros = ros2.options()?;
                serve_controller(&trial, &opts, &ros, &controller, stop)?
            } else if ros2.ros2 {
                let ros = ros2.options()?;
                eprintln!(
                    "publishing {:.1} s of trial as ROS 2 topics at speed {speed}",
                    trial.duration_ns() as f64 * 1e-9
                );
                publish_ros2(&trial, &opts, &ros, stop)?
            } else {
                eprintln!(
                    "publishing {:.1} s of trial on nullstiff/{}/* at speed {speed}",
                    trial.duration_ns() as f64 * 1e-9,
                    opts.rig
                );
                publish(&trial, &opts, stop)?
            };
            println!("published: {written}");
        }
        Command::Samples { out_dir } => {
            write_samples(&out_dir, |path, written| {
                println!("wrote {}: {written}", path.display())
            })?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use clap::CommandFactory;

    use super::*;

    #[test]
    fn the_command_line_is_well_formed_and_states_its_exit_status() {
        Cli::command().debug_assert();
        let help = Cli::command().render_long_help().to_string();
        assert!(help.contains("Exit status: 0 success, 1 data or runtime error, 2 usage error"));
    }

    fn publish_args(extra: &[&str]) -> std::result::Result<Command, clap::Error> {
        let args = ["datasets", "publish"].iter().chain(extra);
        Cli::try_parse_from(args).map(|c| c.command)
    }

    #[test]
    fn durations_are_seconds_and_negative_means_none() {
        let Ok(Command::Publish {
            wait_for_subscribers,
            restart_after,
            restart_pause,
            ..
        }) = publish_args(&["--wait-for-subscribers=-2", "--restart-after", "1.5"])
        else {
            panic!("publish did not parse");
        };
        assert_eq!(wait_for_subscribers, Duration::ZERO);
        assert_eq!(restart_after, Some(Duration::from_millis(1500)));
        assert_eq!(restart_pause, Duration::from_secs(1));
    }

    #[test]
    fn bad_flags_are_usage_errors() {
        for bad in [
            &["--restart-pause", "inf"][..],
            &["--restart-after", "soon"],
            &["--postures", "-1"],
            &["--speed", "inf"],
            &["--speed", "NaN"],
            &["--speed", "-1"],
            &["--speed", "1e-300"],
            &["--no-such-flag"],
        ] {
            let e = publish_args(bad).unwrap_err();
            assert_eq!(e.exit_code(), 2, "{bad:?}: {e}");
        }
    }

    #[test]
    fn the_protocol_flag_takes_a_preset_name() {
        for command in ["generate", "publish"] {
            let args = ["datasets", command, "--protocol", "paper", "--out", "x.mcap"];
            let args = if command == "publish" {
                &args[..4]
            } else {
                &args[..]
            };
            let trial = match Cli::try_parse_from(args).map(|c| c.command) {
                Ok(Command::Generate { trial, .. } | Command::Publish { trial, .. }) => trial,
                other => panic!("{command} did not parse: {other:?}"),
            };
            assert_eq!(trial.protocol, Some(ProtocolPreset::Paper));
        }
        let e = publish_args(&["--protocol", "sideways"]).unwrap_err();
        assert_eq!(e.exit_code(), 2);
        assert!(e.to_string().contains("sideways"), "{e}");
    }

    #[test]
    fn a_trial_preset_brings_its_robot_and_its_configuration() {
        let trial_args = |extra: &[&str]| -> TrialArgs {
            let args = ["datasets", "generate", "--out", "x.mcap"].iter().chain(extra);
            match Cli::try_parse_from(args).map(|c| c.command) {
                Ok(Command::Generate { trial, .. }) => trial,
                other => panic!("{extra:?} did not parse: {other:?}"),
            }
        };
        let (trial, source) = trial_args(&["--preset", "dynamic-iiwa14-paper", "--postures", "1"])
            .plan()
            .unwrap();
        assert_eq!(source.robot().name, "iiwa14");
        assert!(trial.is_dynamic());
        assert_eq!(trial.config().protocol.preset, ProtocolPreset::Paper);
        assert_eq!(trial.postures().len(), 1);
        // --robot still wins, and a robot without inertials cannot take a dynamic preset.
        let e = trial_args(&["--preset", "dynamic-iiwa14", "--robot", "sia10f"])
            .plan()
            .unwrap_err()
            .to_string();
        assert!(e.contains("inertials"), "{e}");
        // Without a preset the default robot and the quasi-static mode, as before.
        let args = trial_args(&["--ideal", "--postures", "1"]);
        assert_eq!(args.robot, None);
        let (trial, source) = args.plan().unwrap();
        assert_eq!(source.robot().name, "sia10f-planar");
        assert!(!trial.is_dynamic());
        for bad in [
            &["--preset", "dynamic-ur5"][..],
            &["--preset", "dynamic-iiwa14", "--config", "c.toml"],
        ] {
            let args = ["datasets", "generate", "--out", "x.mcap"].iter().chain(bad);
            let e = Cli::try_parse_from(args).unwrap_err();
            assert_eq!(e.exit_code(), 2, "{bad:?}: {e}");
        }
        let e = publish_args(&["--preset", "nope"]).unwrap_err().to_string();
        assert!(e.contains("dynamic-iiwa14-paper"), "{e}");
    }

    #[test]
    fn a_speed_of_zero_or_within_range_is_accepted() {
        for good in ["0", "0.001", "1", "20", "1e6"] {
            let Ok(Command::Publish { speed, .. }) = publish_args(&["--speed", good]) else {
                panic!("--speed {good} did not parse");
            };
            assert_eq!(speed, good.parse::<f64>().unwrap());
        }
    }
}
