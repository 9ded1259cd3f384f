//! Planning a synthetic trial (postures, schedule, ground truth) and generating its samples in the order
//! a recorder would receive them.

use nalgebra::{DVector, Vector3};
use nullstiff_model::{
    EquilibriumOptions, PinvOptions, Robot, SelfMotionOptions, StiffnessMap, TaskAxis, continue_self_motion,
    pinv, rows, static_equilibrium, tcp_stiffness,
};
use nullstiff_schemas::live::{
    JointStateSample, PositionSide, TcpPoseSample, TrialEventSample, WrenchSample,
};
use nullstiff_schemas::metadata::{GroundTruth, PostureTruth};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Exp, Normal};

use crate::config::{EncoderSide, Load, TrialConfig};
use crate::error::{DatasetsError, Result};

/// The frame every synthetic wrench and pose is expressed in.
pub const BASE_FRAME: &str = "base_link";

#[derive(Debug, Clone, Copy, PartialEq)]
enum PhaseKind {
    Move,
    Zero,
    RampUp(usize),
    Hold(usize),
    RampDown(usize),
}

#[derive(Debug, Clone, Copy)]
struct Phase {
    start_ns: u64,
    end_ns: u64,
    posture: usize,
    kind: PhaseKind,
}

/// A planned trial: everything needed to generate its samples deterministically.
#[derive(Debug, Clone)]
pub struct Trial {
    robot: Robot,
    config: TrialConfig,
    k_joint: DVector<f64>,
    postures: Vec<DVector<f64>>,
    /// Dense self-motion paths from posture p−1 to p (index p; empty for p = 0).
    moves: Vec<Vec<DVector<f64>>>,
    loads: Vec<Load>,
    phases: Vec<Phase>,
    joint_names: Vec<String>,
}

/// A default reference posture for a robot: known good ones for the presets.
pub fn default_q0(robot: &Robot) -> DVector<f64> {
    match robot.name.as_str() {
        "mrr-r1" => nullstiff_model::paper::mrr_r1_start_q(),
        "sia10f-planar" => DVector::from_vec(vec![0.3, 1.2, -0.9]),
        "sia10f" => DVector::from_vec(vec![0.0, 0.7, 0.0, -1.3, 0.0, 0.9, 0.0]),
        _ => DVector::from_fn(robot.dof(), |i, _| if i % 2 == 0 { 0.3 } else { 0.9 }),
    }
}

fn seconds_ns(s: f64) -> u64 {
    (s * 1e9).round() as u64
}

impl Trial {
    /// Plans a trial: chooses the postures, builds the schedule and checks the joint stiffness.
    pub fn plan(robot: Robot, config: TrialConfig) -> Result<Self> {
        config.validate()?;
        let n = robot.dof();
        let k_joint = match (&config.joint_stiffness_nm_per_rad, &robot.nominal_joint_stiffness) {
            (Some(k), _) => DVector::from_column_slice(k),
            (None, Some(k)) => k.clone(),
            (None, None) => {
                return Err(DatasetsError::Config(
                    "the robot has no nominal joint stiffness; set joint_stiffness_nm_per_rad".into(),
                ));
            }
        };
        nullstiff_model::check_joint_stiffness(&k_joint, n)?;
        let (postures, moves) = match &config.explicit_postures {
            Some(list) => {
                let postures: Vec<DVector<f64>> =
                    list.iter().map(|q| DVector::from_column_slice(q)).collect();
                for q in &postures {
                    robot.check_q(q)?;
                }
                let moves = (0..postures.len())
                    .map(|p| {
                        if p == 0 {
                            Vec::new()
                        } else {
                            vec![postures[p - 1].clone(), postures[p].clone()]
                        }
                    })
                    .collect();
                (postures, moves)
            }
            None => {
                let q0 = config
                    .q0_rad
                    .as_ref()
                    .map(|q| DVector::from_column_slice(q))
                    .unwrap_or_else(|| default_q0(&robot));
                robot.check_q(&q0)?;
                choose_postures(&robot, &q0, config.postures, config.max_condition)?
            }
        };
        let loads = if config.protocol.loads.is_empty() {
            default_loads(&robot, config.protocol.force_n)
        } else {
            config.protocol.loads.clone()
        };
        let p = &config.protocol;
        let mut phases = Vec::new();
        let mut t = 0u64;
        let mut push = |posture, kind, duration_s: f64, phases: &mut Vec<Phase>| {
            let d = seconds_ns(duration_s);
            phases.push(Phase {
                start_ns: t,
                end_ns: t + d,
                posture,
                kind,
            });
            t += d;
        };
        for posture in 0..postures.len() {
            if posture > 0 && p.move_s > 0.0 {
                push(posture, PhaseKind::Move, p.move_s, &mut phases);
            }
            push(posture, PhaseKind::Zero, p.zero_s, &mut phases);
            for l in 0..loads.len() {
                push(posture, PhaseKind::RampUp(l), p.ramp_s, &mut phases);
                push(posture, PhaseKind::Hold(l), p.hold_s, &mut phases);
                push(posture, PhaseKind::RampDown(l), p.ramp_s, &mut phases);
                push(posture, PhaseKind::Zero, p.zero_s, &mut phases);
            }
        }
        let joint_names = robot.joints().iter().map(|j| j.name.clone()).collect();
        Ok(Self {
            robot,
            config,
            k_joint,
            postures,
            moves,
            loads,
            phases,
            joint_names,
        })
    }

