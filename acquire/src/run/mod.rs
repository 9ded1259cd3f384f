//! `acquire run PLAN`: the robot driven through a planned trial over ROS 2.
//!
//! For each planned posture it sends the controller a `FollowJointTrajectory` goal along the
//! self-motion (the first from wherever the arm is), waits for its result and for the joints to
//! settle, then asks for each load in turn. Every step is a trial event on the rig's events service,
//! so `acquire record` and `analyze live` segment the trial by them, and a simulated operator applies
//! the loads it asks for.
//!
//! Safety: nothing is sent before the robot's joint names and every planned point have been checked
//! against the robot description's joints and limits. Ctrl-C or SIGTERM cancels the running goal. A
//! rejected or aborted goal, a joint that leaves its tolerance of the planned posture, and joint
//! states that stop arriving each stop the run with an event that says why, and an error (exit 1).

mod analysis;
mod path;
mod rig;

use std::io::{BufRead, Write};
use std::path::PathBuf;
use std::time::{Duration, Instant};

use nalgebra::DVector;
use nullstiff_model::{Robot, RobotDescription, RobotSpec};
use nullstiff_schemas::dds::{Discovery, RequestReply};
use nullstiff_schemas::plan::{Plan, PlannedLoad};
use nullstiff_schemas::results::{LiveEvent, StiffnessOrigin, VerifiedOptimum};
use nullstiff_schemas::trajectory::SUCCESSFUL;
use ros2_client::action_msgs::GoalStatusEnum;

pub use path::{TimedPath, along_self_motion, check_limits, straight, timed};

use crate::error::{AcquireError, Result, io_error};
use crate::ros2::joints::JointMapping;
use crate::stop::StopFlag;
use analysis::LiveAnalysis;
use rig::{Controller, Events, GoalState, JointWatch};

/// How the run moves on from a load.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LoadAdvance {
    /// After the ramp, the hold and the ramp down.
    Timed {
        /// Hold (s); the plan's when `None`.
        hold_s: Option<f64>,
    },
    /// When the operator presses Enter.
    Enter,
    /// When the live analysis (`analyze live`, a child of the run) has seen the load's hold and the
    /// zero plateau after it.
    Live,
}

/// Where the run sends its trajectories.
#[derive(Debug, Clone, PartialEq)]
pub enum TrajectoryInput {
    /// A `FollowJointTrajectory` action (`/joint_trajectory_controller/follow_joint_trajectory`).
    Action(String),
    /// A `trajectory_msgs/JointTrajectory` topic (`/joint_trajectory_controller/joint_trajectory`):
    /// no result, so a move is over when the joints have settled at its end.
    Topic(String),
}

impl TrajectoryInput {
    /// The controller's action, or with `topic_only` its trajectory topic, as ros2_control names them.
    pub fn of_controller(controller: &str, topic_only: bool) -> Self {
        let controller = controller.trim_end_matches('/');
        match topic_only {
            false => Self::Action(format!("{controller}/follow_joint_trajectory")),
            true => Self::Topic(format!("{controller}/joint_trajectory")),
        }
    }
}

/// Everything `acquire run` needs.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// The plan file.
    pub plan_path: PathBuf,
    /// Rig namespace of the events service.
    pub rig: String,
    /// Domain, discovery range and peers.
    pub discovery: Discovery,
    /// Where the trajectories go.
    pub controller: TrajectoryInput,
    /// How requests and replies travel.
    pub request_reply: RequestReply,
    /// The driver's joint-state topic.
    pub joint_states_topic: String,
    /// Driver name → robot name renames (`--joint-map`), as `acquire ros2` takes them.
    pub joint_renames: std::collections::BTreeMap<String, String>,
    /// How loads advance.
    pub loads: LoadAdvance,
    /// Fastest joint speed of a move (rad/s).
    pub max_speed_rad_per_s: f64,
    /// How far a joint may be from the planned posture while it is held (rad).
    pub tolerance_rad: f64,
    /// Joint states older than this stop the run.
    pub stale_after: Duration,
    /// How long the joints must stay still before the loads (s).
    pub settle_s: f64,
    /// How long to wait for the controller.
    pub wait_for_server: Duration,
    /// The controller is MotoROS2: put it in trajectory mode (`/start_traj_mode`) before the first goal.
    pub motoros2: bool,
    /// After the plan: identify the joint stiffness live, move to the null-space optimum for this
    /// desired TCP stiffness (`k1,k2` or rows `a,b;c,d`, N/m, as `analyze` takes it) and measure it.
    pub verify_kxd: Option<String>,
}

