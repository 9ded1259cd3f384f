//! `analyze plan`: the postures along a TCP point's self-motion, and the loads, that identify the joint
//! compliances best for the noise and timing of the rig.
//!
//! The displacement a load F makes at posture q is, to first order in the deflection and with the
//! loaded model the identification fits (`compare::identify_loaded`), δx = J A⁻¹ Jᵀ F with
//! A = C⁻¹ − K_g(q, F): C = diag(cᵢ) the joint compliances cᵢ = 1/kᵢ, K_g the load's geometric
//! stiffness ∂(JᵀF)/∂q less gravity's ∂g/∂q for a robot with link inertials. Its sensitivity to cᵢ is
//! ∂δx/∂cᵢ = J A⁻¹ eᵢ (eᵢᵀ A⁻¹ Jᵀ F)/cᵢ², computed as (J N)ᵢ (N′ Jᵀ F)ᵢ with N = (I − C K_g)⁻¹ and
//! N′ = (I − K_g C)⁻¹, so that K_g = 0 gives series compliance's column Jᵢ Jᵢᵀ F exactly. Each hold's
//! mean displacement is referred to the zero plateaus around it, so the loads of a posture have the
//! covariance Σ of those means under the tracker's AR(1) noise, consecutive loads sharing a zero
//! plateau; each posture adds Gᵀ Σ⁻¹ G (G the loads' sensitivities stacked) to the information matrix
//! M of c, and M⁻¹ is the covariance the identification will have. The planner picks, among points of
//! the self-motion at least a minimum separation apart, the set that maximises det M (D-optimal) or
//! minimises the average relative variance of the Kx predicted along the self-motion (I-optimal):
//! greedily, then by exchanges until no swap improves it.
//!
//! The noise and timing come from flags, or from a previous recording (`--like FILE`, [`estimate_like`]),
//! flags given beside it winning.

use std::path::{Path, PathBuf};

use nalgebra::{DMatrix, DVector, Isometry3, Translation3};
use nullstiff_model::spread::{acceptable, default_q0, self_motion_curve, spread_picks};
use nullstiff_model::{
    Robot, RobotDescription, RobotSpec, SelfMotionOptions, TaskAxis, correct_onto, geometric_stiffness,
    self_motion_coordinate,
};
pub use nullstiff_schemas::plan::{
    Plan, PlanBaseline, PlanCriterion, PlanLike, PlanPrediction, PlanReport, PlanTiming, PlannedLoad,
    PlannedPosture,
};
use nullstiff_schemas::results::IdentificationModel;

use crate::analysis::AnalysisOptions;
use crate::error::{AnalyzeError, Result};
use crate::noise::variance_factor;
use crate::read::TopicMap;
use crate::segment::SegmentOptions;

/// A plan whose information matrix is worse conditioned than this identifies some joint poorly.
pub const MAX_PLAN_CONDITION: f64 = 100.0;

/// Steps of the homotopy that brings the start posture's TCP to `--at`.
const REACH_STEPS: usize = 20;

/// The timing and noise of a plan that neither flags nor `--like` set: the paper's timing and
/// datasets' default noise.
pub const DEFAULT_TIMING: PlanTiming = PlanTiming {
    hold_s: 2.0,
    ramp_s: 0.5,
    zero_s: 1.0,
    tracker_hz: 250.0,
    tracker_noise_m: 5e-6,
    tracker_noise_ar1: 0.0,
};

/// The load magnitude of a plan that neither `--force` nor `--like` set (N).
pub const DEFAULT_FORCE_N: f64 = 40.0;

/// The noise and timing flags: each value given wins over `--like`'s estimate, which wins over
/// [`DEFAULT_TIMING`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct GivenTiming {
    /// Hold per load (s).
    pub hold_s: Option<f64>,
    /// Each ramp (s).
    pub ramp_s: Option<f64>,
    /// Each zero plateau (s).
    pub zero_s: Option<f64>,
    /// Tracker rate (Hz).
    pub tracker_hz: Option<f64>,
    /// Tracker noise, stationary standard deviation per axis (m).
    pub tracker_noise_m: Option<f64>,
    /// AR(1) coefficient of the tracker noise per sample.
    pub tracker_noise_ar1: Option<f64>,
}

/// What `analyze plan` is asked.
#[derive(Debug, Clone)]
pub struct PlanOptions {
    /// The robot.
    pub robot: RobotSpec,
    /// The TCP point (m, base frame; 2 or 3 values): `None` keeps the start posture's.
    pub at_m: Option<Vec<f64>>,
    /// The start posture (rad), whose TCP orientation the plan keeps; the robot's default otherwise.
    pub q0_rad: Option<DVector<f64>>,
    /// Postures to plan.
    pub postures: usize,
    /// Load labels (`x+`, `y-`, …).
    pub loads: Vec<String>,
    /// Load magnitude (N): `--like`'s, else [`DEFAULT_FORCE_N`], when `None`.
    pub force_n: Option<f64>,
    /// The criterion.
    pub criterion: PlanCriterion,
    /// Noise and timing given as flags.
    pub timing: GivenTiming,
    /// A previous recording to estimate the noise and timing from (`--like`).
    pub like: Option<PathBuf>,
    /// `--topic ROLE=NAME` for reading `like`.
    pub topics: TopicMap,
    /// Segmentation of `like`.
    pub segment: SegmentOptions,
    /// Smallest joint-space distance between two planned postures (rad).
    pub min_separation_rad: f64,
    /// Largest condition number of J at a candidate.
    pub max_jacobian_condition: f64,
    /// Joint stiffness the relative errors are predicted for (N·m/rad); the robot's nominal one
    /// otherwise.
    pub joint_stiffness: Option<DVector<f64>>,
}

