//! The file-reading commands: `fit`, `compare`, `optimize`, `batch`, their options and their outputs.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use nalgebra::{DMatrix, DVector};
use nullstiff_schemas::results::row_major::RowMajor;
use polars::prelude::{Column, DataFrame, NamedFrom, Series};
use polars_io::prelude::{CsvWriter, ParquetWriter, SerWriter};
use serde::{Deserialize, Serialize};

use crate::analysis::{
    AnalysisOptions, Comparison, FileFit, StiffnessSource, VerifySource, attach_verified, check_kxd,
    compare_fits, fit_file, fit_files, hold_out, optimum, true_kx,
};
use crate::compare::relative_error;
use crate::error::{AnalyzeError, Result};
use crate::fit::PostureFit;
use crate::read::TopicMap;
use crate::robot::{RobotSpec, load_robot, parse_numbers};
use crate::segment::SegmentOptions;

/// An analysis configuration file (TOML): `robot`, `[topics]`, `kxd`, `joint_stiffness`.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AnalysisConfig {
    /// Robot preset or file.
    pub robot: Option<String>,
    /// The tip link of a bare URDF `robot` with several leaves.
    pub tip_link: Option<String>,
    /// Role → topic.
    #[serde(default)]
    pub topics: BTreeMap<String, String>,
    /// Desired TCP stiffness rows (N/m).
    pub kxd: Option<Vec<Vec<f64>>>,
    /// Joint stiffness (N·m/rad).
    pub joint_stiffness: Option<Vec<f64>>,
}

impl AnalysisConfig {
    /// Reads the file at `path`; no path is the empty configuration.
    pub fn load(path: Option<&Path>) -> Result<Self> {
        let Some(p) = path else {
            return Ok(Self::default());
        };
        let text = std::fs::read_to_string(p).map_err(|source| AnalyzeError::Read {
            path: p.display().to_string(),
            source,
        })?;
        toml::from_str(&text).map_err(|e| AnalyzeError::Config(e.to_string()))
    }

    /// The file's `robot` with its `tip_link`.
    pub(crate) fn robot_spec(&self) -> Option<RobotSpec> {
        RobotSpec::given(self.robot.clone(), self.tip_link.clone())
    }

    pub(crate) fn kxd(&self) -> Result<Option<DMatrix<f64>>> {
        self.kxd
            .clone()
            .map(|rows| DMatrix::from_row_major(rows).map_err(|e| AnalyzeError::Config(format!("kxd: {e}"))))
            .transpose()
    }
}

/// What the command line says, each value over the configuration file's.
#[derive(Debug, Clone, Default)]
pub struct Overrides {
    /// Role → topic (`--topic ROLE=NAME`).
    pub topics: TopicMap,
    /// Robot preset or robot file (`--robot`, with `--tip`).
    pub robot: Option<RobotSpec>,
    /// Joint stiffness (N·m/rad, `--joint-stiffness`).
    pub joint_stiffness: Option<DVector<f64>>,
    /// Desired TCP stiffness (N/m, `--kxd`).
    pub kxd: Option<DMatrix<f64>>,
    /// Segmentation thresholds and `--ignore-events`.
    pub segment: SegmentOptions,
}

impl AnalysisOptions {
    /// Reading options from the configuration and the overrides (overrides win).
    pub fn from_config(config: &AnalysisConfig, overrides: &Overrides) -> Result<Self> {
        Ok(Self {
            topics: overrides.topics.clone().with_defaults(&config.topics)?,
            robot: overrides.robot.clone().or_else(|| config.robot_spec()),
            segment: overrides.segment,
        })
    }
}

/// Where the per-posture table goes besides the terminal.
#[derive(Debug, Clone, Default)]
pub struct OutputOptions {
    /// Print JSON instead of a table.
    pub json: bool,
    /// Also write the per-posture table as CSV.
    pub csv: Option<PathBuf>,
    /// Also write the per-posture table as Parquet.
    pub parquet: Option<PathBuf>,
}

/// Options of [`fit`].
#[derive(Debug, Clone, Default)]
pub struct FitOptions {
    /// Recordings (MCAP).
    pub files: Vec<PathBuf>,
    /// Reading and segmentation.
    pub analysis: AnalysisOptions,
    /// Output.
    pub output: OutputOptions,
}

