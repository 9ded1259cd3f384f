//! The file-reading commands: `fit`, `compare`, `optimize`, `batch`, and their outputs.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use nalgebra::{DMatrix, DVector};
use polars::prelude::{Column, CsvWriter, DataFrame, NamedFrom, ParquetWriter, SerWriter, Series};
use serde::{Deserialize, Serialize};

use crate::analysis::{
    AnalysisOptions, Comparison, FileFit, StiffnessSource, compare_files, fit_file, optimum,
};
use crate::cli::{BatchArgs, CompareArgs, FitArgs, InputArgs, OptimizeArgs, OutputArgs};
use crate::error::{AnalyzeError, Result};
use crate::read::TopicMap;
use crate::robot::{load_robot, parse_numbers};
use crate::segment::SegmentOptions;

/// An analysis configuration file.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AnalysisConfig {
    /// Robot preset or file.
    pub robot: Option<String>,
    /// Role → topic.
    #[serde(default)]
    pub topics: BTreeMap<String, String>,
    /// Desired TCP stiffness rows (N/m).
    pub kxd: Option<Vec<Vec<f64>>>,
    /// Joint stiffness (N·m/rad).
    pub joint_stiffness: Option<Vec<f64>>,
}

fn load_config(path: Option<&PathBuf>) -> Result<AnalysisConfig> {
    match path {
        None => Ok(AnalysisConfig::default()),
        Some(p) => {
            let text = std::fs::read_to_string(p).map_err(|source| AnalyzeError::Read {
                path: p.display().to_string(),
                source,
            })?;
            toml::from_str(&text).map_err(|e| AnalyzeError::Config(e.to_string()))
        }
    }
}

/// Options from the input flags and the config file (flags win).
pub fn options(input: &InputArgs) -> Result<(AnalysisOptions, AnalysisConfig)> {
    let config = load_config(input.config.as_ref())?;
    let topics = TopicMap::parse(&input.topics)?.with_defaults(&config.topics)?;
    let opts = AnalysisOptions {
        topics,
        robot: input.robot.clone().or_else(|| config.robot.clone()),
        segment: SegmentOptions {
            motion_threshold_rad: input.motion_threshold,
            posture_tolerance_rad: input.posture_tolerance,
            ignore_events: input.ignore_events,
        },
    };
    Ok((opts, config))
}

/// Parses `k1,k2` (diagonal) or `a,b;c,d` (rows) into a matrix.
pub fn parse_kxd(text: &str) -> Result<DMatrix<f64>> {
    let rows: Vec<Vec<f64>> = text
        .split(';')
        .map(|r| parse_numbers("--kxd", r))
        .collect::<Result<_>>()?;
    if rows.len() == 1 {
        return Ok(DMatrix::from_diagonal(&DVector::from_vec(rows[0].clone())));
    }
    let m = rows.len();
    if rows.iter().any(|r| r.len() != m) {
        return Err(AnalyzeError::BadNumbers {
            flag: "--kxd",
            text: text.into(),
        });
    }
    Ok(DMatrix::from_fn(m, m, |r, c| rows[r][c]))
}

/// The JSON of `analyze fit`: `{"postures": [...]}` over all files.
#[derive(Debug, Serialize)]
pub struct FitOutput<'a> {
    /// Every posture, with its file.
    pub postures: Vec<serde_json::Value>,
    /// The per-file context.
    pub files: &'a [FileFit],
}

fn fit_json(fits: &[FileFit]) -> Result<FitOutput<'_>> {
    let mut postures = Vec::new();
    for f in fits {
        for p in &f.postures {
            let mut v = serde_json::to_value(p)?;
            if let Some(obj) = v.as_object_mut() {
                obj.insert("file".into(), f.file.clone().into());
            }
            postures.push(v);
        }
    }
    Ok(FitOutput {
        postures,
        files: fits,
    })
}

/// `analyze fit`.
pub fn fit(args: &FitArgs, out: &mut dyn Write) -> Result<()> {
    let (opts, _) = options(&args.input)?;
    let mut fits = Vec::new();
    for path in &args.input.files {
        fits.push(fit_file(path, &opts)?.0);
    }
    let table = fit_table(&fits, None)?;
    write_tables(&args.output, table)?;
    if args.output.json {
        serde_json::to_writer_pretty(&mut *out, &fit_json(&fits)?)?;
        writeln!(out)?;
        return Ok(());
    }
    for f in &fits {
        writeln!(
            out,
            "{} — robot {}, task {}, segmentation by {}",
            f.file, f.robot, f.task, f.segmentation
        )?;
        for p in &f.postures {
            writeln!(
                out,
                "  posture {} ({} samples, {} loads, R² {:.5}, residual {:.2e} m, load condition {:.2})",
                p.index,
                p.samples,
                p.loads.len(),
                p.r2,
                p.residual_rms_m,
                p.load_condition
            )?;
            write_matrix(out, "    Kx [N/m]", &p.kx, Some(&p.kx_stderr))?;
        }
        for w in &f.warnings {
            writeln!(out, "  warning: {w}")?;
        }
    }
    Ok(())
}

