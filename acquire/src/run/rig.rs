//! What `acquire run` talks to: the robot's joint states over DDS (by the driver's names, mapped onto
//! the robot's as `acquire ros2` maps them), the controller's `FollowJointTrajectory` action, and the
//! rig's events service, where the trial events go for `acquire record`, `analyze live` and the
//! simulated operator.

use std::time::{Duration, Instant};

use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::{NodeBuilder, ipc};
use iceoryx2::service::port_factory::PortFactory as _;
use nalgebra::DVector;
use nullstiff_schemas::dds::{self, CdrBytes, CdrBytesAdapter, Reliability, RequestReply, RosNode};
use nullstiff_schemas::live::{FixedString, TrialEventSample};
use nullstiff_schemas::ros::{self, JointState, RosMessage};
use nullstiff_schemas::service::{ServiceSettings, create_publisher, open_service};
use nullstiff_schemas::trajectory::{
    FollowJointTrajectoryFeedback, FollowJointTrajectoryGoal, FollowJointTrajectoryResult,
    JOINT_TRAJECTORY_TYPE, JointTrajectory, JointTrajectoryPoint, MOTION_READY, RosDuration,
    StartTrajModeRequest, StartTrajModeResponse,
};
use nullstiff_schemas::{Role, live::now_ns};
use ros2_client::action::{ActionClient, GoalId};
use ros2_client::action_msgs::GoalStatusEnum;
use ros2_client::service::RmwRequestId;
use rustdds::no_key::SimpleDataReader;
use rustdds::{DataWriterStatus, StatusEvented, TopicKind};

use super::path::TimedPath;
use crate::error::{AcquireError, Result, ipc_error};
use crate::ros2::joints::{JointMapper, JointMapping};

fn dds_error(operation: impl Into<String>, e: impl std::fmt::Debug) -> AcquireError {
    AcquireError::Dds {
        operation: operation.into(),
        message: format!("{e:?}"),
    }
}

/// The robot's latest joint positions, in the robot's order, and when they came.
pub(crate) struct JointWatch {
    reader: SimpleDataReader<CdrBytes, CdrBytesAdapter>,
    mapper: JointMapper,
    /// The driver's names, as the first message gave them.
    pub(crate) driver_names: Vec<String>,
    pub(crate) latest: Option<(Instant, DVector<f64>)>,
    topic: String,
}

impl JointWatch {
    pub(crate) fn open(node: &RosNode, topic: &str, mapping: JointMapping) -> Result<Self> {
        let participant = node.participant();
        let qos = dds::qos(Reliability::BestEffort, 64);
        let dds_topic = participant
            .create_topic(
                dds::topic_name(topic)?,
                dds::type_name(JointState::SCHEMA_NAME)?,
                &qos,
                TopicKind::NoKey,
            )
            .map_err(|e| dds_error(format!("create topic {topic}"), e))?;
        let subscriber = participant
            .create_subscriber(&qos)
            .map_err(|e| dds_error("create a subscriber", e))?;
        // Best effort matches a reliable driver as well as a best-effort one.
        let reader = subscriber
            .create_simple_datareader_no_key::<CdrBytes, CdrBytesAdapter>(&dds_topic, Some(qos))
            .map_err(|e| dds_error(format!("create a reader on {topic}"), e))?;
        Ok(Self {
            reader,
            mapper: JointMapper::new(mapping)?,
            driver_names: Vec::new(),
            latest: None,
            topic: topic.to_owned(),
        })
    }

    /// Takes what arrived; a payload that does not decode or map is an error naming the topic.
    pub(crate) fn poll(&mut self) -> Result<()> {
        self.reader.drain_read_notifications();
        loop {
            let change = match self.reader.try_take_one() {
                Ok(Some(change)) => change,
                Ok(None) => return Ok(()),
                Err(e) => return Err(dds_error(format!("read {}", self.topic), e)),
            };
            let bytes = change.into_value();
            let msg: JointState = ros::decode(&bytes.0)?;
            let sample = self.mapper.map(&msg, 0)?;
            let positions = sample.positions_rad()?;
            if !positions.iter().all(|v| v.is_finite()) {
                return Err(AcquireError::Run(format!(
                    "{}: a joint position is not a finite number",
                    self.topic
                )));
            }
            if self.driver_names.is_empty() {
                self.driver_names = msg.name.clone();
            }
            self.latest = Some((Instant::now(), DVector::from_column_slice(positions)));
        }
    }

