//! The model side: predicted Kx at the measured postures, and joint stiffness identified from them
//! (Cx(q) = Σᵢ cᵢ Jᵢ Jᵢᵀ is linear in the joint compliances cᵢ = 1/kᵢ).
//!
//! Identification is generalised least squares: each posture's unique compliance entries are whitened
//! by the Cholesky factor of their covariance, and the stacked system is solved with cᵢ ≥ 0 by
//! Lawson–Hanson NNLS. A joint held at cᵢ = 0 is reported in [`JointStiffness::at_bound`] and is rigid
//! in every prediction.

mod nnls;
mod play;

use nalgebra::{DMatrix, DVector};
use nullstiff_model::{LoadDesign, Robot, invert_spd, static_equilibrium};
pub use nullstiff_schemas::results::{Identifiability, IdentificationModel, JointStiffness, StiffnessOrigin};

use crate::error::{AnalyzeError, Result};
use crate::fit::PostureFit;

/// A joint whose relative standard error exceeds this is reported as poorly observed.
pub const POORLY_OBSERVED_REL_STDERR: f64 = 0.05;

/// Uncertainty floor of a compliance entry, relative to the posture's largest entry: a fit that claims
/// less (noise-free synthetic data) would otherwise get an infinite weight.
const COMPLIANCE_FLOOR_REL: f64 = 1e-6;

/// Singular values of the column-normalised design below this fraction of the largest count as zero.
const RANK_TOLERANCE: f64 = 1e-8;

/// How a posture's compliance entries are weighted in the identification.
#[derive(Debug, Clone, PartialEq)]
pub enum Weighting {
    /// By the full covariance of the fitted compliance (generalised least squares).
    Covariance,
    /// By the standard errors of C alone (diagonal): the covariance was missing or unusable, for the
    /// reason given.
    StandardErrors(String),
}

/// One posture's rows of the identification, whitened: L⁻¹ A c ≈ L⁻¹ b, with L Lᵀ the covariance of
/// the compliance entries b and A their model Σᵢ cᵢ Jᵢ Jᵢᵀ.
#[derive(Debug, Clone)]
pub struct PostureRows {
    /// Posture index.
    pub index: usize,
    /// How the rows are weighted.
    pub weighting: Weighting,
    a: DMatrix<f64>,
    b: DVector<f64>,
    /// The whitening factor: L Lᵀ is the covariance of the unwhitened entries.
    l: DMatrix<f64>,
}

impl PostureRows {
    /// The same rows with `delta` (m×m) taken off the measured compliance: the part of it that series
    /// compliance does not model, as the loaded model predicts it.
    fn less(&self, delta: &DMatrix<f64>) -> Self {
        let m = delta.nrows();
        let design = LoadDesign::secant(m);
        let mut d = DVector::zeros(design.compliance_unknowns());
        for r in 0..m {
            for s in r..m {
                d[design.compliance_index(r, s)] = delta[(r, s)];
            }
        }
        let d = self.l.solve_lower_triangular(&d).unwrap_or(d);
        Self {
            b: &self.b - d,
            ..self.clone()
        }
    }
}

/// The elastic compliance of a posture whose secant friction or backlash stiffens, where its loops
/// give one, with its covariance and standard errors: the identification takes it instead of the
/// secant of the holds.
pub fn elastic_compliance(fit: &PostureFit) -> Option<(DMatrix<f64>, &DMatrix<f64>, DMatrix<f64>)> {
    let (Some(kx), Some(cov)) = (&fit.kx_elastic, &fit.elastic_compliance_covariance) else {
        return None;
    };
    let c = invert_spd(kx, "elastic Kx").ok()?;
    let m = c.nrows();
    let design = LoadDesign::secant(m);
    (fit.friction_detected() && cov.nrows() == design.compliance_unknowns()).then(|| {
        let se = DMatrix::from_fn(m, m, |i, j| {
            let k = design.compliance_index(i, j);
            cov[(k, k)].max(0.0).sqrt()
        });
        (c, cov, se)
    })
}

/// The identification rows of one posture.
pub fn posture_rows(robot: &Robot, fit: &PostureFit) -> Result<PostureRows> {
    let j = robot.kinematics(&fit.q)?.jacobian();
    let (m, n) = j.shape();
    let (c, covariance, se) = elastic_compliance(fit).unwrap_or_else(|| {
        (
            fit.compliance_m_per_n.clone(),
            &fit.compliance_covariance,
            fit.compliance_stderr.clone(),
        )
    });
    let c = &c;
    if c.shape() != (m, m) {
        return Err(nullstiff_model::ModelError::DimensionMismatch {
            what: "fitted compliance rows",
            expected: m,
            found: c.nrows(),
        }
        .into());
    }
    let design = LoadDesign::secant(m);
    let u = design.compliance_unknowns();
    let mut a = DMatrix::zeros(u, n);
    let mut b = DVector::zeros(u);
    for r in 0..m {
        for s in r..m {
            let row = design.compliance_index(r, s);
            b[row] = c[(r, s)];
            for i in 0..n {
                a[(row, i)] = j[(r, i)] * j[(s, i)];
            }
        }
    }
    let floor = (COMPLIANCE_FLOOR_REL * c.amax()).max(f64::MIN_POSITIVE);
    let (l, weighting) = match covariance_factor(covariance, u, floor) {
        Ok(l) => (l, Weighting::Covariance),
        Err(why) => {
            let sd = DVector::from_fn(u, |row, _| {
                let (r, s) = entry_of(m, row);
                se.get((r, s))
                    .copied()
                    .filter(|v| v.is_finite())
                    .unwrap_or(0.0)
                    .max(floor)
            });
            (DMatrix::from_diagonal(&sd), Weighting::StandardErrors(why))
        }
    };
    // L is lower triangular and its diagonal is at least the floor, so the solves exist.
    let a = l.solve_lower_triangular(&a).unwrap_or(a);
    let b = l.solve_lower_triangular(&b).unwrap_or(b);
    Ok(PostureRows {
        index: fit.index,
        weighting,
        a,
        b,
        l,
    })
}

/// The (row, column) of unique compliance entry `row` (row-major upper triangle).
fn entry_of(m: usize, mut row: usize) -> (usize, usize) {
    for r in 0..m {
        let len = m - r;
        if row < len {
            return (r, r + row);
        }
        row -= len;
    }
    (m, m)
}