    /// The robot.
    pub fn robot(&self) -> &Robot {
        &self.robot
    }

    /// The configuration.
    pub fn config(&self) -> &TrialConfig {
        &self.config
    }

    /// The chosen postures (rad).
    pub fn postures(&self) -> &[DVector<f64>] {
        &self.postures
    }

    /// The loads of the protocol.
    pub fn loads(&self) -> &[Load] {
        &self.loads
    }

    /// Trial duration (ns).
    pub fn duration_ns(&self) -> u64 {
        self.phases.last().map(|p| p.end_ns).unwrap_or(0)
    }

    /// The ground truth: joint stiffness and the true Kx per posture by series compliance at the
    /// unloaded posture.
    pub fn ground_truth(&self) -> Result<GroundTruth> {
        let mut postures = Vec::with_capacity(self.postures.len());
        for (i, q) in self.postures.iter().enumerate() {
            let j = self.robot.kinematics(q)?.jacobian();
            let kx = tcp_stiffness(&j, &self.k_joint, StiffnessMap::SeriesCompliance)?;
            postures.push(PostureTruth {
                index: i as i32,
                q_rad: q.iter().copied().collect(),
                kx_n_per_m: rows(&kx),
                task: self.robot.task().name(),
            });
        }
        let protocol = serde_json::json!({
            "loads": self.loads,
            "ramp_s": self.config.protocol.ramp_s,
            "hold_s": self.config.protocol.hold_s,
            "zero_s": self.config.protocol.zero_s,
            "move_s": self.config.protocol.move_s,
            "physics": "exact static equilibrium K(q - q_cmd) = J(q)^T F at every sample",
        });
        let noise = serde_json::json!({
            "sensors": self.config.sensors,
            "clock": self.config.clock,
            "rates": self.config.rates,
            "seed": self.config.seed,
        });
        Ok(GroundTruth {
            joint_stiffness_nm_per_rad: self.k_joint.iter().copied().collect(),
            postures,
            protocol,
            noise,
        })
    }

    fn phase_at(&self, t_ns: u64) -> Option<&Phase> {
        let i = self.phases.partition_point(|p| p.end_ns <= t_ns);
        self.phases.get(i)
    }

    /// Commanded posture and applied TCP force (N, base frame) at true time `t_ns`.
    pub fn state_at(&self, t_ns: u64) -> Option<(DVector<f64>, [f64; 3])> {
        let phase = self.phase_at(t_ns)?;
        let frac = (t_ns - phase.start_ns) as f64 / (phase.end_ns - phase.start_ns).max(1) as f64;
        let scaled = |l: usize, s: f64| self.loads[l].force_n.map(|f| f * s);
        let q = match phase.kind {
            PhaseKind::Move => interpolate(&self.moves[phase.posture], frac),
            _ => self.postures[phase.posture].clone(),
        };
        let force = match phase.kind {
            PhaseKind::Move | PhaseKind::Zero => [0.0; 3],
            PhaseKind::RampUp(l) => scaled(l, frac),
            PhaseKind::Hold(l) => scaled(l, 1.0),
            PhaseKind::RampDown(l) => scaled(l, 1.0 - frac),
        };
        Some((q, force))
    }

    /// The loaded (link-side) posture under a base-frame force.
    pub fn loaded_posture(&self, q_cmd: &DVector<f64>, force_n: [f64; 3]) -> Result<DVector<f64>> {
        if force_n == [0.0; 3] {
            return Ok(q_cmd.clone());
        }
        let f = task_force(&self.robot, force_n);
        Ok(static_equilibrium(
            &self.robot,
            q_cmd,
            &self.k_joint,
            &f,
            &EquilibriumOptions::default(),
        )?
        .q)
    }

