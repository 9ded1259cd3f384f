//! Planning a synthetic trial (postures, schedule, ground truth) and generating its samples in the order
//! a recorder would receive them.

use nalgebra::{DVector, Vector3};
use nullstiff_model::{
    EquilibriumOptions, LoadDesign, PinvOptions, Robot, SelfMotionOptions, TaskAxis, continue_self_motion,
    invert_spd, pinv, rest_stiffness, rows, static_equilibrium,
};
use nullstiff_schemas::live::{
    JointStateSample, PositionSide, TcpPoseSample, TrialEventSample, WrenchSample,
};
use nullstiff_schemas::metadata::{
    EvenOrderTruth, GroundTruth, JointTruth, LoadTruth, NoiseTruth, PostureTruth, ProtocolTruth,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Exp, Normal};

use crate::config::{EncoderSide, Load, ProtocolPreset, TrialConfig};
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

/// Knots of the play path per ramp: the play is exact between knots where each joint's frictionless
/// deflection is monotone, which a ramp of a nearly linear equilibrium is on this grid.
const PLAY_KNOTS_PER_RAMP: usize = 64;

/// The joints' play (friction and backlash) along the schedule: the play state after each knot, so
/// that any sample time gets its deflection from the last knot before it, the same for every stream.
#[derive(Debug, Clone)]
struct Play {
    /// ρ = τ_c/k + b/2 per joint (rad).
    radius_rad: DVector<f64>,
    /// (trial time ns, deflection δ at that time), in time order; several may share a time.
    knots: Vec<(u64, DVector<f64>)>,
}

impl Play {
    /// δ = clamp(δ⁻, δ* − ρ, δ* + ρ) per joint.
    fn clamp(&self, previous: &DVector<f64>, frictionless: &DVector<f64>) -> DVector<f64> {
        DVector::from_fn(previous.len(), |i, _| {
            let r = self.radius_rad[i];
            previous[i].clamp(frictionless[i] - r, frictionless[i] + r)
        })
    }

