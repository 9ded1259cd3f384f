//! The dynamic mode (`[dynamics]`): the joints are position servos on the arm's rigid-body dynamics,
//! integrated in time as the sample stream asks for later times.
//!
//! Servo: τ = K (q_cmd − q) + D (q̇_cmd − q̇) + g(q_cmd), K the trial's joint stiffness.
//! Arm: M(q) q̈ + h(q, q̇) = τ + J(q)ᵀ F, with h = C(q, q̇) q̇ + g(q).
//! Step (linearly implicit in the stiff servo part, explicit in gravity, Coriolis and the load):
//! (M + dt D + dt² K) v⁺ = M v + dt [K (q_cmd − q) + D q̇_cmd + g(q_cmd) − h(q, v) + J(q)ᵀ F],
//! q⁺ = q + dt v⁺, with the command taken at the end of the step. At rest (v⁺ = v = 0) this is
//! K (q − q_cmd) + g(q) − g(q_cmd) = J(q)ᵀ F, the static equilibrium of the quasi-static mode, so
//! a settled sample equals the static truth whatever the step. The step is first order: it adds a
//! numerical damping of about ω·dt/2 to a mode of angular frequency ω (≤ π/20 ≈ 0.16 for the
//! fastest mode at the default step, far less for the slow modes that carry the TCP displacement).

use std::collections::VecDeque;

use nalgebra::{Cholesky, DMatrix, DVector, Dyn};
use nullstiff_model::Robot;

use super::{Trial, protocol::seconds_ns, task_force};
use crate::config::{DEFAULT_DAMPING_RATIO, TrialConfig};
use crate::error::{DatasetsError, Result};

/// Default integration steps per shortest servo period.
const STEPS_PER_PERIOD: f64 = 20.0;
/// The fewest steps per shortest servo period a configured step may give.
const MIN_STEPS_PER_PERIOD: f64 = 10.0;
/// The longest default step (s).
const MAX_DEFAULT_STEP_S: f64 = 1e-3;
/// How far the arm may move (rad, any joint) before the step's mass matrix is recomputed and
/// refactorised. M enters only as M (v⁺ − v)/dt, which vanishes at rest, so a stale M leaves the
/// equilibrium exact; in motion it errs by ∂M/∂q·Δq, a relative 1e-3 of the inertial forces, far
/// below the step's own first-order error. Computing M is two thirds of a step's cost.
const MASS_REFRESH_RAD: f64 = 1e-3;

/// The planned servo model of a dynamic trial.
#[derive(Debug, Clone)]
pub(super) struct Servo {
    /// Damping ratio ζ per joint as configured; empty when explicit damping was given.
    pub(super) damping_ratio: Vec<f64>,
    /// Servo damping D per posture, per joint (N·m·s/rad).
    pub(super) damping_nms_per_rad: Vec<DVector<f64>>,
    /// Integration step (ns).
    pub(super) step_ns: u64,
    /// The shortest period 2π/ω of the servo modes (generalised eigenvalues of K and M) over the
    /// postures (s).
    pub(super) shortest_period_s: f64,
}