impl PlanOptions {
    /// The defaults for `robot`: 3 postures, ±x and ±y, the magnitude, timing and noise of
    /// [`DEFAULT_FORCE_N`] and [`DEFAULT_TIMING`].
    pub fn new(robot: RobotSpec) -> Self {
        Self {
            robot,
            at_m: None,
            q0_rad: None,
            postures: 3,
            loads: ["x+", "x-", "y+", "y-"].map(String::from).to_vec(),
            force_n: None,
            criterion: PlanCriterion::DOptimal,
            timing: GivenTiming::default(),
            like: None,
            topics: TopicMap::default(),
            segment: SegmentOptions::default(),
            min_separation_rad: 0.2,
            max_jacobian_condition: 25.0,
            joint_stiffness: None,
        }
    }

    /// How `like` is read: as `analyze fit` reads it, with the plan's robot.
    pub fn like_analysis(&self) -> AnalysisOptions {
        AnalysisOptions {
            topics: self.topics.clone(),
            robot: Some(self.robot.clone()),
            segment: self.segment,
        }
    }
}

/// The median of `values` (`None` when empty); NaNs are left out.
fn median(mut values: Vec<f64>) -> Option<f64> {
    values.retain(|v| v.is_finite());
    if values.is_empty() {
        return None;
    }
    values.sort_by(f64::total_cmp);
    let mid = values.len() / 2;
    Some(if values.len() % 2 == 1 {
        values[mid]
    } else {
        0.5 * (values[mid - 1] + values[mid])
    })
}

/// The noise and timing of a previous recording, as `analyze fit` fits it with `analysis`: the
/// tracker's noise and rate from each posture's noise model, the timing and magnitude from each
/// load's force. The error names the file.
pub fn estimate_like(path: &Path, analysis: &AnalysisOptions) -> Result<PlanLike> {
    let file = path.display().to_string();
    let (fit, _) = crate::analysis::fit_file(path, analysis).map_err(|source| AnalyzeError::Like {
        path: file.clone(),
        source: Box::new(source),
    })?;
    let noises: Vec<_> = fit
        .postures
        .iter()
        .filter_map(|p| p.tracker_noise.as_ref())
        .collect();
    let loads: Vec<_> = fit.postures.iter().flat_map(|p| &p.loads).collect();
    let timings: Vec<_> = loads.iter().filter_map(|l| l.timing).collect();
    let like = PlanLike {
        file,
        postures: fit.postures.len(),
        loads: loads.len(),
        tracker_noise_m: median(noises.iter().flat_map(|n| n.sd_m.iter().copied()).collect()),
        tracker_noise_ar1: median(noises.iter().flat_map(|n| n.ar1.iter().copied()).collect()),
        tracker_hz: median(noises.iter().map(|n| n.rate_hz).collect()),
        hold_s: median(timings.iter().map(|t| t.hold_s).collect()),
        ramp_s: median(
            timings
                .iter()
                .flat_map(|t| [t.ramp_up_s, t.ramp_down_s])
                .collect(),
        ),
        zero_s: median(timings.iter().filter_map(|t| t.zero_after_s).collect()),
        force_n: median(loads.iter().map(|l| l.force_n.norm()).collect()),
    };
    if like.tracker_noise_m.is_none() && like.hold_s.is_none() {
        return Err(AnalyzeError::Config(format!(
            "--like `{}`: its {} postures show neither the tracker's noise nor a load's ramps",
            like.file, like.postures
        )));
    }
    Ok(like)
}

/// The noise, timing and load magnitude a plan is made for, and where they come from.
#[derive(Debug, Clone, PartialEq)]
pub struct ResolvedTiming {
    /// Noise and timing.
    pub timing: PlanTiming,
    /// Load magnitude (N).
    pub force_n: f64,
    /// As [`PlanReport::timing_source`].
    pub source: String,
    /// What `--like` estimated.
    pub like: Option<PlanLike>,
}

/// Each value of `opts` from its flag, else from `--like`'s recording, else the default.
pub fn resolve_timing(opts: &PlanOptions) -> Result<ResolvedTiming> {
    let like = opts
        .like
        .as_deref()
        .map(|path| estimate_like(path, &opts.like_analysis()))
        .transpose()?;
    let (given, estimated) = (&opts.timing, like.clone().unwrap_or_default());
    let (mut flags, mut defaults) = (Vec::new(), Vec::new());
    let mut pick = |name: &'static str, flag: Option<f64>, estimate: Option<f64>, default: f64| match flag {
        Some(v) => {
            flags.push(name);
            v
        }
        None => estimate.unwrap_or_else(|| {
            defaults.push(name);
            default
        }),
    };
    let d = DEFAULT_TIMING;
    // A white tracker can estimate a little below 0, which the planner's model does not take.
    let ar1 = estimated.tracker_noise_ar1.map(|v| v.max(0.0));
    let timing = PlanTiming {
        hold_s: pick("hold_s", given.hold_s, estimated.hold_s, d.hold_s),
        ramp_s: pick("ramp_s", given.ramp_s, estimated.ramp_s, d.ramp_s),
        zero_s: pick("zero_s", given.zero_s, estimated.zero_s, d.zero_s),
        tracker_hz: pick("tracker_hz", given.tracker_hz, estimated.tracker_hz, d.tracker_hz),
        tracker_noise_m: pick(
            "tracker_noise_m",
            given.tracker_noise_m,
            estimated.tracker_noise_m,
            d.tracker_noise_m,
        ),
        tracker_noise_ar1: pick(
            "tracker_noise_ar1",
            given.tracker_noise_ar1,
            ar1,
            d.tracker_noise_ar1,
        ),
    };
    let force_n = pick("force_n", opts.force_n, estimated.force_n, DEFAULT_FORCE_N);
    let source = match &like {
        None => "flags".to_string(),
        Some(l) => {
            let mut s = format!("like:{}", l.file);
            for (what, names) in [("flags", &flags), ("defaults", &defaults)] {
                if !names.is_empty() {
                    s.push_str(&format!("; {what}: {}", names.join(", ")));
                }
            }
            s
        }
    };
    Ok(ResolvedTiming {
        timing,
        force_n,
        source,
        like,
    })
}

