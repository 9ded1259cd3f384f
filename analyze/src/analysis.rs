//! The whole analysis of one or many recordings: fits, comparison with the model, null-space optimum.

use std::path::{Path, PathBuf};

use nalgebra::{DMatrix, DVector};
use nullstiff_model::{
    Criterion, JointStiffnessChoice, Robot, RobotDescription, SelfMotionOptions, StiffnessMap,
    optimize_self_motion, self_motion_coordinate,
};
use nullstiff_schemas::file::FileExtras;
use nullstiff_schemas::metadata::{GROUND_TRUTH_RECORD, GroundTruth, RECORDER_SUMMARY_RECORD};
use nullstiff_schemas::results::row_major::RowMajor;
pub use nullstiff_schemas::results::{
    ComparedPosture, Comparison, CriterionOptimum, FileFit, Optimum, VerifiedOptimum,
};

use crate::compare::{
    JointStiffness, bound_warning, identify_from_rows, leave_one_out, posture_rows, predict_cct,
    predict_series, relative_error, weighting_warning,
};
use crate::error::{AnalyzeError, Result};
use crate::fit::{Hysteresis, HysteresisCause, PostureFit, Z95, fit_posture, task_components};
use crate::read::{
    PostureStream, PostureWindows, Recording, StreamSegmentation, Streamed, TopicMap, align, read_recording,
    segment,
};
use crate::robot::RobotSpec;
use crate::segment::{
    Aligned, MeanJoints, PostureSegment, SegmentOptions, Span, align_rows, posture_of_events,
    posture_of_samples,
};

/// A loop wider than this share of a load's displacement is reported with its cause.
pub const LOOP_WARNING_FRACTION: f64 = 0.05;

/// What an analysis needs besides the files.
#[derive(Debug, Clone, Default)]
pub struct AnalysisOptions {
    /// `--topic ROLE=NAME` mapping.
    pub topics: TopicMap,
    /// `--robot` (and `--tip`): overrides the robot the file describes.
    pub robot: Option<RobotSpec>,
    /// Segmentation thresholds.
    pub segment: SegmentOptions,
}

/// The robot of a recording: `--robot` if given, else the description attached to the file, else the
/// preset its trial metadata names.
pub fn robot_for(rec: &Recording, flag: Option<&RobotSpec>) -> Result<Robot> {
    robot_of(&rec.path, &rec.extras, flag)
}

/// [`robot_for`] from a file's metadata and attachments.
fn robot_of(path: &str, extras: &FileExtras, flag: Option<&RobotSpec>) -> Result<Robot> {
    if let Some(spec) = flag {
        return crate::robot::load_robot(spec);
    }
    let attached = RobotDescription::from_files(extras.robot_description_files()).map_err(|source| {
        AnalyzeError::AttachedRobot {
            path: path.to_string(),
            source,
        }
    })?;
    if let Some(description) = attached {
        return Ok(description.into_robot());
    }
    match extras.trial().map(|t| t.robot_preset).filter(|p| !p.is_empty()) {
        Some(preset) => crate::robot::load_robot(&preset.into()),
        None => Err(AnalyzeError::NoRobot {
            path: path.to_string(),
        }),
    }
}

/// Reads, aligns, segments and fits one file. An indexed file is read posture by posture
/// ([`PostureStream`]), in memory that grows with its longest posture; any other file, or one the
/// stream finds irregular, is read whole. Both give the same results.
pub fn fit_file(path: &Path, opts: &AnalysisOptions) -> Result<(FileFit, Robot)> {
    if let Ok(Some(stream)) = PostureStream::open(path, &opts.topics)
        // Whatever the stream cannot finish, the whole-file reader decides (its error, if any).
        && let Ok(Some(fit)) = fit_streamed(stream, opts)
    {
        return Ok(fit);
    }
    fit_recording(&read_recording(path, &opts.topics)?, opts)
}