/// `analyze compare`.
pub fn compare(args: &CompareArgs, out: &mut dyn Write) -> Result<()> {
    let (opts, config) = options(&args.input)?;
    let source = if args.identify {
        StiffnessSource::Identified
    } else {
        let k = match (&args.joint_stiffness, &config.joint_stiffness) {
            (Some(t), _) => Some(DVector::from_vec(parse_numbers("--joint-stiffness", t)?)),
            (None, Some(k)) => Some(DVector::from_vec(k.clone())),
            (None, None) => None,
        };
        StiffnessSource::Nominal(k)
    };
    let kxd = match (&args.kxd, &config.kxd) {
        (Some(t), _) => Some(parse_kxd(t)?),
        (None, Some(rows)) => Some(crate::fit::matrix(rows)),
        (None, None) => None,
    };
    let paths: Vec<&Path> = args.input.files.iter().map(PathBuf::as_path).collect();
    let comparison = compare_files(&paths, &opts, &source, kxd.as_ref())?;
    write_tables(&args.output, fit_table(&comparison.files, Some(&comparison))?)?;
    if args.output.json {
        serde_json::to_writer_pretty(&mut *out, &comparison)?;
        writeln!(out)?;
        return Ok(());
    }
    print_comparison(&comparison, out)
}

/// Prints a comparison as a terminal table.
pub fn print_comparison(c: &Comparison, out: &mut dyn Write) -> Result<()> {
    writeln!(
        out,
        "robot {}, task {}; joint stiffness {} (N·m/rad):",
        c.robot, c.task, c.joint_stiffness.source
    )?;
    for (i, (v, s)) in c
        .joint_stiffness
        .values
        .iter()
        .zip(&c.joint_stiffness.stderr)
        .enumerate()
    {
        let value = v.map_or("not observed".to_string(), |v| format!("{v:.1}"));
        let se = s.map_or(String::new(), |s| format!(" ± {s:.1}"));
        writeln!(out, "  joint {i}: {value}{se}")?;
    }
    if let Some(id) = &c.joint_stiffness.identifiability {
        writeln!(
            out,
            "  identifiability: rank {}, condition {:.2}, poorly observed: {}",
            id.rank,
            id.condition,
            if id.poorly_observed.is_empty() {
                "none".to_string()
            } else {
                id.poorly_observed.join(", ")
            }
        )?;
    }
    writeln!(
        out,
        "{:<8} {:>14} {:>14} {:>14} {:>12}",
        "posture", "err series", "err CCT", "err truth", "coordinate"
    )?;
    for p in &c.postures {
        let truth = p
            .error_rel_true
            .map_or("-".to_string(), |e| format!("{:.3} %", 100.0 * e));
        let coord = p
            .self_motion_coordinate
            .map_or("-".to_string(), |v| format!("{v:.4}"));
        writeln!(
            out,
            "{:<8} {:>12.3} % {:>12.3} % {:>14} {:>12}",
            p.fit.index,
            100.0 * p.error_rel,
            100.0 * p.error_rel_cct,
            truth,
            coord
        )?;
    }
    if let Some(o) = &c.optimum {
        for opt in &o.optima {
            writeln!(
                out,
                "optimum ({}): value {:.4e} (start {:.4e}) at q = {:?}",
                opt.criterion,
                opt.value,
                opt.start_value,
                opt.q.iter().map(|v| (v * 1e4).round() / 1e4).collect::<Vec<_>>()
            )?;
            write_matrix(out, "  Kx predicted [N/m]", &opt.kx_predicted, None)?;
        }
    }
    for w in &c.warnings {
        writeln!(out, "warning: {w}")?;
    }
    Ok(())
}

fn write_matrix(out: &mut dyn Write, title: &str, m: &[Vec<f64>], se: Option<&Vec<Vec<f64>>>) -> Result<()> {
    writeln!(out, "{title}")?;
    for (r, row) in m.iter().enumerate() {
        let cells: Vec<String> = row
            .iter()
            .enumerate()
            .map(|(c, v)| match se {
                Some(se) => format!("{v:>12.1} ± {:<9.1}", se[r][c]),
                None => format!("{v:>12.1}"),
            })
            .collect();
        writeln!(out, "      {}", cells.join(" "))?;
    }
    Ok(())
}

/// `analyze optimize`.
pub fn optimize(args: &OptimizeArgs, out: &mut dyn Write) -> Result<()> {
    let robot = load_robot(&args.robot)?;
    let q0 = DVector::from_vec(parse_numbers("--q0", &args.q0)?);
    robot.check_q(&q0)?;
    let kxd = parse_kxd(&args.kxd)?;
    let k = match &args.joint_stiffness {
        Some(t) => DVector::from_vec(parse_numbers("--joint-stiffness", t)?),
        None => robot
            .nominal_joint_stiffness
            .clone()
            .ok_or(AnalyzeError::NoJointStiffness)?,
    };
    let report = optimum(&robot, &q0, &kxd, &k)?;
    if args.json {
        serde_json::to_writer_pretty(&mut *out, &report)?;
        writeln!(out)?;
        return Ok(());
    }
    for o in &report.optima {
        writeln!(
            out,
            "{}: {:.4e} → {:.4e} at q = {:?}",
            o.criterion, o.start_value, o.value, o.q
        )?;
        write_matrix(out, "  Kx predicted [N/m]", &o.kx_predicted, None)?;
    }
    Ok(())
}