    /// The trial events: one per phase start except holds and ramp-downs.
    fn events(&self) -> Vec<(u64, TrialEventSample)> {
        let mut out = Vec::new();
        for phase in &self.phases {
            let (label, force, note) = match phase.kind {
                PhaseKind::Move => (
                    "move".to_string(),
                    [0.0; 3],
                    format!("self-motion to posture {}", phase.posture),
                ),
                PhaseKind::Zero => ("zero".to_string(), [0.0; 3], String::new()),
                PhaseKind::RampUp(l) => (self.loads[l].label.clone(), self.loads[l].force_n, String::new()),
                PhaseKind::Hold(_) | PhaseKind::RampDown(_) => continue,
            };
            let seq = out.len() as u64;
            let stamp = self.config.start_ns + phase.start_ns;
            let sample =
                TrialEventSample::new(stamp, seq, phase.posture as i32, &label, force, BASE_FRAME, &note);
            if let Ok(sample) = sample {
                out.push((phase.start_ns, sample));
            }
        }
        out
    }

    /// All samples of the trial, merged in receive (log-time) order.
    pub fn samples(&self) -> SampleStream<'_> {
        let c = &self.config;
        let make = |role: StreamRole, rate_hz: f64, offset_ns: i64, stream_id: u64| StreamGen {
            role,
            period_ns: 1e9 / rate_hz,
            index: 0,
            sequence: 0,
            offset_ns,
            last_log_ns: 0,
            rng: {
                let mut rng = ChaCha8Rng::seed_from_u64(c.seed);
                rng.set_stream(stream_id);
                rng
            },
        };
        let mut bias_rng = ChaCha8Rng::seed_from_u64(c.seed);
        bias_rng.set_stream(100);
        let force_drift = random_direction(&mut bias_rng) * c.sensors.force_drift_n_per_s;
        let tracker_drift = random_direction(&mut bias_rng) * c.sensors.tracker_drift_m_per_s;
        let generators = vec![
            make(
                StreamRole::JointState,
                c.rates.joint_state_hz,
                c.clock.robot_offset_ns,
                1,
            ),
            make(StreamRole::Wrench, c.rates.wrench_hz, c.clock.wrench_offset_ns, 2),
            make(
                StreamRole::TcpPose,
                c.rates.tracker_hz,
                c.clock.tracker_offset_ns,
                3,
            ),
        ];
        let mut events = self.events();
        events.reverse();
        SampleStream {
            trial: self,
            generators,
            heads: vec![None; 3],
            events,
            force_drift,
            tracker_drift,
            started: false,
        }
    }
}

fn random_direction(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    let v = Vector3::new(
        rng.random::<f64>() - 0.5,
        rng.random::<f64>() - 0.5,
        rng.random::<f64>() - 0.5,
    );
    if v.norm() > 1e-9 {
        v.normalize()
    } else {
        Vector3::x()
    }
}

/// The task-space force vector of a base-frame TCP force: position axes take their component, rotation
/// axes get no moment.
pub fn task_force(robot: &Robot, force_n: [f64; 3]) -> DVector<f64> {
    DVector::from_iterator(
        robot.task().dim(),
        robot.task().axes().iter().map(|a| match a {
            TaskAxis::X => force_n[0],
            TaskAxis::Y => force_n[1],
            TaskAxis::Z => force_n[2],
            _ => 0.0,
        }),
    )
}

/// ± `force_n` along each task position axis: x+, x−, y+, y−, (z+, z−).
pub fn default_loads(robot: &Robot, force_n: f64) -> Vec<Load> {
    let mut loads = Vec::new();
    for axis in robot.task().axes() {
        let i = match axis {
            TaskAxis::X => 0,
            TaskAxis::Y => 1,
            TaskAxis::Z => 2,
            _ => continue,
        };
        for sign in [1.0, -1.0] {
            let mut f = [0.0; 3];
            f[i] = sign * force_n;
            loads.push(Load {
                label: format!("{}{}", axis.name(), if sign > 0.0 { "+" } else { "-" }),
                force_n: f,
            });
        }
    }
    loads
}

fn interpolate(path: &[DVector<f64>], frac: f64) -> DVector<f64> {
    match path.len() {
        0 => DVector::zeros(0),
        1 => path[0].clone(),
        len => {
            let x = frac.clamp(0.0, 1.0) * (len - 1) as f64;
            let i = (x.floor() as usize).min(len - 2);
            let s = x - i as f64;
            &path[i] * (1.0 - s) + &path[i + 1] * s
        }
    }
}

/// Chosen postures and the dense self-motion path into each (empty for the first).
pub type PosturePlan = (Vec<DVector<f64>>, Vec<Vec<DVector<f64>>>);