    /// The latest positions, or an error if none came within `stale`.
    pub(crate) fn fresh(&self, stale: Duration) -> Result<&DVector<f64>> {
        match &self.latest {
            Some((at, q)) if at.elapsed() <= stale => Ok(q),
            Some((at, _)) => Err(AcquireError::Run(format!(
                "joint states on {} stopped arriving {:.1} s ago",
                self.topic,
                at.elapsed().as_secs_f64()
            ))),
            None => Err(AcquireError::Run(format!(
                "no joint states on {} within {:.1} s: is the robot driver running (and on this \
                 ROS_DOMAIN_ID)?",
                self.topic,
                stale.as_secs_f64()
            ))),
        }
    }
}

/// The trial events of the run, on the rig's events service.
pub(crate) struct Events {
    publisher: Publisher<ipc::Service, TrialEventSample, ()>,
    service:
        iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, TrialEventSample, ()>,
    sequence: u64,
    _node: iceoryx2::node::Node<ipc::Service>,
}

impl Events {
    pub(crate) fn open(rig: &str) -> Result<Self> {
        let node = NodeBuilder::new()
            .create::<ipc::Service>()
            .map_err(|e| ipc_error("create node", e))?;
        let mut settings = ServiceSettings::for_role(Role::Events);
        settings.publisher_max_block = Some(Duration::from_secs(1));
        let service = open_service::<_, TrialEventSample>(&node, rig, &settings)?;
        let publisher = create_publisher(&service, &settings)?;
        Ok(Self {
            publisher,
            service,
            sequence: 0,
            _node: node,
        })
    }

    /// Subscribers of the events service (the recorder, live viewers, a simulated operator).
    pub(crate) fn subscribers(&self) -> usize {
        self.service.dynamic_config().number_of_subscribers()
    }

    /// Publishes one event, stamped now.
    pub(crate) fn send(&mut self, posture: i32, label: &str, force_n: [f64; 3], note: &str) -> Result<()> {
        let mut event = TrialEventSample {
            stamp_ns: now_ns(),
            sequence: self.sequence,
            posture_index: posture,
            commanded_force_n: force_n,
            frame_id: FixedString::new("base_link")?,
            ..TrialEventSample::default()
        };
        event.load_step = FixedString::truncated(label);
        event.note = FixedString::truncated(note);
        self.sequence += 1;
        self.publisher
            .send_copy(event)
            .map_err(|e| ipc_error("send a trial event", e))?;
        Ok(())
    }
}

/// Whether `future` finishes within `timeout`; a service found is then given a moment, since a match
/// is seen on our side before the server's side sees ours.
fn within(timeout: Duration, future: impl std::future::Future<Output = ()>) -> bool {
    let (tx, rx) = futures::channel::oneshot::channel::<()>();
    std::thread::spawn(move || {
        std::thread::sleep(timeout);
        let _ = tx.send(());
    });
    let done = futures::executor::block_on(async {
        futures::pin_mut!(future);
        matches!(
            futures::future::select(future, rx).await,
            futures::future::Either::Left(_)
        )
    });
    if done {
        std::thread::sleep(Duration::from_millis(500));
    }
    done
}

/// Puts MotoROS2 in trajectory mode (`/start_traj_mode`), as it needs before it takes a goal.
pub(crate) fn start_traj_mode(node: &mut RosNode, mapping: RequestReply, timeout: Duration) -> Result<()> {
    let name = "/start_traj_mode";
    let qos = ros2_client::QosProfile::from(&dds::service_qos());
    let client: ros2_client::Client<StartTrajModeRequest, StartTrajModeResponse> = node
        .node
        .create_client(
            mapping.mapping(),
            &dds::ros_name(name)?,
            &dds::start_traj_mode_type(),
            qos.clone(),
            qos,
        )
        .map_err(|e| dds_error(format!("create a client for {name}"), e))?;
    if !within(timeout, client.wait_for_service(&node.node)) {
        return Err(AcquireError::Run(format!(
            "no MotoROS2 {name} service after {:.0} s: is MotoROS2 running, with its micro-ROS agent?",
            timeout.as_secs_f64()
        )));
    }
    let request = client
        .send_request(StartTrajModeRequest::default())
        .map_err(|e| dds_error(format!("call {name}"), e))?;
    let started = Instant::now();
    while started.elapsed() < GOAL_RESPONSE_TIMEOUT {
        match client
            .receive_response()
            .map_err(|e| dds_error(format!("receive {name}'s response"), e))?
        {
            Some((id, response)) if id == request => {
                return match response.result_code.value {
                    MOTION_READY => Ok(()),
                    code => Err(AcquireError::Run(format!(
                        "MotoROS2 is not ready for trajectories (code {code}): {}",
                        response.message
                    ))),
                };
            }
            _ => std::thread::sleep(Duration::from_millis(5)),
        }
    }
    Err(AcquireError::Run(format!("{name} did not answer within 5 s")))
}

