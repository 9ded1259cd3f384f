//! `analyze live`: Kx at the rig while the trial runs, beside `acquire record`.
//!
//! `inputs.rs` subscribes to the rig's services and keeps each stream's health, `session.rs` decides
//! when a posture is over and fits it with the file's code, `view.rs` draws the terminal UI and
//! writes the plain lines; JSON goes out one object per event.

pub mod inputs;
pub mod session;
pub mod view;

use std::collections::VecDeque;
use std::io::Write;
use std::path::Path;
use std::time::{Duration, Instant};

use iceoryx2::prelude::{NodeBuilder, SignalHandlingMode, ipc};
use nalgebra::DMatrix;
use serde::Serialize;

use self::inputs::{RigInputs, StreamHealth};
use self::session::{LiveEvent, Session, SessionOptions};
use self::view::{Lines, Screen, View};
use crate::analysis::check_kxd;
use crate::commands::{AnalysisConfig, Overrides};
use crate::error::{AnalyzeError, Result};
use crate::robot::{RobotSpec, load_robot};
use crate::segment::SegmentOptions;

/// How often the terminal UI is redrawn.
const REDRAW_EVERY: Duration = Duration::from_millis(100);
/// How long the loop sleeps when no stream had anything.
const IDLE_SLEEP: Duration = Duration::from_millis(2);
/// Warnings the screen keeps.
const RECENT_WARNINGS: usize = 6;

/// Where the live view goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LiveOutput {
    /// The terminal UI (stdout is a terminal).
    Terminal,
    /// Plain lines (stdout is not a terminal).
    #[default]
    Lines,
    /// One JSON object per event.
    Json,
}

/// Options of [`run`].
#[derive(Debug, Clone)]
pub struct LiveOptions {
    /// Rig namespace of the services (`nullstiff/<rig>/...`).
    pub rig: String,
    /// Robot preset or robot file, with the tip of a bare URDF.
    pub robot: RobotSpec,
    /// Segmentation thresholds.
    pub segment: SegmentOptions,
    /// Desired TCP stiffness for the null-space optimum (N/m).
    pub kxd: Option<DMatrix<f64>>,
    /// Warn when a hold cannot reach a 95 % interval this narrow (relative).
    pub target_rel_ci: Option<f64>,
    /// Terminal UI, lines or JSON.
    pub output: LiveOutput,
    /// Stop once the rig's trial is over (its publishers are gone) instead of waiting for the next.
    pub once: bool,
    /// Stop after this long.
    pub duration: Option<Duration>,
    /// Postures from this index on measure the optimum (`--verify-from`).
    pub verify_from: Option<usize>,
}

impl LiveOptions {
    /// The options from the configuration file at `config` (if any) and the overrides: `--robot`
    /// (or `robot` in the file) is required, `--kxd` is checked against the robot's task.
    pub fn from_config(
        rig: String,
        config: Option<&Path>,
        overrides: &Overrides,
        target_rel_ci: Option<f64>,
        output: LiveOutput,
        once: bool,
        duration: Option<Duration>,
    ) -> Result<Self> {
        let file = AnalysisConfig::load(config)?;
        let robot = overrides
            .robot
            .clone()
            .or_else(|| file.robot_spec())
            .ok_or(AnalyzeError::LiveNeedsRobot)?;
        let kxd = match &overrides.kxd {
            Some(k) => Some(k.clone()),
            None => file.kxd()?,
        };
        if let Some(t) = target_rel_ci
            && !(t.is_finite() && t > 0.0 && t < 1.0)
        {
            return Err(AnalyzeError::Config(format!(
                "--target-rel-ci {t}: a relative half-width between 0 and 1 is needed (0.01 is ±1 %)"
            )));
        }
        Ok(Self {
            rig,
            robot,
            segment: overrides.segment,
            kxd,
            target_rel_ci,
            output,
            once,
            duration,
            verify_from: None,
        })
    }
}

/// The last line of `--json`: how the streams fared.
#[derive(Debug, Serialize)]
struct Stopped<'a> {
    event: &'static str,
    postures: usize,
    streams: &'a [StreamHealth],
}

