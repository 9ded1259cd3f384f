//! The simulated ROS 2 rig as a robot under a joint trajectory controller: it serves
//! `control_msgs/action/FollowJointTrajectory`, moves the simulated arm along each accepted goal and,
//! with loads on request, applies each load when a trial event on the rig's events service asks for
//! it, as the operator at a real rig does when `acquire run` prompts.
//!
//! The arm is quasi-static: each sample sees the exact static equilibrium under the commanded
//! posture and the applied force, with the sensors' noise and drift of the trial's configuration.
//! The dynamic mode and joint friction plan their motion ahead and are refused here.
//!
//! Like ros2_control's controller it rejects a goal whose joints are not its own, whose positions
//! leave the joint limits or whose speed exceeds the limit, preempts a running goal with a new one
//! and holds the commanded posture when a goal is cancelled. It also takes trajectories on its
//! `~/joint_trajectory` topic, checked the same way; an empty one holds where the arm is.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::{NodeBuilder, ipc};
use nalgebra::DVector;
use nullstiff_schemas::Role;
use nullstiff_schemas::dds::{self, RequestReply};
use nullstiff_schemas::live::TrialEventSample;
use nullstiff_schemas::service::{ServiceSettings, create_subscriber, open_service};
use nullstiff_schemas::trajectory::{
    FollowJointTrajectoryFeedback, FollowJointTrajectoryGoal, FollowJointTrajectoryResult, INVALID_GOAL,
    INVALID_JOINTS, JointTrajectory, MOTION_READY, MotionReadyEnum, SUCCESSFUL, StartTrajModeRequest,
    StartTrajModeResponse,
};
use ros2_client::action::{ActionServer, GetResultResponse, GoalId, SendGoalResponse};
use ros2_client::action_msgs::{
    CancelGoalResponse, CancelGoalResponseEnum, GoalInfo, GoalStatus, GoalStatusArray, GoalStatusEnum,
};
use ros2_client::builtin_interfaces::Time;
use ros2_client::service::RmwRequestId;

use super::Outlet;
use super::ros2::{Ros2PublishOptions, RosPorts};
use crate::error::{DatasetsError, Result};
use crate::trial::{Trial, seconds_ns};
use crate::write::Written;

/// How the simulated controller behaves.
#[derive(Debug, Clone)]
pub struct ControllerOptions {
    /// The action it serves (`/joint_trajectory_controller/follow_joint_trajectory`).
    pub action: String,
    /// How requests and replies are mapped on the wire.
    pub request_reply: RequestReply,
    /// Apply each load when a trial event asks for it.
    pub loads_on_request: bool,
    /// Fastest joint speed a goal may ask for (rad/s).
    pub max_speed_rad_per_s: f64,
    /// Behave as MotoROS2: serve `/start_traj_mode`, and reject goals until it was called.
    pub motoros2: bool,
}

/// (true time ns, commanded posture), in time order.
type Knots = Vec<(u64, DVector<f64>)>;

/// A goal being followed: from the posture where it was accepted through its points.
struct Goal {
    /// The action's goal id; `None` for a trajectory from the topic, which has no status or result.
    id: Option<GoalId>,
    accepted: Time,
    /// (true time ns, commanded posture), in time order; the first is where the arm was.
    knots: Knots,
    status: GoalStatusEnum,
    result: FollowJointTrajectoryResult,
    /// Result requests waiting for the end of the goal.
    waiting: Vec<RmwRequestId>,
}

impl Goal {
    fn info(&self) -> Option<GoalInfo> {
        Some(GoalInfo {
            goal_id: self.id?,
            stamp: self.accepted,
        })
    }

    fn is_active(&self) -> bool {
        matches!(self.status, GoalStatusEnum::Accepted | GoalStatusEnum::Executing)
    }