/// [`fit_file`] posture by posture: each posture's rows are aligned, segmented (by its events, or by
/// the force magnitude where the joints' motion found it) and fitted, then dropped. `None` where the
/// file must be read whole.
pub fn fit_streamed(stream: PostureStream, opts: &AnalysisOptions) -> Result<Option<(FileFit, Robot)>> {
    let path = stream.path().to_string();
    let robot = robot_of(&path, stream.extras(), opts.robot.as_ref())?;
    let components = task_components(&robot)?;
    let (segmentation, how) = match stream.has_events() && !opts.segment.ignore_events {
        true => (StreamSegmentation::Events, "events"),
        false => (StreamSegmentation::Automatic(opts.segment), "automatic"),
    };
    // The postures are aligned and segmented as they are cut, and fitted on a thread of their own
    // while the stream reads on: one posture is fitted while the next is read and aligned, and
    // handed over when the fitter is done (no third one waits: a posture's aligned samples are tens
    // of MB). The joints are not copied per sample: a segment's mean is taken from the stream's.
    let (send, receive) = std::sync::mpsc::sync_channel::<(PostureSegment, Aligned)>(0);
    let mut align_warnings = None;
    let mut segment_warnings = Vec::new();
    let (streamed, fitted) = std::thread::scope(|scope| {
        let fitter = scope.spawn(|| -> Result<Vec<PostureFit>> {
            receive
                .into_iter()
                .map(|(segment, aligned)| fit_posture(&aligned, &segment, &components))
                .collect()
        });
        let mut segmented = 0;
        // A send fails once the fitter has stopped at an error; its error is the one returned.
        let streamed = stream.run(segmentation, |rows| {
            let (aligned, joints, warnings) = align_rows(&rows.streams, &robot)?;
            align_warnings.get_or_insert(warnings);
            let mean = MeanJoints::Streams(&joints, &rows.streams);
            let segment = match rows.windows {
                PostureWindows::Events { index, windows } => {
                    Some(posture_of_events(index, &windows, &aligned, mean)?)
                        .filter(|s| !s.plateaus.is_empty())
                }
                PostureWindows::Automatic => {
                    let all = Span {
                        start: 0,
                        end: aligned.t_ns.len(),
                    };
                    posture_of_samples(segmented, &aligned, all, mean)?
                }
            };
            let Some(segment) = segment else {
                return Ok(());
            };
            segmented += 1;
            segment_warnings.extend(segment.warnings.iter().cloned());
            send.send((segment, aligned))
                .map_err(|_| AnalyzeError::Segmentation("the posture fitter stopped".into()))
        });
        drop(send);
        let fitted = fitter
            .join()
            .unwrap_or_else(|_| Err(AnalyzeError::Segmentation("the posture fitter failed".into())));
        (streamed, fitted)
    });
    let postures = fitted?;
    let streamed = streamed?;
    let Streamed::Done(end) = streamed else {
        return Ok(None);
    };
    if postures.is_empty() {
        return Ok(None);
    }
    let mut warnings = end.warnings;
    warnings.extend(align_warnings.unwrap_or_default());
    warnings.extend(segment_warnings);
    Ok(Some(file_fit(&path, &end.extras, robot, how, postures, warnings)))
}

/// [`fit_file`] on a recording already read.
pub fn fit_recording(rec: &Recording, opts: &AnalysisOptions) -> Result<(FileFit, Robot)> {
    let robot = robot_for(rec, opts.robot.as_ref())?;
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
    all_warnings.extend(segments.iter().flat_map(|s| s.warnings.iter().cloned()));
    Ok(file_fit(
        &rec.path,
        &rec.extras,
        robot,
        how,
        postures,
        all_warnings,
    ))
}