/// Chooses `count` well-conditioned postures spread along the self-motion manifold of `q0`'s TCP point,
/// with the dense self-motion path between consecutive ones.
pub fn choose_postures(
    robot: &Robot,
    q0: &DVector<f64>,
    count: usize,
    max_condition: f64,
) -> Result<PosturePlan> {
    let curve = self_motion_curve(robot, q0)?;
    let condition = |q: &DVector<f64>| -> f64 {
        robot
            .kinematics(q)
            .ok()
            .and_then(|s| pinv(&s.jacobian(), &PinvOptions::default()).ok())
            .map_or(f64::INFINITY, |p| p.condition())
    };
    let good: Vec<usize> = (0..curve.len())
        .filter(|&i| condition(&curve[i]) <= max_condition && robot.within_limits(&curve[i]))
        .collect();
    if good.len() < count {
        return Err(DatasetsError::TooFewPostures {
            wanted: count,
            found: good.len(),
            limit: max_condition,
        });
    }
    // Evenly spread over the acceptable points, ends included (or the middle one for a single posture).
    let picks: Vec<usize> = if count == 1 {
        vec![good[good.len() / 2]]
    } else {
        (0..count)
            .map(|k| good[k * (good.len() - 1) / (count - 1)])
            .collect()
    };
    let postures: Vec<DVector<f64>> = picks.iter().map(|&i| curve[i].clone()).collect();
    let moves = (0..picks.len())
        .map(|p| {
            if p == 0 {
                Vec::new()
            } else {
                curve[picks[p - 1]..=picks[p]].to_vec()
            }
        })
        .collect();
    Ok((postures, moves))
}

/// A one-dimensional self-motion curve through `q0`, ordered along it, dense enough to pick postures
/// from and to move along between them.
fn self_motion_curve(robot: &Robot, q0: &DVector<f64>) -> Result<Vec<DVector<f64>>> {
    let opts = SelfMotionOptions {
        max_points: 700,
        ..SelfMotionOptions::default()
    };
    let curve = continue_self_motion(robot, q0, &opts)?;
    Ok(curve.points.into_iter().map(|p| DVector::from_vec(p.q)).collect())
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum StreamRole {
    JointState,
    Wrench,
    TcpPose,
}

#[derive(Debug, Clone)]
struct StreamGen {
    role: StreamRole,
    period_ns: f64,
    index: u64,
    sequence: u64,
    offset_ns: i64,
    last_log_ns: u64,
    rng: ChaCha8Rng,
}

/// One generated sample with the time a recorder receives it.
// Samples live one at a time on their way to a writer or publisher; boxing the large joint state
// would cost an allocation per sample for no memory saved.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy)]
pub enum Sample {
    /// Robot joint state.
    JointState(JointStateSample),
    /// F/T wrench.
    Wrench(WrenchSample),
    /// Tracker pose.
    TcpPose(TcpPoseSample),
    /// Trial event.
    Event(TrialEventSample),
}

impl Sample {
    /// The role whose service and topic carry it.
    pub fn role(&self) -> nullstiff_schemas::Role {
        use nullstiff_schemas::Role;
        match self {
            Sample::JointState(_) => Role::JointState,
            Sample::Wrench(_) => Role::Wrench,
            Sample::TcpPose(_) => Role::TcpPose,
            Sample::Event(_) => Role::Events,
        }
    }
}

/// The merged, log-time-ordered samples of a trial: `(log_time_ns, sample)`.
pub struct SampleStream<'a> {
    trial: &'a Trial,
    generators: Vec<StreamGen>,
    heads: Vec<Option<(u64, Sample)>>,
    events: Vec<(u64, TrialEventSample)>,
    force_drift: Vector3<f64>,
    tracker_drift: Vector3<f64>,
    started: bool,
}