    /// The deflection at `t_ns` whose frictionless value is `frictionless`.
    fn deflection_at(&self, t_ns: u64, frictionless: &DVector<f64>) -> DVector<f64> {
        let i = self.knots.partition_point(|(t, _)| *t <= t_ns);
        match i.checked_sub(1).and_then(|i| self.knots.get(i)) {
            Some((_, previous)) => self.clamp(previous, frictionless),
            None => self.clamp(&DVector::zeros(frictionless.len()), frictionless),
        }
    }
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
    play: Option<Play>,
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
        let per_joint = |name: &str, values: &[f64]| -> Result<DVector<f64>> {
            match values.len() {
                0 => Ok(DVector::zeros(n)),
                len if len == n => Ok(DVector::from_column_slice(values)),
                len => Err(DatasetsError::Config(format!(
                    "{name} has {len} values, the robot has {n} joints"
                ))),
            }
        };
        let friction_nm = per_joint("joint_friction_nm", &config.joint_friction_nm)?;
        let backlash_rad = per_joint("joint_backlash_rad", &config.joint_backlash_rad)?;
        let play_radius_rad = friction_nm.component_div(&k_joint) + backlash_rad * 0.5;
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
                choose_postures(
                    &robot,
                    &q0,
                    config.postures,
                    config.max_condition,
                    config.min_posture_separation_rad,
                )?
            }
        };
        let loads = if config.protocol.loads.is_empty() {
            preset_loads(&robot, config.protocol.preset, config.protocol.force_n)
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
        let mut trial = Self {
            robot,
            config,
            k_joint,
            postures,
            moves,
            loads,
            phases,
            joint_names,
            play: None,
        };
        if play_radius_rad.iter().any(|&r| r > 0.0) {
            trial.play = Some(trial.plan_play(play_radius_rad)?);
        }
        Ok(trial)
    }

    /// Runs the play operator along the schedule, reset at each posture's first phase (the posture
    /// changed, so the joints start from their frictionless state), with knots at every phase start
    /// and along every ramp.
    fn plan_play(&self, radius_rad: DVector<f64>) -> Result<Play> {
        let n = self.robot.dof();
        let mut play = Play {
            radius_rad,
            knots: Vec::new(),
        };
        let mut state = DVector::zeros(n);
        let mut posture = None;
        for phase in &self.phases {
            if posture != Some(phase.posture) {
                state = DVector::zeros(n);
                posture = Some(phase.posture);
            }
            let steps = match phase.kind {
                PhaseKind::RampUp(_) | PhaseKind::RampDown(_) => PLAY_KNOTS_PER_RAMP,
                _ => 0,
            };
            let duration_ns = (phase.end_ns - phase.start_ns) as f64;
            for j in 0..=steps {
                let frac = if steps == 0 { 0.0 } else { j as f64 / steps as f64 };
                let (q_cmd, force) = self.state_in(phase, frac);
                let frictionless = self.loaded_posture(&q_cmd, force)? - &q_cmd;
                state = play.clamp(&state, &frictionless);
                let t_ns = phase.start_ns + (duration_ns * frac).round() as u64;
                play.knots.push((t_ns, state.clone()));
            }
        }
        Ok(play)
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

    /// The ground truth: joint stiffness, per posture the true Kx at the unloaded posture (series
    /// compliance, with gravity's stiffness for a robot with inertials) and the secant Kx a fit of this load set returns, the protocol, the noise model and the
    /// joints' friction and backlash.
    pub fn ground_truth(&self) -> Result<GroundTruth> {
        let mut postures = Vec::with_capacity(self.postures.len());
        for (i, q) in self.postures.iter().enumerate() {
            // Gravity's stiffness is in the data of a robot with inertials, so it is in the truth too.
            let kx = rest_stiffness(&self.robot, q, &self.k_joint)?;
            let (kx_secant_n_per_m, even_order) = match self.secant_fit(q)? {
                Some((kx_secant, even)) => (Some(rows(&kx_secant)), even),
                None => (None, Vec::new()),
            };
            postures.push(PostureTruth {
                index: i as i32,
                q_rad: q.iter().copied().collect(),
                kx_n_per_m: rows(&kx),
                task: self.robot.task().name(),
                kx_secant_n_per_m,
                even_order,
            });
        }
        let c = &self.config;
        let p = &c.protocol;
        let protocol = ProtocolTruth {
            preset: if p.loads.is_empty() {
                p.preset.name().to_string()
            } else {
                "explicit".to_string()
            },
            loads: self
                .loads
                .iter()
                .map(|l| LoadTruth {
                    label: l.label.clone(),
                    force_n: l.force_n,
                })
                .collect(),
            ramp_s: p.ramp_s,
            hold_s: p.hold_s,
            zero_s: p.zero_s,
            move_s: p.move_s,
            physics: "exact static equilibrium K(q - q_cmd) = J(q)^T F at every sample; with joint \
                      friction or backlash each joint's deflection q - q_cmd follows it through a play \
                      operator"
                .to_string(),
        };
        let noise = NoiseTruth {
            sensors: c.sensors.clone(),
            clock: c.clock.clone(),
            rates: c.rates.clone(),
            seed: c.seed,
        };
        let joints = JointTruth {
            friction_nm: c.joint_friction_nm.clone(),
            backlash_rad: c.joint_backlash_rad.clone(),
            play_radius_rad: self
                .play
                .as_ref()
                .map(|p| p.radius_rad.iter().copied().collect())
                .unwrap_or_default(),
        };
        Ok(GroundTruth {
            joint_stiffness_nm_per_rad: self.k_joint.iter().copied().collect(),
            postures,
            protocol: Some(protocol),
            noise: Some(noise),
            joints: Some(joints),
        })
    }

    /// What a fit of noise-free, frictionless data with this load set finds at the commanded posture
    /// `q`: [`LoadDesign`] fitted to the exact equilibrium displacements (loaded TCP pose relative to
    /// the unloaded one, task coordinates), as the stiffness C⁻¹ and the even-order terms; `None` when
    /// the load set does not determine C (e.g. a rotation axis is never loaded).
    pub fn secant_fit(
        &self,
        q: &DVector<f64>,
    ) -> Result<Option<(nalgebra::DMatrix<f64>, Vec<EvenOrderTruth>)>> {
        let forces: Vec<DVector<f64>> = self
            .loads
            .iter()
            .map(|l| task_force(&self.robot, l.force_n))
            .collect();
        let unloaded = self.robot.kinematics(q)?.base_from_tcp;
        let mut displacements = Vec::with_capacity(self.loads.len());
        for load in &self.loads {
            let loaded = self.robot.kinematics(&self.loaded_posture(q, load.force_n)?)?;
            // task_error_to is unloaded − loaded, rotations as the base-frame rotation vector.
            displacements.push(-loaded.task_error_to(&unloaded));
        }
        let design = LoadDesign::new(&forces);
        let Some(theta) = design.fit(&forces, &displacements) else {
            return Ok(None);
        };
        let kx = invert_spd(&design.compliance(&theta), "secant compliance")?;
        let even = design
            .even_order(&theta)
            .into_iter()
            .map(|(axis, load_n, e)| EvenOrderTruth {
                axis,
                load_n,
                displacement_m: e.iter().copied().collect(),
            })
            .collect();
        Ok(Some((kx, even)))
    }

    fn phase_at(&self, t_ns: u64) -> Option<&Phase> {
        let i = self.phases.partition_point(|p| p.end_ns <= t_ns);
        self.phases.get(i)
    }

    /// Commanded posture and applied TCP force (N, base frame) at true time `t_ns`.
    pub fn state_at(&self, t_ns: u64) -> Option<(DVector<f64>, [f64; 3])> {
        let phase = self.phase_at(t_ns)?;
        let frac = (t_ns - phase.start_ns) as f64 / (phase.end_ns - phase.start_ns).max(1) as f64;
        Some(self.state_in(phase, frac))
    }

    /// Commanded posture and applied force at fraction `frac` of `phase`.
    fn state_in(&self, phase: &Phase, frac: f64) -> (DVector<f64>, [f64; 3]) {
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
        (q, force)
    }

    /// The link-side posture at true time `t_ns` for the commanded posture and force there: the
    /// frictionless equilibrium, then each joint's deflection through its play.
    pub fn link_posture_at(
        &self,
        t_ns: u64,
        q_cmd: &DVector<f64>,
        force_n: [f64; 3],
    ) -> Result<DVector<f64>> {
        let q_star = self.loaded_posture(q_cmd, force_n)?;
        Ok(match &self.play {
            None => q_star,
            Some(play) => q_cmd + play.deflection_at(t_ns, &(q_star - q_cmd)),
        })
    }

    /// The play radius ρ = τ_c/k + b/2 per joint (rad); zeros without friction and backlash.
    pub fn play_radius_rad(&self) -> DVector<f64> {
        self.play
            .as_ref()
            .map_or_else(|| DVector::zeros(self.robot.dof()), |p| p.radius_rad.clone())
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
            noise: match role {
                StreamRole::JointState => Ar1::new(0.0, 0.0),
                StreamRole::Wrench => Ar1::new(c.sensors.force_noise_n, c.sensors.force_noise_ar1),
                StreamRole::TcpPose => Ar1::new(c.sensors.tracker_noise_m, c.sensors.tracker_noise_ar1),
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
    preset_loads(robot, ProtocolPreset::Symmetric, force_n)
}

/// The loads of `preset` with magnitude `force_n` along each task position axis, axis by axis.
pub fn preset_loads(robot: &Robot, preset: ProtocolPreset, force_n: f64) -> Vec<Load> {
    let mut loads = Vec::new();
    for axis in robot.task().axes() {
        let i = match axis {
            TaskAxis::X => 0,
            TaskAxis::Y => 1,
            TaskAxis::Z => 2,
            _ => continue,
        };
        for &multiple in preset.multiples(i) {
            let mut f = [0.0; 3];
            f[i] = multiple * force_n;
            loads.push(Load {
                label: format!("{}{}", axis.name(), if multiple > 0.0 { "+" } else { "-" }),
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
///
/// The postures sit evenly in arc length over the acceptable (well-conditioned, within limits) points
/// of the traced curve, taken together when they form several disjoint stretches, half a spacing in
/// from the ends of that set so that none sits on the conditioning limit. Every two of them are at
/// least `min_separation_rad` apart in joint space, or planning fails with
/// [`DatasetsError::PosturesTooClose`].
pub fn choose_postures(
    robot: &Robot,
    q0: &DVector<f64>,
    count: usize,
    max_condition: f64,
    min_separation_rad: f64,
) -> Result<PosturePlan> {
    let curve = self_motion_curve(robot, q0)?;
    let condition = |q: &DVector<f64>| -> f64 {
        robot
            .kinematics(q)
            .ok()
            .and_then(|s| pinv(&s.jacobian(), &PinvOptions::default()).ok())
            .map_or(f64::INFINITY, |p| p.condition())
    };
    let good: Vec<bool> = curve
        .iter()
        .map(|q| condition(q) <= max_condition && robot.within_limits(q))
        .collect();
    let found = good.iter().filter(|&&g| g).count();
    if found < count {
        return Err(DatasetsError::TooFewPostures {
            wanted: count,
            found,
            limit: max_condition,
        });
    }
    let picks = spread_picks(&curve, &good, count);
    let postures: Vec<DVector<f64>> = picks.iter().map(|&i| curve[i].clone()).collect();
    let separation_rad = smallest_separation(&postures);
    if separation_rad < min_separation_rad {
        return Err(DatasetsError::PosturesTooClose {
            wanted: count,
            separation_rad,
            minimum_rad: min_separation_rad,
            acceptable_arc_rad: acceptable_runs(&curve, &good).iter().map(|r| r.2).sum(),
        });
    }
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

/// The smallest joint-space distance between two of `postures` (∞ for fewer than two).
pub fn smallest_separation(postures: &[DVector<f64>]) -> f64 {
    let mut smallest = f64::INFINITY;
    for (i, a) in postures.iter().enumerate() {
        for b in &postures[..i] {
            smallest = smallest.min((a - b).norm());
        }
    }
    smallest
}

/// Cumulative joint-space arc length along `curve` (rad), 0 at its first point.
fn arc_lengths(curve: &[DVector<f64>]) -> Vec<f64> {
    let mut s = Vec::with_capacity(curve.len());
    let mut total = 0.0;
    for (i, q) in curve.iter().enumerate() {
        if i > 0 {
            total += (q - &curve[i - 1]).norm();
        }
        s.push(total);
    }
    s
}

/// The maximal stretches of consecutive acceptable points: (first index, last index, arc length rad).
fn acceptable_runs(curve: &[DVector<f64>], good: &[bool]) -> Vec<(usize, usize, f64)> {
    let s = arc_lengths(curve);
    let mut runs = Vec::new();
    let mut start = None;
    for i in 0..=good.len() {
        match (start, good.get(i).copied().unwrap_or(false)) {
            (None, true) => start = Some(i),
            (Some(first), false) => {
                runs.push((first, i - 1, s[i - 1] - s[first]));
                start = None;
            }
            _ => {}
        }
    }
    runs
}

/// Indices of `count` points evenly spread in arc length over the acceptable stretches, in curve order.
fn spread_picks(curve: &[DVector<f64>], good: &[bool], count: usize) -> Vec<usize> {
    let s = arc_lengths(curve);
    let runs = acceptable_runs(curve, good);
    let total: f64 = runs.iter().map(|r| r.2).sum();
    let good_indices: Vec<usize> = (0..good.len()).filter(|&i| good[i]).collect();
    if total <= 0.0 {
        // Isolated acceptable points only: spread by count instead.
        return (0..count)
            .map(|k| good_indices[(2 * k + 1) * good_indices.len() / (2 * count)])
            .collect();
    }
    (0..count)
        .map(|k| {
            // Position along the acceptable stretches laid end to end.
            let mut u = (k as f64 + 0.5) * total / count as f64;
            for (r, &(first, last, length)) in runs.iter().enumerate() {
                if u <= length || r + 1 == runs.len() {
                    let target = s[first] + u.min(length);
                    return (first..=last)
                        .min_by(|&a, &b| (s[a] - target).abs().total_cmp(&(s[b] - target).abs()))
                        .unwrap_or(first);
                }
                u -= length;
            }
            good_indices[0]
        })
        .collect()
}

/// A one-dimensional self-motion curve through `q0`, ordered along it, dense enough to pick postures
/// from and to move along between them.
fn self_motion_curve(robot: &Robot, q0: &DVector<f64>) -> Result<Vec<DVector<f64>>> {
    let opts = SelfMotionOptions {
        max_points: 700,
        ..SelfMotionOptions::default()
    };
    let curve = continue_self_motion(robot, q0, &opts)?;
    let points: Vec<DVector<f64>> = curve.points.into_iter().map(|p| DVector::from_vec(p.q)).collect();
    Ok(one_period(robot, points, opts.step_rad))
}

/// The curve up to where it first comes back to its first point: a closed self-motion traced from
/// both ends (or round more than once) covers part of its loop twice, and postures spread over the
/// repeat would come in near-identical pairs. The tracer's own closure test misses a loop whose
/// points come back more than ¾ of a step from the start, so this looks within two steps.
fn one_period(robot: &Robot, curve: Vec<DVector<f64>>, step_rad: f64) -> Vec<DVector<f64>> {
    let Some(first) = curve.first() else {
        return curve;
    };
    let distance = |q: &DVector<f64>| {
        robot
            .joints()
            .iter()
            .zip(q.iter().zip(first.iter()))
            .map(|(joint, (a, b))| {
                let d = a - b;
                let d = if joint.kind == nullstiff_model::JointKind::Revolute {
                    (d + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
                } else {
                    d
                };
                d * d
            })
            .sum::<f64>()
            .sqrt()
    };
    let Some(left) = curve.iter().position(|q| distance(q) > 10.0 * step_rad) else {
        return curve;
    };
    let near = |i: &usize| distance(&curve[*i]) < 2.0 * step_rad;
    let Some(arrival) = (left..curve.len()).find(near) else {
        return curve;
    };
    // Where the curve is nearest its start on its first way back.
    let end = (arrival..curve.len())
        .take_while(near)
        .min_by(|&a, &b| distance(&curve[a]).total_cmp(&distance(&curve[b])))
        .unwrap_or(arrival);
    curve.into_iter().take(end).collect()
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
    /// The stream's three-axis measurement noise (force or tracker position).
    noise: Ar1,
}

/// Three-axis Gaussian AR(1) noise x_k = φ x_{k−1} + w_k with stationary sd `sd`; its first value is
/// drawn from the stationary distribution, so the stream has no start-up transient.
#[derive(Debug, Clone)]
struct Ar1 {
    sd: f64,
    phi: f64,
    state: Option<[f64; 3]>,
}

impl Ar1 {
    fn new(sd: f64, phi: f64) -> Self {
        Self { sd, phi, state: None }
    }

    /// The next value. White noise (φ = 0) draws exactly as independent N(0, sd²) per axis; no noise
    /// draws nothing.
    fn next(&mut self, rng: &mut ChaCha8Rng) -> [f64; 3] {
        // No draw for a zero (or NaN) sd, as the white-noise draws before AR(1) did.
        if self.sd.is_nan() || self.sd <= 0.0 {
            return [0.0; 3];
        }
        let (previous, innovation_sd) = match self.state {
            Some(x) => (x, self.sd * (1.0 - self.phi * self.phi).sqrt()),
            None => ([0.0; 3], self.sd),
        };
        let normal = Normal::new(0.0, innovation_sd).ok();
        let mut draw = || normal.map_or(0.0, |d| d.sample(rng));
        let x = [
            self.phi * previous[0] + draw(),
            self.phi * previous[1] + draw(),
            self.phi * previous[2] + draw(),
        ];
        self.state = Some(x);
        x
    }

    /// Advances over a sample lost in transport: the sensor still measured it, so a correlated
    /// stream moves on; a white one has nothing to carry and draws nothing, as before AR(1) existed.
    fn skip(&mut self, rng: &mut ChaCha8Rng) {
        if self.phi != 0.0 {
            self.next(rng);
        }
    }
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
                gen_.noise.skip(&mut gen_.rng);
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
                    let q_link = trial.link_posture_at(t, &q_cmd, force)?;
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
                    let f = Vector3::from(force) + self.force_drift * ts;
                    let n = gen_.noise.next(&mut gen_.rng);
                    let measured = [f.x + n[0], f.y + n[1], f.z + n[2]];
                    let st = c.sensors.torque_noise_nm;
                    let torque = [
                        normal(&mut gen_.rng, st),
                        normal(&mut gen_.rng, st),
                        normal(&mut gen_.rng, st),
                    ];
                    Sample::Wrench(WrenchSample::new(stamp, sequence, BASE_FRAME, measured, torque)?)
                }
                StreamRole::TcpPose => {
                    let q_link = trial.link_posture_at(t, &q_cmd, force)?;
                    let pose = trial.robot.kinematics(&q_link)?.base_from_tcp;
                    let p = pose.translation.vector + self.tracker_drift * ts;
                    let n = gen_.noise.next(&mut gen_.rng);
                    let position = [p.x + n[0], p.y + n[1], p.z + n[2]];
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
        let min_separation = TrialConfig::default().min_posture_separation_rad;
        let (postures, moves) = choose_postures(robot, &q0, count, max_condition, min_separation).unwrap();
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
                assert!(
                    (q - other).norm() >= min_separation,
                    "posture {i} is {} rad from another",
                    (q - other).norm()
                );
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
            choose_postures(&square, &DVector::from_vec(vec![0.3, 1.0]), 2, 25.0, 0.2),
            Err(DatasetsError::Model(
                nullstiff_model::ModelError::NoRedundancy { .. }
            ))
        ));
    }

    #[test]
    fn the_default_postures_are_pairwise_separated_by_the_minimum() {
        for (_, robot, count, _) in crate::write::SAMPLES {
            for count in [count, TrialConfig::default().postures] {
                let trial = Trial::plan(
                    Robot::preset(robot).unwrap(),
                    TrialConfig {
                        postures: count,
                        ..TrialConfig::default().ideal()
                    },
                )
                .unwrap();
                let separation = smallest_separation(trial.postures());
                let coordinates: Vec<String> = trial
                    .postures()
                    .iter()
                    .map(|q| {
                        let c = nullstiff_model::self_motion_coordinate(trial.robot(), q).unwrap();
                        c.map_or("-".into(), |c| format!("{c:.2}"))
                    })
                    .collect();
                eprintln!(
                    "{robot} × {count}: smallest separation {separation:.3} rad, self-motion coordinates {}",
                    coordinates.join(", ")
                );
                assert!(
                    separation >= TrialConfig::default().min_posture_separation_rad,
                    "{robot} × {count}: {separation}"
                );
            }
        }
    }

    #[test]
    fn the_16_postures_of_the_benchmark_trial_fit_on_the_7dof_manifold() {
        let trial = Trial::plan(
            robot("sia10f"),
            TrialConfig {
                postures: 16,
                ..TrialConfig::default().ideal()
            },
        )
        .unwrap();
        let separation = smallest_separation(trial.postures());
        assert!(separation >= 0.2, "{separation}");
    }

    #[test]
    fn a_loop_traced_from_both_ends_is_cut_to_one_period() {
        // The planar 3R's self-motion is a closed loop that the tracer goes round more than once.
        let r = robot("sia10f-planar");
        let q0 = default_q0(&r);
        let raw = continue_self_motion(
            &r,
            &q0,
            &SelfMotionOptions {
                max_points: 700,
                ..SelfMotionOptions::default()
            },
        )
        .unwrap()
        .points;
        let curve = self_motion_curve(&r, &q0).unwrap();
        assert!(curve.len() < raw.len(), "{} of {}", curve.len(), raw.len());
        // No point comes back to another, except the ends, which meet.
        let n = curve.len();
        for (i, a) in curve.iter().enumerate() {
            for (j, b) in curve.iter().enumerate().skip(i + 20) {
                if n - (j - i) >= 20 {
                    assert!((a - b).norm() > 0.02, "point {j} comes back to {i} of {n}");
                }
            }
        }
        // The loop closes: its last point is within two steps of its first.
        assert!((&curve[0] - curve.last().unwrap()).norm() < 0.03);
    }

    #[test]
    fn postures_that_cannot_be_held_apart_are_refused_with_the_numbers() {
        let r = robot("sia10f-planar");
        let e = choose_postures(&r, &default_q0(&r), 40, 25.0, 0.5).unwrap_err();
        match &e {
            DatasetsError::PosturesTooClose {
                wanted,
                separation_rad,
                minimum_rad,
                acceptable_arc_rad,
            } => {
                assert_eq!((*wanted, *minimum_rad), (40, 0.5));
                assert!(*separation_rad < 0.5 && *acceptable_arc_rad > 0.0);
            }
            other => panic!("{other}"),
        }
        assert!(e.to_string().contains("min_posture_separation_rad"), "{e}");
    }

    #[test]
    fn presets_build_one_sided_symmetric_and_asymmetric_load_sets() {
        let loads = |task: &str, preset| -> Vec<(String, [f64; 3])> {
            let r = robot("sia10f-planar").with_task(nullstiff_model::TaskSpace::parse(task).unwrap());
            preset_loads(&r, preset, 40.0)
                .into_iter()
                .map(|l| (l.label, l.force_n))
                .collect()
        };
        let l = |label: &str, f: [f64; 3]| (label.to_string(), f);
        assert_eq!(
            loads("xy", ProtocolPreset::Paper),
            vec![l("x+", [40.0, 0.0, 0.0]), l("y+", [0.0, 40.0, 0.0])]
        );
        assert_eq!(
            loads("xy", ProtocolPreset::Asymmetric),
            vec![
                l("x+", [40.0, 0.0, 0.0]),
                l("x-", [-20.0, 0.0, 0.0]),
                l("y+", [0.0, 40.0, 0.0]),
                l("y-", [0.0, -30.0, 0.0]),
            ]
        );
        assert_eq!(loads("xyz", ProtocolPreset::Paper)[2], l("z+", [0.0, 0.0, 40.0]));
        assert_eq!(
            loads("xyz", ProtocolPreset::Asymmetric)[4..],
            [l("z+", [0.0, 0.0, 40.0]), l("z-", [0.0, 0.0, -20.0])]
        );
        assert_eq!(loads("xyz", ProtocolPreset::Symmetric).len(), 6);
        // The preset is what the plan uses unless loads are listed.
        let mut config = TrialConfig {
            explicit_postures: Some(vec![vec![0.3, 1.2, -0.9]]),
            ..TrialConfig::default().ideal()
        };
        config.protocol.preset = ProtocolPreset::Paper;
        let trial = Trial::plan(robot("sia10f-planar"), config.clone()).unwrap();
        assert_eq!(trial.loads().len(), 2);
        config.protocol.loads = vec![Load {
            label: "diag".into(),
            force_n: [10.0, 10.0, 0.0],
        }];
        let trial = Trial::plan(robot("sia10f-planar"), config).unwrap();
        assert_eq!(trial.loads().len(), 1);
        assert_eq!(trial.ground_truth().unwrap().protocol.unwrap().preset, "explicit");
    }

    #[test]
    fn long_holds_and_ramps_make_the_schedule() {
        let mut config = TrialConfig {
            explicit_postures: Some(vec![vec![0.3, 1.2, -0.9]]),
            ..TrialConfig::default().ideal()
        };
        config.protocol.preset = ProtocolPreset::Paper;
        config.protocol.hold_s = 20.0;
        config.protocol.ramp_s = 5.0;
        let trial = Trial::plan(robot("sia10f-planar"), config).unwrap();
        // zero 1, then per load ramp 5 + hold 20 + ramp 5 + zero 1.
        assert_eq!(trial.duration_ns(), seconds_ns(1.0 + 2.0 * 31.0));
        assert_eq!(trial.state_at(seconds_ns(3.5)).unwrap().1, [20.0, 0.0, 0.0]);
        assert_eq!(trial.state_at(seconds_ns(25.9)).unwrap().1, [40.0, 0.0, 0.0]);
        assert_eq!(
            trial.state_at(seconds_ns(32.0 + 15.0)).unwrap().1,
            [0.0, 40.0, 0.0]
        );
    }

    /// Lag-1 autocorrelation and standard deviation of a series.
    fn lag1_and_sd(v: &[f64]) -> (f64, f64) {
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
        let cov = v.windows(2).map(|w| (w[0] - mean) * (w[1] - mean)).sum::<f64>() / n;
        (cov / var, var.sqrt())
    }

    #[test]
    fn ar1_noise_has_the_configured_correlation_and_stationary_spread() {
        let sensors = Sensors {
            force_noise_n: 0.1,
            force_noise_ar1: 0.95,
            tracker_noise_m: 1e-5,
            tracker_noise_ar1: 0.8,
            ..Sensors::ideal()
        };
        let mut config = TrialConfig {
            explicit_postures: Some(vec![vec![0.4, 1.1]]),
            sensors,
            ..TrialConfig::default().ideal()
        };
        config.protocol.loads = vec![Load {
            label: "none".into(),
            force_n: [0.0; 3],
        }];
        config.protocol.hold_s = 80.0;
        let trial = Trial::plan(robot("mrr-r1"), config).unwrap();
        let all = samples(&trial);
        let tcp = trial
            .robot()
            .kinematics(&DVector::from_vec(vec![0.4, 1.1]))
            .unwrap()
            .tcp_position_m();
        for axis in 0..3 {
            let force: Vec<f64> = all
                .iter()
                .filter_map(|(_, s)| {
                    if let Sample::Wrench(w) = s {
                        Some(w.force_n[axis])
                    } else {
                        None
                    }
                })
                .collect();
            let (rho, sd) = lag1_and_sd(&force);
            assert!(force.len() > 80_000);
            assert!((rho - 0.95).abs() < 0.01, "force axis {axis}: lag-1 {rho}");
            assert!((sd / 0.1 - 1.0).abs() < 0.1, "force axis {axis}: sd {sd}");
            let tracker: Vec<f64> = all
                .iter()
                .filter_map(|(_, s)| {
                    if let Sample::TcpPose(p) = s {
                        Some(p.position_m[axis] - tcp[axis])
                    } else {
                        None
                    }
                })
                .collect();
            let (rho, sd) = lag1_and_sd(&tracker);
            assert!((rho - 0.8).abs() < 0.03, "tracker axis {axis}: lag-1 {rho}");
            assert!((sd / 1e-5 - 1.0).abs() < 0.1, "tracker axis {axis}: sd {sd}");
        }
        let truth = trial.ground_truth().unwrap().noise.unwrap();
        assert_eq!(
            (truth.sensors.force_noise_ar1, truth.sensors.tracker_noise_ar1),
            (0.95, 0.8)
        );
        // The stream starts stationary: the first samples spread as widely as the rest.
        let mut first = Vec::new();
        for seed in 0..400 {
            let mut c = trial.config().clone();
            c.seed = seed;
            c.protocol.hold_s = 0.1;
            let t = Trial::plan(robot("mrr-r1"), c).unwrap();
            let w = t
                .samples()
                .find_map(|s| match s.unwrap().1 {
                    Sample::Wrench(w) => Some(w.force_n[0]),
                    _ => None,
                })
                .unwrap();
            first.push(w);
        }
        let (_, sd_first) = lag1_and_sd(&first);
        assert!((sd_first / 0.1 - 1.0).abs() < 0.15, "first-sample sd {sd_first}");
    }

    /// sia10f-planar at one posture, ideal sensors, x+ then y+ loads, with `friction_nm` per joint.
    fn friction_trial(friction_nm: Vec<f64>, backlash_rad: Vec<f64>) -> Trial {
        let mut config = TrialConfig {
            explicit_postures: Some(vec![vec![0.3, 1.2, -0.9]]),
            joint_friction_nm: friction_nm,
            joint_backlash_rad: backlash_rad,
            ..TrialConfig::default().ideal()
        };
        config.protocol.preset = ProtocolPreset::Paper;
        Trial::plan(robot("sia10f-planar"), config).unwrap()
    }

    /// Mean tracked TCP position over [from_s, to_s) of trial time.
    fn tracked(all: &[(u64, Sample)], start_ns: u64, from_s: f64, to_s: f64) -> Vector3<f64> {
        let sel: Vec<Vector3<f64>> = all
            .iter()
            .filter_map(|(_, s)| match s {
                Sample::TcpPose(p) => {
                    let t = (p.stamp_ns - start_ns) as f64 * 1e-9;
                    (t >= from_s && t < to_s).then(|| Vector3::from(p.position_m))
                }
                _ => None,
            })
            .collect();
        assert!(!sel.is_empty());
        sel.iter().sum::<Vector3<f64>>() / sel.len() as f64
    }

    #[test]
    fn friction_lags_the_hold_by_the_play_and_leaves_a_set_after_the_load() {
        let friction_nm = vec![4.0, 2.5, 1.0];
        let trial = friction_trial(friction_nm.clone(), vec![]);
        let free = friction_trial(vec![], vec![]);
        let k = trial.k_joint.clone();
        let r = DVector::from_vec(friction_nm.clone()).component_div(&k);
        assert_eq!(trial.play_radius_rad(), r);
        let q = trial.postures()[0].clone();
        let state = trial.robot().kinematics(&q).unwrap();
        let j = state.jacobian();
        let start = trial.config().start_ns;
        let (with, without) = (samples(&trial), samples(&free));
        // Schedule: zero [0, 1), x+ ramp [1, 1.5), hold [1.5, 3.5), ramp down, zero [4, 5), y+ ...
        let zero_before = tracked(&with, start, 0.2, 1.0);
        approx::assert_relative_eq!(zero_before, state.tcp_position_m(), epsilon = 1e-12);
        let f = task_force(trial.robot(), [40.0, 0.0, 0.0]);
        // Every joint deflects by more than its play here, so each lags by exactly ρ behind δ*.
        let delta_star = trial.loaded_posture(&q, [40.0, 0.0, 0.0]).unwrap() - &q;
        assert!(
            delta_star.iter().zip(r.iter()).all(|(d, r)| d.abs() > 2.0 * r),
            "{delta_star}"
        );
        let lag = -delta_star.map(f64::signum).component_mul(&r);
        let hold_lag = tracked(&with, start, 1.7, 3.5) - tracked(&without, start, 1.7, 3.5);
        let predicted_lag = &j * &lag;
        // The set after unloading: each joint stays at δ* − ρ until the spring pulls it back to ρ.
        let set = delta_star.zip_map(&r, |d, r| d.signum() * (d.abs() - r).min(r));
        let residual = tracked(&with, start, 4.2, 5.0) - zero_before;
        let predicted_set = &j * &set;
        eprintln!(
            "hold lag {:.2} µm (predicted {:.2}), set {:.2} µm (predicted {:.2}); elastic {:.1} µm",
            hold_lag.norm() * 1e6,
            predicted_lag.norm() * 1e6,
            residual.norm() * 1e6,
            predicted_set.norm() * 1e6,
            (series(&j, &k) * &f).norm() * 1e6,
        );
        for axis in 0..2 {
            // Linearisation of the kinematics about q: second order in the µrad deflections.
            assert!((hold_lag[axis] - predicted_lag[axis]).abs() < 0.02 * predicted_lag.norm());
            assert!((residual[axis] - predicted_set[axis]).abs() < 0.02 * predicted_set.norm());
        }
        assert!(
            predicted_set.norm() > 1e-6,
            "the set is {} m",
            predicted_set.norm()
        );
        assert!(hold_lag.z.abs() < 1e-12);
        // The link encoders see the same play as the tracker: their forward kinematics is the pose.
        let mut checked = 0;
        let poses: std::collections::BTreeMap<u64, Vector3<f64>> = with
            .iter()
            .filter_map(|(_, s)| match s {
                Sample::TcpPose(p) => Some((p.stamp_ns, Vector3::from(p.position_m))),
                _ => None,
            })
            .collect();
        for (_, s) in &with {
            if let Sample::JointState(js) = s
                && let Some(p) = poses.get(&js.stamp_ns)
            {
                let q_link = DVector::from_iterator(3, js.position_rad.iter().take(3).copied());
                let tcp = trial.robot().kinematics(&q_link).unwrap().tcp_position_m();
                assert!((tcp - p).norm() < 1e-12);
                checked += 1;
            }
        }
        assert!(checked > 1000);
        let truth = trial.ground_truth().unwrap().joints.unwrap();
        assert_eq!(truth.friction_nm, friction_nm);
        assert_eq!(truth.play_radius_rad, r.iter().copied().collect::<Vec<_>>());
    }

    fn matrix(rows: &[Vec<f64>]) -> nalgebra::DMatrix<f64> {
        nalgebra::DMatrix::from_fn(rows.len(), rows.len(), |r, c| rows[r][c])
    }

    fn series(j: &nalgebra::DMatrix<f64>, k: &DVector<f64>) -> nalgebra::DMatrix<f64> {
        nullstiff_model::series_compliance(j, k).unwrap()
    }

    #[test]
    fn backlash_is_a_play_of_half_its_width_and_resets_at_a_new_posture() {
        let b = vec![2e-4, 1e-4, 0.0];
        let trial = friction_trial(vec![], b.clone());
        assert_eq!(trial.play_radius_rad().as_slice(), &[1e-4, 5e-5, 0.0]);
        let both = friction_trial(vec![8.0, 0.0, 0.0], b);
        assert!((both.play_radius_rad()[0] - (8.0 / 40000.0 + 1e-4)).abs() < 1e-15);
        // Two postures: after the move the play starts from zero, so the new zero plateau is exactly
        // the unloaded posture.
        let mut config = TrialConfig {
            explicit_postures: Some(vec![vec![0.3, 1.2, -0.9], vec![0.35, 1.1, -0.8]]),
            joint_friction_nm: vec![8.0, 5.0, 2.0],
            ..TrialConfig::default().ideal()
        };
        config.protocol.preset = ProtocolPreset::Paper;
        let trial = Trial::plan(robot("sia10f-planar"), config).unwrap();
        // Per posture: zero 1 + 2 × (0.5 + 2 + 0.5 + 1) = 9 s, then a 2 s move.
        let q1 = trial.postures()[1].clone();
        let end_of_first = seconds_ns(9.0 - 0.1);
        let (q_cmd, force) = trial.state_at(end_of_first).unwrap();
        assert_eq!(force, [0.0; 3]);
        let set = trial.link_posture_at(end_of_first, &q_cmd, force).unwrap() - &q_cmd;
        assert!(set.norm() > 1e-5, "the first posture keeps a set: {set}");
        let t = seconds_ns(11.5);
        let (q_cmd, force) = trial.state_at(t).unwrap();
        assert_eq!(q_cmd, q1);
        assert_eq!(trial.link_posture_at(t, &q_cmd, force).unwrap(), q1);
    }

    #[test]
    fn the_secant_truth_is_what_a_fit_of_exact_displacements_returns() {
        let mut config = TrialConfig {
            explicit_postures: Some(vec![vec![0.3, 1.2, -0.9]]),
            ..TrialConfig::default().ideal()
        };
        let mut kx = Vec::new();
        for preset in ProtocolPreset::ALL {
            config.protocol.preset = preset;
            let trial = Trial::plan(robot("sia10f-planar"), config.clone()).unwrap();
            let truth = trial.ground_truth().unwrap();
            let posture = &truth.postures[0];
            let tangent = matrix(&posture.kx_n_per_m);
            let secant = matrix(posture.kx_secant_n_per_m.as_ref().unwrap());
            let rel = (&secant - &tangent).norm() / tangent.norm();
            eprintln!("{}: secant vs tangent Kx {rel:.2e}", preset.name());
            kx.push((secant, rel, posture.even_order.len()));
        }
        // One-sided: the secant carries the loaded (CCT) part, of order F·∂J; both ways: that part
        // goes to the even-order terms, and C is the tangent to second order.
        let (paper, symmetric, asymmetric) = (&kx[0], &kx[1], &kx[2]);
        assert_eq!((paper.2, symmetric.2, asymmetric.2), (0, 2, 2));
        assert!(paper.1 > 1e-4, "{}", paper.1);
        assert!(symmetric.1 < 0.1 * paper.1, "{} vs {}", symmetric.1, paper.1);
        assert!(asymmetric.1 < 0.5 * paper.1, "{} vs {}", asymmetric.1, paper.1);
        // A task with an axis no load reaches has no secant truth.
        let r = robot("sia10f-planar").with_task(nullstiff_model::TaskSpace::parse("x,rz").unwrap());
        let mut c = config.clone();
        c.explicit_postures = Some(vec![vec![0.3, 1.2, -0.9]]);
        let trial = Trial::plan(r, c).unwrap();
        assert_eq!(trial.ground_truth().unwrap().postures[0].kx_secant_n_per_m, None);
    }
}