/// The Cholesky factor of a posture's compliance covariance, with the floor added to its diagonal; why
/// not, when it is missing, of the wrong size or not positive definite.
fn covariance_factor(cov: &DMatrix<f64>, u: usize, floor: f64) -> std::result::Result<DMatrix<f64>, String> {
    if cov.is_empty() {
        return Err("no compliance covariance".into());
    }
    if cov.shape() != (u, u) {
        return Err(format!(
            "compliance covariance is {}×{}, expected {u}×{u}",
            cov.nrows(),
            cov.ncols()
        ));
    }
    if cov.iter().any(|v| !v.is_finite()) {
        return Err("compliance covariance is not finite".into());
    }
    let sym = (cov + cov.transpose()) * 0.5 + DMatrix::identity(u, u) * floor * floor;
    sym.cholesky()
        .map(|c| c.l())
        .ok_or_else(|| "compliance covariance is not positive definite".into())
}

/// The one warning of a posture set whose covariances were not all usable.
pub fn weighting_warning(rows: &[PostureRows]) -> Option<String> {
    let fallbacks: Vec<String> = rows
        .iter()
        .filter_map(|r| match &r.weighting {
            Weighting::StandardErrors(why) => Some(format!("posture {} ({why})", r.index)),
            Weighting::Covariance => None,
        })
        .collect();
    (!fallbacks.is_empty()).then(|| {
        format!(
            "joint stiffness identification weights {} by the standard errors of C only, without their \
             correlations: {}",
            if fallbacks.len() == rows.len() {
                "every posture"
            } else {
                "some postures"
            },
            fallbacks.join(", ")
        )
    })
}

/// Identifies the diagonal joint stiffness from the fitted compliances of every posture, by
/// generalised least squares with non-negative compliances, with the loaded model
/// ([`identify_loaded`]); also the warnings it raises.
pub fn identify(robot: &Robot, fits: &[PostureFit]) -> Result<(JointStiffness, Vec<String>)> {
    let rows = fits
        .iter()
        .map(|f| posture_rows(robot, f))
        .collect::<Result<Vec<_>>>()?;
    let (js, warnings) = identify_from_rows(robot, fits, &rows)?;
    let warnings = weighting_warning(&rows)
        .into_iter()
        .chain(bound_warning(robot, &js))
        .chain(warnings)
        .collect();
    Ok((js, warnings))
}

/// [`identify`] from the rows of `fits`, with the warnings of the models it takes (friction's and the
/// loads'), not those of the rows' weighting or the bound, which a comparison gives for any source.
pub fn identify_from_rows(
    robot: &Robot,
    fits: &[PostureFit],
    rows: &[PostureRows],
) -> Result<(JointStiffness, Vec<String>)> {
    let series = identify_rows(robot, &rows.iter().collect::<Vec<_>>())?;
    let loaded = identify_loaded(robot, fits, rows, &series)?;
    let loaded_warning = series_warning(robot, &series, &loaded);
    let (js, friction_warning) = identify_friction(robot, fits, loaded);
    Ok((js, friction_warning.into_iter().chain(loaded_warning).collect()))
}

/// Where friction or backlash was found at some posture, the identification with a play per joint
/// ([`play::identify_with_play`]) from `loaded`, and the warning that says what was done: the play
/// model, or, where it cannot be fitted, the elastic Kx of the loops' mid-line.
fn identify_friction(
    robot: &Robot,
    fits: &[PostureFit],
    loaded: JointStiffness,
) -> (JointStiffness, Option<String>) {
    let found: Vec<String> = fits
        .iter()
        .filter(|f| f.friction_detected())
        .map(|f| f.index.to_string())
        .collect();
    if found.is_empty() {
        return (loaded, None);
    }
    let name = |i: usize| {
        robot
            .joints()
            .get(i)
            .map_or_else(|| format!("joint {i}"), |j| j.name.clone())
    };
    let found = found.join(", ");
    match play::identify_with_play(robot, fits, &loaded) {
        Ok(fit) => {
            let plays: Vec<String> = fit
                .stiffness
                .identifiability
                .iter()
                .flat_map(|id| id.play_rad.iter().enumerate())
                .filter_map(|(i, r)| r.map(|r| format!("{} {:.2e}", name(i), r)))
                .collect();
            let mut text = format!(
                "friction or backlash at posture {found}: the joint stiffness is identified with a play \
                 per joint, fitted to every load's unloading step (play radius, rad: {})",
                plays.join(", ")
            );
            if !fit.stuck.is_empty() {
                let stuck: Vec<String> = fit.stuck.iter().map(|&i| name(i)).collect();
                text.push_str(&format!(
                    "; {} never slid under these loads, so {} the secants', which friction stiffens",
                    stuck.join(", "),
                    if stuck.len() == 1 {
                        "its stiffness is"
                    } else {
                        "their stiffnesses are"
                    }
                ));
            }
            (fit.stiffness, Some(text))
        }
        Err(e) => {
            let elastic: Vec<String> = fits
                .iter()
                .filter(|f| elastic_compliance(f).is_some())
                .map(|f| f.index.to_string())
                .collect();
            let used = if elastic.is_empty() {
                "the secants, which friction stiffens, are used".to_string()
            } else {
                format!(
                    "the elastic Kx from the loops' mid-line is used at posture {}",
                    elastic.join(", ")
                )
            };
            (
                loaded,
                Some(format!(
                    "friction or backlash at posture {found}, but a play per joint could not be fitted \
                     ({e}): {used}"
                )),
            )
        }
    }
}

/// Iterations of the loaded identification, and the relative change of every compliance below which
/// it has converged.
const LOADED_MAX_ITERATIONS: usize = 50;
const LOADED_TOLERANCE: f64 = 1e-10;

