//! Writing a planned trial into a self-describing MCAP file.

use std::collections::BTreeMap;
use std::io::{Seek, Write};
use std::path::Path;

use nullstiff_schemas::Role;
use nullstiff_schemas::file::{TrialWriter, TrialWriterOptions};
use nullstiff_schemas::metadata::TrialMetadata;
use nullstiff_schemas::ros::ToRos;
use nullstiff_schemas::viewer::{DEFAULT_TF_RATE_HZ, Drawing, Frames, TF_TOPIC};

use crate::config::TrialConfig;
use crate::error::{Result, io_error};
use crate::trial::{Sample, Trial};
use nullstiff_model::RobotDescription;

/// What a generation wrote.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Written {
    /// Messages per MCAP topic.
    pub messages: BTreeMap<String, u64>,
    /// Trial duration (s).
    pub duration_s: f64,
    /// File size (bytes), when written to a file.
    pub bytes: u64,
    /// Live samples per topic that reached no subscriber (lost to whoever was not listening yet).
    pub undelivered: BTreeMap<String, u64>,
}

impl std::fmt::Display for Written {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let topics: Vec<String> = self.messages.iter().map(|(t, n)| format!("{t} {n}")).collect();
        write!(f, "{:.1} s of trial, {}", self.duration_s, topics.join(", "))?;
        // A live publish has no size.
        if self.bytes > 0 {
            write!(f, "; {:.2} MB", self.bytes as f64 / 1e6)?;
        }
        if !self.undelivered.is_empty() {
            let lost: Vec<String> = self.undelivered.iter().map(|(t, n)| format!("{t} {n}")).collect();
            write!(f, "; reached no subscriber: {}", lost.join(", "))?;
        }
        Ok(())
    }
}

/// The roles a synthetic trial publishes.
pub const TRIAL_ROLES: [Role; 4] = [Role::JointState, Role::Wrench, Role::TcpPose, Role::Events];

/// The trial metadata record of a synthetic trial.
pub fn trial_metadata(trial: &Trial, source: &RobotDescription) -> TrialMetadata {
    TrialMetadata {
        rig: "simulated".into(),
        operator: "nullstiff datasets".into(),
        robot_preset: source.label().to_owned(),
        date: nullstiff_schemas::metadata::iso8601(trial.config().start_ns),
        notes: format!(
            "synthetic trial: {} postures, {} loads, seed {}",
            trial.postures().len(),
            trial.loads().len(),
            trial.config().seed
        ),
        extra: BTreeMap::from([("synthetic".to_string(), "true".to_string())]),
    }
}

/// Writes the whole trial to `w`; `on_message` is called after each message (for progress).
pub fn write_trial<W: Write + Seek>(
    trial: &Trial,
    source: &RobotDescription,
    w: W,
    mut on_message: impl FnMut(),
) -> Result<(Written, W)> {
    let mut writer: TrialWriter<W> = TrialWriterOptions::new().roles(&TRIAL_ROLES).create(w)?;
    writer.write_metadata(&trial_metadata(trial, source))?;
    writer.write_ground_truth(&trial.ground_truth()?)?;
    for file in source.files() {
        writer.attach_robot_description(&file.name, &file.media_type, &file.bytes)?;
    }
    let mut written = Written {
        duration_s: trial.duration_ns() as f64 * 1e-9,
        ..Written::default()
    };
    // The viewer topics, as `acquire record` writes them for the same robot.
    let mut frames = Frames::new(Drawing::of(source)?, DEFAULT_TF_RATE_HZ);
    let viewer = frames.start_file(&mut writer, trial.config().start_ns)?;
    for item in trial.samples() {
        let (log_ns, sample) = item?;
        let tf = match &sample {
            Sample::JointState(s) => {
                let msg = s.to_ros()?;
                writer.write_message(s.stamp_ns, log_ns, s.sequence as u32, &msg)?;
                frames.of_joints(s.stamp_ns, &msg)?.map(|tf| (s.stamp_ns, tf))
            }
            Sample::TcpPose(s) => {
                let msg = s.to_ros()?;
                writer.write_message(s.stamp_ns, log_ns, s.sequence as u32, &msg)?;
                frames
                    .of_measured_tcp(s.stamp_ns, &msg)?
                    .map(|tf| (s.stamp_ns, tf))
            }
            Sample::Wrench(s) => {
                writer.write_sample(s, log_ns)?;
                None
            }
            Sample::Event(s) => {
                writer.write_sample(s, log_ns)?;
                None
            }
        };
        if let Some((stamp_ns, tf)) = tf {
            writer.write_encoded(viewer.tf, stamp_ns, log_ns, frames.next_sequence(), &tf)?;
            *written.messages.entry(TF_TOPIC.to_string()).or_default() += 1;
        }
        *written
            .messages
            .entry(sample.role().default_topic().to_string())
            .or_default() += 1;
        on_message();
    }
    writer.finish()?;
    let w = writer.into_inner()?;
    Ok((written, w))
}

/// Writes the trial to a file, with an optional progress bar.
pub fn generate_file(
    trial: &Trial,
    source: &RobotDescription,
    path: &Path,
    progress: bool,
) -> Result<Written> {
    let file = std::fs::File::create(path).map_err(io_error(path))?;
    let bar = if progress {
        indicatif::ProgressBar::new(expected_messages(trial))
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} messages ({eta} left)")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let mut count = 0u64;
    let (mut written, file) = write_trial(trial, source, std::io::BufWriter::new(file), || {
        count += 1;
        if count.is_multiple_of(4096) {
            bar.set_position(count);
        }
    })?;
    bar.finish_and_clear();
    let file = file.into_inner().map_err(|e| crate::DatasetsError::Io {
        path: path.display().to_string(),
        source: e.into_error(),
    })?;
    file.sync_all().map_err(io_error(path))?;
    written.bytes = file.metadata().map_err(io_error(path))?.len();
    Ok(written)
}

/// Roughly how many messages a trial has (for the progress bar).
pub fn expected_messages(trial: &Trial) -> u64 {
    let r = &trial.config().rates;
    (trial.duration_ns() as f64 * 1e-9 * (r.wrench_hz + r.joint_state_hz + r.tracker_hz)) as u64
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

/// Writes the [`SAMPLES`] into `out_dir` (created if missing); `on_file` is called after each file.
pub fn write_samples(out_dir: &Path, mut on_file: impl FnMut(&Path, &Written)) -> Result<()> {
    std::fs::create_dir_all(out_dir).map_err(io_error(out_dir))?;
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
        on_file(&path, &written);
    }
    Ok(())
}