/// The start posture of `--orientation-from FILE`: a TOML file with `q = [...]` (rad).
pub fn read_q0(path: &Path) -> Result<DVector<f64>> {
    #[derive(serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    struct File {
        q: Vec<f64>,
    }
    let text = std::fs::read_to_string(path).map_err(|source| AnalyzeError::Read {
        path: path.display().to_string(),
        source,
    })?;
    let file: File =
        toml::from_str(&text).map_err(|e| AnalyzeError::Config(format!("{}: {e}", path.display())))?;
    Ok(DVector::from_vec(file.q))
}

/// Writes `plan` as TOML to `path`, refusing to replace a file.
pub fn write_plan(plan: &Plan, path: &Path) -> Result<()> {
    let text = toml::to_string(plan).map_err(|e| AnalyzeError::Config(format!("plan: {e}")))?;
    let cannot = |e: std::io::Error| match e.kind() {
        std::io::ErrorKind::AlreadyExists => AnalyzeError::OutputExists {
            path: path.display().to_string(),
        },
        _ => AnalyzeError::Config(format!("cannot write {}: {e}", path.display())),
    };
    let mut file = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(path)
        .map_err(cannot)?;
    std::io::Write::write_all(&mut file, text.as_bytes()).map_err(cannot)
}

/// A load label as a base-frame force of magnitude `force_n`.
fn load_of(label: &str, force_n: f64) -> Result<PlannedLoad> {
    let bad = || AnalyzeError::Config(format!("--loads: `{label}` is not one of x+, x-, y+, y-, z+, z-"));
    let mut chars = label.chars();
    let axis = match chars.next() {
        Some('x') => 0,
        Some('y') => 1,
        Some('z') => 2,
        _ => return Err(bad()),
    };
    let sign = match (chars.next(), chars.next()) {
        (Some('+'), None) => 1.0,
        (Some('-'), None) => -1.0,
        _ => return Err(bad()),
    };
    let mut f = [0.0; 3];
    f[axis] = sign * force_n;
    Ok(PlannedLoad {
        label: label.to_string(),
        force_n: f,
    })
}

/// The task force (one value per task coordinate) of a base-frame force at the TCP.
fn task_force(robot: &Robot, force_n: &[f64; 3]) -> DVector<f64> {
    let axes = robot.task().axes();
    DVector::from_iterator(
        axes.len(),
        axes.iter().map(|a| match a {
            TaskAxis::X => force_n[0],
            TaskAxis::Y => force_n[1],
            TaskAxis::Z => force_n[2],
            _ => 0.0,
        }),
    )
}

/// One candidate posture and what it tells about the compliances.
struct Candidate {
    q: DVector<f64>,
    /// Its Fisher information about c (n×n), the loads' noise covariance already divided in.
    information: DMatrix<f64>,
    /// The predicted compliance's unique entries as a linear map of c, scaled by their size.
    prediction: DMatrix<f64>,
    /// Along the curve (rad of arc).
    arc_rad: f64,
}

/// The covariance, per axis (m²), of the mean displacements of a posture's `loads` loads in the order
/// they are applied. The fit refers each hold to the zero plateaus before and after it, halfway between
/// them in time: a load has its hold mean's variance and half a zero plateau's, and two loads in a row
/// share the zero plateau between them, a quarter of its variance. A zero plateau's first and last
/// tenth are not used ([`crate::segment::ZERO_TRIM_DIVISOR`]); plateaus a ramp apart are independent.
fn load_covariance(t: &PlanTiming, loads: usize) -> DMatrix<f64> {
    let mean = |seconds: f64| {
        let n = (seconds * t.tracker_hz).floor().max(1.0) as usize;
        t.tracker_noise_m.powi(2) * variance_factor(n, t.tracker_noise_ar1) / n as f64
    };
    let used = 1.0 - 2.0 / crate::segment::ZERO_TRIM_DIVISOR as f64;
    let (hold, zero) = (mean(t.hold_s), mean(used * t.zero_s));
    DMatrix::from_fn(loads, loads, |k, l| match k.abs_diff(l) {
        0 => hold + 0.5 * zero,
        1 => 0.25 * zero,
        _ => 0.0,
    })
}

/// The sensitivity G (m×n) of the displacement δx = J A⁻¹ Jᵀ F to the compliances c, A = C⁻¹ − K_g:
/// column i is (J N)ᵢ (N′ Jᵀ F)ᵢ with N = (I − C K_g)⁻¹, N′ = (I − K_g C)⁻¹. With K_g = 0 both are
/// the identity and G is series compliance's, Jᵢ (Jᵢᵀ F), to the last bit. `None` where I − C K_g is
/// singular: the load buckles the arm.
fn load_sensitivity(
    j: &DMatrix<f64>,
    kg: &DMatrix<f64>,
    c: &DVector<f64>,
    f: &DVector<f64>,
) -> Option<DMatrix<f64>> {
    let (m, n) = j.shape();
    let ck = DMatrix::from_fn(n, n, |r, s| c[r] * kg[(r, s)]);
    let kc = DMatrix::from_fn(n, n, |r, s| kg[(r, s)] * c[s]);
    let identity = DMatrix::<f64>::identity(n, n);
    // (J N)ᵀ = Nᵀ Jᵀ solves (I − C K_g)ᵀ X = Jᵀ.
    let jn = (&identity - ck)
        .transpose()
        .lu()
        .solve(&j.transpose())?
        .transpose();
    let w = (&identity - kc).lu().solve(&(j.transpose() * f))?;
    Some(DMatrix::from_fn(m, n, |r, i| jn[(r, i)] * w[i]))
}