/// A file's fit from its postures' fits and the warnings of reading and aligning it; the posture
/// warnings and the file's ground truth and recorder summary are added here.
fn file_fit(
    path: &str,
    extras: &FileExtras,
    robot: Robot,
    how: &str,
    postures: Vec<PostureFit>,
    mut all_warnings: Vec<String>,
) -> (FileFit, Robot) {
    for p in &postures {
        all_warnings.extend(posture_warnings(p));
    }
    let ground_truth = match extras.ground_truth() {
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
    let recorder_summary = match extras.recorder_summary() {
        Ok(summary) => summary,
        Err(e) => {
            all_warnings.push(format!("{RECORDER_SUMMARY_RECORD} skipped: {e}"));
            None
        }
    };
    (
        FileFit {
            file: path.to_string(),
            robot: robot.name.clone(),
            task: robot.task().name(),
            segmentation: how.to_string(),
            postures,
            warnings: all_warnings,
            trial: extras.trial(),
            ground_truth,
            recorder_summary,
        },
        robot,
    )
}

/// What a posture's fit warns about: a poor R², loops wider than [`LOOP_WARNING_FRACTION`], an
/// ill-conditioned load set. The file's analysis and the live view give the same warnings.
pub fn posture_warnings(p: &PostureFit) -> Vec<String> {
    let mut warnings = Vec::new();
    if p.r2 < 0.99 {
        warnings.push(format!("posture {}: poor fit, R² = {:.4}", p.index, p.r2));
    }
    let wide: Vec<&Hysteresis> = p
        .hysteresis
        .iter()
        .filter(|h| h.loop_fraction > LOOP_WARNING_FRACTION)
        .collect();
    if !wide.is_empty() {
        let loops: Vec<String> = wide
            .iter()
            .map(|h| {
                let set = if h.set_measured {
                    format!("set {:.1} ± {:.1} µm", 1e6 * h.set_m, 1e6 * h.set_stderr_m)
                } else {
                    "no zero plateau after it".to_string()
                };
                format!(
                    "{} {:.1} % (loop {:.1} µm, {set}; {})",
                    h.label,
                    100.0 * h.loop_fraction,
                    1e6 * h.loop_width_m,
                    h.cause
                )
            })
            .collect();
        warnings.push(format!(
            "posture {}: the loading and unloading ramps are apart by more than {:.0} % of the \
             displacement: {}. {}",
            p.index,
            100.0 * LOOP_WARNING_FRACTION,
            loops.join(", "),
            hysteresis_cause(p, &wide)
        ));
    }
    if p.load_condition > 10.0 {
        warnings.push(format!(
            "posture {}: ill-conditioned load set (condition {:.1})",
            p.index, p.load_condition
        ));
    }
    warnings
}

/// What the loops of `wide` say about their cause, and what follows for the secant and elastic Kx:
/// only what the data show.
fn hysteresis_cause(p: &PostureFit, wide: &[&Hysteresis]) -> String {
    let has = |cause| wide.iter().any(|h| h.cause == cause);
    if has(HysteresisCause::FrictionOrBacklash) {
        let stiffer = match (&p.kx_elastic, &p.kx_elastic_stderr) {
            (Some(elastic), Some(elastic_se)) => {
                let names = ["xx", "yy", "zz"];
                let elements: Vec<String> = (0..elastic.nrows().min(3))
                    .filter(|&i| {
                        let se = (elastic_se[(i, i)].powi(2) + p.kx_stderr[(i, i)].powi(2)).sqrt();
                        p.kx[(i, i)] - elastic[(i, i)] > Z95 * se
                    })
                    .map(|i| format!("kx {}", names[i]))
                    .collect();
                if elements.is_empty() {
                    "the elastic Kx from the loops' mid-line (kx_elastic) differs from the secant Kx of the \
                     holds beyond their intervals"
                        .to_string()
                } else {
                    format!(
                        "the secant Kx of the holds is stiffer than the elastic Kx from the loops' mid-line \
                         (kx_elastic) in {}, beyond both intervals; the identification fits a play per joint",
                        elements.join(", ")
                    )
                }
            }
            _ => "the loops' mid-line does not give an elastic Kx that differs from the secant beyond its \
                  interval; the identification fits a play per joint"
                .to_string(),
        };
        format!(
            "Cause: joint friction or backlash, for the zero plateau after a load keeps a set of about half \
             the loop; {stiffer}"
        )
    } else if wide.iter().all(|h| h.cause == HysteresisCause::RateDependent) {
        "Cause: rate-dependent (viscous damping or servo lag): the loops close, with no set after \
         unloading above the noise; the settled holds give the static Kx"
            .to_string()
    } else {
        "The data cannot tell friction or backlash from a rate-dependent loop (viscous damping or servo \
         lag): the set after unloading is neither clearly zero nor clearly half the loop, or was not \
         measured; the secant Kx of the holds is given as measured"
            .to_string()
    }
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

/// Largest joint-space distance (max over joints of the wrapped difference, rad; m for a prismatic
/// joint) between a fit's posture and a ground-truth posture for the two to be matched.
pub const TRUTH_MATCH_TOLERANCE_RAD: f64 = 0.02;

/// How a fitted posture found (or missed) its ground truth.
#[derive(Debug, Clone, PartialEq)]
pub enum TruthMatch {
    /// The file has no ground truth.
    NoTruth,
    /// The true Kx of the matched truth posture (N/m).
    Matched {
        /// Index of the truth posture.
        truth_index: i32,
        /// Its Kx.
        kx: DMatrix<f64>,
    },
    /// The file has ground truth, but none for this posture, for the reason given.
    Unmatched(String),
}

fn joint_distance(a: &DVector<f64>, b: &[f64]) -> f64 {
    if a.len() != b.len() {
        return f64::INFINITY;
    }
    a.iter()
        .zip(b)
        .map(|(x, y)| {
            let d = x - y;
            (d + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
        })
        .map(f64::abs)
        .fold(0.0, f64::max)
}

/// The ground truth of a fitted posture. Event segmentation numbers postures as the trial did, so the
/// truth of the same index is taken, provided its joint vector agrees; automatic segmentation numbers
/// them in the order found, which need not be the trial's (a posture may be missed or split), so the
/// truth posture nearest to the fit's joint vector is taken, within [`TRUTH_MATCH_TOLERANCE_RAD`].
pub fn match_truth(file: &FileFit, fit: &PostureFit) -> TruthMatch {
    let Some(truth) = file.ground_truth.as_ref() else {
        return TruthMatch::NoTruth;
    };
    let candidate = if file.segmentation == "events" {
        truth
            .postures
            .iter()
            .find(|p| usize::try_from(p.index).ok() == Some(fit.index))
    } else {
        truth
            .postures
            .iter()
            .min_by(|a, b| joint_distance(&fit.q, &a.q_rad).total_cmp(&joint_distance(&fit.q, &b.q_rad)))
    };
    let Some(posture) = candidate else {
        return TruthMatch::Unmatched(format!(
            "posture {}: the ground truth has no posture of that index",
            fit.index
        ));
    };
    let distance = joint_distance(&fit.q, &posture.q_rad);
    if distance.is_nan() || distance > TRUTH_MATCH_TOLERANCE_RAD {
        return TruthMatch::Unmatched(format!(
            "posture {}: no ground-truth posture within {TRUTH_MATCH_TOLERANCE_RAD} rad of its joint vector              (nearest: truth posture {}, {distance:.4} rad away); compared without truth",
            fit.index, posture.index
        ));
    }
    match DMatrix::from_row_major(posture.kx_n_per_m.clone()) {
        Ok(kx) if kx.shape() == fit.kx.shape() => TruthMatch::Matched {
            truth_index: posture.index,
            kx,
        },
        _ => TruthMatch::Unmatched(format!(
            "posture {}: the true Kx of truth posture {} is not of the fit's shape",
            fit.index, posture.index
        )),
    }
}

/// The true Kx of a fitted posture of a synthetic trial, as [`match_truth`] finds it.
pub fn true_kx(file: &FileFit, fit: &PostureFit) -> Option<DMatrix<f64>> {
    match match_truth(file, fit) {
        TruthMatch::Matched { kx, .. } => Some(kx),
        _ => None,
    }
}

/// Compares every posture of `files` with the model; optionally finds the optimum for `kxd`.
pub fn compare_files(
    files: &[&Path],
    opts: &AnalysisOptions,
    source: &StiffnessSource,
    kxd: Option<&DMatrix<f64>>,
) -> Result<Analysis> {
    let (fits, robot) = fit_files(files, opts)?;
    compare_fits(fits, robot, source, kxd)
}

/// Every file's fit, and the robot they share.
pub fn fit_files(files: &[&Path], opts: &AnalysisOptions) -> Result<(Vec<FileFit>, Robot)> {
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
    Ok((fits, robot.ok_or(AnalyzeError::NoFiles)?))
}

/// Where the posture measured at the optimum comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum VerifySource {
    /// A recording of its own (`--verify FILE`: `acquire run` of `analyze plan --optimum-of`).
    File(PathBuf),
    /// The postures from this index on, in the recordings analysed (`--verify-from N`: `acquire run
    /// --verify-kxd` records the optimum after the N planned postures).
    From(usize),
}

/// The posture at the optimum, taken out of `fits` for [`VerifySource::From`] so that it is verified,
/// not identified from; with the file it came from.
pub fn hold_out(fits: &mut [FileFit], verify: &VerifySource) -> Result<Option<(String, PostureFit)>> {
    let VerifySource::From(from) = *verify else {
        return Ok(None);
    };
    let mut held = None;
    for f in fits.iter_mut() {
        let (keep, out): (Vec<PostureFit>, Vec<PostureFit>) = std::mem::take(&mut f.postures)
            .into_iter()
            .partition(|p| p.index < from);
        f.postures = keep;
        if held.is_none() {
            held = out.into_iter().next().map(|p| (f.file.clone(), p));
        }
    }
    match held {
        Some(held) => Ok(Some(held)),
        None => Err(AnalyzeError::Verify {
            file: fits.first().map(|f| f.file.clone()).unwrap_or_default(),
            why: format!("--verify-from {from}: no posture from index {from} on"),
        }),
    }
}

/// Sets the optimum's measurement from `verify` (with the posture [`hold_out`] took) on `analysis`.
pub fn attach_verified(
    analysis: &mut Analysis,
    verify: &VerifySource,
    held: Option<(String, PostureFit)>,
    opts: &AnalysisOptions,
) -> Result<()> {
    let verified = match (verify, held) {
        (VerifySource::File(path), _) => verify_optimum(analysis, path, opts)?,
        (VerifySource::From(_), Some((file, fit))) => {
            verify_fit(&analysis.robot, &analysis.comparison, &fit, &file)?
        }
        (VerifySource::From(from), None) => {
            return Err(AnalyzeError::Verify {
                file: String::new(),
                why: format!("--verify-from {from}: no posture held out"),
            });
        }
    };
    if let Some(o) = analysis.comparison.optimum.as_mut() {
        o.verified = Some(verified);
    }
    Ok(())
}

/// [`compare_files`] on fits already made.
pub fn compare_fits(
    fits: Vec<FileFit>,
    robot: Robot,
    source: &StiffnessSource,
    kxd: Option<&DMatrix<f64>>,
) -> Result<Analysis> {
    if let Some(kxd) = kxd {
        check_kxd(kxd, Some(robot.task().dim()))?;
    }
    let mut warnings: Vec<String> = fits
        .iter()
        .flat_map(|f| f.warnings.iter().map(move |w| format!("{}: {w}", f.file)))
        .collect();
    let all: Vec<PostureFit> = fits.iter().flat_map(|f| f.postures.iter().cloned()).collect();
    let rows = all
        .iter()
        .map(|f| posture_rows(&robot, f))
        .collect::<Result<Vec<_>>>()?;
    warnings.extend(weighting_warning(&rows));
    let joint_stiffness = match source {
        StiffnessSource::Identified => {
            let (js, model_warnings) = identify_from_rows(&robot, &all, &rows)?;
            warnings.extend(model_warnings);
            js
        }
        StiffnessSource::Nominal(Some(k)) => {
            nullstiff_model::check_joint_stiffness(k, robot.dof())?;
            JointStiffness::nominal(k)
        }
        StiffnessSource::Nominal(None) => JointStiffness::nominal(
            robot
                .nominal_joint_stiffness
                .as_ref()
                .ok_or(AnalyzeError::NoJointStiffness)?,
        ),
    };
    warnings.extend(bound_warning(&robot, &joint_stiffness));
    let loo = leave_one_out(&robot, &rows, &all);
    warnings.extend(loo.warnings);
    // One rule for joints at the bound: rigid, in the series and in the loaded prediction alike.
    let compliances = joint_stiffness.compliances();
    let k_model = joint_stiffness.finite_stiffness();
    let mut postures = Vec::new();
    let mut loo_predictions = loo.predictions.into_iter();
    for file in &fits {
        for fit in &file.postures {
            let predicted = predict_series(&robot, &fit.q, &compliances)?;
            let forces: Vec<DVector<f64>> = fit.loads.iter().map(|l| l.force_n.clone()).collect();
            let cct = match predict_cct(&robot, &fit.q, &k_model, &forces)? {
                Some(cct) => cct,
                None => {
                    warnings.push(format!(
                        "{}: posture {}: its loads do not determine C, so the CCT column repeats the series                          prediction",
                        file.file, fit.index
                    ));
                    predicted.clone()
                }
            };
            let truth = match match_truth(file, fit) {
                TruthMatch::Matched { kx, .. } => Some(kx),
                TruthMatch::NoTruth => None,
                TruthMatch::Unmatched(why) => {
                    warnings.push(format!("{}: {why}", file.file));
                    None
                }
            };
            let loo = loo_predictions.next().flatten();
            postures.push(ComparedPosture {
                file: file.file.clone(),
                error_rel: relative_error(&fit.kx, &predicted),
                error_rel_cct: relative_error(&fit.kx, &cct),
                kx_predicted: predicted,
                kx_predicted_cct: cct,
                self_motion_coordinate: self_motion_coordinate(&robot, &fit.q)?,
                error_rel_true: truth.as_ref().map(|t| relative_error(&fit.kx, t)),
                kx_true: truth,
                error_rel_loo: loo.as_ref().map(|l| relative_error(&fit.kx, l)),
                kx_predicted_loo: loo,
                fit: fit.clone(),
            });
        }
    }
    let optimum = match (kxd, postures.first()) {
        (Some(kxd), Some(first)) => Some(optimum(&robot, &first.fit.q, kxd, &k_model)?),
        _ => None,
    };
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

/// Relative tolerance of the symmetry check of Kxd, against its largest entry.
pub const KXD_SYMMETRY_TOLERANCE: f64 = 1e-9;

/// Checks a desired TCP stiffness: finite, square of the task's dimension (when known), symmetric
/// within [`KXD_SYMMETRY_TOLERANCE`] and positive definite.
pub fn check_kxd(kxd: &DMatrix<f64>, task_dim: Option<usize>) -> Result<()> {
    let m = task_dim.unwrap_or(kxd.nrows());
    if kxd.shape() != (m, m) {
        return Err(AnalyzeError::BadKxd {
            expected: m,
            found: kxd.nrows(),
        });
    }
    if let Some(at) = kxd.iter().position(|v| !v.is_finite()) {
        return Err(AnalyzeError::KxdNotFinite {
            row: at % m,
            col: at / m,
        });
    }
    let scale = kxd.amax();
    for r in 0..m {
        for c in r + 1..m {
            let (upper, lower) = (kxd[(r, c)], kxd[(c, r)]);
            if (upper - lower).abs() > KXD_SYMMETRY_TOLERANCE * scale {
                return Err(AnalyzeError::KxdNotSymmetric {
                    row: r,
                    col: c,
                    upper,
                    lower,
                    tolerance: KXD_SYMMETRY_TOLERANCE,
                });
            }
        }
    }
    let min_eigenvalue = ((kxd + kxd.transpose()) * 0.5)
        .symmetric_eigenvalues()
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min);
    if m == 0 || min_eigenvalue.is_nan() || min_eigenvalue <= 0.0 {
        return Err(AnalyzeError::KxdNotPositiveDefinite {
            min_eigenvalue: if m == 0 { 0.0 } else { min_eigenvalue },
        });
    }
    Ok(())
}

/// The optimum posture on the self-motion manifold of `q0`'s TCP point, for both criteria.
pub fn optimum(
    robot: &Robot,
    q0: &DVector<f64>,
    kxd: &DMatrix<f64>,
    k_joint: &DVector<f64>,
) -> Result<Optimum> {
    check_kxd(kxd, Some(robot.task().dim()))?;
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
        verified: None,
    })
}