impl FitOptions {
    /// The options from the configuration file at `config` (if any) and the overrides.
    pub fn from_config(
        files: Vec<PathBuf>,
        config: Option<&Path>,
        overrides: &Overrides,
        output: OutputOptions,
    ) -> Result<Self> {
        let config = AnalysisConfig::load(config)?;
        Ok(Self {
            files,
            analysis: AnalysisOptions::from_config(&config, overrides)?,
            output,
        })
    }
}

/// Options of [`compare`].
#[derive(Debug, Clone)]
pub struct CompareOptions {
    /// Recordings (MCAP).
    pub files: Vec<PathBuf>,
    /// Reading and segmentation.
    pub analysis: AnalysisOptions,
    /// The joint stiffness of the predictions.
    pub stiffness: StiffnessSource,
    /// Desired TCP stiffness for the null-space optimum (N/m).
    pub kxd: Option<DMatrix<f64>>,
    /// The posture measured at the optimum (`--verify FILE`, `--verify-from N`).
    pub verify: Option<VerifySource>,
    /// Output.
    pub output: OutputOptions,
}

impl CompareOptions {
    /// The options from the configuration file at `config` (if any) and the overrides; `identify`
    /// identifies the joint stiffness instead of using the given or nominal one.
    pub fn from_config(
        files: Vec<PathBuf>,
        config: Option<&Path>,
        overrides: &Overrides,
        identify: bool,
        output: OutputOptions,
    ) -> Result<Self> {
        let config = AnalysisConfig::load(config)?;
        let stiffness = if identify {
            StiffnessSource::Identified
        } else {
            StiffnessSource::Nominal(
                overrides
                    .joint_stiffness
                    .clone()
                    .or_else(|| config.joint_stiffness.clone().map(DVector::from_vec)),
            )
        };
        Ok(Self {
            files,
            analysis: AnalysisOptions::from_config(&config, overrides)?,
            stiffness,
            kxd: match &overrides.kxd {
                Some(k) => Some(k.clone()),
                None => config.kxd()?,
            },
            verify: None,
            output,
        })
    }
}

/// Options of [`crate::report::run`].
#[derive(Debug, Clone, Default)]
pub struct ReportOptions {
    /// Recordings (MCAP).
    pub files: Vec<PathBuf>,
    /// Reading and segmentation.
    pub analysis: AnalysisOptions,
    /// Output folder.
    pub out: PathBuf,
    /// Replace a report already in `out`.
    pub force: bool,
    /// Insist on identifying the joint stiffness (else fall back to the nominal one when the postures
    /// cannot identify it).
    pub identify: bool,
    /// Desired TCP stiffness for the optimum (N/m); the mean measured Kx when `None`.
    pub kxd: Option<DMatrix<f64>>,
    /// The posture measured at the optimum (`--verify FILE`, `--verify-from N`).
    pub verify: Option<VerifySource>,
}

impl ReportOptions {
    /// The options from the configuration file at `config` (if any) and the overrides.
    pub fn from_config(
        files: Vec<PathBuf>,
        config: Option<&Path>,
        overrides: &Overrides,
        identify: bool,
        out: PathBuf,
        force: bool,
    ) -> Result<Self> {
        let config = AnalysisConfig::load(config)?;
        Ok(Self {
            files,
            analysis: AnalysisOptions::from_config(&config, overrides)?,
            out,
            force,
            identify,
            kxd: match &overrides.kxd {
                Some(k) => Some(k.clone()),
                None => config.kxd()?,
            },
            verify: None,
        })
    }
}

/// Options of [`batch`].
#[derive(Debug, Clone, Default)]
pub struct BatchOptions {
    /// Files or glob patterns.
    pub patterns: Vec<String>,
    /// Output table: `.parquet`, else CSV.
    pub out: PathBuf,
    /// Reading and segmentation, for every file.
    pub analysis: AnalysisOptions,
}