impl Servo {
    /// Checks that `robot` can be simulated and sizes the damping and the step from its mass matrix
    /// at each posture.
    pub(super) fn plan(
        robot: &Robot,
        k_joint: &DVector<f64>,
        postures: &[DVector<f64>],
        config: &TrialConfig,
    ) -> Result<Option<Self>> {
        let Some(dynamics) = &config.dynamics else {
            return Ok(None);
        };
        if !robot.has_inertials() {
            return Err(DatasetsError::Config(format!(
                "[dynamics] needs the robot's link inertials for its mass matrix and gravity, and robot \
                 `{}` has none (its URDF has no <inertial> elements); use a robot with inertials such \
                 as the preset `iiwa14`, or drop [dynamics]",
                robot.name
            )));
        }
        if postures.is_empty() {
            return Err(DatasetsError::Config(
                "[dynamics] needs at least one posture".into(),
            ));
        }
        if postures.len() > 1 && config.protocol.move_s <= 0.0 {
            return Err(DatasetsError::Config(
                "[dynamics] moves the arm between postures along a trajectory, so protocol.move_s \
                 must be > 0"
                    .into(),
            ));
        }
        let n = robot.dof();
        let masses = postures
            .iter()
            .map(|q| robot.mass_matrix(q))
            .collect::<std::result::Result<Vec<_>, _>>()?;
        let (damping_ratio, damping_nms_per_rad) =
            match (&dynamics.damping_ratio, &dynamics.damping_nms_per_rad) {
                (_, Some(d)) => {
                    if d.len() != n {
                        return Err(DatasetsError::Config(format!(
                            "dynamics.damping_nms_per_rad has {} values, the robot has {n} joints",
                            d.len()
                        )));
                    }
                    (Vec::new(), vec![DVector::from_column_slice(d); postures.len()])
                }
                (ratio, None) => {
                    let ratio = match ratio.as_deref() {
                        None => vec![DEFAULT_DAMPING_RATIO; n],
                        Some([one]) => vec![*one; n],
                        Some(each) if each.len() == n => each.to_vec(),
                        Some(other) => {
                            return Err(DatasetsError::Config(format!(
                                "dynamics.damping_ratio has {} values, the robot has {n} joints; give \
                             one for all or one per joint",
                                other.len()
                            )));
                        }
                    };
                    let damping = masses
                        .iter()
                        .map(|m| DVector::from_fn(n, |i, _| 2.0 * ratio[i] * (k_joint[i] * m[(i, i)]).sqrt()))
                        .collect();
                    (ratio, damping)
                }
            };
        let mut shortest = (f64::INFINITY, 0);
        for (p, m) in masses.iter().enumerate() {
            let period = shortest_period_s(m, k_joint).ok_or_else(|| {
                DatasetsError::Config(format!(
                    "the mass matrix of robot `{}` is not positive definite at posture {p}",
                    robot.name
                ))
            })?;
            if period < shortest.0 {
                shortest = (period, p);
            }
        }
        let (period_s, posture) = shortest;
        let step_s = match dynamics.step_s {
            Some(step) => {
                let largest = period_s / MIN_STEPS_PER_PERIOD;
                if step > largest {
                    return Err(DatasetsError::Config(format!(
                        "dynamics.step_s = {step} s is not well below the shortest servo period, \
                         {period_s:.4} s at posture {posture}: the integration needs at least \
                         {MIN_STEPS_PER_PERIOD} steps per period, a step of at most {largest:.3e} s \
                         (leave step_s out for 1/{STEPS_PER_PERIOD} of the period)"
                    )));
                }
                step
            }
            None => (period_s / STEPS_PER_PERIOD).min(MAX_DEFAULT_STEP_S),
        };
        let step_ns = seconds_ns(step_s);
        if step_ns == 0 {
            return Err(DatasetsError::Config(format!(
                "dynamics.step_s = {step_s} s is shorter than 1 ns"
            )));
        }
        Ok(Some(Self {
            damping_ratio,
            damping_nms_per_rad,
            step_ns,
            shortest_period_s: period_s,
        }))
    }

    /// The integration step (s).
    pub(super) fn step_s(&self) -> f64 {
        self.step_ns as f64 * 1e-9
    }
}

/// 2π/ω_max of the servo modes: ω² the generalised eigenvalues of K v = ω² M v, the largest of
/// which is at least every k_i/M_ii (so the period is at most min 2π √(M_ii/k_i)).
fn shortest_period_s(mass: &DMatrix<f64>, k_joint: &DVector<f64>) -> Option<f64> {
    let inverse = mass.clone().cholesky()?.inverse();
    let root_k = DMatrix::from_diagonal(&k_joint.map(f64::sqrt));
    let largest = (&root_k * inverse * &root_k).symmetric_eigenvalues().max();
    (largest > 0.0).then(|| std::f64::consts::TAU / largest.sqrt())
}