impl SampleStream<'_> {
    fn produce(&mut self, g: usize) -> Result<Option<(u64, Sample)>> {
        let trial = self.trial;
        let c = &trial.config;
        let duration = trial.duration_ns();
        let gen_ = &mut self.generators[g];
        loop {
            let t = (gen_.index as f64 * gen_.period_ns).round() as u64;
            if t >= duration {
                return Ok(None);
            }
            gen_.index += 1;
            let sequence = gen_.sequence;
            gen_.sequence += 1;
            if c.clock.dropout_probability > 0.0 && gen_.rng.random::<f64>() < c.clock.dropout_probability {
                continue;
            }
            let jitter = if c.clock.jitter_ns > 0.0 {
                Normal::new(0.0, c.clock.jitter_ns)
                    .map(|d| d.sample(&mut gen_.rng))
                    .unwrap_or(0.0)
            } else {
                0.0
            };
            let stamp = (c.start_ns as i128 + t as i128 + gen_.offset_ns as i128 + jitter.round() as i128)
                .max(0) as u64;
            let latency = if c.clock.latency_ns > 0.0 {
                Exp::new(1.0 / c.clock.latency_ns)
                    .map(|d| d.sample(&mut gen_.rng))
                    .unwrap_or(0.0)
            } else {
                0.0
            };
            let log = (c.start_ns + t + latency.round() as u64).max(gen_.last_log_ns);
            gen_.last_log_ns = log;
            let Some((q_cmd, force)) = trial.state_at(t) else {
                return Ok(None);
            };
            let ts = t as f64 * 1e-9;
            let normal = |rng: &mut ChaCha8Rng, sd: f64| {
                if sd > 0.0 {
                    Normal::new(0.0, sd).map(|d| d.sample(rng)).unwrap_or(0.0)
                } else {
                    0.0
                }
            };
            let sample = match gen_.role {
                StreamRole::JointState => {
                    let q_link = trial.loaded_posture(&q_cmd, force)?;
                    let measured = match c.sensors.encoder_side {
                        EncoderSide::Link => &q_link,
                        EncoderSide::Motor => &q_cmd,
                    };
                    let res = c.sensors.encoder_resolution_rad;
                    let position: Vec<f64> = measured
                        .iter()
                        .map(|&v| {
                            let v = v + normal(&mut gen_.rng, c.sensors.encoder_noise_rad);
                            if res > 0.0 { (v / res).round() * res } else { v }
                        })
                        .collect();
                    let effort: Vec<f64> = trial
                        .k_joint
                        .component_mul(&(&q_link - &q_cmd))
                        .iter()
                        .copied()
                        .collect();
                    let names: Vec<&str> = trial.joint_names.iter().map(String::as_str).collect();
                    let side = match c.sensors.encoder_side {
                        EncoderSide::Link => PositionSide::Link,
                        EncoderSide::Motor => PositionSide::Motor,
                    };
                    Sample::JointState(JointStateSample::new(
                        stamp,
                        sequence,
                        side,
                        &names,
                        &position,
                        None,
                        Some(&effort),
                    )?)
                }
                StreamRole::Wrench => {
                    let s = c.sensors.force_noise_n;
                    let f = Vector3::from(force) + self.force_drift * ts;
                    let measured = [
                        f.x + normal(&mut gen_.rng, s),
                        f.y + normal(&mut gen_.rng, s),
                        f.z + normal(&mut gen_.rng, s),
                    ];
                    let st = c.sensors.torque_noise_nm;
                    let torque = [
                        normal(&mut gen_.rng, st),
                        normal(&mut gen_.rng, st),
                        normal(&mut gen_.rng, st),
                    ];
                    Sample::Wrench(WrenchSample::new(stamp, sequence, BASE_FRAME, measured, torque)?)
                }
                StreamRole::TcpPose => {
                    let q_link = trial.loaded_posture(&q_cmd, force)?;
                    let pose = trial.robot.kinematics(&q_link)?.base_from_tcp;
                    let p = pose.translation.vector + self.tracker_drift * ts;
                    let s = c.sensors.tracker_noise_m;
                    let position = [
                        p.x + normal(&mut gen_.rng, s),
                        p.y + normal(&mut gen_.rng, s),
                        p.z + normal(&mut gen_.rng, s),
                    ];
                    let r = pose.rotation.coords;
                    Sample::TcpPose(TcpPoseSample::new(
                        stamp,
                        sequence,
                        BASE_FRAME,
                        position,
                        [r.x, r.y, r.z, r.w],
                    )?)
                }
            };
            return Ok(Some((log, sample)));
        }
    }
}