type TrajectoryWriter = rustdds::no_key::DataWriterCdr<JointTrajectory>;

type TrajectoryClient =
    ActionClient<FollowJointTrajectoryGoal, FollowJointTrajectoryResult, FollowJointTrajectoryFeedback>;

/// How a goal stands.
pub(crate) enum GoalState {
    /// Still moving.
    Running,
    /// Done, with the controller's status and result.
    Done(GoalStatusEnum, FollowJointTrajectoryResult),
}

/// A trajectory sent and, for an action, accepted.
pub(crate) enum RunningGoal {
    /// An action goal and its result request.
    Action {
        id: GoalId,
        result_request: RmwRequestId,
    },
    /// A trajectory on the topic: it has no result, only the time it is due to end.
    Topic { due: Instant },
}

/// How the controller takes trajectories.
enum Link {
    /// Its `FollowJointTrajectory` action.
    Action(Box<TrajectoryClient>),
    /// Its `~/joint_trajectory` topic (`--topic-only`).
    Topic(Box<TrajectoryWriter>),
}

/// The controller, by its action or its trajectory topic.
pub(crate) struct Controller {
    link: Link,
    /// The action's or the topic's name, for messages.
    pub(crate) name: String,
}

/// How long a controller may take to accept or reject a goal.
const GOAL_RESPONSE_TIMEOUT: Duration = Duration::from_secs(5);

impl Controller {
    pub(crate) fn open(node: &mut RosNode, action: &str, mapping: RequestReply) -> Result<Self> {
        let client = node
            .node
            .create_action_client(
                mapping.mapping(),
                &dds::ros_name(action)?,
                &dds::follow_joint_trajectory_type(),
                dds::action_client_qos(),
            )
            .map_err(|e| dds_error(format!("create an action client for {action}"), e))?;
        Ok(Self {
            link: Link::Action(Box::new(client)),
            name: action.to_owned(),
        })
    }

    /// A controller that takes `trajectory_msgs/JointTrajectory` on `topic`, as ros2_control's joint
    /// trajectory controller does on `~/joint_trajectory`. A plain RustDDS writer: a trajectory is
    /// waited on until the controller has it, the hold sent on Ctrl-C above all.
    pub(crate) fn open_topic(node: &RosNode, topic: &str) -> Result<Self> {
        let participant = node.participant();
        let qos = dds::qos(Reliability::Reliable, 10);
        let dds_topic = participant
            .create_topic(
                dds::topic_name(topic)?,
                dds::type_name(JOINT_TRAJECTORY_TYPE)?,
                &qos,
                TopicKind::NoKey,
            )
            .map_err(|e| dds_error(format!("create topic {topic}"), e))?;
        let writer = participant
            .create_publisher(&qos)
            .and_then(|p| p.create_datawriter_no_key_cdr::<JointTrajectory>(&dds_topic, Some(qos)))
            .map_err(|e| dds_error(format!("create a writer on {topic}"), e))?;
        Ok(Self {
            link: Link::Topic(Box::new(writer)),
            name: topic.to_owned(),
        })
    }

    /// Writes a trajectory on the topic and waits until the controller has acknowledged it.
    fn publish(&self, writer: &TrajectoryWriter, trajectory: JointTrajectory) -> Result<()> {
        writer
            .write(trajectory, None)
            .map_err(|e| dds_error(format!("publish on {}", self.name), e))?;
        match writer.wait_for_acknowledgments(Duration::from_secs(2)) {
            Ok(true) => Ok(()),
            _ => Err(AcquireError::Run(format!(
                "the controller did not acknowledge the trajectory on {} within 2 s",
                self.name
            ))),
        }
    }

    /// Waits until the action's goal and result services, or the topic's subscriber, are matched,
    /// at most `timeout`.
    pub(crate) fn wait_for_server(&self, node: &RosNode, timeout: Duration) -> Result<()> {
        let matched = match &self.link {
            Link::Action(client) => within(timeout, async {
                client.goal_client().wait_for_service(&node.node).await;
                client.result_client().wait_for_service(&node.node).await;
            }),
            Link::Topic(writer) => {
                let until = Instant::now() + timeout;
                let mut matched = 0;
                while matched == 0 && Instant::now() < until {
                    while let Some(status) = writer.try_recv_status() {
                        if let DataWriterStatus::PublicationMatched { current, .. } = status {
                            matched = current.count();
                        }
                    }
                    std::thread::sleep(Duration::from_millis(20));
                }
                matched > 0
            }
        };
        if matched {
            return Ok(());
        }
        let what = match self.link {
            Link::Action(_) => "FollowJointTrajectory server",
            Link::Topic(_) => "subscriber of the trajectory topic",
        };
        Err(AcquireError::Run(format!(
            "no {what} at {} after {:.0} s: is the controller active, and is --controller right?",
            self.name,
            timeout.as_secs_f64()
        )))
    }

