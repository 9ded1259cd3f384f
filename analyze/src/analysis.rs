//! The whole analysis of one or many recordings: fits, comparison with the model, null-space optimum.

use std::path::Path;

use nalgebra::{DMatrix, DVector};
use nullstiff_model::{
    Criterion, JointStiffnessChoice, Robot, RobotDescription, SelfMotionOptions, StiffnessMap,
    optimize_self_motion, self_motion_coordinate,
};
use nullstiff_schemas::metadata::{GROUND_TRUTH_RECORD, GroundTruth, RECORDER_SUMMARY_RECORD};
use nullstiff_schemas::results::row_major::RowMajor;
pub use nullstiff_schemas::results::{ComparedPosture, Comparison, CriterionOptimum, FileFit, Optimum};

use crate::compare::{
    JointStiffness, identify, predict_cct, predict_series, relative_error, stiffness_for_cct,
};
use crate::error::{AnalyzeError, Result};
use crate::fit::{PostureFit, fit_posture, task_components};
use crate::read::{Recording, TopicMap, read_recording};
use crate::segment::{SegmentOptions, align, segment};

/// A loop wider than this share of a load's displacement is reported with its cause.
pub const LOOP_WARNING_FRACTION: f64 = 0.05;

/// What an analysis needs besides the files.
#[derive(Debug, Clone, Default)]
pub struct AnalysisOptions {
    /// `--topic ROLE=NAME` mapping.
    pub topics: TopicMap,
    /// `--robot`: overrides the robot the file describes.
    pub robot: Option<String>,
    /// Segmentation thresholds.
    pub segment: SegmentOptions,
}

/// The robot of a recording: `--robot` if given, else the description attached to the file, else the
/// preset its trial metadata names.
pub fn robot_for(rec: &Recording, flag: Option<&str>) -> Result<Robot> {
    if let Some(spec) = flag {
        return crate::robot::load_robot(spec);
    }
    let attached = RobotDescription::from_files(rec.extras.robot_description_files()).map_err(|source| {
        AnalyzeError::AttachedRobot {
            path: rec.path.clone(),
            source,
        }
    })?;
    if let Some(description) = attached {
        return Ok(description.into_robot());
    }
    match rec
        .extras
        .trial()
        .map(|t| t.robot_preset)
        .filter(|p| !p.is_empty())
    {
        Some(preset) => crate::robot::load_robot(&preset),
        None => Err(AnalyzeError::NoRobot {
            path: rec.path.clone(),
        }),
    }
}

/// Reads, aligns, segments and fits one file.
pub fn fit_file(path: &Path, opts: &AnalysisOptions) -> Result<(FileFit, Robot)> {
    fit_recording(&read_recording(path, &opts.topics)?, opts)
}