    /// The commanded posture at true time `t`.
    fn command_at(&self, t: u64) -> DVector<f64> {
        let i = self.knots.partition_point(|(tk, _)| *tk <= t);
        match (i.checked_sub(1).map(|i| &self.knots[i]), self.knots.get(i)) {
            (Some((t0, q0)), Some((t1, q1))) => {
                let s = (t - t0) as f64 / (t1 - t0).max(1) as f64;
                q0 + (q1 - q0) * s
            }
            (Some((_, q)), None) | (None, Some((_, q))) => q.clone(),
            (None, None) => DVector::zeros(0),
        }
    }

    fn end_ns(&self) -> u64 {
        self.knots.last().map_or(0, |(t, _)| *t)
    }
}

/// One load the operator applies: up over a ramp, held, down over a ramp.
#[derive(Debug, Clone, Copy)]
struct LoadCycle {
    force_n: [f64; 3],
    start_ns: u64,
}

/// The arm, the goals and the loads, in true time since the rig started.
struct Rig<'a> {
    trial: &'a Trial,
    options: &'a ControllerOptions,
    /// MotoROS2 takes goals only in trajectory mode.
    traj_mode_started: bool,
    /// The controller's joint names (the driver's, prefix included), in the robot's order.
    joint_names: Vec<String>,
    /// Where the arm is held when no goal moves it.
    hold: DVector<f64>,
    goal: Option<Goal>,
    loads: Vec<LoadCycle>,
    ramp_ns: u64,
    hold_ns: u64,
}

impl Rig<'_> {
    fn command_at(&self, t: u64) -> DVector<f64> {
        match &self.goal {
            Some(goal) if goal.status != GoalStatusEnum::Canceled => goal.command_at(t),
            _ => self.hold.clone(),
        }
    }

    fn force_at(&self, t: u64) -> [f64; 3] {
        let Some(cycle) = self.loads.iter().rev().find(|c| c.start_ns <= t) else {
            return [0.0; 3];
        };
        let dt = t - cycle.start_ns;
        let (ramp, hold) = (self.ramp_ns.max(1), self.hold_ns);
        let share = if dt < ramp {
            dt as f64 / ramp as f64
        } else if dt < ramp + hold {
            1.0
        } else if dt < 2 * ramp + hold {
            1.0 - (dt - ramp - hold) as f64 / ramp as f64
        } else {
            0.0
        };
        cycle.force_n.map(|f| f * share)
    }

    /// Whether a load is still on or on its way down at `t`.
    fn loaded_at(&self, t: u64) -> bool {
        self.loads
            .last()
            .is_some_and(|c| t < c.start_ns + 2 * self.ramp_ns + self.hold_ns)
    }

    /// Checks a goal as the controller would; the knots from `q_now` at `t` on if it is followable.
    fn plan_goal(
        &self,
        goal: &FollowJointTrajectoryGoal,
        t: u64,
        q_now: &DVector<f64>,
    ) -> std::result::Result<Knots, (i32, String)> {
        if !self.traj_mode_started {
            return Err((
                INVALID_GOAL,
                "not in trajectory mode: call /start_traj_mode".into(),
            ));
        }
        let robot = self.trial.robot();
        let n = robot.dof();
        let names = &goal.trajectory.joint_names;
        let order: Vec<Option<usize>> = self
            .joint_names
            .iter()
            .map(|name| names.iter().position(|g| g == name))
            .collect();
        if names.len() != n || order.iter().any(Option::is_none) {
            return Err((
                INVALID_JOINTS,
                format!(
                    "joints {names:?} are not this controller's {:?}",
                    self.joint_names
                ),
            ));
        }
        if goal.trajectory.points.is_empty() {
            return Err((INVALID_GOAL, "the trajectory has no points".into()));
        }
        let mut knots = vec![(t, q_now.clone())];
        for (k, point) in goal.trajectory.points.iter().enumerate() {
            if point.positions.len() != n {
                return Err((
                    INVALID_GOAL,
                    format!("point {k} has {} positions for {n} joints", point.positions.len()),
                ));
            }
            let q = DVector::from_iterator(n, order.iter().map(|i| point.positions[i.unwrap_or(0)]));
            for (joint, &v) in robot.joints().iter().zip(q.iter()) {
                if !joint.within_limits(v) {
                    return Err((
                        INVALID_GOAL,
                        format!(
                            "point {k}: {} = {v} rad is outside [{}, {}]",
                            joint.name, joint.lower, joint.upper
                        ),
                    ));
                }
            }
            let due_s = point.time_from_start.as_secs_f64();
            let (t_prev, q_prev) = knots.last().cloned().unwrap_or((t, q_now.clone()));
            let due = t + seconds_ns(due_s);
            if !due_s.is_finite() || due < t_prev {
                return Err((INVALID_GOAL, format!("point {k} is due before the one before it")));
            }
            let step = (&q - &q_prev).amax();
            let speed = step / ((due - t_prev) as f64 * 1e-9).max(1e-9);
            // A controller allows the round-off of a trajectory timed to its limit.
            if step > 1e-9 && speed > 1.01 * self.options.max_speed_rad_per_s {
                return Err((
                    INVALID_GOAL,
                    format!(
                        "point {k} needs {speed:.3} rad/s, faster than the limit of {} rad/s",
                        self.options.max_speed_rad_per_s
                    ),
                ));
            }
            knots.push((due, q));
        }
        Ok(knots)
    }
}