impl BatchOptions {
    /// The options from the configuration file at `config` (if any) and the overrides.
    pub fn from_config(
        patterns: Vec<String>,
        config: Option<&Path>,
        overrides: &Overrides,
        out: PathBuf,
    ) -> Result<Self> {
        let config = AnalysisConfig::load(config)?;
        Ok(Self {
            patterns,
            out,
            analysis: AnalysisOptions::from_config(&config, overrides)?,
        })
    }
}

/// Options of [`optimize`].
#[derive(Debug, Clone)]
pub struct OptimizeOptions {
    /// Robot preset or robot file, with the tip of a bare URDF.
    pub robot: RobotSpec,
    /// Desired TCP stiffness (N/m).
    pub kxd: DMatrix<f64>,
    /// Start posture (rad); its TCP point fixes the self-motion manifold.
    pub q0: DVector<f64>,
    /// Joint stiffness for the mismatch criterion (N·m/rad); the nominal one when `None`.
    pub joint_stiffness: Option<DVector<f64>>,
    /// Print JSON instead of text.
    pub json: bool,
}

/// Parses `k1,k2` (diagonal) or `a,b;c,d` (rows) into a matrix, and checks that it is a stiffness:
/// finite, symmetric and positive definite (its size is checked against the task where the robot is
/// known, [`check_kxd`]).
pub fn parse_kxd(text: &str) -> Result<DMatrix<f64>> {
    let rows: Vec<Vec<f64>> = text
        .split(';')
        .map(|r| parse_numbers("--kxd", r))
        .collect::<Result<_>>()?;
    let kxd = if rows.len() == 1 {
        DMatrix::from_diagonal(&DVector::from_vec(rows[0].clone()))
    } else {
        let m = rows.len();
        if rows.iter().any(|r| r.len() != m) {
            return Err(AnalyzeError::BadNumbers {
                flag: "--kxd",
                text: text.into(),
            });
        }
        DMatrix::from_fn(m, m, |r, c| rows[r][c])
    };
    check_kxd(&kxd, None)?;
    Ok(kxd)
}

/// The JSON of `analyze fit`: every posture of every file, with its file; the per-file context; and
/// the warnings of all files, each prefixed with its file, as in `compare`.
#[derive(Debug, Serialize)]
pub struct FitOutput<'a> {
    /// Every posture, with its file.
    pub postures: Vec<FitPostureOutput<'a>>,
    /// The per-file context.
    pub files: &'a [FileFit],
    /// Problems that did not stop the analysis.
    pub warnings: Vec<String>,
}

/// One posture of `analyze fit --json`.
#[derive(Debug, Serialize)]
pub struct FitPostureOutput<'a> {
    /// The file it comes from.
    pub file: &'a str,
    /// The fit.
    #[serde(flatten)]
    pub fit: &'a PostureFit,
}

fn fit_json(fits: &[FileFit]) -> FitOutput<'_> {
    FitOutput {
        postures: fits
            .iter()
            .flat_map(|f| {
                f.postures
                    .iter()
                    .map(|fit| FitPostureOutput { file: &f.file, fit })
            })
            .collect(),
        files: fits,
        warnings: fits
            .iter()
            .flat_map(|f| f.warnings.iter().map(|w| format!("{}: {w}", f.file)))
            .collect(),
    }
}

/// `value` as pretty JSON and a newline, through a buffer: standard output flushes at every line,
/// and a fit's JSON has thousands (a write each took longer than the JSON).
pub fn write_json(out: &mut dyn Write, value: &impl Serialize) -> Result<()> {
    let mut buffered = std::io::BufWriter::new(out);
    serde_json::to_writer_pretty(&mut buffered, value)?;
    writeln!(buffered)?;
    buffered.flush()?;
    Ok(())
}