/// One integration knot: the arm's state at a step boundary.
#[derive(Debug, Clone)]
struct Knot {
    q: DVector<f64>,
    v: DVector<f64>,
}

/// The step's left-hand side M + dt D + dt² K, factorised, and the mass matrix it was built from.
#[derive(Debug, Clone)]
struct StepMatrix {
    posture: usize,
    at_q: DVector<f64>,
    mass: DMatrix<f64>,
    factor: Cholesky<f64, Dyn>,
}

/// The simulated arm of a dynamic trial, integrated lazily: [`Motion::posture_at`] steps on to the
/// time asked for and keeps a window of knots, [`Motion::forget_before`] drops those no one can ask
/// for any more, so a trial of any length needs a bounded memory.
///
/// Between knots the posture is interpolated linearly: the step moves q at the constant velocity v⁺
/// over each step (q⁺ = q + dt v⁺), so the straight line is the integrator's own path; its
/// departure from the smooth solution, dt²|q̈|/8, is below the step's own first-order error.
#[derive(Debug, Clone)]
pub struct Motion<'a> {
    trial: &'a Trial,
    servo: &'a Servo,
    /// Knots at times (first + i) × step, i = 0, 1, …
    knots: VecDeque<Knot>,
    /// Step index of the first knot.
    first: u64,
    matrix: Option<StepMatrix>,
    /// g(q_cmd) of the last command seen.
    gravity_at_command: Option<(DVector<f64>, DVector<f64>)>,
    /// The most knots held at once.
    peak: usize,
}

impl Trial {
    /// The simulated arm of a dynamic trial (`None` in the quasi-static mode), at rest at its first
    /// posture at time 0: every schedule starts on a zero plateau, whose equilibrium is the
    /// commanded posture itself.
    pub fn motion(&self) -> Option<Motion<'_>> {
        let servo = self.servo.as_ref()?;
        let n = self.robot.dof();
        let q = self.command_at(0).map_or_else(|| DVector::zeros(n), |c| c.q_rad);
        Some(Motion {
            trial: self,
            servo,
            knots: VecDeque::from([Knot {
                q,
                v: DVector::zeros(n),
            }]),
            first: 0,
            matrix: None,
            gravity_at_command: None,
            peak: 1,
        })
    }
}