fn ros2_error(operation: &str, e: impl std::fmt::Debug) -> DatasetsError {
    DatasetsError::Dds(format!("{operation}: {e:?}"))
}

type TrajectoryServer =
    ActionServer<FollowJointTrajectoryGoal, FollowJointTrajectoryResult, FollowJointTrajectoryFeedback>;

/// The rig's trial events, where `acquire run` asks for each load.
struct LoadRequests {
    subscriber: Subscriber<ipc::Service, TrialEventSample, ()>,
    _node: iceoryx2::node::Node<ipc::Service>,
}

impl LoadRequests {
    fn open(rig: &str) -> Result<Self> {
        let node = NodeBuilder::new()
            .create::<ipc::Service>()
            .map_err(|e| DatasetsError::Ipc(format!("create node: {e:?}")))?;
        let settings = ServiceSettings::for_role(Role::Events);
        let service = open_service::<_, TrialEventSample>(&node, rig, &settings)?;
        let subscriber = create_subscriber(&service, &settings)?;
        Ok(Self {
            subscriber,
            _node: node,
        })
    }

    /// The force of every load asked for since the last look.
    fn requested(&self) -> Result<Vec<[f64; 3]>> {
        let mut forces = Vec::new();
        while let Some(sample) = self
            .subscriber
            .receive()
            .map_err(|e| DatasetsError::Ipc(format!("receive on the events service: {e:?}")))?
        {
            let force = sample.commanded_force_n;
            if force.iter().all(|f| f.is_finite()) && force.iter().any(|&f| f != 0.0) {
                forces.push(force);
            }
        }
        Ok(forces)
    }
}