/// The stiffness the loaded model takes off C⁻¹ at a posture under task force `f`: the load's
/// geometric stiffness, less gravity's ∂g/∂q (`gravity`, for a robot with link inertials), as the
/// identification's equilibrium has them.
fn loaded_stiffness(
    state: &nullstiff_model::KinematicState,
    gravity: Option<&DMatrix<f64>>,
    f: &DVector<f64>,
) -> Result<DMatrix<f64>> {
    let kg = geometric_stiffness(state, f)?;
    Ok(match gravity {
        Some(g) => kg - g,
        None => kg,
    })
}

/// Gᵀ Σ⁻¹ G of one posture: G its loads' sensitivities stacked, Σ = S ⊗ I (the axes independent),
/// `weight` = S⁻¹.
fn posture_information(sensitivities: &[DMatrix<f64>], weight: &DMatrix<f64>, n: usize) -> DMatrix<f64> {
    let mut information = DMatrix::zeros(n, n);
    for (k, gk) in sensitivities.iter().enumerate() {
        for (l, gl) in sensitivities.iter().enumerate() {
            information += gk.transpose() * gl * weight[(k, l)];
        }
    }
    information
}

fn candidate(
    robot: &Robot,
    q: DVector<f64>,
    arc_rad: f64,
    forces: &[DVector<f64>],
    c: &DVector<f64>,
    weight: &DMatrix<f64>,
) -> Result<Candidate> {
    let state = robot.kinematics(&q)?;
    let j = state.jacobian();
    let (m, n) = j.shape();
    let gravity = robot
        .has_inertials()
        .then(|| robot.gravity_stiffness(&q))
        .transpose()?;
    let sensitivities = forces
        .iter()
        .map(|f| {
            let kg = loaded_stiffness(&state, gravity.as_ref(), f)?;
            load_sensitivity(&j, &kg, c, f).ok_or_else(|| {
                AnalyzeError::Config(format!(
                    "a load of {:.1} N buckles the arm at q = {:?}: lower --force",
                    f.norm(),
                    q.as_slice()
                ))
            })
        })
        .collect::<Result<Vec<_>>>()?;
    let information = posture_information(&sensitivities, weight, n);
    let compliance = &j * DMatrix::from_diagonal(c) * j.transpose();
    let scale = compliance.norm().max(f64::MIN_POSITIVE);
    let entries = m * (m + 1) / 2;
    let mut prediction = DMatrix::zeros(entries, n);
    let mut row = 0;
    for r in 0..m {
        for s in r..m {
            for i in 0..n {
                prediction[(row, i)] = j[(r, i)] * j[(s, i)] / scale;
            }
            row += 1;
        }
    }
    Ok(Candidate {
        q,
        information,
        prediction,
        arc_rad,
    })
}

/// The start posture brought to the TCP point `at` (its orientation kept), by small steps of the
/// target so that Newton's corrector stays in its basin.
fn reach(robot: &Robot, q0: &DVector<f64>, at: &[f64]) -> Result<DVector<f64>> {
    let start = robot.kinematics(q0)?.base_from_tcp;
    let mut goal = start.translation.vector;
    match at.len() {
        2 => goal.fixed_rows_mut::<2>(0).copy_from_slice(at),
        3 => goal.copy_from_slice(at),
        n => {
            return Err(AnalyzeError::Config(format!(
                "--at: {n} values, expected x,y or x,y,z (m)"
            )));
        }
    }
    let opts = SelfMotionOptions::default();
    let mut q = q0.clone();
    for k in 1..=REACH_STEPS {
        let s = k as f64 / REACH_STEPS as f64;
        let target = Isometry3::from_parts(
            Translation3::from(start.translation.vector * (1.0 - s) + goal * s),
            start.rotation,
        );
        q = correct_onto(robot, &q, &target, &opts).map_err(|e| {
            AnalyzeError::Config(format!(
                "--at {at:?}: the robot does not reach it from its start posture ({e})"
            ))
        })?;
    }
    robot.check_q(&q).map_err(|e| {
        AnalyzeError::Config(format!(
            "--at {at:?}: the posture that reaches it is outside the robot ({e})"
        ))
    })?;
    Ok(q)
}

/// log det of an SPD matrix, −∞ where it is singular.
fn log_det(m: &DMatrix<f64>) -> f64 {
    match m.clone().cholesky() {
        Some(ch) => 2.0 * ch.l().diagonal().iter().map(|v| v.ln()).sum::<f64>(),
        None => f64::NEG_INFINITY,
    }
}

/// The criterion's value of a posture set (larger is better): log det M, or minus the average scaled
/// prediction variance over `all`.
fn score(criterion: PlanCriterion, set: &[usize], candidates: &[Candidate], ridge: f64) -> f64 {
    let n = candidates[0].information.nrows();
    let mut m = DMatrix::identity(n, n) * ridge;
    for &i in set {
        m += &candidates[i].information;
    }
    match criterion {
        // An optimum plan is no choice among candidates; were it asked, the D-optimal one stands in.
        PlanCriterion::DOptimal | PlanCriterion::Optimum => log_det(&m),
        PlanCriterion::IOptimal => {
            let Some(inv) = m.try_inverse() else {
                return f64::NEG_INFINITY;
            };
            let total: f64 = candidates
                .iter()
                .map(|c| (&c.prediction * &inv * c.prediction.transpose()).trace())
                .sum();
            -total / candidates.len() as f64
        }
    }
}