/// The identification with the loaded model, from the series solution `series`.
///
/// What a posture's fit measures is not J K⁻¹ Jᵀ: with one-sided loads it is the secant, which holds
/// the loads' own geometric stiffness ∂(JᵀF)/∂q, and for a robot with link inertials the arm's tangent
/// holds gravity's ∂g/∂q as well. Both are known from the model at each posture and load, so each
/// posture's measurement is modelled as the exact equilibrium under its own loads, fitted with the
/// same load design ([`predict_loaded_compliance`]). The compliances solve that by a fixed point:
/// each round takes off the measured compliances the part the series model lacks, as the current
/// estimate predicts it, and solves the series problem again. The part is a few per cent, so the
/// rounds contract fast; the intervals are the last round's, whose design is the loaded model's
/// Jacobian to first order.
pub fn identify_loaded(
    robot: &Robot,
    fits: &[PostureFit],
    rows: &[PostureRows],
    series: &JointStiffness,
) -> Result<JointStiffness> {
    let model = if robot.has_inertials() {
        IdentificationModel::LoadedWithGravity
    } else {
        IdentificationModel::Loaded
    };
    let mut js = series.clone();
    for _ in 0..LOADED_MAX_ITERATIONS {
        let (k, c) = (js.finite_stiffness(), js.compliances());
        let corrected = rows
            .iter()
            .zip(fits)
            .map(|(r, fit)| {
                let forces: Vec<DVector<f64>> = fit.loads.iter().map(|l| l.force_n.clone()).collect();
                Ok(match predict_loaded_compliance(robot, &fit.q, &k, &forces)? {
                    Some(loaded) => r.less(&(loaded - series_compliance_of(robot, &fit.q, &c)?)),
                    None => r.clone(),
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let next = identify_rows(robot, &corrected.iter().collect::<Vec<_>>())?;
        let next_c = next.compliances();
        let change = c
            .iter()
            .zip(next_c.iter())
            .map(|(a, b)| (a - b).abs() / a.abs().max(b.abs()).max(f64::MIN_POSITIVE))
            .fold(0.0, f64::max);
        js = next;
        if change < LOADED_TOLERANCE {
            if let Some(id) = js.identifiability.as_mut() {
                id.model = model;
            }
            return Ok(js);
        }
    }
    Err(AnalyzeError::Identification(format!(
        "the identification with the loaded model did not settle in {LOADED_MAX_ITERATIONS} rounds: the \
         loads' geometric stiffness is too large against the joints' for this posture set"
    )))
}

/// The warning that names each joint whose loaded identification differs from series compliance
/// alone by more than its standard error: there the loads' (or gravity's) own stiffness matters.
pub fn series_warning(robot: &Robot, series: &JointStiffness, loaded: &JointStiffness) -> Option<String> {
    let joints: Vec<String> = (0..loaded.values.len())
        .filter_map(|i| {
            let (Some(k), Some(se), Some(k_series)) = (loaded.values[i], loaded.stderr[i], series.values[i])
            else {
                return None;
            };
            ((k_series - k).abs() > se).then(|| {
                let name = robot
                    .joints()
                    .get(i)
                    .map_or_else(|| format!("joint {i}"), |j| j.name.clone());
                format!(
                    "{name}: {k:.0} ± {se:.0} N·m/rad, series compliance alone {k_series:.0} ({:+.1} %)",
                    100.0 * (k_series / k - 1.0)
                )
            })
        })
        .collect();
    (!joints.is_empty()).then(|| {
        format!(
            "the joint stiffness identified with the loaded model differs from series compliance alone by \
             more than its standard error, because the loads' geometric stiffness (and gravity's) is in the \
             measured compliances; the loaded values are used: {}",
            joints.join("; ")
        )
    })
}

/// The one warning about joints at the bound, naming them; `None` when there are none.
pub fn bound_warning(robot: &Robot, js: &JointStiffness) -> Option<String> {
    let names: Vec<String> = (0..js.values.len())
        .filter(|&i| js.is_at_bound(i))
        .map(|i| {
            robot
                .joints()
                .get(i)
                .map_or_else(|| format!("joint {i}"), |j| format!("{} (joint {i})", j.name))
        })
        .collect();
    (!names.is_empty()).then(|| {
        format!(
            "joint compliance at the bound c = 0 for {}: not observed by these postures, or the data prefer \
             no compliance; every prediction treats {} as rigid",
            names.join(", "),
            if names.len() == 1 { "it" } else { "them" }
        )
    })
}

/// [`identify`] on prepared rows (a subset of postures, for leave-one-out).
pub fn identify_rows(robot: &Robot, rows: &[&PostureRows]) -> Result<JointStiffness> {
    let n = robot.dof();
    let total: usize = rows.iter().map(|r| r.b.len()).sum();
    let mut a = DMatrix::zeros(total, n);
    let mut b = DVector::zeros(total);
    let mut at = 0;
    for r in rows {
        a.view_mut((at, 0), (r.b.len(), n)).copy_from(&r.a);
        b.rows_mut(at, r.b.len()).copy_from(&r.b);
        at += r.b.len();
    }
    let solved = solve_nonnegative(&a, &b, n)?;
    Ok(solved.joint_stiffness(robot, IdentificationModel::Series))
}

/// A whitened non-negative least-squares solution, with what the intervals need.
pub(crate) struct Solved {
    /// The minimiser, every entry ≥ 0.
    pub(crate) x: DVector<f64>,
    /// The unknowns off the bound, in order.
    pub(crate) free: Vec<usize>,
    /// Covariance of the free unknowns (ordered as `free`).
    pub(crate) covariance: DMatrix<f64>,
    rank: usize,
    condition: f64,
}

/// Solves the whitened system A x ≈ b with x ≥ 0, its first `joints` unknowns the joint compliances.
///
/// Rank and condition are those of the column-normalised design; a column of round-off (a tool-spin
/// joint whose axis passes through the TCP gives 1e-17 m/rad, not 0) counts as unobserved, since NNLS
/// would fit the noise with a compliance of 1e24.
pub(crate) fn solve_nonnegative(a: &DMatrix<f64>, b: &DVector<f64>, joints: usize) -> Result<Solved> {
    let n = a.ncols();
    let norms: Vec<f64> = a.column_iter().map(|c| c.norm()).collect();
    let max_norm = norms.iter().copied().fold(0.0, f64::max);
    let observed: Vec<bool> = norms.iter().map(|&v| v > 1e-9 * max_norm && v > 0.0).collect();
    let observed_count = observed.iter().filter(|&&o| o).count();
    let scaled = DMatrix::from_fn(
        a.nrows(),
        n,
        |r, c| if observed[c] { a[(r, c)] / norms[c] } else { 0.0 },
    );
    let sv = scaled.singular_values();
    let s_max = sv.max();
    let nonzero: Vec<f64> = sv
        .iter()
        .copied()
        .filter(|&s| s > RANK_TOLERANCE * s_max)
        .collect();
    let rank = nonzero.len();
    let condition = if rank == observed_count && rank > 0 {
        s_max / nonzero.iter().copied().fold(f64::INFINITY, f64::min)
    } else {
        f64::INFINITY
    };
    let unidentifiable = |rank| AnalyzeError::Unidentifiable {
        rank,
        joints,
        condition,
    };
    // Dependent columns leave some unknowns undetermined: NNLS would pick one of many minimisers and
    // report the others at the bound, which would read as "rigid" rather than "unknown".
    if rank < observed_count || observed_count == 0 {
        return Err(unidentifiable(rank));
    }
    let a = DMatrix::from_fn(a.nrows(), n, |r, c| if observed[c] { a[(r, c)] } else { 0.0 });
    let solution = nnls::nnls(&a, b).map_err(|e| AnalyzeError::Identification(e.to_string()))?;
    let free: Vec<usize> = (0..n)
        .filter(|&i| solution.passive[i] && solution.x[i] > 0.0)
        .collect();
    if free.is_empty() {
        return Err(unidentifiable(0));
    }
    // Covariance of the free unknowns, (A_Pᵀ A_P)⁻¹ for whitened rows. It is inflated by the reduced
    // χ² when the data scatter more than their covariances claim (misfit of the model), and not
    // shrunk below them when they scatter less.
    let sub = DMatrix::from_fn(a.nrows(), free.len(), |r, k| a[(r, free[k])]);
    let residual = b - &a * &solution.x;
    let dof = a.nrows().saturating_sub(free.len());
    let chi2 = if dof > 0 {
        residual.norm_squared() / dof as f64
    } else {
        1.0
    };
    let covariance = (sub.transpose() * &sub)
        .try_inverse()
        .ok_or_else(|| unidentifiable(rank))?
        * chi2.max(1.0);
    Ok(Solved {
        x: solution.x,
        free,
        covariance,
        rank,
        condition,
    })
}

impl Solved {
    /// The joint stiffness of the first `robot.dof()` unknowns (the compliances).
    pub(crate) fn joint_stiffness(&self, robot: &Robot, model: IdentificationModel) -> JointStiffness {
        let n = robot.dof();
        let names: Vec<String> = robot.joints().iter().map(|j| j.name.clone()).collect();
        let mut values = vec![None; n];
        let mut stderr = vec![None; n];
        let mut rel = vec![f64::INFINITY; n];
        for (k, &i) in self.free.iter().enumerate().filter(|(_, i)| **i < n) {
            let c = self.x[i];
            let se_c = self.covariance[(k, k)].max(0.0).sqrt();
            values[i] = Some(1.0 / c);
            stderr[i] = Some(se_c / (c * c));
            rel[i] = se_c / c;
        }
        let poorly = (0..n)
            .filter(|&i| rel[i].is_nan() || rel[i] > POORLY_OBSERVED_REL_STDERR)
            .map(|i| names.get(i).cloned().unwrap_or_else(|| format!("joint {i}")))
            .collect();
        let mut covariance = DMatrix::zeros(n, n);
        for (a, &i) in self.free.iter().enumerate().filter(|(_, i)| **i < n) {
            for (b, &j) in self.free.iter().enumerate().filter(|(_, j)| **j < n) {
                covariance[(i, j)] = self.covariance[(a, b)];
            }
        }
        JointStiffness {
            compliance_covariance: Some(covariance),
            at_bound: (0..n).filter(|i| values[*i].is_none()).collect(),
            values,
            stderr,
            source: StiffnessOrigin::Identified,
            identifiability: Some(Identifiability {
                rank: self.rank,
                condition: self.condition,
                relative_stderr: rel,
                poorly_observed: poorly,
                model,
                play_rad: Vec::new(),
            }),
        }
    }
}

/// Leave-one-posture-out validation: for each posture, the Kx predicted (series compliance) by the
/// joint stiffness identified on all the other postures; `None` where the others do not identify it,
/// with one warning saying for which postures and why.
pub fn leave_one_out(robot: &Robot, rows: &[PostureRows], fits: &[PostureFit]) -> LeaveOneOut {
    let mut out = LeaveOneOut::default();
    if fits.len() < 2 {
        out.predictions = vec![None; fits.len()];
        if !fits.is_empty() {
            out.warnings
                .push("no leave-one-out validation: a single posture leaves nothing to identify from".into());
        }
        return out;
    }
    let mut failed = Vec::new();
    for (k, fit) in fits.iter().enumerate() {
        let others: Vec<&PostureRows> = rows
            .iter()
            .enumerate()
            .filter(|(i, _)| *i != k)
            .map(|(_, r)| r)
            .collect();
        match identify_rows(robot, &others).and_then(|js| predict_series(robot, &fit.q, &js.compliances())) {
            Ok(kx) => out.predictions.push(Some(kx)),
            Err(e) => {
                out.predictions.push(None);
                failed.push((fit.index, e));
            }
        }
    }
    if let Some((_, first)) = failed.first() {
        let which: Vec<String> = failed.iter().map(|(i, _)| i.to_string()).collect();
        out.warnings.push(format!(
            "no leave-one-out prediction for posture{} {}: the other postures do not identify the joint              stiffness ({first})",
            if which.len() == 1 { "" } else { "s" },
            which.join(", ")
        ));
    }
    out
}

/// The result of [`leave_one_out`].
#[derive(Debug, Clone, Default)]
pub struct LeaveOneOut {
    /// One prediction per posture, in order (N/m).
    pub predictions: Vec<Option<DMatrix<f64>>>,
    /// Why some are missing.
    pub warnings: Vec<String>,
}

/// The model's Kx at a posture from joint compliances, by series compliance: Cx = Σ cᵢ Jᵢ Jᵢᵀ.
pub fn predict_series(robot: &Robot, q: &DVector<f64>, compliances: &DVector<f64>) -> Result<DMatrix<f64>> {
    Ok(invert_spd(
        &series_compliance_of(robot, q, compliances)?,
        "predicted compliance J C Jᵀ",
    )?)
}

/// The loaded (CCT) prediction of what the fit estimates for this load set, as a stiffness (N/m); see
/// [`predict_loaded_compliance`].
pub fn predict_cct(
    robot: &Robot,
    q: &DVector<f64>,
    k_joint: &DVector<f64>,
    forces: &[DVector<f64>],
) -> Result<Option<DMatrix<f64>>> {
    match predict_loaded_compliance(robot, q, k_joint, forces)? {
        Some(c) => Ok(Some(invert_spd(&c, "CCT compliance")?)),
        None => Ok(None),
    }
}

/// Series compliance J diag(c) Jᵀ (m/N) at `q`.
fn series_compliance_of(robot: &Robot, q: &DVector<f64>, compliances: &DVector<f64>) -> Result<DMatrix<f64>> {
    let j = robot.kinematics(q)?.jacobian();
    let mut jc = j.clone();
    for (mut col, &c) in jc.column_iter_mut().zip(compliances.iter()) {
        col *= c;
    }
    Ok(jc * j.transpose())
}

/// The loaded (CCT) prediction of the compliance (m/N) the fit estimates for this load set: the
/// exact equilibrium displacement of the model under each applied load `forces[k]` (task coordinates,
/// N; gravity too for a robot with link inertials), fitted with the load design the measured data
/// are fitted with. `None` when the loads do not determine C.
///
/// With ± loads the design separates the even-order part and this differs from the series prediction
/// at second order in the load only; with one-sided loads it is the secant at the applied loads.
pub fn predict_loaded_compliance(
    robot: &Robot,
    q: &DVector<f64>,
    k_joint: &DVector<f64>,
    forces: &[DVector<f64>],
) -> Result<Option<DMatrix<f64>>> {
    // LoadDesign::new of no loads takes the SVD of an empty design, which nalgebra refuses by panicking.
    if forces.is_empty() {
        return Ok(None);
    }
    let unloaded = robot.kinematics(q)?;
    let mut displacements = Vec::with_capacity(forces.len());
    for f in forces {
        let eq = static_equilibrium(robot, q, k_joint, f, &Default::default())?;
        let loaded = robot.kinematics(&eq.q)?;
        // target − x(q₀) with the loaded pose as target: loaded minus unloaded, in task coordinates.
        displacements.push(unloaded.task_error_to(&loaded.base_from_tcp));
    }
    let design = LoadDesign::new(forces);
    let Some(theta) = design.fit(forces, &displacements) else {
        return Ok(None);
    };
    Ok(Some(design.compliance(&theta)))
}

/// Relative Frobenius error ‖A − B‖ / ‖B‖.
pub fn relative_error(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    (a - b).norm() / b.norm()
}

#[cfg(test)]
mod tests {
    use approx::assert_relative_eq;
    use nalgebra::{DVector, dmatrix, dvector};
    use nullstiff_model::{Robot, StiffnessMap, loaded_compliance, series_compliance, tcp_stiffness};

    use super::*;

    const POSTURES: [[f64; 3]; 4] = [
        [0.3, 1.2, -0.9],
        [0.5, 0.8, 0.4],
        [-0.2, 1.5, 1.0],
        [0.9, -0.7, 0.6],
    ];

    fn robot() -> Robot {
        Robot::preset("sia10f-planar").unwrap()
    }

    /// The fits a perfect measurement of `k` would give at [`POSTURES`]: C = J K⁻¹ Jᵀ exactly, with a
    /// 0.1 % standard error on each entry and no covariance.
    fn exact_fits(robot: &Robot, k: &DVector<f64>) -> Vec<PostureFit> {
        POSTURES
            .iter()
            .enumerate()
            .map(|(index, q)| {
                let q = DVector::from_column_slice(q);
                let j = robot.kinematics(&q).unwrap().jacobian();
                let c = series_compliance(&j, k).unwrap();
                PostureFit {
                    index,
                    kx: c.clone().try_inverse().unwrap(),
                    compliance_stderr: c.map(|v| 1e-3 * v.abs()),
                    compliance_m_per_n: c,
                    q,
                    ..PostureFit::default()
                }
            })
            .collect()
    }

    /// A covariance of C's three unique entries (xx, xy, yy) with strong correlations, its Cholesky
    /// factor and a deterministic "noise" draw from it.
    fn correlated(scale: f64) -> (DMatrix<f64>, DMatrix<f64>) {
        let l = dmatrix![1.0, 0.0, 0.0; 0.95, 0.3, 0.0; -0.6, 0.5, 0.4] * scale;
        (&l * l.transpose(), l)
    }

    #[test]
    fn relative_error_is_the_relative_frobenius_distance() {
        let b = dmatrix![3.0, 0.0; 0.0, 4.0];
        assert_eq!(relative_error(&b, &b), 0.0);
        assert_relative_eq!(relative_error(&(&b * 1.1), &b), 0.1, max_relative = 1e-12);
        // ‖(0, 5; 0, 0)‖ / ‖b‖ = 5 / 5.
        assert_relative_eq!(
            relative_error(&dmatrix![3.0, 5.0; 0.0, 4.0], &b),
            1.0,
            max_relative = 1e-12
        );
    }

    #[test]
    fn predict_series_is_the_models_series_compliance_stiffness() {
        let robot = robot();
        let k = dvector![4.0e4, 2.5e4, 1.2e4];
        let compliances = k.map(|v| 1.0 / v);
        for q in POSTURES {
            let q = DVector::from_column_slice(&q);
            let j = robot.kinematics(&q).unwrap().jacobian();
            let model = tcp_stiffness(&j, &k, StiffnessMap::SeriesCompliance).unwrap();
            let ours = predict_series(&robot, &q, &compliances).unwrap();
            assert_relative_eq!(ours, model, max_relative = 1e-9);
        }
    }

    #[test]
    fn identify_recovers_the_joint_stiffness_of_exact_fits() {
        let robot = robot();
        let k = dvector![4.4e4, 2.2e4, 1.3e4];
        let fits = exact_fits(&robot, &k);
        let (js, warnings) = identify(&robot, &fits).unwrap();
        assert_eq!(js.source, StiffnessOrigin::Identified);
        for (value, truth) in js.values.iter().zip(k.iter()) {
            assert_relative_eq!(value.unwrap(), *truth, max_relative = 1e-8);
        }
        assert!(js.at_bound.is_empty());
        let id = js.identifiability.clone().unwrap();
        assert_eq!(id.rank, 3);
        assert!(id.poorly_observed.is_empty(), "{id}");
        // The fits have no covariance: the fallback is named, once, for every posture.
        assert_eq!(warnings.len(), 1, "{warnings:?}");
        assert!(
            warnings[0].contains("every posture")
                && warnings[0].contains("posture 3 (no compliance covariance)"),
            "{warnings:?}"
        );
        // The identified stiffness predicts the fits back.
        for f in &fits {
            let predicted = predict_series(&robot, &f.q, &js.compliances()).unwrap();
            assert!(relative_error(&f.kx, &predicted) < 1e-9);
        }
    }

    #[test]
    fn whitening_by_the_full_covariance_is_generalised_least_squares() {
        // Correlated errors on each posture's C entries: GLS (the covariance) must give the closed form
        // (Aᵀ Σ⁻¹ A)⁻¹ Aᵀ Σ⁻¹ b, which weighting by the diagonal alone does not.
        let robot = robot();
        let k = dvector![4.4e4, 2.2e4, 1.3e4];
        let mut fits = exact_fits(&robot, &k);
        let mut a_rows = Vec::new();
        let mut b_rows = Vec::new();
        let mut w_blocks = Vec::new();
        for (p, fit) in fits.iter_mut().enumerate() {
            let scale = 2e-3 * fit.compliance_m_per_n.amax();
            let (cov, l) = correlated(scale);
            let noise = &l * dvector![1.0, -0.7 + 0.4 * p as f64, 0.5 - 0.3 * p as f64];
            let c = &mut fit.compliance_m_per_n;
            c[(0, 0)] += noise[0];
            c[(0, 1)] += noise[1];
            c[(1, 0)] += noise[1];
            c[(1, 1)] += noise[2];
            fit.compliance_stderr =
                dmatrix![cov[(0, 0)].sqrt(), cov[(1, 1)].sqrt(); cov[(1, 1)].sqrt(), cov[(2, 2)].sqrt()];
            fit.compliance_covariance = cov.clone();
            let j = robot.kinematics(&fit.q).unwrap().jacobian();
            for (r, s) in [(0, 0), (0, 1), (1, 1)] {
                a_rows.push((0..3).map(|i| j[(r, i)] * j[(s, i)]).collect::<Vec<_>>());
                b_rows.push(c[(r, s)]);
            }
            w_blocks.push(cov.try_inverse().unwrap());
        }
        let a = DMatrix::from_fn(a_rows.len(), 3, |r, i| a_rows[r][i]);
        let b = DVector::from_vec(b_rows);
        let mut w = DMatrix::zeros(a.nrows(), a.nrows());
        for (p, block) in w_blocks.iter().enumerate() {
            w.view_mut((3 * p, 3 * p), (3, 3)).copy_from(block);
        }
        let gls = (a.transpose() * &w * &a).try_inverse().unwrap() * a.transpose() * &w * &b;
        let (js, warnings) = identify(&robot, &fits).unwrap();
        assert!(warnings.is_empty(), "{warnings:?}");
        let c: Vec<f64> = js.values.iter().map(|v| 1.0 / v.unwrap()).collect();
        for i in 0..3 {
            // The floor on the covariance's diagonal shifts the weights by ~1e-6 relative.
            assert_relative_eq!(c[i], gls[i], max_relative = 1e-6);
        }
        // Dropping the correlations moves the estimate measurably: the test can tell the two apart.
        for f in &mut fits {
            f.compliance_covariance = DMatrix::zeros(0, 0);
        }
        let (diag, warnings) = identify(&robot, &fits).unwrap();
        assert_eq!(warnings.len(), 1);
        let c_diag: Vec<f64> = diag.values.iter().map(|v| 1.0 / v.unwrap()).collect();
        let moved = (0..3)
            .map(|i| ((c_diag[i] - gls[i]) / gls[i]).abs())
            .fold(0.0, f64::max);
        assert!(moved > 1e-4, "{moved}");
    }

    #[test]
    fn a_covariance_of_the_wrong_size_falls_back_to_the_standard_errors_with_a_warning() {
        let robot = robot();
        let k = dvector![4.4e4, 2.2e4, 1.3e4];
        let mut fits = exact_fits(&robot, &k);
        for f in &mut fits {
            f.compliance_covariance = correlated(1e-9).0;
        }
        fits[2].compliance_covariance = DMatrix::identity(2, 2);
        let (_, warnings) = identify(&robot, &fits).unwrap();
        assert_eq!(
            warnings,
            vec![
                "joint stiffness identification weights some postures by the standard errors of C only, \
                 without their correlations: posture 2 (compliance covariance is 2×2, expected 3×3)"
                    .to_string()
            ]
        );
    }

    #[test]
    fn a_joint_the_data_want_negative_is_held_at_the_bound_and_is_rigid_everywhere() {
        // Data of a robot whose last joint is rigid, plus a small bias that pulls its unconstrained
        // compliance negative: NNLS holds it at 0, and every consumer treats it as rigid.
        let robot = robot();
        let k = dvector![3.0e4, 2.0e4, 1.0e12];
        let mut fits = exact_fits(&robot, &k);
        for f in &mut fits {
            let j = robot.kinematics(&f.q).unwrap().jacobian();
            let j2 = j.column(2);
            f.compliance_m_per_n -= j2 * j2.transpose() * 2e-6;
        }
        let (js, warnings) = identify(&robot, &fits).unwrap();
        assert_eq!(js.at_bound, vec![2]);
        assert_eq!(js.values[2], None);
        assert!(js.is_at_bound(2) && !js.is_at_bound(0));
        assert_eq!(js.compliances()[2], 0.0);
        let finite = js.finite_stiffness();
        let stiffest = js.values[0].unwrap().max(js.values[1].unwrap());
        assert_relative_eq!(finite[2], 1e6 * stiffest, max_relative = 1e-12);
        let bound: Vec<&String> = warnings.iter().filter(|w| w.contains("at the bound")).collect();
        assert_eq!(bound.len(), 1, "{warnings:?}");
        assert!(
            bound[0].contains("(joint 2)") && !bound[0].contains("(joint 1)"),
            "{bound:?}"
        );
        // The two remaining joints are still found.
        assert_relative_eq!(js.values[0].unwrap(), 3.0e4, max_relative = 0.05);
        // Series and loaded predictions of the same posture agree on what "rigid" means: to first order
        // in the load, the CCT prediction under ± loads is the series prediction with c₂ = 0.
        let f = &fits[0];
        let series = predict_series(&robot, &f.q, &js.compliances()).unwrap();
        let loads = [
            dvector![5.0, 0.0],
            dvector![-5.0, 0.0],
            dvector![0.0, 5.0],
            dvector![0.0, -5.0],
        ];
        let cct = predict_cct(&robot, &f.q, &finite, &loads).unwrap().unwrap();
        assert!(
            relative_error(&cct, &series) < 1e-4,
            "{}",
            relative_error(&cct, &series)
        );
    }

    #[test]
    fn too_few_equations_are_unidentifiable_not_at_the_bound() {
        // MRR-R1 sees only x: one posture gives one equation for two joint compliances. NNLS alone would
        // return one of many minimisers with a joint "at the bound"; the rank test refuses instead.
        let mrr = Robot::preset("mrr-r1").unwrap();
        let q = dvector![0.4, 1.1];
        let j = mrr.kinematics(&q).unwrap().jacobian();
        let c = series_compliance(&j, &dvector![1e4, 2e4]).unwrap();
        let fit = PostureFit {
            compliance_stderr: c.map(|v| 1e-3 * v),
            compliance_m_per_n: c,
            q,
            ..PostureFit::default()
        };
        assert!(matches!(
            identify(&mrr, &[fit]),
            Err(AnalyzeError::Unidentifiable {
                rank: 1,
                joints: 2,
                ..
            })
        ));
    }

    #[test]
    fn leave_one_out_predicts_each_posture_from_the_others() {
        let robot = robot();
        let k = dvector![4.4e4, 2.2e4, 1.3e4];
        let mut fits = exact_fits(&robot, &k);
        // Posture 1 measured 10 % stiffer than the model says: in-sample its error is diluted by the
        // fit absorbing part of it; left out, the others predict the model value.
        fits[1].compliance_m_per_n /= 1.1;
        fits[1].kx *= 1.1;
        let rows: Vec<PostureRows> = fits.iter().map(|f| posture_rows(&robot, f).unwrap()).collect();
        let loo = leave_one_out(&robot, &rows, &fits);
        assert!(loo.warnings.is_empty(), "{:?}", loo.warnings);
        assert_eq!(loo.predictions.len(), 4);
        let j = robot.kinematics(&fits[1].q).unwrap().jacobian();
        let model = tcp_stiffness(&j, &k, StiffnessMap::SeriesCompliance).unwrap();
        let left_out = loo.predictions[1].as_ref().unwrap();
        assert_relative_eq!(*left_out, model, max_relative = 1e-6);
        assert_relative_eq!(relative_error(&fits[1].kx, left_out), 0.1, max_relative = 1e-6);
        let (js, _) = identify(&robot, &fits).unwrap();
        let in_sample = predict_series(&robot, &fits[1].q, &js.compliances()).unwrap();
        assert!(relative_error(&fits[1].kx, &in_sample) < 0.09);
        // A single posture has nothing to be validated against.
        let one = leave_one_out(&robot, &rows[..1], &fits[..1]);
        assert_eq!(one.predictions, vec![None]);
        assert_eq!(one.warnings.len(), 1);
    }

    /// The CCT formula this module used before: the mean over the loads of C + ½(C_CCT(F) − C).
    fn old_cct(robot: &Robot, q: &DVector<f64>, k: &DVector<f64>, loads: &[DVector<f64>]) -> DMatrix<f64> {
        let j = robot.kinematics(q).unwrap().jacobian();
        let c0 = series_compliance(&j, k).unwrap();
        let mut sum = DMatrix::zeros(2, 2);
        for f in loads {
            let eq = static_equilibrium(robot, q, k, f, &Default::default()).unwrap();
            let cl = loaded_compliance(&robot.kinematics(&eq.q).unwrap(), k, f).unwrap();
            sum += &c0 + (cl - &c0) * 0.5;
        }
        invert_spd(&(sum / loads.len() as f64), "old").unwrap()
    }

    /// A direct simulation of a measurement: the TCP position at each load's exact equilibrium minus
    /// the unloaded one, fitted by the normal equations of the load design.
    fn simulated_fit(
        robot: &Robot,
        q: &DVector<f64>,
        k: &DVector<f64>,
        loads: &[DVector<f64>],
    ) -> DMatrix<f64> {
        let p0 = robot.kinematics(q).unwrap().tcp_position_m();
        let design = LoadDesign::new(loads);
        let a = design.matrix(loads);
        let mut y = Vec::new();
        for f in loads {
            let eq = static_equilibrium(robot, q, k, f, &Default::default()).unwrap();
            let d = robot.kinematics(&eq.q).unwrap().tcp_position_m() - p0;
            y.extend([d.x, d.y]);
        }
        let theta = (a.transpose() * &a).try_inverse().unwrap() * a.transpose() * DVector::from_vec(y);
        design.compliance(&theta).try_inverse().unwrap()
    }

    #[test]
    fn cct_under_plus_minus_loads_differs_from_series_at_second_order_only() {
        let robot = robot();
        let k = dvector![6e3, 4e3, 2e3];
        let q = DVector::from_column_slice(&POSTURES[0]);
        let series = predict_series(&robot, &q, &k.map(|v| 1.0 / v)).unwrap();
        let gap = |f: f64| {
            let loads = [
                dvector![f, 0.0],
                dvector![-f, 0.0],
                dvector![0.0, f],
                dvector![0.0, -f],
            ];
            let cct = predict_cct(&robot, &q, &k, &loads).unwrap().unwrap();
            relative_error(&cct, &series)
        };
        let (g40, g20) = (gap(40.0), gap(20.0));
        // Halving the load quarters the gap: second order.
        assert!((g40 / g20 - 4.0).abs() < 0.2, "{g40} / {g20}");
        // One-sided loads of the same size move it at first order, far more.
        let one_sided = [dvector![40.0, 0.0], dvector![0.0, 40.0]];
        let secant = predict_cct(&robot, &q, &k, &one_sided).unwrap().unwrap();
        assert!(relative_error(&secant, &series) > 10.0 * g40, "{g40}");
    }

    #[test]
    fn cct_under_one_sided_or_asymmetric_loads_is_what_a_simulated_measurement_fits() {
        let robot = robot();
        let k = dvector![6e3, 4e3, 2e3];
        let sets: [Vec<DVector<f64>>; 2] = [
            vec![dvector![60.0, 0.0], dvector![0.0, 60.0]],
            vec![dvector![60.0, 0.0], dvector![-25.0, 0.0], dvector![0.0, 45.0]],
        ];
        for q in POSTURES {
            let q = DVector::from_column_slice(&q);
            let series = predict_series(&robot, &q, &k.map(|v| 1.0 / v)).unwrap();
            for loads in &sets {
                let direct = simulated_fit(&robot, &q, &k, loads);
                let cct = predict_cct(&robot, &q, &k, loads).unwrap().unwrap();
                let effect = relative_error(&direct, &series);
                assert!(effect > 1e-3, "the load set must matter: {effect}");
                assert!(relative_error(&cct, &direct) < 1e-6 * effect, "{cct} vs {direct}");
                let old = old_cct(&robot, &q, &k, loads);
                assert!(
                    relative_error(&old, &direct) > 0.2 * effect,
                    "old formula {} vs effect {effect}",
                    relative_error(&old, &direct)
                );
            }
        }
    }

    #[test]
    fn cct_of_a_load_set_that_does_not_span_the_task_is_none() {
        let robot = robot();
        let q = DVector::from_column_slice(&POSTURES[1]);
        let k = dvector![6e3, 4e3, 2e3];
        let loads = [dvector![40.0, 0.0], dvector![-40.0, 0.0]];
        assert_eq!(predict_cct(&robot, &q, &k, &loads).unwrap(), None);
        assert_eq!(predict_cct(&robot, &q, &k, &[]).unwrap(), None);
    }

    /// The identified joint stiffness keeps its 95 % promise under the noise a rig has: 60 simulated
    /// trials of the 4 postures (240 postures per noise model), each posture fitted from in-memory
    /// samples with AR(1) tracker and F/T noise, then identified together.
    #[test]
    fn identified_joint_stiffness_intervals_hold_their_coverage_under_correlated_noise() {
        use nalgebra::Vector3;

        use crate::fit::simulate::{self, Noise, Schedule};
        let robot = Robot::preset("sia10f-planar").unwrap();
        let k_true = robot.nominal_joint_stiffness.clone().unwrap();
        let loads = [Vector3::new(40.0, 0.0, 0.0), Vector3::new(0.0, 40.0, 0.0)];
        for phi in [0.0, 0.98] {
            let noise = Noise::rig(phi, 0.0);
            let (mut hits, mut total, mut sq, mut half) = (0usize, 0usize, 0.0, 0.0);
            for trial in 0..60u64 {
                let fits: Vec<PostureFit> = POSTURES
                    .iter()
                    .enumerate()
                    .map(|(k, q)| {
                        let q = DVector::from_column_slice(q);
                        let j = robot.kinematics(&q).unwrap().jacobian();
                        let c = series_compliance(&j, &k_true).unwrap();
                        let seed = trial * 10 + k as u64;
                        let (a, segment) =
                            simulate::posture(&c, &[0, 1], &loads, Schedule::default(), noise, seed);
                        let mut fit = crate::fit::fit_posture(&a, &segment, &[0, 1]).unwrap();
                        fit.q = q;
                        fit.index = k;
                        fit
                    })
                    .collect();
                let (js, _) = identify(&robot, &fits).unwrap();
                for (i, (v, se)) in js.values.iter().zip(&js.stderr).enumerate() {
                    let (v, se) = (v.unwrap(), se.unwrap());
                    hits += usize::from((v - k_true[i]).abs() <= 1.959_963_984_540_054 * se);
                    total += 1;
                    sq += ((v - k_true[i]) / k_true[i]).powi(2);
                    half += 1.96 * se / k_true[i];
                }
            }
            let coverage = hits as f64 / total as f64;
            let ratio = (half / total as f64) / (sq / total as f64).sqrt();
            eprintln!(
                "φ = {phi}: joint stiffness coverage {:.1} %, half-width {ratio:.2}× the RMS error",
                100.0 * coverage
            );
            assert!(
                coverage >= 0.90,
                "φ = {phi}: intervals cover {:.1} %",
                100.0 * coverage
            );
            assert!(
                (1.0..=3.0).contains(&ratio),
                "φ = {phi}: half-width {ratio:.2}× the RMS error"
            );
        }
    }

    /// Noise-free fits of `robot` with joint stiffness `k` at `postures` under `loads`: each posture's
    /// compliance is what the exact equilibrium under those loads, fitted with their design, gives.
    fn loaded_fits(
        robot: &Robot,
        k: &DVector<f64>,
        postures: &[DVector<f64>],
        loads: &[DVector<f64>],
    ) -> Vec<PostureFit> {
        postures
            .iter()
            .enumerate()
            .map(|(index, q)| {
                let c = predict_loaded_compliance(robot, q, k, loads).unwrap().unwrap();
                PostureFit {
                    index,
                    kx: c.clone().try_inverse().unwrap(),
                    compliance_stderr: c.map(|v| 1e-3 * v.abs().max(1e-3 * c.amax())),
                    compliance_m_per_n: c,
                    q: q.clone(),
                    loads: loads
                        .iter()
                        .map(|f| nullstiff_schemas::results::LoadPoint {
                            force_n: f.clone(),
                            ..Default::default()
                        })
                        .collect(),
                    ..PostureFit::default()
                }
            })
            .collect()
    }

    #[test]
    fn one_sided_loads_identify_the_joints_with_the_loaded_model_not_with_series_compliance() {
        // The paper's protocol, one way along each axis, on a 7-DOF arm: the secants hold the loads'
        // geometric stiffness, which series compliance puts into the joints.
        for (preset, force_n) in [("sia10f", 40.0), ("iiwa14", 40.0)] {
            let robot = Robot::preset(preset).unwrap();
            let k = robot.nominal_joint_stiffness.clone().unwrap();
            let postures: Vec<DVector<f64>> = [
                [0.2, 0.5, 0.1, -1.2, 0.3, 0.8, 0.1],
                [-0.4, 0.9, -0.6, -0.7, 1.1, -0.5, 0.4],
                [0.9, 0.3, 0.8, -1.6, -0.9, 1.2, -0.3],
                [-0.1, 1.2, 0.4, -0.4, 0.6, 0.3, 1.0],
                [0.5, 0.7, -1.0, -1.1, -0.2, -1.0, -0.6],
            ]
            .iter()
            .map(|q| DVector::from_column_slice(q))
            .collect();
            let loads = [
                dvector![force_n, 0.0, 0.0],
                dvector![0.0, force_n, 0.0],
                dvector![0.0, 0.0, force_n],
            ];
            let fits = loaded_fits(&robot, &k, &postures, &loads);
            let rows: Vec<PostureRows> = fits.iter().map(|f| posture_rows(&robot, f).unwrap()).collect();
            let series = identify_rows(&robot, &rows.iter().collect::<Vec<_>>()).unwrap();
            let loaded = identify_loaded(&robot, &fits, &rows, &series).unwrap();
            // The last joint spins the tool about the TCP: no position task sees it.
            let seen: Vec<usize> = (0..k.len() - 1).collect();
            assert_eq!(loaded.at_bound, [k.len() - 1], "{preset}: {:?}", loaded.values);
            let err = |js: &JointStiffness| -> f64 {
                seen.iter()
                    .map(|&i| (js.values[i].unwrap() / k[i] - 1.0).abs())
                    .fold(0.0, f64::max)
            };
            // Round-off in the equilibria, through the 7-DOF design's conditioning, is what is left.
            assert!(
                err(&loaded) < 1e-5,
                "{preset}: loaded identification off by {:.2e} (series {:.2e})",
                err(&loaded),
                err(&series)
            );
            assert!(
                err(&series) > 1e-3,
                "{preset}: the loads must matter: {:.2e}",
                err(&series)
            );
            let id = loaded.identifiability.as_ref().unwrap();
            let expected = if robot.has_inertials() {
                IdentificationModel::LoadedWithGravity
            } else {
                IdentificationModel::Loaded
            };
            assert_eq!(id.model, expected, "{preset}");
            let warning = series_warning(&robot, &series, &loaded).unwrap();
            let worst = seen
                .iter()
                .copied()
                .max_by(|&a, &b| {
                    let off = |i: usize| (series.values[i].unwrap() / k[i] - 1.0).abs();
                    off(a).total_cmp(&off(b))
                })
                .unwrap();
            assert!(
                warning.contains(&robot.joints()[worst].name),
                "{preset}: {warning}"
            );
        }
    }

    #[test]
    fn plus_minus_loads_identify_the_same_joints_with_either_model_to_second_order() {
        let robot = robot();
        let k = dvector![6e3, 4e3, 2e3];
        let postures: Vec<DVector<f64>> = POSTURES.iter().map(|q| DVector::from_column_slice(q)).collect();
        let loads = [
            dvector![5.0, 0.0],
            dvector![-5.0, 0.0],
            dvector![0.0, 5.0],
            dvector![0.0, -5.0],
        ];
        let fits = loaded_fits(&robot, &k, &postures, &loads);
        let rows: Vec<PostureRows> = fits.iter().map(|f| posture_rows(&robot, f).unwrap()).collect();
        let series = identify_rows(&robot, &rows.iter().collect::<Vec<_>>()).unwrap();
        let loaded = identify_loaded(&robot, &fits, &rows, &series).unwrap();
        for i in 0..3 {
            assert_relative_eq!(loaded.values[i].unwrap(), k[i], max_relative = 1e-8);
            assert_relative_eq!(series.values[i].unwrap(), k[i], max_relative = 1e-3);
        }
    }
}