/// Runs the simulated controller until `stop` is set: the trial's sensors as ROS 2 topics, the
/// action served, loads applied as they are asked for.
pub fn serve_controller(
    trial: &Trial,
    opts: &super::PublishOptions,
    ros: &Ros2PublishOptions,
    options: &ControllerOptions,
    stop: &AtomicBool,
) -> Result<Written> {
    if trial.is_dynamic() || trial.play_radius_rad().iter().any(|&r| r > 0.0) {
        return Err(DatasetsError::Config(
            "the simulated controller moves a quasi-static arm without friction: the dynamic mode \
             and joint friction plan their motion ahead"
                .into(),
        ));
    }
    if options.max_speed_rad_per_s.is_nan() || options.max_speed_rad_per_s <= 0.0 {
        return Err(DatasetsError::Config("the speed limit must be positive".into()));
    }
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    let mut ports = RosPorts::open(ros)?;
    let ros_node = ros.discovery.ros_node("simulated_controller")?;
    let mut node = ros_node.node;
    let mut server: TrajectoryServer = node
        .create_action_server(
            options.request_reply.mapping(),
            &dds::ros_name(&options.action)?,
            &dds::follow_joint_trajectory_type(),
            dds::action_server_qos(),
        )
        .map_err(|e| ros2_error("create the action server", e))?;
    let qos = ros2_client::QosProfile::from(&dds::service_qos());
    let traj_mode: Option<ros2_client::Server<StartTrajModeRequest, StartTrajModeResponse>> =
        match options.motoros2 {
            true => Some(
                node.create_server(
                    options.request_reply.mapping(),
                    &dds::ros_name("/start_traj_mode")?,
                    &dds::start_traj_mode_type(),
                    qos.clone(),
                    qos,
                )
                .map_err(|e| ros2_error("create the start_traj_mode server", e))?,
            ),
            false => None,
        };
    // MotoROS2 takes trajectories only through its action.
    let trajectory_topic = match options.action.strip_suffix("/follow_joint_trajectory") {
        Some(controller) if !options.motoros2 => {
            let name = format!("{controller}/joint_trajectory");
            let qos = ros2_client::QosProfile::from(&dds::qos(dds::Reliability::Reliable, 10));
            let topic = node
                .create_topic(&dds::ros_name(&name)?, dds::joint_trajectory_type(), &qos)
                .map_err(|e| ros2_error("create the trajectory topic", e))?;
            let subscription: ros2_client::Subscription<JointTrajectory> = node
                .create_subscription(&topic, None)
                .map_err(|e| ros2_error("subscribe to the trajectory topic", e))?;
            Some(subscription)
        }
        _ => None,
    };
    let requests = match options.loads_on_request {
        true => Some(LoadRequests::open(&opts.rig)?),
        false => None,
    };
    let protocol = &trial.config().protocol;
    let start_posture = trial
        .postures()
        .first()
        .cloned()
        .ok_or_else(|| DatasetsError::Config("the trial has no posture to start in".into()))?;
    let mut rig = Rig {
        trial,
        options,
        traj_mode_started: !options.motoros2,
        joint_names: trial
            .robot()
            .joints()
            .iter()
            .map(|j| format!("{}{}", ros.joint_prefix, j.name))
            .collect(),
        hold: start_posture,
        goal: None,
        loads: Vec::new(),
        ramp_ns: seconds_ns(protocol.ramp_s),
        hold_ns: seconds_ns(protocol.hold_s),
    };
    eprintln!(
        "simulated controller: {} ({}), joints {:?}",
        options.action,
        ros.discovery.describe(),
        rig.joint_names
    );
    let mut generators = trial.generators();
    let drift = trial.drift();
    let mut written = Written::default();
    let start_ns = nullstiff_schemas::live::now_ns();
    let t0 = Instant::now();
    while !stop.load(Ordering::Relaxed) {
        let now = u64::try_from(t0.elapsed().as_nanos()).unwrap_or(u64::MAX);
        if let Some(traj_mode) = &traj_mode {
            while let Some((request, _)) = traj_mode
                .receive_request()
                .map_err(|e| ros2_error("receive a start_traj_mode request", e))?
            {
                rig.traj_mode_started = true;
                eprintln!("trajectory mode started");
                traj_mode
                    .send_response(
                        request,
                        StartTrajModeResponse {
                            result_code: MotionReadyEnum { value: MOTION_READY },
                            message: "ready".into(),
                        },
                    )
                    .map_err(|e| ros2_error("answer start_traj_mode", e))?;
            }
        }
        serve_goals(&mut server, &mut rig, now)?;
        if let Some(topic) = &trajectory_topic {
            serve_topic(topic, &server, &mut rig, now)?;
        }
        if let Some(requests) = &requests {
            for force_n in requests.requested()? {
                if rig.loaded_at(now) {
                    eprintln!("a load was asked for while one is on: ignored");
                } else {
                    rig.loads.push(LoadCycle {
                        force_n,
                        start_ns: now,
                    });
                }
            }
        }
        for generator in &mut generators {
            while generator.next_t_ns() <= now {
                let (t, sequence) = generator.advance();
                let q_cmd = rig.command_at(t);
                let force = rig.force_at(t);
                let stamp = start_ns.saturating_add(t);
                let sample = generator.measure(trial, t, stamp, sequence, &q_cmd, force, &drift, || {
                    trial.loaded_posture(&q_cmd, force)
                })?;
                let topic = sample.role().default_topic().to_string();
                if !ports.send(sample)? {
                    *written.undelivered.entry(topic.clone()).or_default() += 1;
                }
                *written.messages.entry(topic).or_default() += 1;
            }
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    ports.finish();
    written.duration_s = t0.elapsed().as_secs_f64();
    Ok(written)
}

/// Publishes the action goal's status; a topic's trajectory has none.
fn send_status(server: &TrajectoryServer, goal: &Goal) -> Result<()> {
    let Some(goal_info) = goal.info() else {
        return Ok(());
    };
    let status = GoalStatusArray {
        status_list: vec![GoalStatus {
            goal_info,
            status: goal.status,
        }],
    };
    server
        .send_goal_statuses(status)
        .map_err(|e| ros2_error("publish the goal status", e))
}

/// Ends the current goal with `status` and answers the result requests waiting for it.
fn finish_goal(
    server: &TrajectoryServer,
    goal: &mut Goal,
    status: GoalStatusEnum,
    result: FollowJointTrajectoryResult,
) -> Result<()> {
    goal.status = status;
    goal.result = result;
    send_status(server, goal)?;
    for request in goal.waiting.drain(..) {
        server
            .send_result(
                request,
                GetResultResponse {
                    status: goal.status,
                    result: goal.result.clone(),
                },
            )
            .map_err(|e| ros2_error("send a result", e))?;
    }
    Ok(())
}

/// A running goal ends where the arm is, for a new one.
fn preempt(server: &TrajectoryServer, rig: &mut Rig<'_>, q_now: &DVector<f64>) -> Result<()> {
    if let Some(old) = rig.goal.as_mut().filter(|g| g.is_active()) {
        rig.hold = q_now.clone();
        finish_goal(
            server,
            old,
            GoalStatusEnum::Aborted,
            FollowJointTrajectoryResult {
                error_code: SUCCESSFUL,
                error_string: "preempted by a new goal".into(),
            },
        )?;
    }
    Ok(())
}

/// Trajectories on the topic: each replaces the running goal; an empty one holds the arm.
fn serve_topic(
    topic: &ros2_client::Subscription<JointTrajectory>,
    server: &TrajectoryServer,
    rig: &mut Rig<'_>,
    now: u64,
) -> Result<()> {
    while let Some((trajectory, _)) = topic
        .take()
        .map_err(|e| ros2_error("take a trajectory from the topic", e))?
    {
        let q_now = rig.command_at(now);
        if trajectory.points.is_empty() {
            preempt(server, rig, &q_now)?;
            rig.goal = None;
            eprintln!("an empty trajectory: holding");
            continue;
        }
        let goal = FollowJointTrajectoryGoal {
            trajectory,
            ..FollowJointTrajectoryGoal::default()
        };
        match rig.plan_goal(&goal, now, &q_now) {
            Ok(knots) => {
                preempt(server, rig, &q_now)?;
                eprintln!(
                    "following a trajectory of {} points from the topic",
                    knots.len() - 1
                );
                rig.goal = Some(Goal {
                    id: None,
                    accepted: Time::now(),
                    knots,
                    status: GoalStatusEnum::Executing,
                    result: FollowJointTrajectoryResult::default(),
                    waiting: Vec::new(),
                });
            }
            Err((code, why)) => eprintln!("ignored a trajectory from the topic ({code}): {why}"),
        }
    }
    Ok(())
}

/// New goals, cancel and result requests, and the end of the running goal.
fn serve_goals(server: &mut TrajectoryServer, rig: &mut Rig<'_>, now: u64) -> Result<()> {
    while let Some((request, new)) = server
        .receive_goal()
        .map_err(|e| ros2_error("receive a goal", e))?
    {
        let q_now = rig.command_at(now);
        let planned = rig.plan_goal(&new.goal, now, &q_now);
        let accepted = planned.is_ok();
        server
            .send_goal_response(
                request,
                SendGoalResponse {
                    accepted,
                    stamp: Time::now(),
                },
            )
            .map_err(|e| ros2_error("answer a goal", e))?;
        let knots = match planned {
            Ok(knots) => knots,
            Err((code, why)) => {
                eprintln!("rejected a goal ({code}): {why}");
                continue;
            }
        };
        preempt(server, rig, &q_now)?;
        let goal = Goal {
            id: Some(new.goal_id),
            accepted: Time::now(),
            knots,
            status: GoalStatusEnum::Executing,
            result: FollowJointTrajectoryResult::default(),
            waiting: Vec::new(),
        };
        send_status(server, &goal)?;
        eprintln!("following a goal of {} points", goal.knots.len() - 1);
        rig.goal = Some(goal);
    }
    while let Some((request, _)) = server
        .receive_cancel_request()
        .map_err(|e| ros2_error("receive a cancel request", e))?
    {
        let q_now = rig.command_at(now);
        let (code, canceling) = match rig.goal.as_mut().filter(|g| g.is_active()) {
            Some(goal) => {
                rig.hold = q_now;
                let info = goal.info();
                finish_goal(
                    server,
                    goal,
                    GoalStatusEnum::Canceled,
                    FollowJointTrajectoryResult {
                        error_code: SUCCESSFUL,
                        error_string: "cancelled".into(),
                    },
                )?;
                eprintln!("cancelled the goal; holding");
                (CancelGoalResponseEnum::None, info.into_iter().collect())
            }
            None => (CancelGoalResponseEnum::UnknownGoal, Vec::new()),
        };
        server
            .send_cancel_response(
                request,
                CancelGoalResponse {
                    return_code: code,
                    goals_canceling: canceling,
                },
            )
            .map_err(|e| ros2_error("answer a cancel request", e))?;
    }
    while let Some((request, asked)) = server
        .receive_result_request()
        .map_err(|e| ros2_error("receive a result request", e))?
    {
        match rig.goal.as_mut().filter(|g| g.id == Some(asked.goal_id)) {
            Some(goal) if goal.is_active() => goal.waiting.push(request),
            Some(goal) => server
                .send_result(
                    request,
                    GetResultResponse {
                        status: goal.status,
                        result: goal.result.clone(),
                    },
                )
                .map_err(|e| ros2_error("send a result", e))?,
            None => server
                .send_result(
                    request,
                    GetResultResponse {
                        status: GoalStatusEnum::Unknown,
                        result: FollowJointTrajectoryResult {
                            error_code: INVALID_GOAL,
                            error_string: "no such goal".into(),
                        },
                    },
                )
                .map_err(|e| ros2_error("send a result", e))?,
        }
    }
    if let Some(goal) = rig.goal.as_mut().filter(|g| g.is_active() && now >= g.end_ns()) {
        rig.hold = goal.command_at(now);
        finish_goal(
            server,
            goal,
            GoalStatusEnum::Succeeded,
            FollowJointTrajectoryResult {
                error_code: SUCCESSFUL,
                error_string: String::new(),
            },
        )?;
    }
    Ok(())
}