impl Iterator for SampleStream<'_> {
    type Item = Result<(u64, Sample)>;

    fn next(&mut self) -> Option<Self::Item> {
        if !self.started {
            self.started = true;
            for g in 0..self.generators.len() {
                match self.produce(g) {
                    Ok(head) => self.heads[g] = head,
                    Err(e) => return Some(Err(e)),
                }
            }
        }
        let best = self
            .heads
            .iter()
            .enumerate()
            .filter_map(|(i, h)| h.as_ref().map(|(t, _)| (*t, i)))
            .min();
        let start = self.trial.config.start_ns;
        // Events go first at equal times, so a segment is announced before its samples.
        if let Some(&(t_rel, _)) = self.events.last()
            && best.is_none_or(|(t, _)| start + t_rel <= t)
        {
            let (t_rel, event) = self.events.pop()?;
            return Some(Ok((start + t_rel, Sample::Event(event))));
        }
        let (_, g) = best?;
        let head = self.heads[g].take();
        match self.produce(g) {
            Ok(next) => self.heads[g] = next,
            Err(e) => return Some(Err(e)),
        }
        head.map(Ok)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{Clock, Sensors};

    fn robot(name: &str) -> Robot {
        Robot::preset(name).unwrap()
    }

    /// One explicit posture of the 2R arm under a single zero load, so every sample is noise around a
    /// known value.
    fn still_trial(sensors: Sensors, clock: Clock) -> Trial {
        let mut config = TrialConfig {
            explicit_postures: Some(vec![vec![0.4, 1.1]]),
            sensors,
            clock,
            ..TrialConfig::default()
        };
        config.protocol.loads = vec![Load {
            label: "none".into(),
            force_n: [0.0; 3],
        }];
        Trial::plan(robot("mrr-r1"), config).unwrap()
    }

    fn samples(trial: &Trial) -> Vec<(u64, Sample)> {
        trial.samples().collect::<Result<_>>().unwrap()
    }

    fn wrenches(trial: &Trial) -> Vec<WrenchSample> {
        samples(trial)
            .into_iter()
            .filter_map(|(_, s)| match s {
                Sample::Wrench(w) => Some(w),
                _ => None,
            })
            .collect()
    }

    fn mean_std(values: impl IntoIterator<Item = f64>) -> (f64, f64, usize) {
        let v: Vec<f64> = values.into_iter().collect();
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
        (mean, var.sqrt(), v.len())
    }

    /// The sample mean is within five standard errors of zero and the spread within `rel` of `sd`.
    fn assert_noise(values: impl IntoIterator<Item = f64>, sd: f64, rel: f64) {
        let (mean, std, n) = mean_std(values);
        assert!(n > 1000, "{n} samples");
        assert!(
            mean.abs() < 5.0 * sd / (n as f64).sqrt(),
            "mean {mean} for sd {sd}"
        );
        assert!((std / sd - 1.0).abs() < rel, "std {std} for sd {sd}");
    }

    #[test]
    fn schedule_has_the_configured_durations_and_force_profile() {
        let config = TrialConfig {
            explicit_postures: Some(vec![vec![0.4, 1.1], vec![0.6, 0.9]]),
            ..TrialConfig::default().ideal()
        };
        let trial = Trial::plan(robot("mrr-r1"), config).unwrap();
        // Per posture: zero 1 s, then for x+ and x−: ramp 0.5, hold 2, ramp 0.5, zero 1; a 2 s move between.
        let per_posture = 1.0 + 2.0 * (0.5 + 2.0 + 0.5 + 1.0);
        assert_eq!(trial.duration_ns(), seconds_ns(2.0 * per_posture + 2.0));
        let at = |s: f64| trial.state_at(seconds_ns(s)).unwrap();
        let force = |s: f64| at(s).1;
        assert_eq!(force(0.5), [0.0; 3]);
        assert_eq!(force(1.25), [20.0, 0.0, 0.0]); // half-way up the first ramp
        assert_eq!(force(1.5), [40.0, 0.0, 0.0]); // hold starts
        assert_eq!(force(3.4), [40.0, 0.0, 0.0]);
        assert_eq!(force(3.625), [30.0, 0.0, 0.0]); // a quarter down
        assert_eq!(force(4.5), [0.0; 3]);
        assert_eq!(force(5.0 + 0.5 + 1.0), [-40.0, 0.0, 0.0]); // the x− hold
        assert_eq!(force(per_posture - 0.01), [0.0; 3]);
        // The move to posture 1 carries no load and passes through the middle of the path.
        let (q_mid, f_mid) = at(per_posture + 1.0);
        assert_eq!(f_mid, [0.0; 3]);
        assert!((q_mid - DVector::from_vec(vec![0.5, 1.0])).norm() < 1e-12);
        let (q1, _) = at(per_posture + 2.0 + 2.0);
        assert_eq!(q1, DVector::from_vec(vec![0.6, 0.9]));
        assert_eq!(force(per_posture + 2.0 + 1.0 + 0.5 + 1.0), [40.0, 0.0, 0.0]);
        assert!(trial.state_at(trial.duration_ns()).is_none());
        // One event per move, zero plateau and ramp-up, stamped at its phase start.
        let events: Vec<(u64, String)> = trial
            .events()
            .into_iter()
            .map(|(t, e)| (t, e.load_step.copy_str().unwrap()))
            .collect();
        assert_eq!(events.len(), 2 * 5 + 1);
        assert_eq!(events[1], (seconds_ns(1.0), "x+".to_string()));
        assert_eq!(events[5].0, seconds_ns(per_posture));
    }

    #[test]
    fn default_loads_push_both_ways_along_each_task_position_axis() {
        let labels = |task: &str| -> Vec<(String, [f64; 3])> {
            let r = robot("sia10f-planar").with_task(nullstiff_model::TaskSpace::parse(task).unwrap());
            default_loads(&r, 40.0)
                .into_iter()
                .map(|l| (l.label, l.force_n))
                .collect()
        };
        assert_eq!(
            labels("xy"),
            vec![
                ("x+".to_string(), [40.0, 0.0, 0.0]),
                ("x-".to_string(), [-40.0, 0.0, 0.0]),
                ("y+".to_string(), [0.0, 40.0, 0.0]),
                ("y-".to_string(), [0.0, -40.0, 0.0]),
            ]
        );
        // Rotation axes get no load of their own.
        assert_eq!(labels("x,rz").len(), 2);
        assert_eq!(default_loads(&robot("sia10f"), 5.0).len(), 6);
        assert_eq!(
            task_force(&robot("sia10f"), [1.0, 2.0, 3.0]).as_slice(),
            &[1.0, 2.0, 3.0]
        );
    }

    #[test]
    fn the_same_seed_gives_the_same_samples() {
        let run = |seed: u64| {
            let mut config = TrialConfig {
                explicit_postures: Some(vec![vec![0.4, 1.1]]),
                seed,
                ..TrialConfig::default()
            };
            config.protocol.hold_s = 0.2;
            config.protocol.zero_s = 0.2;
            config.clock.dropout_probability = 0.05;
            let trial = Trial::plan(robot("mrr-r1"), config).unwrap();
            format!("{:?}", samples(&trial))
        };
        assert_eq!(run(7), run(7));
        assert_ne!(run(7), run(8));
    }

    #[test]
    fn sensor_noise_has_zero_mean_and_the_configured_spread() {
        let sensors = Sensors {
            force_noise_n: 0.1,
            torque_noise_nm: 0.01,
            tracker_noise_m: 1e-4,
            encoder_noise_rad: 1e-4,
            ..Sensors::ideal()
        };
        let trial = still_trial(sensors, Clock::ideal());
        let all = samples(&trial);
        let wrench: Vec<&WrenchSample> = all
            .iter()
            .filter_map(|(_, s)| if let Sample::Wrench(w) = s { Some(w) } else { None })
            .collect();
        for axis in 0..3 {
            assert_noise(wrench.iter().map(|w| w.force_n[axis]), 0.1, 0.05);
            assert_noise(wrench.iter().map(|w| w.torque_nm[axis]), 0.01, 0.05);
        }
        let q = DVector::from_vec(vec![0.4, 1.1]);
        let tcp = trial
            .robot()
            .kinematics(&q)
            .unwrap()
            .base_from_tcp
            .translation
            .vector;
        let poses: Vec<[f64; 3]> = all
            .iter()
            .filter_map(|(_, s)| {
                if let Sample::TcpPose(p) = s {
                    Some(p.position_m)
                } else {
                    None
                }
            })
            .collect();
        for axis in 0..3 {
            assert_noise(poses.iter().map(|p| p[axis] - tcp[axis]), 1e-4, 0.1);
        }
        let joints: Vec<&JointStateSample> = all
            .iter()
            .filter_map(|(_, s)| {
                if let Sample::JointState(j) = s {
                    Some(j)
                } else {
                    None
                }
            })
            .collect();
        for (i, qi) in q.iter().enumerate() {
            assert_noise(joints.iter().map(|j| j.position_rad[i] - qi), 1e-4, 0.1);
        }
    }

    #[test]
    fn encoders_quantise_to_their_resolution() {
        let res = 1e-3;
        let sensors = Sensors {
            encoder_resolution_rad: res,
            ..Sensors::ideal()
        };
        let trial = still_trial(sensors, Clock::ideal());
        for (_, s) in samples(&trial) {
            if let Sample::JointState(j) = s {
                for (i, q) in [0.4, 1.1].into_iter().enumerate() {
                    let v = j.position_rad[i];
                    assert!(((v / res).round() - v / res).abs() < 1e-9);
                    assert!((v - q).abs() <= 0.5 * res + 1e-12);
                }
            }
        }
    }

    #[test]
    fn drift_grows_linearly_in_one_fixed_direction() {
        let sensors = Sensors {
            force_drift_n_per_s: 0.01,
            tracker_drift_m_per_s: 1e-6,
            ..Sensors::ideal()
        };
        let trial = still_trial(sensors, Clock::ideal());
        let start = trial.config().start_ns;
        let mut direction: Option<Vector3<f64>> = None;
        let mut last_t = 0.0;
        for w in wrenches(&trial) {
            let t_s = (w.stamp_ns - start) as f64 * 1e-9;
            let f = Vector3::from(w.force_n);
            if t_s > 0.0 {
                assert!((f.norm() / t_s - 0.01).abs() < 1e-9, "{} N at {t_s} s", f.norm());
                let d = *direction.get_or_insert(f.normalize());
                assert!((f.normalize() - d).norm() < 1e-9);
            }
            assert!(w.torque_nm == [0.0; 3]);
            last_t = t_s;
        }
        assert!(last_t > 4.9, "{last_t}");
        let tcp = trial
            .robot()
            .kinematics(&DVector::from_vec(vec![0.4, 1.1]))
            .unwrap()
            .base_from_tcp
            .translation
            .vector;
        for (_, s) in samples(&trial) {
            if let Sample::TcpPose(p) = s {
                let t_s = (p.stamp_ns - start) as f64 * 1e-9;
                let drift = Vector3::from(p.position_m) - tcp;
                assert!((drift.norm() - 1e-6 * t_s).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn clocks_have_the_configured_offset_jitter_latency_and_dropouts() {
        let clock = Clock {
            wrench_offset_ns: 150_000,
            jitter_ns: 20_000.0,
            latency_ns: 200_000.0,
            dropout_probability: 0.2,
            ..Clock::ideal()
        };
        let trial = still_trial(Sensors::ideal(), clock);
        let start = trial.config().start_ns as f64;
        let period_ns = 1e9 / trial.config().rates.wrench_hz;
        let mut stamp_error = Vec::new();
        let mut latency = Vec::new();
        let mut sequences = Vec::new();
        for (log, s) in samples(&trial) {
            if let Sample::Wrench(w) = s {
                let true_ns = start + (w.sequence as f64 * period_ns).round();
                stamp_error.push(w.stamp_ns as f64 - true_ns - 150_000.0);
                latency.push(log as f64 - true_ns);
                sequences.push(w.sequence);
            }
        }
        assert_noise(stamp_error, 20_000.0, 0.05);
        let (mean_latency, _, _) = mean_std(latency.iter().copied());
        assert!(latency.iter().all(|&l| l >= 0.0));
        assert!((mean_latency / 200_000.0 - 1.0).abs() < 0.1, "{mean_latency}");
        // Lost samples leave gaps in the sequence numbers, at the configured rate.
        let sent = (trial.duration_ns() as f64 / period_ns).round();
        let lost = 1.0 - sequences.len() as f64 / sent;
        assert!((lost - 0.2).abs() < 0.02, "{lost}");
        assert!(sequences.windows(2).all(|w| w[0] < w[1]));
    }

    fn check_spread(robot: &Robot, count: usize) {
        let q0 = default_q0(robot);
        let max_condition = 25.0;
        let (postures, moves) = choose_postures(robot, &q0, count, max_condition).unwrap();
        assert_eq!(postures.len(), count);
        let target = robot.kinematics(&q0).unwrap().base_from_tcp;
        for (i, q) in postures.iter().enumerate() {
            let state = robot.kinematics(q).unwrap();
            assert!(
                state.task_error_to(&target).norm() < 1e-9,
                "posture {i} left the TCP point"
            );
            let condition = pinv(&state.jacobian(), &PinvOptions::default())
                .unwrap()
                .condition();
            assert!(condition <= max_condition, "posture {i}: condition {condition}");
            assert!(robot.within_limits(q));
            for other in &postures[..i] {
                assert!((q - other).norm() > 0.05, "posture {i} repeats another");
            }
        }
        // The moves follow the manifold from one posture to the next.
        assert!(moves[0].is_empty());
        for p in 1..count {
            assert_eq!(moves[p].first(), Some(&postures[p - 1]));
            assert_eq!(moves[p].last(), Some(&postures[p]));
            for q in &moves[p] {
                assert!(robot.kinematics(q).unwrap().task_error_to(&target).norm() < 1e-9);
            }
        }
    }

    #[test]
    fn postures_are_distinct_well_conditioned_and_share_the_tcp_point() {
        // Redundancy 1 (the traced curve) and 4 (the continuation along one null direction).
        check_spread(&robot("mrr-r1"), 3);
        check_spread(&robot("sia10f-planar"), 4);
        check_spread(&robot("sia10f"), 3);
    }

    #[test]
    fn a_robot_without_redundancy_has_no_self_motion_to_spread_over() {
        let square = robot("mrr-r1").with_task(nullstiff_model::TaskSpace::parse("xy").unwrap());
        assert!(matches!(
            choose_postures(&square, &DVector::from_vec(vec![0.3, 1.0]), 2, 25.0),
            Err(DatasetsError::Model(
                nullstiff_model::ModelError::NoRedundancy { .. }
            ))
        ));
    }
}