/// `analyze fit`.
pub fn fit(opts: &FitOptions, out: &mut dyn Write) -> Result<()> {
    let mut fits = Vec::new();
    for path in &opts.files {
        fits.push(fit_file(path, &opts.analysis)?.0);
    }
    let table = fit_table(&fits, None)?;
    write_tables(&opts.output, table)?;
    if opts.output.json {
        write_json(out, &fit_json(&fits))?;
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
            writeln!(
                out,
                "    loads {} ({}): Kx is {}; {:.0} effective samples",
                p.protocol.loads.join(", "),
                p.protocol.sides,
                p.protocol.kx_is,
                p.effective_samples
            )?;
            write_matrix(out, "    Kx [N/m]", &p.kx, Some(&p.kx_stderr))?;
            if let Some(elastic) = &p.kx_elastic {
                write_matrix(
                    out,
                    "    Kx elastic, from the loops' mid-line [N/m]",
                    elastic,
                    p.kx_elastic_stderr.as_ref(),
                )?;
            }
            for h in &p.hysteresis {
                writeln!(
                    out,
                    "    hysteresis {}: loop {:.1} µm ({:.1} % of the displacement), set {:.1} µm",
                    h.label,
                    h.loop_width_m * 1e6,
                    h.loop_fraction * 100.0,
                    h.set_m * 1e6
                )?;
            }
        }
        for w in &f.warnings {
            writeln!(out, "  warning: {w}")?;
        }
    }
    Ok(())
}

/// `analyze compare`.
pub fn compare(opts: &CompareOptions, out: &mut dyn Write) -> Result<()> {
    let paths: Vec<&Path> = opts.files.iter().map(PathBuf::as_path).collect();
    let (mut fits, robot) = fit_files(&paths, &opts.analysis)?;
    let held = match &opts.verify {
        Some(verify) => hold_out(&mut fits, verify)?,
        None => None,
    };
    let mut analysis = compare_fits(fits, robot, &opts.stiffness, opts.kxd.as_ref())?;
    if let Some(verify) = &opts.verify {
        attach_verified(&mut analysis, verify, held, &opts.analysis)?;
    }
    let comparison = &analysis.comparison;
    write_tables(&opts.output, fit_table(&analysis.files, Some(comparison))?)?;
    if opts.output.json {
        write_json(out, comparison)?;
        return Ok(());
    }
    print_comparison(comparison, out)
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
        let value = match v {
            Some(v) if !c.joint_stiffness.is_at_bound(i) => format!("{v:.1}"),
            _ => "at the bound c = 0: rigid in every prediction".to_string(),
        };
        let se = s.map_or(String::new(), |s| format!(" ± {s:.1}"));
        writeln!(out, "  joint {i}: {value}{se}")?;
    }
    if let Some(id) = &c.joint_stiffness.identifiability {
        writeln!(out, "  identifiability: {id}")?;
        writeln!(out, "  model: {}", id.model)?;
    }
    let percent = |e: Option<f64>| e.map_or("-".to_string(), |e| format!("{:.3} %", 100.0 * e));
    writeln!(
        out,
        "{:<8} {:>14} {:>14} {:>16} {:>14} {:>12}",
        "posture", "err series", "err CCT", "err left out", "err truth", "coordinate"
    )?;
    for p in &c.postures {
        let coord = p
            .self_motion_coordinate
            .map_or("-".to_string(), |v| format!("{v:.4}"));
        writeln!(
            out,
            "{:<8} {:>12.3} % {:>12.3} % {:>16} {:>14} {:>12}",
            p.fit.index,
            100.0 * p.error_rel,
            100.0 * p.error_rel_cct,
            percent(p.error_rel_loo),
            percent(p.error_rel_true),
            coord
        )?;
    }
    writeln!(
        out,
        "(err left out: each posture predicted from the joint stiffness identified on the others; \
         the series and CCT errors are in-sample when the stiffness is identified)"
    )?;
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

fn write_matrix(out: &mut dyn Write, title: &str, m: &DMatrix<f64>, se: Option<&DMatrix<f64>>) -> Result<()> {
    writeln!(out, "{title}")?;
    for (r, row) in m.row_iter().enumerate() {
        let cells: Vec<String> = row
            .iter()
            .enumerate()
            .map(|(c, v)| match se.and_then(|se| se.get((r, c))) {
                Some(se) => format!("{v:>12.1} ± {se:<9.1}"),
                None => format!("{v:>12.1}"),
            })
            .collect();
        writeln!(out, "      {}", cells.join(" "))?;
    }
    Ok(())
}