/// The optimum of `analysis` measured by the first posture of the recording `path` (made at the
/// optimum, after the postures the joint stiffness was identified from): the measured Kx against the
/// prediction there, each with its interval.
///
/// The prediction is the loaded (CCT) model's for the recording's loads, the series one where they do
/// not determine it. Its standard errors propagate the covariance of the identified compliances by
/// the delta method, ∂Kx/∂cᵢ = −Kx Jᵢ Jᵢᵀ Kx.
pub fn verify_optimum(analysis: &Analysis, path: &Path, opts: &AnalysisOptions) -> Result<VerifiedOptimum> {
    let (file, _) = fit_file(path, opts)?;
    let fit = file.postures.first().ok_or_else(|| AnalyzeError::Verify {
        file: path.display().to_string(),
        why: "the recording has no posture".into(),
    })?;
    verify_fit(&analysis.robot, &analysis.comparison, fit, &file.file)
}

/// [`verify_optimum`] of a posture fitted already, from the recording (or live source) `file`.
pub fn verify_fit(robot: &Robot, c: &Comparison, fit: &PostureFit, file: &str) -> Result<VerifiedOptimum> {
    let optimum = c.optimum.as_ref().ok_or_else(|| AnalyzeError::Verify {
        file: file.to_owned(),
        why: "no optimum to verify: give --kxd".into(),
    })?;
    let target = optimum
        .optima
        .iter()
        .find(|o| o.criterion == "mismatch")
        .or(optimum.optima.first())
        .map(|o| o.q.clone())
        .unwrap_or_else(|| fit.q.clone());
    if target.len() != fit.q.len() {
        return Err(AnalyzeError::Verify {
            file: file.to_owned(),
            why: format!(
                "its posture has {} joints, the robot {}",
                fit.q.len(),
                target.len()
            ),
        });
    }
    let compliances = c.joint_stiffness.compliances();
    let k_model = c.joint_stiffness.finite_stiffness();
    let forces: Vec<DVector<f64>> = fit.loads.iter().map(|l| l.force_n.clone()).collect();
    let series = predict_series(robot, &fit.q, &compliances)?;
    let predicted = predict_cct(robot, &fit.q, &k_model, &forces)?.unwrap_or_else(|| series.clone());
    let j = robot.kinematics(&fit.q)?.jacobian();
    let n = robot.dof();
    let derivative: Vec<DMatrix<f64>> = (0..n)
        .map(|i| {
            let column = j.column(i);
            -(&series * column * column.transpose() * &series)
        })
        .collect();
    // Identified stiffness carries its covariance; a nominal one is taken as exact.
    let covariance = c
        .joint_stiffness
        .compliance_covariance
        .clone()
        .unwrap_or_else(|| DMatrix::zeros(n, n));
    let mut variance = DMatrix::zeros(series.nrows(), series.ncols());
    for a in 0..n {
        for b in 0..n {
            if covariance[(a, b)] != 0.0 {
                variance += derivative[a].component_mul(&derivative[b]) * covariance[(a, b)];
            }
        }
    }
    let predicted_stderr = variance.map(f64::sqrt);
    let within = |a: &DMatrix<f64>, b: &DMatrix<f64>, se: &DMatrix<f64>| {
        a.iter()
            .zip(b.iter())
            .zip(se.iter())
            .all(|((a, b), se)| (a - b).abs() <= Z95 * se)
    };
    let combined = fit.kx_stderr.zip_map(&predicted_stderr, |a, b| a.hypot(b));
    Ok(VerifiedOptimum {
        file: file.to_owned(),
        distance_rad: (&fit.q - &target).amax(),
        q: fit.q.clone(),
        error_rel: relative_error(&fit.kx, &predicted),
        kxd_error_rel: relative_error(&fit.kx, &optimum.kxd),
        prediction_within_interval: within(&fit.kx, &predicted, &combined),
        kxd_within_interval: within(&optimum.kxd, &fit.kx, &fit.kx_stderr),
        kx_predicted: predicted,
        kx_predicted_stderr: predicted_stderr,
        kx_measured: fit.kx.clone(),
        kx_measured_stderr: fit.kx_stderr.clone(),
    })
}