impl RunOptions {
    /// Defaults for a plan on a rig, with the ROS 2 environment's discovery.
    pub fn new(
        plan_path: impl Into<PathBuf>,
        rig: &str,
        controller: TrajectoryInput,
        discovery: Discovery,
    ) -> Self {
        Self {
            plan_path: plan_path.into(),
            rig: rig.to_owned(),
            discovery,
            controller,
            request_reply: RequestReply::default(),
            joint_states_topic: "/joint_states".into(),
            joint_renames: Default::default(),
            loads: LoadAdvance::Enter,
            max_speed_rad_per_s: 0.2,
            tolerance_rad: 0.05,
            stale_after: Duration::from_secs(1),
            settle_s: 0.5,
            wait_for_server: Duration::from_secs(20),
            motoros2: false,
            verify_kxd: None,
        }
    }
}

/// What a finished run did.
#[derive(Debug, Clone, PartialEq)]
pub struct RunReport {
    /// Postures measured, the optimum's included.
    pub postures: usize,
    /// Loads asked for.
    pub loads: usize,
    /// Seconds from the first goal to the last zero plateau.
    pub duration_s: f64,
    /// With `--verify-kxd`: the Kx measured at the optimum against the prediction there.
    pub verified: Option<VerifiedOptimum>,
}

impl RunReport {
    /// The lines `acquire run` prints.
    pub fn print(&self, out: &mut dyn Write) -> std::io::Result<()> {
        writeln!(
            out,
            "ran {} postures with {} loads in {:.1} s",
            self.postures, self.loads, self.duration_s
        )?;
        if let Some(v) = &self.verified {
            let entries = |m: &nalgebra::DMatrix<f64>, se: &nalgebra::DMatrix<f64>| {
                let diagonal: Vec<String> = (0..m.nrows().min(m.ncols()))
                    .map(|i| format!("{:.0} ± {:.0}", m[(i, i)], 1.96 * se[(i, i)]))
                    .collect();
                diagonal.join(", ")
            };
            writeln!(
                out,
                "optimum: Kx measured diag [{}] N/m, predicted [{}] N/m (95 % intervals): {:.2} % apart, \
                 the prediction {} the intervals; {:.1} % from Kxd, Kxd {} the measured interval",
                entries(&v.kx_measured, &v.kx_measured_stderr),
                entries(&v.kx_predicted, &v.kx_predicted_stderr),
                100.0 * v.error_rel,
                if v.prediction_within_interval {
                    "within"
                } else {
                    "outside"
                },
                100.0 * v.kxd_error_rel,
                if v.kxd_within_interval {
                    "within"
                } else {
                    "outside"
                },
            )?;
        }
        Ok(())
    }
}

/// The plan file and the robot it names.
fn read_plan(path: &std::path::Path) -> Result<(Plan, Robot)> {
    let text = std::fs::read_to_string(path).map_err(io_error("read", path))?;
    let plan = Plan::parse(&text).map_err(|message| AcquireError::ConfigFile {
        path: path.to_owned(),
        message,
    })?;
    let spec = RobotSpec {
        spec: plan.robot.clone(),
        tip_link: plan.tip_link.clone(),
    };
    let robot = RobotDescription::read_spec(&spec)?.into_robot();
    if plan.postures[0].q.len() != robot.dof() {
        return Err(AcquireError::ConfigFile {
            path: path.to_owned(),
            message: format!(
                "its postures have {} joints, robot {} has {}",
                plan.postures[0].q.len(),
                plan.robot,
                robot.dof()
            ),
        });
    }
    Ok((plan, robot))
}

/// How long an operator may take over a load before the run gives up on it.
const LIVE_LOAD_TIMEOUT: Duration = Duration::from_secs(600);
/// How long the live analysis may take to fit a posture once it is over.
const LIVE_FIT_TIMEOUT: Duration = Duration::from_secs(60);

/// The prompt for a load: "apply +40 N along x".
fn prompt(load: &PlannedLoad) -> String {
    let f = load.force_n;
    let axes: Vec<usize> = (0..3).filter(|&i| f[i] != 0.0).collect();
    match axes[..] {
        [i] => format!("apply {:+} N along {}", f[i], ["x", "y", "z"][i]),
        _ => format!("apply ({}, {}, {}) N", f[0], f[1], f[2]),
    }
}