/// One row per (file, posture): the table of `--csv`, `--parquet` and `batch`.
pub fn fit_table(fits: &[FileFit], comparison: Option<&Comparison>) -> Result<DataFrame> {
    let mut file = Vec::new();
    let mut posture = Vec::new();
    let mut numbers: BTreeMap<String, Vec<Option<f64>>> = BTreeMap::new();
    let mut row = 0usize;
    for f in fits {
        for p in &f.postures {
            file.push(f.file.clone());
            posture.push(p.index as u32);
            let mut put =
                |name: String, v: Option<f64>| numbers.entry(name).or_insert_with(|| vec![None; row]).push(v);
            for (i, q) in p.q.iter().enumerate() {
                put(format!("q{i}_rad"), Some(*q));
            }
            let m = p.kx.len();
            for r in 0..m {
                for c in r..m {
                    put(format!("kx_{r}{c}_n_per_m"), Some(p.kx[r][c]));
                    put(format!("kx_{r}{c}_stderr"), Some(p.kx_stderr[r][c]));
                }
            }
            put("r2".into(), Some(p.r2));
            put("residual_rms_m".into(), Some(p.residual_rms_m));
            put("load_condition".into(), Some(p.load_condition));
            put("samples".into(), Some(p.samples as f64));
            let truth = f
                .ground_truth
                .as_ref()
                .and_then(|t| t.postures.iter().find(|t| t.index as usize == p.index));
            put(
                "error_rel_true".into(),
                truth.map(|t| {
                    crate::compare::relative_error(
                        &crate::fit::matrix(&p.kx),
                        &crate::fit::matrix(&t.kx_n_per_m),
                    )
                }),
            );
            if let Some(c) = comparison {
                let cp = c
                    .postures
                    .iter()
                    .find(|cp| cp.file == f.file && cp.fit.index == p.index);
                put("error_rel_predicted".into(), cp.map(|cp| cp.error_rel));
                put("error_rel_cct".into(), cp.map(|cp| cp.error_rel_cct));
            }
            row += 1;
            for col in numbers.values_mut() {
                col.resize(row, None);
            }
        }
    }
    let mut columns: Vec<Column> = vec![
        Series::new("file".into(), file).into(),
        Series::new("posture".into(), posture).into(),
    ];
    for (name, values) in numbers {
        columns.push(Series::new(name.as_str().into(), values).into());
    }
    Ok(DataFrame::new_infer_height(columns)?)
}

fn write_tables(output: &OutputArgs, mut table: DataFrame) -> Result<()> {
    if let Some(path) = &output.csv {
        write_table(path, &mut table, false)?;
    }
    if let Some(path) = &output.parquet {
        write_table(path, &mut table, true)?;
    }
    Ok(())
}

/// Writes a table as CSV or Parquet.
pub fn write_table(path: &Path, table: &mut DataFrame, parquet: bool) -> Result<()> {
    let file = std::fs::File::create(path).map_err(|source| AnalyzeError::Read {
        path: path.display().to_string(),
        source,
    })?;
    if parquet {
        ParquetWriter::new(file).finish(table)?;
    } else {
        CsvWriter::new(file).finish(table)?;
    }
    Ok(())
}

/// `analyze batch`: every file, a progress bar, one table; failing files are listed, not fatal.
pub fn batch(args: &BatchArgs, out: &mut dyn Write) -> Result<()> {
    let mut paths = Vec::new();
    for pattern in &args.patterns {
        let matches: Vec<PathBuf> = glob::glob(pattern)
            .map(|g| g.filter_map(|p| p.ok()).collect())
            .unwrap_or_default();
        if matches.is_empty() {
            paths.push(PathBuf::from(pattern));
        } else {
            paths.extend(matches);
        }
    }
    let opts = AnalysisOptions {
        topics: TopicMap::parse(&args.topics)?,
        robot: args.robot.clone(),
        segment: SegmentOptions::default(),
    };
    let bar = if std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        indicatif::ProgressBar::new(paths.len() as u64)
    } else {
        indicatif::ProgressBar::hidden()
    };
    let mut fits = Vec::new();
    let mut failures = Vec::new();
    for path in &paths {
        bar.set_message(path.display().to_string());
        match fit_file(path, &opts) {
            Ok((fit, _)) => fits.push(fit),
            Err(e) => failures.push((
                path.display().to_string(),
                format!("{:#}", anyhow::Error::from(e)),
            )),
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    let mut table = fit_table(&fits, None)?;
    let parquet = args.out.extension().is_some_and(|e| e == "parquet");
    write_table(&args.out, &mut table, parquet)?;
    writeln!(
        out,
        "{} files, {} postures → {}",
        fits.len(),
        table.height(),
        args.out.display()
    )?;
    for (path, error) in &failures {
        writeln!(out, "failed: {path}: {error}")?;
    }
    Ok(())
}