/// `analyze live`: runs until Ctrl-C (or `q` in the terminal UI), the rig's end with `once`, or
/// `duration`; the open posture is fitted with what arrived before it stops.
pub fn run(opts: &LiveOptions, out: &mut dyn Write) -> Result<()> {
    let robot = load_robot(&opts.robot)?;
    if let Some(kxd) = &opts.kxd {
        check_kxd(kxd, Some(robot.task().dim()))?;
    }
    let mut session = Session::new(SessionOptions {
        robot,
        segment: opts.segment,
        kxd: opts.kxd.clone(),
        target_rel_ci: opts.target_rel_ci,
        name: format!("live:{}", opts.rig),
        verify_from: opts.verify_from,
    })?;
    // iceoryx2's warning that no config file exists is noise to an operator; IOX2_LOG_LEVEL still wins.
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    let node = NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
        .create::<ipc::Service>()
        .map_err(|e| AnalyzeError::Live(format!("create node: {e:?}")))?;
    let mut inputs = RigInputs::open(&node, &opts.rig)?;
    // On stderr, so that it neither breaks the JSON nor the screen, and a script can wait for it.
    eprintln!(
        "watching nullstiff/{}/* (robot {}): Ctrl-C{} stops",
        opts.rig,
        session.robot().name,
        if opts.output == LiveOutput::Terminal {
            " or q"
        } else {
            ""
        }
    );
    let mut screen = match opts.output {
        LiveOutput::Terminal => Some(Screen::open()?),
        _ => None,
    };
    let mut lines = Lines::default();
    let mut recent: VecDeque<String> = VecDeque::new();
    let started = Instant::now();
    let mut last_draw = started - REDRAW_EVERY;
    let mut trial_over = false;
    loop {
        let taken = inputs.poll(&mut session)?;
        let now = Instant::now();
        session.tick(now);
        if inputs.rig_gone() {
            session.finish(now);
            trial_over = true;
        }
        for event in session.drain_events() {
            if let LiveEvent::Warning { message, .. } = &event {
                recent.push_back(message.clone());
                if recent.len() > RECENT_WARNINGS {
                    recent.pop_front();
                }
            }
            match opts.output {
                LiveOutput::Json => {
                    serde_json::to_writer(&mut *out, &event)?;
                    writeln!(out)?;
                    out.flush()?;
                }
                LiveOutput::Lines => lines.event(&event, out)?,
                LiveOutput::Terminal => {}
            }
        }
        if opts.output == LiveOutput::Lines {
            lines.progress(&session.progress(), out)?;
        }
        let mut quit = false;
        if let Some(screen) = &mut screen
            && now.saturating_duration_since(last_draw) >= REDRAW_EVERY
        {
            last_draw = now;
            let health = inputs.health(now);
            let view = View {
                rig: &opts.rig,
                session: &session,
                health: &health,
                warnings: recent.make_contiguous(),
                trial_over,
            };
            screen.draw(&view)?;
            quit = screen.quit_requested()?;
        }
        let timed_out = opts
            .duration
            .is_some_and(|d| now.saturating_duration_since(started) >= d);
        // The terminal UI stays up after the trial, until the operator quits.
        let over = opts.once && trial_over && screen.is_none();
        if quit || timed_out || over {
            break;
        }
        if taken == 0 && node.wait(IDLE_SLEEP).is_err() {
            // Ctrl-C or a termination request.
            break;
        }
    }
    drop(screen);
    session.finish(Instant::now());
    let health = inputs.health(Instant::now());
    for event in session.drain_events() {
        match opts.output {
            LiveOutput::Json => {
                serde_json::to_writer(&mut *out, &event)?;
                writeln!(out)?;
            }
            _ => lines.event(&event, out)?,
        }
    }
    match opts.output {
        LiveOutput::Json => {
            let stopped = Stopped {
                event: "stopped",
                postures: session.postures().len(),
                streams: &health,
            };
            serde_json::to_writer(&mut *out, &stopped)?;
            writeln!(out)?;
        }
        _ => lines.summary(&session, &health, out)?,
    }
    out.flush()?;
    Ok(())
}