/// Whether `q` is at least `min` from every posture of `set` but `skip`.
fn separated(
    candidates: &[Candidate],
    set: &[usize],
    skip: Option<usize>,
    q: &DVector<f64>,
    min: f64,
) -> bool {
    set.iter()
        .enumerate()
        .filter(|(k, _)| Some(*k) != skip)
        .all(|(_, &i)| (&candidates[i].q - q).norm() >= min)
}

/// The greedy choice of `count` candidates, then exchanges while one improves the score.
fn choose(
    criterion: PlanCriterion,
    candidates: &[Candidate],
    count: usize,
    min_sep: f64,
    ridge: f64,
) -> Vec<usize> {
    let mut set: Vec<usize> = Vec::new();
    while set.len() < count {
        let best = (0..candidates.len())
            .filter(|i| !set.contains(i) && separated(candidates, &set, None, &candidates[*i].q, min_sep))
            .map(|i| {
                let mut trial = set.clone();
                trial.push(i);
                (i, score(criterion, &trial, candidates, ridge))
            })
            .max_by(|a, b| a.1.total_cmp(&b.1));
        match best {
            Some((i, _)) => set.push(i),
            None => break,
        }
    }
    let mut current = score(criterion, &set, candidates, ridge);
    loop {
        let mut improved = false;
        for k in 0..set.len() {
            for i in 0..candidates.len() {
                if set.contains(&i) || !separated(candidates, &set, Some(k), &candidates[i].q, min_sep) {
                    continue;
                }
                let mut trial = set.clone();
                trial[k] = i;
                let s = score(criterion, &trial, candidates, ridge);
                if s > current + 1e-9 * current.abs().max(1.0) {
                    set = trial;
                    current = s;
                    improved = true;
                }
            }
        }
        if !improved {
            break;
        }
    }
    set.sort_by(|a, b| candidates[*a].arc_rad.total_cmp(&candidates[*b].arc_rad));
    set
}

/// The predicted relative standard errors of the joint stiffness and the condition of the set, over
/// the joints some candidate identifies (the others are `None`, not a variance of round-off).
fn predict(
    set: &[usize],
    candidates: &[Candidate],
    c: &DVector<f64>,
    identifiable: &[bool],
) -> PlanPrediction {
    let n = c.len();
    let mut m = DMatrix::zeros(n, n);
    for &i in set {
        m += &candidates[i].information;
    }
    let observed: Vec<usize> = (0..n)
        .filter(|&i| identifiable[i] && m[(i, i)] > 0.0 && c[i] > 0.0)
        .collect();
    let sub = DMatrix::from_fn(observed.len(), observed.len(), |a, b| {
        m[(observed[a], observed[b])]
    });
    // Condition of the column-scaled square root: that of the scaled information's square root.
    let scale = DVector::from_iterator(observed.len(), observed.iter().map(|&i| m[(i, i)].sqrt()));
    let scaled = DMatrix::from_fn(sub.nrows(), sub.ncols(), |a, b| {
        sub[(a, b)] / (scale[a] * scale[b])
    });
    let eig = scaled.clone().symmetric_eigen().eigenvalues;
    let (lo, hi) = (eig.min(), eig.max());
    let condition = if lo > 0.0 { (hi / lo).sqrt() } else { f64::INFINITY };
    let mut rel = vec![None; n];
    if let Some(inv) = sub.try_inverse() {
        for (a, &i) in observed.iter().enumerate() {
            let var = inv[(a, a)];
            if var.is_finite() && var > 0.0 && condition.is_finite() {
                rel[i] = Some(var.sqrt() / c[i]);
            }
        }
    }
    PlanPrediction {
        joint_relative_stderr: rel,
        condition,
    }
}

/// The largest relative error over the joints some posture set can identify (∞ where this set
/// cannot).
fn worst(rel: &[Option<f64>], identifiable: &[bool]) -> f64 {
    rel.iter()
        .zip(identifiable)
        .filter(|(_, id)| **id)
        .map(|(r, _)| r.unwrap_or(f64::INFINITY))
        .fold(0.0, f64::max)
}

