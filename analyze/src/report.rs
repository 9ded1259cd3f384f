//! `analyze report`: the analysis results and what only the report shows, rendered by `reports`.

use std::io::Write;
use std::path::{Path, PathBuf};

use nalgebra::{DMatrix, DVector};
use nullstiff_reports::{RecorderRow, RecordingTopics, ReportInput};
use nullstiff_schemas::Role;

use crate::analysis::{Analysis, StiffnessSource, compare_fits};
use crate::commands::ReportOptions;
use crate::error::{AnalyzeError, Result};

/// The files of a report folder that an existing report leaves, besides its figures.
const REPORT_FILES: [&str; 4] = [
    "report.html",
    "summary.md",
    "report.json",
    nullstiff_reports::foxglove_layout::FILE_NAME,
];

/// The report input of an analysis: its comparison, and the files' metadata and recorder counters.
pub fn report_input(analysis: Analysis) -> ReportInput {
    let Analysis {
        comparison,
        files,
        robot,
    } = analysis;
    ReportInput {
        title: format!(
            "Stiffness validation: {} ({} postures)",
            comparison.robot,
            comparison.postures.len()
        ),
        files: files.iter().map(|f| f.file.clone()).collect(),
        trial_metadata: files
            .iter()
            .map(|f| {
                f.trial
                    .as_ref()
                    .map(|t| t.to_map().into_iter().collect())
                    .unwrap_or_default()
            })
            .collect(),
        recorder: files
            .iter()
            .flat_map(|f| {
                f.recorder_summary
                    .iter()
                    .flat_map(|s| s.topics.iter())
                    .map(|t| RecorderRow {
                        file: f.file.clone(),
                        stats: t.clone(),
                    })
            })
            .collect(),
        joint_names: robot.joints().iter().map(|j| j.name.clone()).collect(),
        nominal_joint_stiffness: robot.nominal_joint_stiffness.clone(),
        true_joint_stiffness: files
            .iter()
            .find_map(|f| f.ground_truth.as_ref())
            .map(|t| DVector::from_vec(t.joint_stiffness_nm_per_rad.clone())),
        recording_topics: None,
        comparison,
    }
}

/// The topics of the recording at `path` for its Foxglove layout, each role's as `opts` maps them;
/// `None` without a wrench topic.
pub fn recording_topics(
    path: &Path,
    opts: &crate::analysis::AnalysisOptions,
) -> Result<Option<RecordingTopics>> {
    let mut roles = crate::read::role_topics(path, &opts.topics)?;
    let Some(wrench) = roles.remove(&Role::Wrench) else {
        return Ok(None);
    };
    Ok(Some(RecordingTopics {
        file: path.display().to_string(),
        wrench,
        tcp_pose: roles.remove(&Role::TcpPose),
        tcp_displacement: roles.remove(&Role::TcpDisplacement),
        events: roles.remove(&Role::Events),
        recorder_stats: roles.remove(&Role::RecorderStats),
    }))
}

/// `analyze report`: identified joint stiffness when the postures allow it (else nominal, with a
/// warning); Kxd from the options, or the mean measured Kx.
pub fn run(opts: &ReportOptions, out: &mut dyn Write) -> Result<()> {
    // Refused before any analysis, so that nothing of an earlier report is touched.
    if !opts.force
        && let Some(existing) = REPORT_FILES.iter().map(|f| opts.out.join(f)).find(|p| p.exists())
    {
        return Err(AnalyzeError::OutputExists {
            path: existing.display().to_string(),
        });
    }
    let paths: Vec<&Path> = opts.files.iter().map(PathBuf::as_path).collect();
    let (mut fits, robot) = crate::analysis::fit_files(&paths, &opts.analysis)?;
    let held = match &opts.verify {
        Some(verify) => crate::analysis::hold_out(&mut fits, verify)?,
        None => None,
    };
    let mut analysis = match compare_fits(fits.clone(), robot.clone(), &StiffnessSource::Identified, None) {
        Ok(a) => a,
        Err(e @ AnalyzeError::Unidentifiable { .. }) if !opts.identify => {
            let mut a = compare_fits(fits, robot, &StiffnessSource::Nominal(None), None)?;
            a.comparison.warnings.push(format!(
                "joint stiffness not identified ({e}); predictions use the nominal stiffness"
            ));
            a
        }
        Err(e) => return Err(e),
    };
    let c = &analysis.comparison;
    let kxd = match &opts.kxd {
        Some(k) => k.clone(),
        None => {
            let sum = c
                .postures
                .iter()
                .map(|p| p.fit.kx.clone())
                .reduce(|a: DMatrix<f64>, k| a + k);
            sum.map(|s| s / c.postures.len() as f64)
                .ok_or(AnalyzeError::NoFiles)?
        }
    };
    let optimum = match c.postures.first() {
        Some(first) => {
            let k = c.joint_stiffness.finite_stiffness();
            Some(crate::analysis::optimum(&analysis.robot, &first.fit.q, &kxd, &k)?)
        }
        None => None,
    };
    if optimum.is_some() {
        analysis.comparison.optimum = optimum;
    }
    if let Some(verify) = &opts.verify {
        crate::analysis::attach_verified(&mut analysis, verify, held, &opts.analysis)?;
    }
    let robot = analysis.robot.clone();
    let mut input = report_input(analysis);
    // The layout is the first recording's: Foxglove opens one file at a time.
    input.recording_topics = match paths.first() {
        Some(first) => recording_topics(first, &opts.analysis)?,
        None => None,
    };
    let files = nullstiff_reports::render(&input, &robot, &opts.out)?;
    // The report's numbers, for scripts and tests.
    let json = opts.out.join("report.json");
    std::fs::write(&json, serde_json::to_vec_pretty(&input)?).map_err(|source| AnalyzeError::Read {
        path: json.display().to_string(),
        source,
    })?;
    writeln!(out, "report: {}", files.html.display())?;
    writeln!(out, "summary: {}", files.markdown.display())?;
    if let Some(layout) = &files.foxglove_layout {
        writeln!(out, "foxglove layout: {}", layout.display())?;
    }
    crate::commands::print_comparison(&input.comparison, out)?;
    Ok(())
}