/// `analyze optimize`.
pub fn optimize(opts: &OptimizeOptions, out: &mut dyn Write) -> Result<()> {
    let robot = load_robot(&opts.robot)?;
    robot.check_q(&opts.q0)?;
    let k = crate::robot::given_or_nominal(&robot, opts.joint_stiffness.as_ref())?;
    let report = optimum(&robot, &opts.q0, &opts.kxd, &k)?;
    if opts.json {
        write_json(out, &report)?;
        return Ok(());
    }
    for o in &report.optima {
        writeln!(
            out,
            "{}: {:.4e} → {:.4e} at q = {:?}",
            o.criterion,
            o.start_value,
            o.value,
            o.q.as_slice()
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
            let m = p.kx.nrows();
            for r in 0..m {
                for c in r..m {
                    put(format!("kx_{r}{c}_n_per_m"), Some(p.kx[(r, c)]));
                    put(format!("kx_{r}{c}_stderr"), p.kx_stderr.get((r, c)).copied());
                }
            }
            put("r2".into(), Some(p.r2));
            put("residual_rms_m".into(), Some(p.residual_rms_m));
            put("load_condition".into(), Some(p.load_condition));
            put("samples".into(), Some(p.samples as f64));
            put("effective_samples".into(), Some(p.effective_samples));
            if let Some(elastic) = &p.kx_elastic {
                for r in 0..m {
                    for c in r..m {
                        put(format!("kx_elastic_{r}{c}_n_per_m"), elastic.get((r, c)).copied());
                    }
                }
            }
            put(
                "loop_fraction_max".into(),
                p.hysteresis.iter().map(|h| h.loop_fraction).reduce(f64::max),
            );
            put(
                "error_rel_true".into(),
                true_kx(f, p).map(|t| relative_error(&p.kx, &t)),
            );
            if let Some(c) = comparison {
                let cp = c
                    .postures
                    .iter()
                    .find(|cp| cp.file == f.file && cp.fit.index == p.index);
                put("error_rel_predicted".into(), cp.map(|cp| cp.error_rel));
                put("error_rel_cct".into(), cp.map(|cp| cp.error_rel_cct));
                put("error_rel_loo".into(), cp.and_then(|cp| cp.error_rel_loo));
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

fn write_tables(output: &OutputOptions, mut table: DataFrame) -> Result<()> {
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
pub fn batch(opts: &BatchOptions, out: &mut dyn Write) -> Result<()> {
    let mut paths = Vec::new();
    for pattern in &opts.patterns {
        let matches: Vec<PathBuf> = glob::glob(pattern)
            .map(|g| g.filter_map(|p| p.ok()).collect())
            .unwrap_or_default();
        if matches.is_empty() {
            paths.push(PathBuf::from(pattern));
        } else {
            paths.extend(matches);
        }
    }
    let bar = if std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        indicatif::ProgressBar::new(paths.len() as u64)
    } else {
        indicatif::ProgressBar::hidden()
    };
    // One file per core at a time: a file's fit runs on one core after its chunk-parallel read.
    // Results keep the order of the files.
    let workers = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(paths.len().max(1));
    let next = std::sync::atomic::AtomicUsize::new(0);
    let mut results: Vec<Option<Result<FileFit>>> = Vec::new();
    results.resize_with(paths.len(), || None);
    let done = std::sync::Mutex::new(results);
    std::thread::scope(|scope| {
        for _ in 0..workers {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    let Some(path) = paths.get(i) else { break };
                    let fit = fit_file(path, &opts.analysis).map(|(fit, _)| fit);
                    if let Ok(mut done) = done.lock() {
                        done[i] = Some(fit);
                    }
                    bar.inc(1);
                }
            });
        }
    });
    bar.finish_and_clear();
    let mut fits = Vec::new();
    let mut failures = Vec::new();
    let results = done
        .into_inner()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    for (path, result) in paths.iter().zip(results) {
        match result {
            Some(Ok(fit)) => fits.push(fit),
            Some(Err(e)) => failures.push((
                path.display().to_string(),
                format!("{:#}", anyhow::Error::from(e)),
            )),
            None => failures.push((path.display().to_string(), "not analysed".to_string())),
        }
    }
    let mut table = fit_table(&fits, None)?;
    let parquet = opts.out.extension().is_some_and(|e| e == "parquet");
    write_table(&opts.out, &mut table, parquet)?;
    writeln!(
        out,
        "{} files, {} postures → {}",
        fits.len(),
        table.height(),
        opts.out.display()
    )?;
    for (path, error) in &failures {
        writeln!(out, "failed: {path}: {error}")?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use nalgebra::dmatrix;
    use nullstiff_schemas::results::{ComparedPosture, JointStiffness, PostureFit};

    use super::*;

    #[test]
    fn kxd_is_parsed_as_a_diagonal_or_as_rows() {
        assert_eq!(parse_kxd("3e4,2e4").unwrap(), dmatrix![3e4, 0.0; 0.0, 2e4]);
        assert_eq!(
            parse_kxd("3e4, 100; 100, 2e4").unwrap(),
            dmatrix![3e4, 100.0; 100.0, 2e4]
        );
    }

    #[test]
    fn a_kxd_that_is_no_stiffness_is_refused_with_its_cause() {
        let err = parse_kxd("3e4,100;-100,2e4").unwrap_err();
        assert!(
            matches!(err, AnalyzeError::KxdNotSymmetric { row: 0, col: 1, upper, lower, .. }
                if upper == 100.0 && lower == -100.0),
            "{err}"
        );
        assert!(err.to_string().contains("not symmetric"), "{err}");
        // Within the relative tolerance is symmetric.
        assert!(parse_kxd("3e4,100;100.000000001,2e4").is_ok());
        let err = parse_kxd("1e3,2e3;2e3,1e3").unwrap_err();
        match err {
            AnalyzeError::KxdNotPositiveDefinite { min_eigenvalue } => {
                assert!((min_eigenvalue + 1e3).abs() < 1e-6, "{min_eigenvalue}")
            }
            other => panic!("{other}"),
        }
        assert!(matches!(
            parse_kxd("3e4,0"),
            Err(AnalyzeError::KxdNotPositiveDefinite { .. })
        ));
        assert!(matches!(
            parse_kxd("3e4,inf"),
            Err(AnalyzeError::KxdNotFinite { row: 1, col: 1 })
        ));
        assert!(matches!(parse_kxd("1,2;3"), Err(AnalyzeError::BadNumbers { .. })));
        // The task's dimension is checked where the robot is known.
        let err = check_kxd(&dmatrix![1.0, 0.0; 0.0, 1.0], Some(3)).unwrap_err();
        assert!(
            matches!(
                err,
                AnalyzeError::BadKxd {
                    expected: 3,
                    found: 2
                }
            ),
            "{err}"
        );
    }

    #[test]
    fn the_comparison_table_shows_the_left_out_error_and_joints_at_the_bound() {
        let c = Comparison {
            postures: vec![
                ComparedPosture {
                    fit: PostureFit {
                        index: 4,
                        ..PostureFit::default()
                    },
                    error_rel: 0.01,
                    error_rel_cct: 0.02,
                    error_rel_loo: Some(0.0456),
                    ..ComparedPosture::default()
                },
                ComparedPosture {
                    fit: PostureFit {
                        index: 5,
                        ..PostureFit::default()
                    },
                    ..ComparedPosture::default()
                },
            ],
            joint_stiffness: JointStiffness {
                values: vec![Some(1.0e4), None],
                stderr: vec![Some(10.0), None],
                at_bound: vec![1],
                compliance_covariance: None,
                ..JointStiffness::default()
            },
            ..Comparison::default()
        };
        let mut out = Vec::new();
        print_comparison(&c, &mut out).unwrap();
        let text = String::from_utf8(out).unwrap();
        assert!(text.contains("err left out"), "{text}");
        let row4 = text.lines().find(|l| l.starts_with("4 ")).unwrap();
        assert!(row4.contains("4.560 %"), "{row4}");
        let row5 = text.lines().find(|l| l.starts_with("5 ")).unwrap();
        assert_eq!(row5.matches(" -").count(), 3, "{row5}");
        assert!(text.contains("joint 0: 10000.0 ± 10.0"), "{text}");
        assert!(
            text.contains("joint 1: at the bound c = 0: rigid in every prediction"),
            "{text}"
        );
    }
}