    /// Sends `path` for the controller's joints `names`; an action goal is waited on until accepted.
    pub(crate) fn send(&self, names: &[String], path: &TimedPath) -> Result<RunningGoal> {
        let trajectory = JointTrajectory {
            joint_names: names.to_vec(),
            points: path
                .points
                .iter()
                .zip(&path.due_s)
                .skip(1)
                .map(|(q, &t)| JointTrajectoryPoint {
                    positions: q.iter().copied().collect(),
                    time_from_start: RosDuration::from_secs_f64(t),
                    ..JointTrajectoryPoint::default()
                })
                .collect(),
            ..JointTrajectory::default()
        };
        let client = match &self.link {
            Link::Action(client) => client,
            Link::Topic(writer) => {
                self.publish(writer, trajectory)?;
                let duration_s = path.due_s.last().copied().unwrap_or(0.0);
                return Ok(RunningGoal::Topic {
                    due: Instant::now() + Duration::from_secs_f64(duration_s),
                });
            }
        };
        let goal = FollowJointTrajectoryGoal {
            trajectory,
            goal_time_tolerance: RosDuration::from_secs_f64(1.0),
            ..FollowJointTrajectoryGoal::default()
        };
        let (request, id) = client
            .send_goal(goal)
            .map_err(|e| dds_error(format!("send a goal to {}", self.name), e))?;
        let started = Instant::now();
        let response = loop {
            // A reply in the other mapping's layout does not decode: the same question as silence.
            if let Some(response) = client.receive_goal_response(request).map_err(|e| {
                AcquireError::Run(format!(
                    "{} answered the goal in a form this client cannot read ({e:?}): does --rmw name \
                     the controller's rmw (fastdds or cyclonedds)?",
                    self.name
                ))
            })? {
                break response;
            }
            if started.elapsed() > GOAL_RESPONSE_TIMEOUT {
                // Both mappings use the same topics and types: a server on the other mapping is
                // found, but cannot read our requests (Cyclone DDS drops them) or we its replies.
                // A wrong --rmw shows only here.
                return Err(AcquireError::Run(format!(
                    "{} did not answer the goal within {:.0} s: does --rmw name the controller's rmw \
                     (fastdds or cyclonedds)?",
                    self.name,
                    GOAL_RESPONSE_TIMEOUT.as_secs_f64()
                )));
            }
            std::thread::sleep(Duration::from_millis(5));
        };
        if !response.accepted {
            return Err(AcquireError::Run(format!(
                "{} rejected the goal (see the controller's log for why)",
                self.name
            )));
        }
        let result_request = client
            .request_result(id)
            .map_err(|e| dds_error("ask for the goal's result", e))?;
        Ok(RunningGoal::Action { id, result_request })
    }

    /// Whether the goal has ended; a topic's trajectory ends when it is due, the joints' settling
    /// tells whether it was followed.
    pub(crate) fn poll(&self, goal: &RunningGoal) -> Result<GoalState> {
        Ok(match (&self.link, goal) {
            (Link::Action(client), RunningGoal::Action { result_request, .. }) => match client
                .receive_result(*result_request)
                .map_err(|e| dds_error("receive the goal's result", e))?
            {
                Some((status, result)) => GoalState::Done(status, result),
                None => GoalState::Running,
            },
            (_, RunningGoal::Topic { due }) if Instant::now() >= *due => {
                GoalState::Done(GoalStatusEnum::Succeeded, FollowJointTrajectoryResult::default())
            }
            _ => GoalState::Running,
        })
    }

    /// Stops the robot where it is: cancels the action goal and waits briefly for the answer, or
    /// sends the topic an empty trajectory, which makes the controller hold its position.
    pub(crate) fn cancel(&self, goal: &RunningGoal) -> Result<()> {
        let (client, id) = match (&self.link, goal) {
            (Link::Action(client), RunningGoal::Action { id, .. }) => (client, *id),
            (Link::Topic(writer), _) => return self.publish(writer, JointTrajectory::default()),
            (Link::Action(_), RunningGoal::Topic { .. }) => return Ok(()),
        };
        let request = client
            .cancel_goal(id)
            .map_err(|e| dds_error("cancel the goal", e))?;
        let started = Instant::now();
        while started.elapsed() < GOAL_RESPONSE_TIMEOUT {
            if client
                .receive_cancel_response(request)
                .map_err(|e| dds_error("receive the cancel response", e))?
                .is_some()
            {
                return Ok(());
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        Err(AcquireError::Run(format!(
            "{} did not confirm the cancel: stop the robot at the pendant",
            self.name
        )))
    }
}
