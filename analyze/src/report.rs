//! `analyze report` and `analyze paper --out`: analysis results into the `reports` crate's input.

use std::io::Write;
use std::path::{Path, PathBuf};

use nalgebra::DMatrix;
use nullstiff_reports::input::{
    CriterionReport, JointStiffnessReport, LoadReport, OptimumInput, PostureReport, RecorderRow, ReportInput,
};

use crate::analysis::{Comparison, StiffnessSource, compare_files};
use crate::cli::ReportArgs;
use crate::commands::{options, parse_kxd};
use crate::error::{AnalyzeError, Result};
use crate::fit::matrix;

/// The report input of a comparison.
pub fn report_input(c: &Comparison, robot: &nullstiff_model::Robot) -> ReportInput {
    let postures = c
        .postures
        .iter()
        .map(|p| PostureReport {
            file: p.file.clone(),
            index: p.fit.index,
            q: p.fit.q.clone(),
            kx: p.fit.kx.clone(),
            kx_stderr: p.fit.kx_stderr.clone(),
            kx_predicted: p.kx_predicted.clone(),
            kx_predicted_cct: p.kx_predicted_cct.clone(),
            kx_true: p.kx_true.clone(),
            error_rel: p.error_rel,
            error_rel_true: p.error_rel_true,
            r2: p.fit.r2,
            residual_rms_m: p.fit.residual_rms_m,
            load_condition: p.fit.load_condition,
            self_motion_coordinate: p.self_motion_coordinate,
            loads: p
                .fit
                .loads
                .iter()
                .map(|l| LoadReport {
                    label: l.label.clone(),
                    force_n: l.force_n.clone(),
                    displacement_m: l.displacement_m.clone(),
                })
                .collect(),
        })
        .collect();
    let truth = c
        .files
        .iter()
        .find_map(|f| f.ground_truth.as_ref())
        .map(|t| t.joint_stiffness_nm_per_rad.clone());
    let js = &c.joint_stiffness;
    let identifiability = js.identifiability.as_ref().map(|i| {
        format!(
            "rank {}, condition {:.2}, poorly observed: {}",
            i.rank,
            i.condition,
            if i.poorly_observed.is_empty() {
                "none".to_string()
            } else {
                i.poorly_observed.join(", ")
            }
        )
    });
    let mut recorder = Vec::new();
    for f in &c.files {
        let topics = f
            .recorder_summary
            .as_ref()
            .and_then(|s| s.get("topics"))
            .and_then(|t| t.as_array())
            .cloned()
            .unwrap_or_default();
        for t in topics {
            let n = |k: &str| t.get(k).and_then(serde_json::Value::as_u64).unwrap_or(0);
            recorder.push(RecorderRow {
                file: f.file.clone(),
                topic: t.get("topic").and_then(|v| v.as_str()).unwrap_or("").to_string(),
                received: n("received"),
                gaps: n("sequence_gaps"),
                dropped: n("dropped"),
            });
        }
    }
    ReportInput {
        title: format!(
            "Stiffness validation: {} ({} postures)",
            c.robot,
            c.postures.len()
        ),
        files: c.files.iter().map(|f| f.file.clone()).collect(),
        robot: c.robot.clone(),
        task: c.task.clone(),
        trial_metadata: c
            .files
            .iter()
            .map(|f| {
                f.trial
                    .as_ref()
                    .map(|t| t.to_map().into_iter().collect())
                    .unwrap_or_default()
            })
            .collect(),
        recorder,
        warnings: c.warnings.clone(),
        postures,
        joint_stiffness: JointStiffnessReport {
            names: robot.joints().iter().map(|j| j.name.clone()).collect(),
            values: js.values.clone(),
            stderr: js.stderr.clone(),
            source: js.source.to_string(),
            truth,
            nominal: robot
                .nominal_joint_stiffness
                .as_ref()
                .map(|k| k.iter().copied().collect()),
            identifiability,
        },
        optimum: c.optimum.as_ref().map(|o| OptimumInput {
            kxd: o.kxd.clone(),
            optima: o
                .optima
                .iter()
                .map(|x| CriterionReport {
                    criterion: x.criterion.to_string(),
                    q: x.q.clone(),
                    value: x.value,
                    start_value: x.start_value,
                    kx_predicted: x.kx_predicted.clone(),
                    self_motion_coordinate: x.self_motion_coordinate,
                    curve: x.curve.clone(),
                })
                .collect(),
        }),
    }
}

/// `analyze report`: identified joint stiffness when the postures allow it (else nominal, with a
/// warning); Kxd from the flag, the config, or the mean measured Kx.
pub fn run(args: &ReportArgs, out: &mut dyn Write) -> Result<()> {
    let (opts, config) = options(&args.input)?;
    let paths: Vec<&Path> = args.input.files.iter().map(PathBuf::as_path).collect();
    let mut comparison = match compare_files(&paths, &opts, &StiffnessSource::Identified, None) {
        Ok(c) => c,
        Err(e @ AnalyzeError::Unidentifiable { .. }) if !args.identify => {
            let mut c = compare_files(&paths, &opts, &StiffnessSource::Nominal(None), None)?;
            c.warnings.push(format!(
                "joint stiffness not identified ({e}); predictions use the nominal stiffness"
            ));
            c
        }
        Err(e) => return Err(e),
    };
    let kxd = match (&args.kxd, &config.kxd) {
        (Some(t), _) => parse_kxd(t)?,
        (None, Some(rows)) => matrix(rows),
        (None, None) => {
            let sum = comparison
                .postures
                .iter()
                .map(|p| matrix(&p.fit.kx))
                .fold(None, |acc: Option<DMatrix<f64>>, k| {
                    Some(acc.map_or(k.clone(), |a| a + k))
                });
            sum.map(|s| s / comparison.postures.len() as f64)
                .ok_or(AnalyzeError::NoFiles)?
        }
    };
    let robot = comparison.robot_model.clone();
    if let Some(first) = comparison.postures.first() {
        let k = crate::compare::stiffness_for_cct(
            &comparison.joint_stiffness,
            robot.nominal_joint_stiffness.as_ref(),
        );
        comparison.optimum = Some(crate::analysis::optimum(
            &robot,
            &nalgebra::DVector::from_column_slice(&first.fit.q),
            &kxd,
            &k,
        )?);
    }
    let input = report_input(&comparison, &robot);
    let files = nullstiff_reports::render(&input, &robot, &args.out)?;
    // The report's numbers, for scripts and tests.
    let json = args.out.join("report.json");
    std::fs::write(&json, serde_json::to_vec_pretty(&input)?).map_err(|source| AnalyzeError::Read {
        path: json.display().to_string(),
        source,
    })?;
    writeln!(out, "report: {}", files.html.display())?;
    writeln!(out, "summary: {}", files.markdown.display())?;
    crate::commands::print_comparison(&comparison, out)?;
    Ok(())
}

/// The default folder of `analyze paper --out`.
pub fn default_paper_dir() -> PathBuf {
    PathBuf::from("reports/paper-mrr-r1")
}