/// [`fit_file`] on a recording already read.
pub fn fit_recording(rec: &Recording, opts: &AnalysisOptions) -> Result<(FileFit, Robot)> {
    let robot = robot_for(rec, opts.robot.as_deref())?;
    let components = task_components(&robot)?;
    let (aligned, mut warnings) = align(rec, &robot)?;
    let (segments, how) = segment(rec, &aligned, &opts.segment)?;
    let damaged = !rec.warnings.is_empty();
    let mut postures = Vec::with_capacity(segments.len());
    let mut all_warnings = rec.warnings.clone();
    for s in &segments {
        match fit_posture(&aligned, s, &components) {
            Ok(fit) => postures.push(fit),
            // A truncated recording may end inside a posture: keep what is complete.
            Err(e) if damaged => all_warnings.push(format!("posture {} skipped: {e}", s.index)),
            Err(e) => return Err(e),
        }
    }
    if postures.is_empty() {
        return Err(AnalyzeError::Segmentation(format!(
            "no posture of `{}` could be fitted",
            rec.path
        )));
    }
    all_warnings.append(&mut warnings);
    for p in &postures {
        if p.r2 < 0.99 {
            all_warnings.push(format!("posture {}: poor fit, R² = {:.4}", p.index, p.r2));
        }
        for h in p
            .hysteresis
            .iter()
            .filter(|h| h.loop_fraction > LOOP_WARNING_FRACTION)
        {
            all_warnings.push(format!(
                "posture {}, load {}: the loading and unloading ramps are {:.1} % of the displacement apart \
                 (loop {:.1} µm, set {:.1} µm after unloading): joint friction or backlash. The secant Kx \
                 from the holds is stiffer than the elastic Kx from the loop's mid-line{}",
                p.index,
                h.label,
                100.0 * h.loop_fraction,
                1e6 * h.loop_width_m,
                1e6 * h.set_m,
                if p.kx_elastic.is_some() {
                    " (kx_elastic)"
                } else {
                    "; the ramps were too short for it"
                }
            ));
        }
        if p.load_condition > 10.0 {
            all_warnings.push(format!(
                "posture {}: ill-conditioned load set (condition {:.1})",
                p.index, p.load_condition
            ));
        }
    }
    let ground_truth = match rec.extras.ground_truth() {
        Ok(truth) => truth.and_then(|t| match check_ground_truth(&t, &robot) {
            Ok(()) => Some(t),
            Err(why) => {
                all_warnings.push(format!("{GROUND_TRUTH_RECORD} skipped: {why}"));
                None
            }
        }),
        Err(e) => {
            all_warnings.push(format!("{GROUND_TRUTH_RECORD} skipped: {e}"));
            None
        }
    };
    let recorder_summary = match rec.extras.recorder_summary() {
        Ok(summary) => summary,
        Err(e) => {
            all_warnings.push(format!("{RECORDER_SUMMARY_RECORD} skipped: {e}"));
            None
        }
    };
    Ok((
        FileFit {
            file: rec.path.clone(),
            robot: robot.name.clone(),
            task: robot.task().name(),
            segmentation: how.to_string(),
            postures,
            warnings: all_warnings,
            trial: rec.extras.trial(),
            ground_truth,
            recorder_summary,
        },
        robot,
    ))
}

/// Whether a file's ground truth fits the robot it is analysed with: one stiffness per joint, and
/// per posture one angle per joint and a square, finite Kx of the task's size.
fn check_ground_truth(truth: &GroundTruth, robot: &Robot) -> std::result::Result<(), String> {
    let (dof, m) = (robot.dof(), robot.task().dim());
    let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
    if truth.joint_stiffness_nm_per_rad.len() != dof || !finite(&truth.joint_stiffness_nm_per_rad) {
        return Err(format!(
            "{} finite joint stiffnesses expected, found {:?}",
            dof, truth.joint_stiffness_nm_per_rad
        ));
    }
    for p in &truth.postures {
        if p.q_rad.len() != dof || !finite(&p.q_rad) {
            return Err(format!("posture {}: {dof} finite joint angles expected", p.index));
        }
        if p.kx_n_per_m.len() != m || p.kx_n_per_m.iter().any(|row| row.len() != m || !finite(row)) {
            return Err(format!("posture {}: Kx must be a finite {m}×{m} matrix", p.index));
        }
    }
    Ok(())
}

/// A comparison with what it was computed from.
#[derive(Debug, Clone)]
pub struct Analysis {
    /// The results, as `compare --json` prints them and the report draws them.
    pub comparison: Comparison,
    /// The per-file fits (their postures are repeated in the comparison).
    pub files: Vec<FileFit>,
    /// The robot model used.
    pub robot: Robot,
}

/// Where the joint stiffness of a comparison comes from.
#[derive(Debug, Clone)]
pub enum StiffnessSource {
    /// The robot's nominal stiffness, or this one when given.
    Nominal(Option<DVector<f64>>),
    /// Identified from all postures.
    Identified,
}

/// The true Kx of posture `index` of a synthetic trial, when the file has one of the fit's shape.
pub fn true_kx(file: &FileFit, fit: &PostureFit) -> Option<DMatrix<f64>> {
    let truth = file.ground_truth.as_ref()?;
    let posture = truth.postures.iter().find(|p| p.index as usize == fit.index)?;
    DMatrix::from_row_major(posture.kx_n_per_m.clone())
        .ok()
        .filter(|k| k.shape() == fit.kx.shape())
}

