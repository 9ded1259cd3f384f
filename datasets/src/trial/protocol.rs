//! The load protocol: the phases of the schedule, the load sets, the commanded state along the
//! schedule and the trial events.

use nalgebra::DVector;
use nullstiff_model::{Robot, TaskAxis};
use nullstiff_schemas::live::TrialEventSample;

use super::{BASE_FRAME, Trial};
use crate::config::{Load, Protocol, ProtocolPreset};

#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum PhaseKind {
    Move,
    Zero,
    RampUp(usize),
    Hold(usize),
    RampDown(usize),
}

#[derive(Debug, Clone, Copy)]
pub(super) struct Phase {
    pub(super) start_ns: u64,
    pub(super) end_ns: u64,
    pub(super) posture: usize,
    pub(super) kind: PhaseKind,
}

/// Seconds as whole nanoseconds (a negative time is 0).
pub(crate) fn seconds_ns(s: f64) -> u64 {
    (s * 1e9).round() as u64
}

/// The phases at every posture: a move into it (after the first), a zero plateau, then per load a
/// ramp up, a hold, a ramp down and a zero plateau.
pub(super) fn schedule(p: &Protocol, postures: usize, loads: usize) -> Vec<Phase> {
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
    for posture in 0..postures {
        if posture > 0 && p.move_s > 0.0 {
            push(posture, PhaseKind::Move, p.move_s, &mut phases);
        }
        push(posture, PhaseKind::Zero, p.zero_s, &mut phases);
        for l in 0..loads {
            push(posture, PhaseKind::RampUp(l), p.ramp_s, &mut phases);
            push(posture, PhaseKind::Hold(l), p.hold_s, &mut phases);
            push(posture, PhaseKind::RampDown(l), p.ramp_s, &mut phases);
            push(posture, PhaseKind::Zero, p.zero_s, &mut phases);
        }
    }
    phases
}

impl Trial {
    pub(super) fn phase_at(&self, t_ns: u64) -> Option<&Phase> {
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
    pub(super) fn state_in(&self, phase: &Phase, frac: f64) -> (DVector<f64>, [f64; 3]) {
        let scaled = |l: usize, s: f64| self.loads[l].force_n.map(|f| f * s);
        let q = match phase.kind {
            PhaseKind::Move => interpolate(&self.moves[phase.posture], self.move_profile(frac).0),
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

    /// How far along its path a move is at fraction `frac` of its time, and the rate of that per
    /// unit `frac`. A quasi-static trial moves at constant speed (its samples do not depend on the
    /// speed); a dynamic one starts and stops smoothly, with zero velocity and acceleration at both
    /// ends (the quintic smoothstep), as a trajectory generator would command it.
    fn move_profile(&self, frac: f64) -> (f64, f64) {
        if self.servo.is_none() {
            return (frac, 1.0);
        }
        let f = frac.clamp(0.0, 1.0);
        (
            f * f * f * (10.0 - 15.0 * f + 6.0 * f * f),
            30.0 * f * f * (1.0 - f) * (1.0 - f),
        )
    }

    /// The command of a dynamic trial at true time `t_ns`: posture, velocity and applied force; after
    /// the end of the trial, its last state (`None` only for a trial without phases).
    pub(super) fn command_at(&self, t_ns: u64) -> Option<Command> {
        let (phase, frac) = match self.phase_at(t_ns) {
            Some(phase) => (
                phase,
                (t_ns - phase.start_ns) as f64 / (phase.end_ns - phase.start_ns).max(1) as f64,
            ),
            None => (self.phases.last()?, 1.0),
        };
        let (q_rad, force_n) = self.state_in(phase, frac);
        let qd_rad_per_s = match phase.kind {
            PhaseKind::Move => {
                let (s, ds_dfrac) = self.move_profile(frac);
                let duration_s = (phase.end_ns - phase.start_ns) as f64 * 1e-9;
                path_tangent(&self.moves[phase.posture], s) * (ds_dfrac / duration_s)
            }
            _ => DVector::zeros(q_rad.len()),
        };
        Some(Command {
            q_rad,
            qd_rad_per_s,
            force_n,
            posture: phase.posture,
        })
    }

    /// The trial events: one per phase start except holds and ramp-downs.
    pub(super) fn events(&self) -> Vec<(u64, TrialEventSample)> {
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

/// What the joint servos are commanded at one time.
#[derive(Debug, Clone)]
pub(super) struct Command {
    /// Commanded posture q_cmd (rad).
    pub(super) q_rad: DVector<f64>,
    /// Commanded joint velocity q̇_cmd (rad/s).
    pub(super) qd_rad_per_s: DVector<f64>,
    /// Applied TCP force, base frame (N).
    pub(super) force_n: [f64; 3],
    /// The posture whose phases these are (a move belongs to the posture it goes to).
    pub(super) posture: usize,
}

pub(super) fn interpolate(path: &[DVector<f64>], frac: f64) -> DVector<f64> {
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

/// d[`interpolate`]/d`frac` on the same segment `interpolate` takes at `frac`.
fn path_tangent(path: &[DVector<f64>], frac: f64) -> DVector<f64> {
    match path.len() {
        0 => DVector::zeros(0),
        1 => DVector::zeros(path[0].len()),
        len => {
            let x = frac.clamp(0.0, 1.0) * (len - 1) as f64;
            let i = (x.floor() as usize).min(len - 2);
            (&path[i + 1] - &path[i]) * (len - 1) as f64
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::TrialConfig;
    use crate::trial::testing::robot;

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
}