/// Plans the trial `opts` asks for.
pub fn plan(opts: &PlanOptions) -> Result<PlanReport> {
    let description = RobotDescription::read_spec(&opts.robot)?;
    let robot = description.robot();
    let n = robot.dof();
    if robot.redundancy() < 1 {
        return Err(AnalyzeError::Config(format!(
            "{}: {n} joints for a {}-D task leave no self-motion to plan along",
            opts.robot,
            robot.task().dim()
        )));
    }
    if opts.postures == 0 {
        return Err(AnalyzeError::Config("--postures: at least 1".into()));
    }
    let k = crate::robot::given_or_nominal(robot, opts.joint_stiffness.as_ref())?;
    nullstiff_model::check_joint_stiffness(&k, n)?;
    let c = k.map(|v| 1.0 / v);
    let resolved = resolve_timing(opts)?;
    let t = &resolved.timing;
    for (name, v) in [
        ("hold", t.hold_s),
        ("zero", t.zero_s),
        ("tracker rate", t.tracker_hz),
        ("tracker noise", t.tracker_noise_m),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(AnalyzeError::Config(format!("{name}: {v} must be above 0")));
        }
    }
    if !(0.0..1.0).contains(&t.tracker_noise_ar1) {
        return Err(AnalyzeError::Config(format!(
            "tracker AR(1) {}: must be in [0, 1)",
            t.tracker_noise_ar1
        )));
    }
    let force_n = resolved.force_n;
    if !(force_n.is_finite() && force_n > 0.0) {
        return Err(AnalyzeError::Config(format!(
            "--force {force_n}: must be above 0 N"
        )));
    }
    let loads = opts
        .loads
        .iter()
        .map(|l| load_of(l, force_n))
        .collect::<Result<Vec<_>>>()?;
    if loads.is_empty() {
        return Err(AnalyzeError::Config("--loads: at least one".into()));
    }
    let forces: Vec<DVector<f64>> = loads.iter().map(|l| task_force(robot, &l.force_n)).collect();
    let q0 = opts.q0_rad.clone().unwrap_or_else(|| default_q0(robot));
    robot.check_q(&q0)?;
    let start = match &opts.at_m {
        Some(at) => reach(robot, &q0, at)?,
        None => q0,
    };
    let curve = self_motion_curve(robot, &start)?;
    let good = acceptable(robot, &curve, opts.max_jacobian_condition);
    let weight = load_covariance(t, forces.len())
        .try_inverse()
        .ok_or_else(|| AnalyzeError::Config("the loads' noise covariance is singular".into()))?;
    let mut arc = 0.0;
    let mut candidates = Vec::new();
    let mut index_of_point = vec![None; curve.len()];
    for (p, q) in curve.iter().enumerate() {
        if p > 0 {
            arc += (q - &curve[p - 1]).norm();
        }
        if good[p] {
            index_of_point[p] = Some(candidates.len());
            candidates.push(candidate(robot, q.clone(), arc, &forces, &c, &weight)?);
        }
    }
    if candidates.len() < opts.postures {
        return Err(AnalyzeError::Config(format!(
            "{}: {} acceptable postures along the self-motion (within limits, J's condition ≤ {}), {} \
             asked for",
            opts.robot,
            candidates.len(),
            opts.max_jacobian_condition,
            opts.postures
        )));
    }
    let total: DMatrix<f64> = candidates.iter().map(|c| &c.information).sum();
    let ridge = 1e-12 * total.diagonal().max();
    let names: Vec<String> = robot.joints().iter().map(|j| j.name.clone()).collect();
    let mut warnings = Vec::new();
    let identifiable: Vec<bool> = (0..n)
        .map(|i| total[(i, i)] > 1e-12 * total.diagonal().max())
        .collect();
    let blind: Vec<String> = (0..n)
        .filter(|&i| !identifiable[i])
        .map(|i| names[i].clone())
        .collect();
    if !blind.is_empty() {
        warnings.push(format!(
            "{}: no posture set identifies {}: every load's line of action passes through {} axis at \
             every candidate",
            opts.robot,
            blind.join(", "),
            if blind.len() == 1 { "its" } else { "their" }
        ));
    }
    let chosen = choose(
        opts.criterion,
        &candidates,
        opts.postures,
        opts.min_separation_rad,
        ridge,
    );
    if chosen.len() < opts.postures {
        return Err(AnalyzeError::Config(format!(
            "{}: only {} postures along the self-motion are {} rad apart, {} asked for",
            opts.robot,
            chosen.len(),
            opts.min_separation_rad,
            opts.postures
        )));
    }
    let baseline: Vec<usize> = spread_picks(&curve, &good, opts.postures)
        .into_iter()
        .filter_map(|p| index_of_point[p])
        .collect();
    let predicted = predict(&chosen, &candidates, &c, &identifiable);
    let even = predict(&baseline, &candidates, &c, &identifiable);
    if predicted.condition > MAX_PLAN_CONDITION {
        warnings.push(format!(
            "the planned postures' information matrix has condition {:.0} (above {MAX_PLAN_CONDITION:.0}): \
             some joint compliances are poorly separated; add postures or loads",
            predicted.condition
        ));
    }
    let posture = |i: &usize| -> Result<PlannedPosture> {
        let cand = &candidates[*i];
        Ok(PlannedPosture {
            q: cand.q.iter().copied().collect(),
            coordinate: self_motion_coordinate(robot, &cand.q)?.unwrap_or(cand.arc_rad),
        })
    };
    Ok(PlanReport {
        robot: opts.robot.spec.clone(),
        criterion: opts.criterion,
        postures: chosen.iter().map(posture).collect::<Result<_>>()?,
        loads,
        worst_joint_ratio: worst(&even.joint_relative_stderr, &identifiable)
            / worst(&predicted.joint_relative_stderr, &identifiable),
        baseline: PlanBaseline {
            postures: baseline.iter().map(posture).collect::<Result<_>>()?,
            joint_relative_stderr: even.joint_relative_stderr,
            condition: even.condition,
        },
        predicted,
        identification_model: if robot.has_inertials() {
            IdentificationModel::LoadedWithGravity
        } else {
            IdentificationModel::Loaded
        },
        candidates: candidates.len(),
        timing: resolved.timing,
        timing_source: resolved.source,
        like: resolved.like,
        warnings,
    })
}