/// Compares every posture of `files` with the model; optionally finds the optimum for `kxd`.
pub fn compare_files(
    files: &[&Path],
    opts: &AnalysisOptions,
    source: &StiffnessSource,
    kxd: Option<&DMatrix<f64>>,
) -> Result<Analysis> {
    let mut fits = Vec::new();
    let mut robot: Option<Robot> = None;
    for path in files {
        let (fit, r) = fit_file(path, opts)?;
        if let Some(first) = &robot
            && (first.dof() != r.dof() || first.task() != r.task())
        {
            return Err(AnalyzeError::MixedRobots {
                first: first.name.clone(),
                other: r.name.clone(),
                file: fit.file.clone(),
            });
        }
        robot.get_or_insert(r);
        fits.push(fit);
    }
    let robot = robot.ok_or(AnalyzeError::NoFiles)?;
    let all: Vec<PostureFit> = fits.iter().flat_map(|f| f.postures.iter().cloned()).collect();
    let nominal = robot.nominal_joint_stiffness.clone();
    let joint_stiffness = match source {
        StiffnessSource::Identified => identify(&robot, &all)?,
        StiffnessSource::Nominal(Some(k)) => {
            nullstiff_model::check_joint_stiffness(k, robot.dof())?;
            JointStiffness::nominal(k)
        }
        StiffnessSource::Nominal(None) => {
            JointStiffness::nominal(nominal.as_ref().ok_or(AnalyzeError::NoJointStiffness)?)
        }
    };
    let compliances = joint_stiffness.compliances();
    let k_cct = stiffness_for_cct(&joint_stiffness, nominal.as_ref());
    let mut postures = Vec::new();
    for file in &fits {
        for fit in &file.postures {
            let predicted = predict_series(&robot, &fit.q, &compliances)?;
            let loads: Vec<DVector<f64>> = fit.loads.iter().map(|l| l.force_n.clone()).collect();
            let cct = predict_cct(&robot, &fit.q, &k_cct, &loads)?;
            let truth = true_kx(file, fit);
            postures.push(ComparedPosture {
                file: file.file.clone(),
                error_rel: relative_error(&fit.kx, &predicted),
                error_rel_cct: relative_error(&fit.kx, &cct),
                kx_predicted: predicted,
                kx_predicted_cct: cct,
                self_motion_coordinate: self_motion_coordinate(&robot, &fit.q)?,
                error_rel_true: truth.as_ref().map(|t| relative_error(&fit.kx, t)),
                kx_true: truth,
                fit: fit.clone(),
            });
        }
    }
    let optimum = match (kxd, postures.first()) {
        (Some(kxd), Some(first)) => Some(optimum(&robot, &first.fit.q, kxd, &k_cct)?),
        _ => None,
    };
    let warnings = fits
        .iter()
        .flat_map(|f| f.warnings.iter().map(move |w| format!("{}: {w}", f.file)))
        .collect();
    Ok(Analysis {
        comparison: Comparison {
            postures,
            joint_stiffness,
            optimum,
            robot: robot.name.clone(),
            task: robot.task().name(),
            warnings,
        },
        files: fits,
        robot,
    })
}

/// The optimum posture on the self-motion manifold of `q0`'s TCP point, for both criteria.
pub fn optimum(
    robot: &Robot,
    q0: &DVector<f64>,
    kxd: &DMatrix<f64>,
    k_joint: &DVector<f64>,
) -> Result<Optimum> {
    let m = robot.task().dim();
    if kxd.shape() != (m, m) {
        return Err(AnalyzeError::BadKxd {
            expected: m,
            found: kxd.nrows(),
        });
    }
    let criteria = [
        Criterion::OffDiagonal { kxd: kxd.clone() },
        Criterion::Mismatch {
            kxd: kxd.clone(),
            joint_stiffness: JointStiffnessChoice::Given(k_joint.clone()),
            map: StiffnessMap::SeriesCompliance,
        },
    ];
    let mut optima = Vec::new();
    for criterion in &criteria {
        let o = optimize_self_motion(robot, q0, criterion, &SelfMotionOptions::default())?;
        let q = DVector::from_vec(o.q);
        let j = robot.kinematics(&q)?.jacobian();
        let kx = nullstiff_model::tcp_stiffness(&j, k_joint, StiffnessMap::SeriesCompliance)?;
        optima.push(CriterionOptimum {
            criterion: criterion.name().to_string(),
            self_motion_coordinate: self_motion_coordinate(robot, &q)?,
            q,
            value: o.value,
            start_value: o.start_value,
            kx_predicted: kx,
            curve: o.curve,
        });
    }
    Ok(Optimum {
        kxd: kxd.clone(),
        optima,
    })
}
