//! Sensor noise and clocks: the per-stream generators with their AR(1) noise, and the merged,
//! log-time-ordered stream of a trial's samples.

use nalgebra::{DVector, Vector3};
use nullstiff_schemas::live::{
    JointStateSample, PositionSide, TcpPoseSample, TrialEventSample, WrenchSample,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Exp, Normal};

use super::{BASE_FRAME, Motion, Trial};
use crate::config::EncoderSide;
use crate::error::Result;

impl Trial {
    /// All samples of the trial, merged in receive (log-time) order.
    pub fn samples(&self) -> SampleStream<'_> {
        let drift = self.drift();
        let generators = self.generators();
        let mut events = self.events();
        events.reverse();
        SampleStream {
            trial: self,
            generators,
            heads: vec![None; 3],
            events,
            drift,
            started: false,
            motion: self.motion(),
        }
    }

    /// The joint state, wrench and tracker streams with their rates, clocks, seeds and noise.
    pub(crate) fn generators(&self) -> Vec<StreamGen> {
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
        vec![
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
        ]
    }

    /// The sensors' drifts, in directions drawn from the seed.
    pub(crate) fn drift(&self) -> Drift {
        let c = &self.config;
        let mut bias_rng = ChaCha8Rng::seed_from_u64(c.seed);
        bias_rng.set_stream(100);
        let force = random_direction(&mut bias_rng) * c.sensors.force_drift_n_per_s;
        let tracker = random_direction(&mut bias_rng) * c.sensors.tracker_drift_m_per_s;
        Drift {
            force_n_per_s: force,
            tracker_m_per_s: tracker,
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

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum StreamRole {
    JointState,
    Wrench,
    TcpPose,
}

#[derive(Debug, Clone)]
pub(crate) struct StreamGen {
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

impl StreamGen {
    /// The true time of the generator's next sample (ns).
    pub(crate) fn next_t_ns(&self) -> u64 {
        (self.index as f64 * self.period_ns).round() as u64
    }

    /// Takes the next sample's true time (ns) and sequence number.
    pub(crate) fn advance(&mut self) -> (u64, u64) {
        let t = self.next_t_ns();
        self.index += 1;
        self.sequence += 1;
        (t, self.sequence - 1)
    }
}

/// The sensors' slow drifts: a force offset and a tracker offset growing with time.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Drift {
    pub(crate) force_n_per_s: Vector3<f64>,
    pub(crate) tracker_m_per_s: Vector3<f64>,
}

impl StreamGen {
    /// What this stream's sensor measures at true time `t` (ns) under the commanded posture and
    /// force, with its noise; `link_posture` gives the arm's posture there, asked only by the streams
    /// that see it.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn measure(
        &mut self,
        trial: &Trial,
        t: u64,
        stamp: u64,
        sequence: u64,
        q_cmd: &DVector<f64>,
        force: [f64; 3],
        drift: &Drift,
        link_posture: impl FnOnce() -> Result<DVector<f64>>,
    ) -> Result<Sample> {
        let c = &trial.config;
        let ts = t as f64 * 1e-9;
        let normal = |rng: &mut ChaCha8Rng, sd: f64| {
            if sd > 0.0 {
                Normal::new(0.0, sd).map(|d| d.sample(rng)).unwrap_or(0.0)
            } else {
                0.0
            }
        };
        let sample = match self.role {
            StreamRole::JointState => {
                let q_link = link_posture()?;
                let measured = match c.sensors.encoder_side {
                    EncoderSide::Link => &q_link,
                    EncoderSide::Motor => q_cmd,
                };
                let res = c.sensors.encoder_resolution_rad;
                let position: Vec<f64> = measured
                    .iter()
                    .map(|&v| {
                        let v = v + normal(&mut self.rng, c.sensors.encoder_noise_rad);
                        if res > 0.0 { (v / res).round() * res } else { v }
                    })
                    .collect();
                let effort: Vec<f64> = trial
                    .k_joint
                    .component_mul(&(&q_link - q_cmd))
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
                let f = Vector3::from(force) + drift.force_n_per_s * ts;
                let n = self.noise.next(&mut self.rng);
                let measured = [f.x + n[0], f.y + n[1], f.z + n[2]];
                let st = c.sensors.torque_noise_nm;
                let torque = [
                    normal(&mut self.rng, st),
                    normal(&mut self.rng, st),
                    normal(&mut self.rng, st),
                ];
                Sample::Wrench(WrenchSample::new(stamp, sequence, BASE_FRAME, measured, torque)?)
            }
            StreamRole::TcpPose => {
                let q_link = link_posture()?;
                let pose = trial.robot.kinematics(&q_link)?.base_from_tcp;
                let p = pose.translation.vector + drift.tracker_m_per_s * ts;
                let n = self.noise.next(&mut self.rng);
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
        Ok(sample)
    }
}

/// The link posture at `t_ns`: simulated in a dynamic trial, the static one (through the play)
/// otherwise.
fn link_posture(
    trial: &Trial,
    motion: &mut Option<Motion<'_>>,
    t_ns: u64,
    q_cmd: &DVector<f64>,
    force_n: [f64; 3],
) -> Result<DVector<f64>> {
    match motion {
        Some(motion) => motion.posture_at(t_ns),
        None => trial.link_posture_at(t_ns, q_cmd, force_n),
    }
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
    drift: Drift,
    started: bool,
    /// The simulated arm of a dynamic trial.
    motion: Option<Motion<'a>>,
}

impl<'a> SampleStream<'a> {
    /// The simulated arm of a dynamic trial, as far as the stream has taken it.
    #[cfg(test)]
    pub(super) fn motion(&self) -> Option<&Motion<'a>> {
        self.motion.as_ref()
    }

    /// The next sample of generator `g`; then the simulated arm forgets what no generator can ask
    /// for any more (each asks for later times only).
    fn produce(&mut self, g: usize) -> Result<Option<(u64, Sample)>> {
        let next = self.generate(g);
        if let Some(motion) = &mut self.motion {
            let earliest = self
                .generators
                .iter()
                .filter(|g| g.role != StreamRole::Wrench)
                .map(StreamGen::next_t_ns)
                .min();
            if let Some(t) = earliest {
                motion.forget_before(t);
            }
        }
        next
    }

    fn generate(&mut self, g: usize) -> Result<Option<(u64, Sample)>> {
        let trial = self.trial;
        let c = &trial.config;
        let duration = trial.duration_ns();
        let gen_ = &mut self.generators[g];
        loop {
            if gen_.next_t_ns() >= duration {
                return Ok(None);
            }
            let (t, sequence) = gen_.advance();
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
            let drift = self.drift;
            let motion = &mut self.motion;
            let sample = gen_.measure(trial, t, stamp, sequence, &q_cmd, force, &drift, || {
                link_posture(trial, motion, t, &q_cmd, force)
            })?;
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

    use crate::config::{Clock, Load, Sensors, TrialConfig};
    use crate::trial::testing::{robot, samples};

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
}