#[cfg(test)]
mod verify_tests;

#[cfg(test)]
mod tests {
    use nalgebra::{dmatrix, dvector};
    use nullstiff_schemas::metadata::PostureTruth;

    use super::*;

    fn truth_posture(index: i32, q: [f64; 3], kxx: f64) -> PostureTruth {
        PostureTruth {
            index,
            q_rad: q.to_vec(),
            kx_n_per_m: vec![vec![kxx, 0.0], vec![0.0, 1.0]],
            task: "xy".into(),
            ..PostureTruth::default()
        }
    }

    fn file(segmentation: &str) -> FileFit {
        FileFit {
            segmentation: segmentation.into(),
            ground_truth: Some(GroundTruth {
                joint_stiffness_nm_per_rad: vec![1.0; 3],
                postures: vec![
                    truth_posture(0, [0.3, 1.2, -0.9], 100.0),
                    truth_posture(1, [0.5, 0.8, 0.4], 200.0),
                    truth_posture(2, [-0.2, 1.5, 1.0], 300.0),
                ],
                ..GroundTruth::default()
            }),
            ..FileFit::default()
        }
    }

    fn fit(index: usize, q: DVector<f64>) -> PostureFit {
        PostureFit {
            index,
            q,
            kx: DMatrix::identity(2, 2),
            ..PostureFit::default()
        }
    }