/// The report as text: the planned postures, the predicted relative errors beside the even spread's.
pub fn render(report: &PlanReport, robot: &Robot) -> String {
    let mut out = format!(
        "{} plan for {}: {} postures from {} candidates, loads {}\n",
        report.criterion.name(),
        report.robot,
        report.postures.len(),
        report.candidates,
        report
            .loads
            .iter()
            .map(|l| l.label.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    );
    for (i, p) in report.postures.iter().enumerate() {
        let q: Vec<String> = p.q.iter().map(|v| format!("{v:.4}")).collect();
        out.push_str(&format!(
            "  posture {i}: q = [{}] (coordinate {:.4})\n",
            q.join(", "),
            p.coordinate
        ));
    }
    out.push_str("  predicted relative standard error of each joint stiffness (plan | even spread):\n");
    let fmt = |r: Option<f64>| r.map_or("not identified".to_string(), |v| format!("{:.2} %", 100.0 * v));
    for (i, joint) in robot.joints().iter().enumerate() {
        out.push_str(&format!(
            "    {:<16} {:>14} | {}\n",
            joint.name,
            fmt(report.predicted.joint_relative_stderr[i]),
            fmt(report.baseline.joint_relative_stderr[i])
        ));
    }
    out.push_str(&format!(
        "  worst joint: the even spread's error is {:.2}× the plan's; condition {:.1} (even spread {:.1})\n",
        report.worst_joint_ratio, report.predicted.condition, report.baseline.condition
    ));
    let t = &report.timing;
    out.push_str(&format!(
        "  predicted for the identification by {}\n",
        report.identification_model
    ));
    out.push_str(&format!(
        "  noise and timing ({}): hold {:.2} s, ramp {:.2} s, zero {:.2} s, tracker {:.1} Hz, σ {:.2} µm, \
         AR(1) {:.2}\n",
        report.timing_source,
        t.hold_s,
        t.ramp_s,
        t.zero_s,
        t.tracker_hz,
        1e6 * t.tracker_noise_m,
        t.tracker_noise_ar1
    ));
    for w in &report.warnings {
        out.push_str(&format!("warning: {w}\n"));
    }
    out
}

/// The plan that measures the null-space optimum: its one posture is the optimum for `kxd` (the
/// mismatch criterion's) on the self-motion of the first posture of `files`, with the joint stiffness
/// identified from them; its loads and timing are `opts`'.
pub fn optimum_plan(
    opts: &PlanOptions,
    files: &[PathBuf],
    analysis: &crate::analysis::AnalysisOptions,
    kxd: &DMatrix<f64>,
) -> Result<Plan> {
    let paths: Vec<&Path> = files.iter().map(PathBuf::as_path).collect();
    let result = crate::analysis::compare_files(
        &paths,
        analysis,
        &crate::analysis::StiffnessSource::Identified,
        Some(kxd),
    )?;
    let optimum = result
        .comparison
        .optimum
        .as_ref()
        .and_then(|o| o.optima.iter().find(|c| c.criterion == "mismatch"))
        .ok_or(AnalyzeError::NoFiles)?;
    let resolved = resolve_timing(opts)?;
    let loads = opts
        .loads
        .iter()
        .map(|l| load_of(l, resolved.force_n))
        .collect::<Result<Vec<_>>>()?;
    Ok(Plan {
        robot: opts.robot.spec.clone(),
        tip_link: opts.robot.tip_link.clone(),
        criterion: PlanCriterion::Optimum,
        loads,
        postures: vec![PlannedPosture {
            q: optimum.q.iter().copied().collect(),
            coordinate: optimum.self_motion_coordinate.unwrap_or(0.0),
        }],
        timing: resolved.timing,
    })
}

/// `analyze plan`: plans, prints the report (text or JSON) to `out`, and writes the plan to `plan_out`.
pub fn run(
    opts: &PlanOptions,
    plan_out: Option<&Path>,
    json: bool,
    out: &mut dyn std::io::Write,
) -> Result<()> {
    let report = plan(opts)?;
    if let Some(path) = plan_out {
        write_plan(&report.plan(opts.robot.tip_link.clone()), path)?;
    }
    if json {
        serde_json::to_writer_pretty(&mut *out, &report)?;
        writeln!(out)?;
    } else {
        let robot = RobotDescription::read_spec(&opts.robot)?.into_robot();
        out.write_all(render(&report, &robot).as_bytes())?;
        if let Some(path) = plan_out {
            writeln!(out, "wrote {}", path.display())?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn planned_postures_keep_the_tcp_point_and_beat_a_poor_even_spread() {
        for criterion in [PlanCriterion::DOptimal, PlanCriterion::IOptimal] {
            let mut opts = PlanOptions::new("sia10f-planar".into());
            opts.criterion = criterion;
            opts.postures = 2;
            let report = plan(&opts).unwrap();
            assert_eq!(report.postures.len(), 2);
            assert_eq!(report.baseline.postures.len(), 2);
            assert!(report.worst_joint_ratio.is_finite(), "{report:?}");
            let robot = RobotDescription::read("sia10f-planar").unwrap().into_robot();
            let target = robot
                .kinematics(&DVector::from_vec(report.postures[0].q.clone()))
                .unwrap()
                .base_from_tcp;
            for p in &report.postures {
                let q = DVector::from_vec(p.q.clone());
                assert!(robot.within_limits(&q));
                let e = robot.kinematics(&q).unwrap().task_error_to(&target);
                assert!(e.norm() < 1e-9, "the planned postures keep the TCP point: {e}");
            }
            // Two postures spread evenly over the loop separate the joints poorly (condition 17).
            if criterion == PlanCriterion::DOptimal {
                assert!(report.worst_joint_ratio > 2.0, "{report:?}");
            }
        }
    }

    /// The sensitivity of one load at a posture of `robot`, with its K_g and without.
    fn sensitivities(preset: &str, force: [f64; 3]) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
        let robot = RobotDescription::read(preset).unwrap().into_robot();
        let q = default_q0(&robot);
        let state = robot.kinematics(&q).unwrap();
        let j = state.jacobian();
        let c = robot.nominal_joint_stiffness.clone().unwrap().map(|k| 1.0 / k);
        let f = task_force(&robot, &force);
        let gravity = robot
            .has_inertials()
            .then(|| robot.gravity_stiffness(&q).unwrap());
        let kg = loaded_stiffness(&state, gravity.as_ref(), &f).unwrap();
        let n = robot.dof();
        let loaded = load_sensitivity(&j, &kg, &c, &f).unwrap();
        let none = load_sensitivity(&j, &DMatrix::zeros(n, n), &c, &f).unwrap();
        // δx(c) = J (C⁻¹ − K_g)⁻¹ Jᵀ F by central differences in each cᵢ.
        let dx = |c: &DVector<f64>| {
            let a = DMatrix::from_diagonal(&c.map(|v| 1.0 / v)) - &kg;
            &j * a.try_inverse().unwrap() * j.transpose() * &f
        };
        let numeric = DMatrix::from_fn(j.nrows(), n, |r, i| {
            let h = 1e-4 * c[i];
            let (mut up, mut down) = (c.clone(), c.clone());
            up[i] += h;
            down[i] -= h;
            (dx(&up)[r] - dx(&down)[r]) / (2.0 * h)
        });
        (loaded, none, numeric)
    }

    #[test]
    fn without_geometric_stiffness_the_information_is_series_compliances_to_the_last_bit() {
        let weight = load_covariance(&DEFAULT_TIMING, 4).try_inverse().unwrap();
        for preset in ["sia10f-planar", "iiwa14"] {
            let robot = RobotDescription::read(preset).unwrap().into_robot();
            let (q, n) = (default_q0(&robot), robot.dof());
            let j = robot.kinematics(&q).unwrap().jacobian();
            let c = robot.nominal_joint_stiffness.clone().unwrap().map(|k| 1.0 / k);
            let (mut series, mut none) = (Vec::new(), Vec::new());
            for force in [
                [40.0, 0.0, 0.0],
                [-40.0, 0.0, 0.0],
                [0.0, 40.0, 0.0],
                [0.0, -40.0, 0.0],
            ] {
                let f = task_force(&robot, &force);
                let tau = j.transpose() * &f;
                series.push(DMatrix::from_fn(j.nrows(), n, |r, i| j[(r, i)] * tau[i]));
                none.push(load_sensitivity(&j, &DMatrix::zeros(n, n), &c, &f).unwrap());
            }
            assert_eq!(none, series, "{preset}: the sensitivities");
            assert_eq!(
                posture_information(&none, &weight, n),
                posture_information(&series, &weight, n),
                "{preset}: the information matrix"
            );
        }
    }

    #[test]
    fn one_load_has_its_hold_means_variance_and_half_a_zero_plateaus() {
        let t = PlanTiming {
            tracker_noise_ar1: 0.5,
            ..DEFAULT_TIMING
        };
        let mean = |n: usize| t.tracker_noise_m.powi(2) * variance_factor(n, 0.5) / n as f64;
        // 2 s of hold and 0.8 of a 1 s zero plateau at 250 Hz.
        let (hold, zero) = (mean(500), mean(200));
        approx::assert_relative_eq!(
            load_covariance(&t, 1)[(0, 0)],
            hold + 0.5 * zero,
            max_relative = 1e-12
        );
        let s = load_covariance(&t, 3);
        approx::assert_relative_eq!(s[(0, 1)], 0.25 * zero, max_relative = 1e-12);
        assert_eq!((s[(0, 2)], s[(1, 0)]), (0.0, s[(0, 1)]));
    }

    #[test]
    fn the_loaded_sensitivity_is_the_derivative_of_the_loaded_displacement() {
        // One-sided, as the paper loads; on the 7-DOF arm gravity's stiffness is in K_g too.
        for (preset, force) in [
            ("sia10f-planar", [40.0, 0.0, 0.0]),
            ("sia10f-planar", [0.0, 40.0, 0.0]),
            ("iiwa14", [0.0, 40.0, 0.0]),
        ] {
            let (loaded, none, numeric) = sensitivities(preset, force);
            approx::assert_relative_eq!(
                loaded,
                numeric,
                max_relative = 1e-6,
                epsilon = 1e-9 * numeric.amax()
            );
            let change = (&loaded - &none).norm() / none.norm();
            eprintln!("{preset} {force:?}: the loaded sensitivity differs from series by {change:.2e}");
            assert!(change > 1e-6, "{preset}: K_g should change the sensitivity");
        }
    }

    #[test]
    fn bad_requests_are_errors_that_say_why() {
        let mut opts = PlanOptions::new("sia10f-planar".into());
        opts.loads = vec!["w+".into()];
        assert!(plan(&opts).unwrap_err().to_string().contains("`w+`"));
        let mut opts = PlanOptions::new("sia10f-planar".into());
        opts.at_m = Some(vec![5.0, 5.0]);
        assert!(plan(&opts).unwrap_err().to_string().contains("does not reach"));
        let mut opts = PlanOptions::new("sia10f-planar".into());
        opts.postures = 500;
        assert!(plan(&opts).unwrap_err().to_string().contains("asked for"));
        let mut opts = PlanOptions::new("sia10f-planar".into());
        opts.timing.tracker_noise_ar1 = Some(1.0);
        assert!(plan(&opts).is_err());
    }

    #[test]
    fn a_plan_file_round_trips_and_is_never_written_over() {
        let report = plan(&PlanOptions::new("sia10f-planar".into())).unwrap();
        let path = std::env::temp_dir().join(format!("nullstiff-plan-{}.toml", std::process::id()));
        let _ = std::fs::remove_file(&path);
        let written = report.plan(None);
        write_plan(&written, &path).unwrap();
        let read: Plan = toml::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        assert_eq!(read, written);
        let err = write_plan(&written, &path).unwrap_err();
        assert!(err.to_string().contains("exists already"), "{err}");
        std::fs::remove_file(&path).unwrap();
    }
}