impl Motion<'_> {
    /// The link-side posture at true time `t_ns` (rad), integrating on as far as needed. Times
    /// before [`Motion::forget_before`]'s are no longer known and are an error.
    pub fn posture_at(&mut self, t_ns: u64) -> Result<DVector<f64>> {
        let step = self.servo.step_ns;
        let start_ns = self.first * step;
        if t_ns < start_ns {
            return Err(DatasetsError::Config(format!(
                "the simulated arm was asked for t = {t_ns} ns after it forgot the times before \
                 {start_ns} ns"
            )));
        }
        let offset = ((t_ns - start_ns) / step) as usize;
        while self.knots.len() < offset + 2 {
            self.step()?;
        }
        let (a, b) = (&self.knots[offset], &self.knots[offset + 1]);
        let s = ((t_ns - start_ns) % step) as f64 / step as f64;
        Ok(if s == 0.0 {
            a.q.clone()
        } else {
            &a.q * (1.0 - s) + &b.q * s
        })
    }

    /// Drops the knots that only times before `t_ns` need.
    pub fn forget_before(&mut self, t_ns: u64) {
        let step = self.servo.step_ns;
        while self.knots.len() > 1 && (self.first + 1) * step <= t_ns {
            self.knots.pop_front();
            self.first += 1;
        }
    }

    /// The knots held now.
    pub fn knots(&self) -> usize {
        self.knots.len()
    }

    /// The most knots held at once so far.
    pub fn peak_knots(&self) -> usize {
        self.peak
    }

    /// One step from the last knot.
    fn step(&mut self) -> Result<()> {
        let trial = self.trial;
        let robot = &trial.robot;
        let k = &trial.k_joint;
        let step_index = self.first + self.knots.len() as u64;
        let Some(command) = trial.command_at(step_index * self.servo.step_ns) else {
            return Err(DatasetsError::Config("a dynamic trial without phases".into()));
        };
        let dt = self.servo.step_s();
        let d = &self.servo.damping_nms_per_rad[command.posture];
        let Some(last) = self.knots.back() else {
            return Err(DatasetsError::Config("the simulated arm has no state".into()));
        };
        let (q, v) = (&last.q, &last.v);
        let stale = match &self.matrix {
            Some(m) => m.posture != command.posture || (q - &m.at_q).amax() > MASS_REFRESH_RAD,
            None => true,
        };
        if stale {
            let mass = robot.mass_matrix(q)?;
            let lhs = &mass + DMatrix::from_diagonal(&(d * dt + k * (dt * dt)));
            let factor = lhs.cholesky().ok_or_else(|| {
                DatasetsError::Config(format!(
                    "the step matrix M + dt D + dt² K of robot `{}` is not positive definite",
                    robot.name
                ))
            })?;
            self.matrix = Some(StepMatrix {
                posture: command.posture,
                at_q: q.clone(),
                mass,
                factor,
            });
        }
        let gravity_known = matches!(&self.gravity_at_command, Some((at, _)) if *at == command.q_rad);
        if !gravity_known {
            let g = robot.gravity_torques(&command.q_rad)?;
            self.gravity_at_command = Some((command.q_rad.clone(), g));
        }
        let (Some(matrix), Some((_, g_cmd))) = (&self.matrix, &self.gravity_at_command) else {
            return Err(DatasetsError::Config("the servo step has no matrix".into()));
        };
        let mut torque =
            k.component_mul(&(&command.q_rad - q)) + d.component_mul(&command.qd_rad_per_s) + g_cmd
                - robot.nonlinear_effects(q, v)?;
        if command.force_n != [0.0; 3] {
            // Jᵀ F as the static equilibrium forms it: the task Jacobian and the task-space force.
            torque += robot.kinematics(q)?.jacobian().transpose() * task_force(robot, command.force_n);
        }
        let v_next = matrix.factor.solve(&(&matrix.mass * v + torque * dt));
        let q_next = q + &v_next * dt;
        self.knots.push_back(Knot { q: q_next, v: v_next });
        self.peak = self.peak.max(self.knots.len());
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::Vector3;

    use super::*;
    use crate::config::{Dynamics, Load, Sensors};
    use crate::trial::Sample;
    use crate::trial::testing::robot;

    const F_N: [f64; 3] = [30.0, 0.0, 0.0];

    /// The 7-DOF arm at one posture, ideal sensors, one load of [`F_N`] (zero 1 s, ramp 0.5 s, hold
    /// 2 s, ramp down, zero 1 s), the servo model `dynamics`, then `edit`.
    fn iiwa_trial(dynamics: Dynamics, edit: impl FnOnce(&mut TrialConfig)) -> Trial {
        let mut config = TrialConfig {
            postures: 1,
            dynamics: Some(dynamics),
            ..TrialConfig::default().ideal()
        };
        config.protocol.loads = vec![Load {
            label: "x+".into(),
            force_n: F_N,
        }];
        edit(&mut config);
        Trial::plan(robot("iiwa14"), config).unwrap()
    }

    fn tcp(trial: &Trial, q: &DVector<f64>) -> Vector3<f64> {
        trial.robot().kinematics(q).unwrap().tcp_position_m()
    }

    fn ns(s: f64) -> u64 {
        seconds_ns(s)
    }

    /// The slowest decay rate σ = −Re λ (1/s) of the servo modes linearised at the loaded posture
    /// `q`: ẍ = −M⁻¹ (K + ∂g/∂q − K_g) x − M⁻¹ D ẋ.
    fn slowest_decay_per_s(trial: &Trial, q: &DVector<f64>, force: &DVector<f64>) -> f64 {
        let robot = trial.robot();
        let n = robot.dof();
        let state = robot.kinematics(q).unwrap();
        let tangent = DMatrix::from_diagonal(&trial.k_joint) + robot.gravity_stiffness(q).unwrap()
            - nullstiff_model::geometric_stiffness(&state, force).unwrap();
        let m_inv = robot.mass_matrix(q).unwrap().try_inverse().unwrap();
        let d = DMatrix::from_diagonal(&trial.servo.as_ref().unwrap().damping_nms_per_rad[0]);
        let mut a = DMatrix::zeros(2 * n, 2 * n);
        a.view_mut((0, n), (n, n)).copy_from(&DMatrix::identity(n, n));
        a.view_mut((n, 0), (n, n)).copy_from(&(-&m_inv * tangent));
        a.view_mut((n, n), (n, n)).copy_from(&(-&m_inv * d));
        a.complex_eigenvalues()
            .iter()
            .map(|l| -l.re)
            .fold(f64::INFINITY, f64::min)
    }

    #[test]
    fn a_settled_hold_is_the_static_equilibrium_and_its_start_lags_it() {
        let trial = iiwa_trial(Dynamics::default(), |c| c.protocol.hold_s = 3.0);
        let q_cmd = trial.postures()[0].clone();
        let q_star = trial.loaded_posture(&q_cmd, F_N).unwrap();
        let (x0, x_star) = (tcp(&trial, &q_cmd), tcp(&trial, &q_star));
        let static_m = (x_star - x0).norm();
        let direction = (x_star - x0) / static_m;
        let mut motion = trial.motion().unwrap();
        // Schedule: zero [0, 1), ramp [1, 1.5), hold [1.5, 4.5), ramp down [4.5, 5), zero [5, 6).
        let along = |motion: &mut Motion, t_s: f64| {
            (tcp(&trial, &motion.posture_at(ns(t_s)).unwrap()) - x0).dot(&direction)
        };
        assert_eq!(
            motion.posture_at(ns(0.5)).unwrap(),
            q_cmd,
            "at rest before the load"
        );
        let lag_m = static_m - along(&mut motion, 1.5);
        // The decay towards the equilibrium, sampled every 5 ms over the hold.
        let errors: Vec<(f64, f64)> = (0..600)
            .map(|i| {
                let t_s = 1.5 + 0.005 * i as f64;
                let q = motion.posture_at(ns(t_s)).unwrap();
                (t_s, (tcp(&trial, &q) - x_star).norm())
            })
            .collect();
        let settled = (motion.posture_at(ns(4.49)).unwrap() - &q_star).amax();
        let sigma = slowest_decay_per_s(&trial, &q_star, &task_force(trial.robot(), F_N));
        // Envelope of the late decay (between 1e-8 and 1e-12 m, the slowest mode's): the log of the
        // largest error in each 50 ms window, fitted by a line.
        let mut windows = Vec::new();
        for chunk in errors.chunks(10) {
            let peak = chunk.iter().map(|e| e.1).fold(0.0, f64::max);
            if (1e-12..1e-8).contains(&peak) {
                windows.push((chunk[0].0, peak.ln()));
            }
        }
        assert!(windows.len() >= 4, "{windows:?}");
        let n = windows.len() as f64;
        let (mt, ml) = windows
            .iter()
            .fold((0.0, 0.0), |a, w| (a.0 + w.0 / n, a.1 + w.1 / n));
        let slope = windows.iter().map(|w| (w.0 - mt) * (w.1 - ml)).sum::<f64>()
            / windows.iter().map(|w| (w.0 - mt).powi(2)).sum::<f64>();
        eprintln!(
            "hold start lags by {:.2} µm of {:.1} µm ({:.2} %); settled to {settled:.1e} rad; \
             decay {:.1}/s against the slowest mode's {sigma:.1}/s",
            lag_m * 1e6,
            static_m * 1e6,
            100.0 * lag_m / static_m,
            -slope
        );
        assert!(settled < 1e-9, "{settled}");
        // Far above the tracker's noise per sample, and a few per cent of the displacement.
        assert!(lag_m > 2.0 * Sensors::default().tracker_noise_m, "{lag_m}");
        assert!((0.01..0.06).contains(&(lag_m / static_m)), "{}", lag_m / static_m);
        assert!((-slope / sigma - 1.0).abs() < 0.3, "decay {} vs {sigma}", -slope);
        // Twice the damping: the approach is slower (an overdamped mode) or faster, but not the same.
        let stiff = iiwa_trial(
            Dynamics {
                damping_ratio: Some(vec![1.0]),
                ..Dynamics::default()
            },
            |c| c.protocol.hold_s = 3.0,
        );
        let mut m2 = stiff.motion().unwrap();
        let lag2 = static_m - (tcp(&stiff, &m2.posture_at(ns(1.5)).unwrap()) - x0).dot(&direction);
        assert!(lag2 > 1.5 * lag_m, "ζ = 1 lags {lag2}, ζ = 0.5 {lag_m}");
    }

    /// Loop width at mid-force along the static displacement: unloading minus loading ramp, as a
    /// fraction of the hold's static displacement, and the set left at the end of the zero plateau
    /// after the load (rad).
    fn loop_and_set(ramp_s: f64, dynamics: Option<Dynamics>) -> (f64, f64) {
        let mut config = TrialConfig {
            postures: 1,
            dynamics,
            ..TrialConfig::default().ideal()
        };
        config.protocol.loads = vec![Load {
            label: "x+".into(),
            force_n: F_N,
        }];
        config.protocol.ramp_s = ramp_s;
        config.protocol.zero_s = 2.0;
        let trial = Trial::plan(robot("iiwa14"), config).unwrap();
        let q_cmd = trial.postures()[0].clone();
        let x0 = tcp(&trial, &q_cmd);
        let x_star = tcp(&trial, &trial.loaded_posture(&q_cmd, F_N).unwrap());
        let direction = (x_star - x0).normalize();
        let mut motion = trial.motion();
        let mut at = |t_s: f64| match &mut motion {
            Some(m) => m.posture_at(ns(t_s)).unwrap(),
            None => {
                let (q, f) = trial.state_at(ns(t_s)).unwrap();
                trial.link_posture_at(ns(t_s), &q, f).unwrap()
            }
        };
        // Zero [0, 2), ramp up, hold 2 s, ramp down, zero 2 s.
        let up = (tcp(&trial, &at(2.0 + 0.5 * ramp_s)) - x0).dot(&direction);
        let down_t = 2.0 + ramp_s + 2.0 + 0.5 * ramp_s;
        let down = (tcp(&trial, &at(down_t)) - x0).dot(&direction);
        let end = 2.0 + 2.0 * ramp_s + 2.0 + 1.99;
        let set = (at(end) - &q_cmd).amax();
        ((down - up) / (x_star - x0).norm(), set)
    }

    #[test]
    fn a_viscous_loop_narrows_with_slower_ramps_and_leaves_no_set() {
        let (fast, set_fast) = loop_and_set(0.5, Some(Dynamics::default()));
        let (slow, set_slow) = loop_and_set(2.0, Some(Dynamics::default()));
        let (none, _) = loop_and_set(0.5, None);
        eprintln!(
            "loop at mid-force: {:.2} % with 0.5 s ramps, {:.2} % with 2 s, {none:e} quasi-static; \
             sets {set_fast:.1e} and {set_slow:.1e} rad",
            100.0 * fast,
            100.0 * slow
        );
        // The unloading ramp lags above the loading one, by a width proportional to the rate.
        assert!(fast > 0.02, "{fast}");
        assert!((fast / slow - 4.0).abs() < 1.0, "{fast} vs {slow}");
        assert_eq!(none, 0.0);
        assert!(set_fast < 1e-9 && set_slow < 1e-9, "{set_fast} {set_slow}");
    }

    #[test]
    fn a_finer_step_changes_the_settling_little() {
        // The TCP's approach to its equilibrium over the first 0.3 s of the hold, every 2 ms.
        let approach = |step_s: Option<f64>| {
            let trial = iiwa_trial(
                Dynamics {
                    step_s,
                    ..Dynamics::default()
                },
                |_| {},
            );
            let q_cmd = trial.postures()[0].clone();
            let x_star = tcp(&trial, &trial.loaded_posture(&q_cmd, F_N).unwrap());
            let mut motion = trial.motion().unwrap();
            let error: Vec<Vector3<f64>> = (0..150)
                .map(|i| tcp(&trial, &motion.posture_at(ns(1.5 + 0.002 * i as f64)).unwrap()) - x_star)
                .collect();
            (error, trial.servo.as_ref().unwrap().step_s())
        };
        let (coarse, step) = approach(None);
        let (fine, _) = approach(Some(step / 8.0));
        let lag = fine[0].norm();
        let worst = coarse
            .iter()
            .zip(&fine)
            .map(|(c, f)| (c - f).norm())
            .fold(0.0, f64::max);
        eprintln!(
            "default step {step:.2e} s: the approach departs from an eighth's by {:.3} µm at most, \
             {:.2} % of the hold-start lag",
            worst * 1e6,
            100.0 * worst / lag
        );
        assert!(step <= 1e-3 && step > 0.0);
        assert!(worst < 0.02 * lag, "{worst} of {lag}");
    }

    #[test]
    fn moves_start_and_stop_smoothly_along_the_self_motion_and_settle() {
        let mut config = TrialConfig {
            postures: 2,
            dynamics: Some(Dynamics::default()),
            ..TrialConfig::default().ideal()
        };
        config.protocol.loads = vec![Load {
            label: "x+".into(),
            force_n: F_N,
        }];
        let trial = Trial::plan(robot("iiwa14"), config).unwrap();
        let move_start = trial
            .phases
            .iter()
            .find(|p| p.kind == super::super::protocol::PhaseKind::Move)
            .unwrap()
            .start_ns;
        let command = |t_ns: u64| trial.command_at(t_ns).unwrap();
        let (start, end) = (move_start, move_start + ns(2.0));
        assert_eq!(command(start).q_rad, trial.postures()[0]);
        assert!(command(start).qd_rad_per_s.amax() == 0.0);
        assert!(command(end - 1).qd_rad_per_s.amax() < 1e-6);
        assert_eq!(command(end).q_rad, trial.postures()[1]);
        // In the middle the velocity is the derivative of the commanded path.
        let mid = start + ns(0.7);
        let h = 1_000;
        let fd = (command(mid + h).q_rad - command(mid - h).q_rad) / (2.0 * h as f64 * 1e-9);
        let qd = command(mid).qd_rad_per_s;
        assert!((&fd - &qd).amax() < 1e-3 * qd.amax(), "{fd} vs {qd}");
        // The arm follows, and has settled onto the new posture by the end of its zero plateau.
        let mut motion = trial.motion().unwrap();
        let during = motion.posture_at(mid).unwrap();
        assert!((&during - command(mid).q_rad).amax() < 0.05);
        let settled = (motion.posture_at(end + ns(0.99)).unwrap() - &trial.postures()[1]).amax();
        assert!(settled < 1e-9, "{settled}");
    }

    #[test]
    fn the_knot_window_stays_bounded_over_a_long_trial() {
        // Default rates and clocks (latency, jitter): the streams ask for times a little apart.
        let mut config = TrialConfig {
            postures: 1,
            dynamics: Some(Dynamics::default()),
            ..TrialConfig::default()
        };
        config.protocol.loads = vec![Load {
            label: "x+".into(),
            force_n: F_N,
        }];
        config.protocol.hold_s = 60.0;
        let trial = Trial::plan(robot("iiwa14"), config).unwrap();
        let mut stream = trial.samples();
        let mut poses = 0;
        for item in stream.by_ref() {
            if let Sample::TcpPose(_) = item.unwrap().1 {
                poses += 1;
            }
        }
        let motion = stream.motion().unwrap();
        let steps = motion.first + motion.knots() as u64;
        eprintln!(
            "{steps} steps, {poses} poses, at most {} knots held",
            motion.peak_knots()
        );
        assert!(
            steps as f64 > 0.9 * trial.duration_ns() as f64 / trial.servo.as_ref().unwrap().step_ns as f64
        );
        assert!(poses > 15_000);
        assert!(motion.peak_knots() <= 64, "{}", motion.peak_knots());
    }

    #[test]
    fn the_same_configuration_gives_the_same_samples() {
        let run = || {
            let mut config = TrialConfig {
                postures: 1,
                dynamics: Some(Dynamics::default()),
                ..TrialConfig::default()
            };
            config.protocol.loads = vec![Load {
                label: "x+".into(),
                force_n: F_N,
            }];
            config.protocol.hold_s = 0.5;
            config.clock.dropout_probability = 0.05;
            let trial = Trial::plan(robot("iiwa14"), config).unwrap();
            format!("{:?}", crate::trial::testing::samples(&trial))
        };
        assert_eq!(run(), run());
    }

    fn plan_error(robot_name: &str, dynamics: Dynamics, edit: impl FnOnce(&mut TrialConfig)) -> String {
        let mut config = TrialConfig {
            postures: 1,
            dynamics: Some(dynamics),
            ..TrialConfig::default().ideal()
        };
        edit(&mut config);
        Trial::plan(robot(robot_name), config).unwrap_err().to_string()
    }

    #[test]
    fn a_robot_or_step_the_servo_model_cannot_use_is_refused_with_the_cause() {
        let e = plan_error("sia10f", Dynamics::default(), |_| {});
        assert!(e.contains("`sia10f`") && e.contains("inertials"), "{e}");
        let e = plan_error(
            "iiwa14",
            Dynamics {
                step_s: Some(1e-3),
                ..Dynamics::default()
            },
            |_| {},
        );
        assert!(
            e.contains("step_s") && e.contains("servo period") && e.contains("0.003"),
            "{e}"
        );
        let e = plan_error(
            "iiwa14",
            Dynamics {
                damping_ratio: Some(vec![0.5, 0.5]),
                ..Dynamics::default()
            },
            |_| {},
        );
        assert!(
            e.contains("damping_ratio has 2 values") && e.contains("7 joints"),
            "{e}"
        );
        let e = plan_error(
            "iiwa14",
            Dynamics {
                damping_nms_per_rad: Some(vec![10.0]),
                ..Dynamics::default()
            },
            |_| {},
        );
        assert!(e.contains("damping_nms_per_rad has 1 values"), "{e}");
        let e = plan_error("iiwa14", Dynamics::default(), |c| {
            c.postures = 2;
            c.protocol.move_s = 0.0;
        });
        assert!(e.contains("protocol.move_s"), "{e}");
        let e = plan_error("iiwa14", Dynamics::default(), |c| {
            c.joint_friction_nm = vec![0.5; 7];
        });
        assert!(e.contains("friction"), "{e}");
        // A quasi-static trial's posture is refused only in the dynamic mode.
        let trial = iiwa_trial(Dynamics::default(), |_| {});
        let (q, f) = trial.state_at(0).unwrap();
        let e = trial.link_posture_at(0, &q, f).unwrap_err().to_string();
        assert!(e.contains("Trial::motion"), "{e}");
        // Explicit damping is used as given, at every posture.
        let d = vec![100.0, 200.0, 50.0, 60.0, 5.0, 4.0, 1.0];
        let trial = iiwa_trial(
            Dynamics {
                damping_nms_per_rad: Some(d.clone()),
                ..Dynamics::default()
            },
            |_| {},
        );
        let servo = trial.servo.as_ref().unwrap();
        assert_eq!(servo.damping_nms_per_rad[0].as_slice(), d.as_slice());
        assert!(servo.damping_ratio.is_empty());
    }
}