    #[test]
    fn automatic_segmentation_matches_truth_by_joint_vector_not_index() {
        let f = file("automatic");
        // The segmenter missed truth posture 0: its posture 0 is the trial's posture 1, measured
        // 3 mrad off (and one joint wrapped by a full turn).
        let found = fit(0, dvector![0.503, 0.8 - std::f64::consts::TAU, 0.399]);
        match match_truth(&f, &found) {
            TruthMatch::Matched { truth_index, kx } => {
                assert_eq!(truth_index, 1);
                assert_eq!(kx, dmatrix![200.0, 0.0; 0.0, 1.0]);
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(true_kx(&f, &found).unwrap()[(0, 0)], 200.0);
        // A posture far from every truth posture gets none, and says how far the nearest is.
        let stray = fit(1, dvector![1.0, 0.0, 0.0]);
        match match_truth(&f, &stray) {
            TruthMatch::Unmatched(why) => {
                assert!(
                    why.starts_with("posture 1: no ground-truth posture within 0.02 rad"),
                    "{why}"
                )
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(true_kx(&f, &stray), None);
    }

    #[test]
    fn event_segmentation_matches_by_index_and_checks_the_joint_vector() {
        let f = file("events");
        assert_eq!(
            true_kx(&f, &fit(2, dvector![-0.2, 1.5, 1.0])).unwrap()[(0, 0)],
            300.0
        );
        // Same index, another posture: no truth rather than the wrong one.
        assert!(matches!(
            match_truth(&f, &fit(2, dvector![0.3, 1.2, -0.9])),
            TruthMatch::Unmatched(_)
        ));
        assert!(matches!(
            match_truth(&f, &fit(7, dvector![0.3, 1.2, -0.9])),
            TruthMatch::Unmatched(_)
        ));
        assert_eq!(
            match_truth(&FileFit::default(), &fit(0, dvector![0.0, 0.0, 0.0])),
            TruthMatch::NoTruth
        );
        // A truth Kx of another shape is not a match.
        let mut one_d = fit(0, dvector![0.3, 1.2, -0.9]);
        one_d.kx = DMatrix::identity(1, 1);
        assert!(matches!(match_truth(&f, &one_d), TruthMatch::Unmatched(_)));
    }

    #[test]
    fn kxd_must_be_the_tasks_size() {
        assert!(check_kxd(&dmatrix![1.0, 0.0; 0.0, 2.0], Some(2)).is_ok());
        assert!(matches!(
            check_kxd(&dmatrix![1.0], Some(2)),
            Err(AnalyzeError::BadKxd {
                expected: 2,
                found: 1
            })
        ));
    }
}