/// The run in progress: what it talks to and what it holds.
struct Run<'a> {
    options: &'a RunOptions,
    stop: &'a StopFlag,
    joints: JointWatch,
    events: Events,
    controller: Controller,
    /// The controller's names of the robot's joints, in the robot's order.
    driver_names: Vec<String>,
    /// `analyze live` beside the run, for live loads and the optimum.
    analysis: Option<LiveAnalysis>,
}

impl Run<'_> {
    /// Waits `duration` while watching the joints: fresh, and within tolerance of `hold`.
    fn watch(&mut self, duration: Duration, hold: &DVector<f64>) -> Result<()> {
        let until = Instant::now() + duration;
        while Instant::now() < until {
            self.check(Some(hold))?;
            std::thread::sleep(Duration::from_millis(10));
        }
        Ok(())
    }

    /// The stop flag, fresh joint states and, with `hold`, the tolerance.
    fn check(&mut self, hold: Option<&DVector<f64>>) -> Result<DVector<f64>> {
        if !self.stop.is_running() {
            return Err(AcquireError::Run(format!("stopped by {}", self.stop.reason())));
        }
        self.joints.poll()?;
        let q = self.joints.fresh(self.options.stale_after)?.clone();
        if let Some(hold) = hold {
            let off = &q - hold;
            if let Some((i, v)) = off
                .iter()
                .enumerate()
                .find(|(_, v)| v.abs() > self.options.tolerance_rad)
            {
                return Err(AcquireError::Run(format!(
                    "joint {} is {v:+.4} rad from the planned posture, beyond the tolerance of {} rad",
                    self.driver_names[i], self.options.tolerance_rad
                )));
            }
        }
        Ok(q)
    }

    /// One posture: the move event (unless `move_note` is empty: sent already), the move, the zero
    /// plateau and every load; the loads asked for.
    fn measure(
        &mut self,
        index: usize,
        path: &TimedPath,
        hold: &DVector<f64>,
        plan: &Plan,
        move_note: &str,
    ) -> Result<usize> {
        let posture = index as i32;
        if !move_note.is_empty() {
            self.events.send(posture, "move", [0.0; 3], move_note)?;
        }
        eprintln!(
            "posture {index}: moving ({:.1} s)",
            path.due_s.last().copied().unwrap_or(0.0)
        );
        self.move_along(path)?;
        self.events.send(posture, "zero", [0.0; 3], "")?;
        self.watch(Duration::from_secs_f64(plan.timing.zero_s), hold)?;
        for load in &plan.loads {
            self.load(posture, load, plan, hold)?;
        }
        Ok(plan.loads.len())
    }

    /// Waits for the live analysis' event that `pick` takes, watching the joints (held at `hold`).
    fn wait_for_live<T>(
        &mut self,
        timeout: Duration,
        what: &str,
        hold: Option<&DVector<f64>>,
        pick: impl FnMut(LiveEvent) -> Option<T>,
    ) -> Result<T> {
        let mut analysis = self
            .analysis
            .take()
            .ok_or_else(|| AcquireError::Run("no live analysis runs beside the run".into()))?;
        let found = analysis.wait_for(timeout, what, || self.check(hold).map(drop), pick);
        self.analysis = Some(analysis);
        found
    }

    /// Moves along `path`: the goal, its result, then the joints settled at its end.
    fn move_along(&mut self, path: &TimedPath) -> Result<()> {
        let goal = self.controller.send(&self.driver_names, path)?;
        let outcome = loop {
            if let Err(e) = self.check(None) {
                // Whatever stops the run stops the robot first.
                if let Err(cancel) = self.controller.cancel(&goal) {
                    eprintln!("{cancel}");
                }
                return Err(e);
            }
            if let GoalState::Done(status, result) = self.controller.poll(&goal)? {
                break (status, result);
            }
            std::thread::sleep(Duration::from_millis(10));
        };
        match outcome {
            (GoalStatusEnum::Succeeded, result) if result.error_code == SUCCESSFUL => {}
            (status, result) => {
                return Err(AcquireError::Run(format!(
                    "{} ended the goal {status:?}: {} {}",
                    self.controller.name,
                    result.code_name(),
                    result.error_string
                )));
            }
        }
        let end = path.points.last().cloned().unwrap_or_default();
        // Settled: every joint within a tenth of the tolerance of the end, and still, for settle_s.
        let started = Instant::now();
        let mut still_since = Instant::now();
        let mut last = self.check(None)?;
        loop {
            let q = self.check(None)?;
            let moving = (&q - &last).amax() > 1e-4 || (&q - &end).amax() > 0.1 * self.options.tolerance_rad;
            if moving {
                still_since = Instant::now();
            }
            last = q;
            if still_since.elapsed().as_secs_f64() >= self.options.settle_s {
                return Ok(());
            }
            if started.elapsed() > Duration::from_secs(30) {
                return Err(AcquireError::Run(format!(
                    "the joints did not settle at the end of the move within 30 s: did {} take the \
                     trajectory? (its log says why not)",
                    self.controller.name
                )));
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// One load at a held posture: the event, the prompt, the wait, the zero plateau after it.
    fn load(&mut self, posture: i32, load: &PlannedLoad, plan: &Plan, hold: &DVector<f64>) -> Result<()> {
        let prompt = prompt(load);
        self.events.send(posture, &load.label, load.force_n, &prompt)?;
        let timing = &plan.timing;
        match self.options.loads {
            LoadAdvance::Timed { hold_s } => {
                let hold_s = hold_s.unwrap_or(timing.hold_s);
                eprintln!("posture {posture}: {prompt} ({hold_s} s hold)");
                self.watch(Duration::from_secs_f64(2.0 * timing.ramp_s + hold_s), hold)?;
            }
            LoadAdvance::Live => {
                eprintln!("posture {posture}: {prompt}, hold it, then release it");
                let hold_s = self.wait_for_live(
                    LIVE_LOAD_TIMEOUT,
                    &format!("the hold of {} at posture {posture}", load.label),
                    Some(hold),
                    |event| match event {
                        LiveEvent::LoadDone {
                            posture: p,
                            label,
                            hold_s,
                        } if p as i32 == posture && label == load.label => Some(hold_s),
                        _ => None,
                    },
                )?;
                if hold_s < 0.5 * timing.hold_s {
                    eprintln!(
                        "posture {posture}: the {} hold lasted {hold_s:.1} s, the plan asks for {} s",
                        load.label, timing.hold_s
                    );
                }
            }
            LoadAdvance::Enter => {
                eprintln!("posture {posture}: {prompt}, hold it, release it, then press Enter");
                let (tx, rx) = std::sync::mpsc::channel();
                std::thread::spawn(move || {
                    let mut line = String::new();
                    let _ = std::io::stdin().lock().read_line(&mut line);
                    let _ = tx.send(());
                });
                while rx.try_recv().is_err() {
                    self.check(Some(hold))?;
                    std::thread::sleep(Duration::from_millis(10));
                }
            }
        }
        self.events.send(posture, "zero", [0.0; 3], "")?;
        self.watch(Duration::from_secs_f64(timing.zero_s), hold)
    }
}

/// Runs the plan; see the module documentation.
pub fn run_plan(options: &RunOptions, stop: &StopFlag) -> Result<RunReport> {
    let (plan, robot) = read_plan(&options.plan_path)?;
    let postures: Vec<DVector<f64>> = plan
        .postures
        .iter()
        .map(|p| DVector::from_column_slice(&p.q))
        .collect();
    for (i, q) in postures.iter().enumerate() {
        check_limits(
            &robot,
            std::slice::from_ref(q),
            &format!("posture {i} of the plan"),
        )?;
    }
    let robot_names: Vec<String> = robot.joints().iter().map(|j| j.name.clone()).collect();
    let mut node = options.discovery.ros_node("acquire_run")?;
    let mapping = JointMapping {
        robot: Some(robot_names.clone()),
        renames: options.joint_renames.clone(),
    };
    let joints = JointWatch::open(&node, &options.joint_states_topic, mapping)?;
    let controller = match &options.controller {
        TrajectoryInput::Action(action) => Controller::open(&mut node, action, options.request_reply)?,
        TrajectoryInput::Topic(topic) => Controller::open_topic(&node, topic)?,
    };
    let events = Events::open(&options.rig)?;
    let mut run = Run {
        options,
        stop,
        joints,
        events,
        controller,
        driver_names: Vec::new(),
        analysis: None,
    };
    // The robot's current state: its names must map onto the robot's joints.
    let started = Instant::now();
    while run.joints.latest.is_none() && started.elapsed() < Duration::from_secs(10) && stop.is_running() {
        // A message whose names do not map is an error at once; only silence is waited out.
        run.joints.poll()?;
        std::thread::sleep(Duration::from_millis(20));
    }
    let q_now = run.check(None)?;
    // The controller's names of the robot's joints: the driver's names, renamed back.
    let renamed_to: std::collections::BTreeMap<&str, &str> = options
        .joint_renames
        .iter()
        .map(|(driver, robot)| (robot.as_str(), driver.as_str()))
        .collect();
    run.driver_names = robot_names
        .iter()
        .map(|name| renamed_to.get(name.as_str()).copied().unwrap_or(name).to_owned())
        .collect();
    let first = timed(straight(&q_now, &postures[0]), options.max_speed_rad_per_s);
    check_limits(&robot, &first.points, "the move to posture 0")?;
    let mut paths = vec![first];
    for (i, pair) in postures.windows(2).enumerate() {
        let points = along_self_motion(&robot, &pair[0], &pair[1])?;
        check_limits(&robot, &points, &format!("the move to posture {}", i + 1))?;
        paths.push(timed(points, options.max_speed_rad_per_s));
    }
    if options.motoros2 {
        rig::start_traj_mode(&mut node, options.request_reply, options.wait_for_server)?;
        eprintln!("MotoROS2 is in trajectory mode");
    }
    run.controller.wait_for_server(&node, options.wait_for_server)?;
    if run.events.subscribers() == 0 {
        eprintln!(
            "warning: nothing subscribes to nullstiff/{}/events: is `acquire record` running?",
            options.rig
        );
    }
    if options.loads == LoadAdvance::Live || options.verify_kxd.is_some() {
        run.analysis = Some(LiveAnalysis::start(
            &options.rig,
            &plan.robot,
            plan.tip_link.as_deref(),
            options.verify_kxd.as_deref(),
            postures.len(),
            LIVE_FIT_TIMEOUT,
        )?);
    }
    let t0 = Instant::now();
    let mut loads = 0;
    let mut verified = None;
    let result = (|| -> Result<()> {
        for (p, (path, hold)) in paths.iter().zip(&postures).enumerate() {
            loads += run.measure(p, path, hold, &plan, &format!("self-motion to posture {p}"))?;
        }
        if options.verify_kxd.is_some() {
            let n = postures.len();
            let last = &postures[n - 1];
            // The move event ends the last planned posture, which the live analysis then fits.
            run.events.send(
                n as i32,
                "move",
                [0.0; 3],
                "self-motion to the null-space optimum for Kxd",
            )?;
            let optimum = run.wait_for_live(
                LIVE_FIT_TIMEOUT,
                "the identification from the planned postures",
                Some(last),
                |event| match event {
                    LiveEvent::IdentificationUpdated(id) if id.postures == n => Some(id.comparison),
                    _ => None,
                },
            )?;
            if optimum.joint_stiffness.source != StiffnessOrigin::Identified {
                return Err(AcquireError::Run(format!(
                    "the joint stiffness could not be identified from the {n} planned postures, so \
                     there is no optimum to measure: {}",
                    optimum.warnings.join("; ")
                )));
            }
            let q_optimum = optimum
                .optimum
                .and_then(|o| o.optima.into_iter().find(|c| c.criterion == "mismatch"))
                .map(|c| c.q)
                .ok_or_else(|| AcquireError::Run("the live analysis found no optimum for Kxd".into()))?;
            let points = along_self_motion(&robot, last, &q_optimum)?;
            check_limits(&robot, &points, "the move to the optimum")?;
            let path = timed(points, options.max_speed_rad_per_s);
            let hold = path.points.last().cloned().unwrap_or(q_optimum);
            loads += run.measure(n, &path, &hold, &plan, "")?;
            run.events.send(-1, "end", [0.0; 3], "")?;
            verified = Some(
                run.wait_for_live(LIVE_FIT_TIMEOUT, "the optimum's fit", None, |event| match event {
                    LiveEvent::OptimumVerified(v) => Some(*v),
                    _ => None,
                })?,
            );
        } else {
            run.events.send(-1, "end", [0.0; 3], "")?;
        }
        Ok(())
    })();
    if let Err(e) = &result {
        // The recording says why the trial stopped.
        if let Err(send) = run.events.send(-1, "stopped", [0.0; 3], &e.to_string()) {
            eprintln!("{send}");
        }
    }
    result?;
    Ok(RunReport {
        postures: postures.len() + usize::from(verified.is_some()),
        loads,
        duration_s: t0.elapsed().as_secs_f64(),
        verified,
    })
}
