//! The per-posture fit of the TCP compliance C (and Kx = C⁻¹) from load plateaus: each load's hold is
//! referenced to its own zero plateaus, and the referenced means are fitted with the one load design
//! ([`LoadDesign`]: Δx = C F, plus an even-order term per direction loaded both ways) by generalised
//! least squares under the posture's correlated noise ([`noise`]). The ramps give the hysteresis and the
//! elastic Kx (`hysteresis.rs`).

use nalgebra::{DMatrix, DVector, Vector3};
use nullstiff_model::{LoadDesign, Robot, TaskAxis, invert_spd};

use crate::error::{AnalyzeError, Result};
use crate::segment::{Aligned, PostureSegment, Span};

/// Two-sided 95 % normal quantile.
pub const Z95: f64 = 1.959_963_984_540_054;

/// Loads whose smallest singular value is below this fraction of the largest do not span the task: a
/// direction pushed with less than 1 % of the largest load is not loaded.
const SPAN_RATIO: f64 = 0.01;

pub use nullstiff_schemas::results::{
    EvenOrder, Hysteresis, HysteresisCause, LoadPoint, LoadProtocol, LoadSides, LoadTiming, PostureFit,
    TrackerNoise,
};

/// Position rows of the task; rotation axes cannot be fitted from a force and a tracked position.
pub fn task_components(robot: &Robot) -> Result<Vec<usize>> {
    robot
        .task()
        .axes()
        .iter()
        .map(|a| match a {
            TaskAxis::X => Ok(0),
            TaskAxis::Y => Ok(1),
            TaskAxis::Z => Ok(2),
            other => Err(AnalyzeError::UnsupportedTask(other.name().into())),
        })
        .collect()
}

mod hysteresis;
mod timing;
/// The AR(1) noise model, below the fit since segmentation's settling test uses it too.
pub use crate::noise;
#[cfg(test)]
mod settling_tests;
#[cfg(test)]
pub(crate) mod simulate;

use hysteresis::{RampLoop, TrackerSamples, cause_of, tracker_samples};
use noise::NoiseModel;

/// How the intervals are computed, as the output says it.
pub const INTERVAL_METHOD: &str = "generalised least squares on plateau means; each mean's variance from \
an AR(1) noise model per axis (pooled over the posture's plateaus, demeaning bias corrected), plus, for a \
plateau cut where the TCP had settled, the bound on the transient left; zero-plateau references included; \
normal 95 % quantile";

/// The plateaus' means and residual series of one posture.
struct SpanStats {
    /// Mean time (s since the posture's first sample).
    t_s: f64,
    /// Mean position over the distinct tracker samples (m, task coordinates).
    x_m: DVector<f64>,
    /// Mean force over the same tracker samples, each the mean of the wrench samples matched to it
    /// (N, task coordinates).
    f_n: DVector<f64>,
    /// Each distinct tracker sample with the mean force of the wrench samples matched to it.
    tracker: TrackerSamples,
}

/// The task coordinates of base-frame 3-vectors: the components the task uses, in order.
#[derive(Clone, Copy)]
pub(super) struct TaskAxes<'c>(&'c [usize]);

impl TaskAxes<'_> {
    pub(super) fn dim(&self) -> usize {
        self.0.len()
    }
}

impl SpanStats {
    fn new(a: &Aligned, span: Span, origin_ns: i64, axes: TaskAxes<'_>) -> Self {
        // The task's axes are some of x, y and z, each once (`task_components`): one to three.
        match axes.dim() {
            0 | 1 => Self::of::<1>(a, span, origin_ns, axes),
            2 => Self::of::<2>(a, span, origin_ns, axes),
            _ => Self::of::<3>(a, span, origin_ns, axes),
        }
    }

    /// [`SpanStats::new`] of a task of (at most) `M` axes: `M` a constant, so that the sums stay in
    /// registers; each is summed in sample order, as a vector's components were summed before.
    ///
    /// Position and force are averaged over the same tracker samples. A hold's span starts and ends
    /// on the ramps (the samples at 97 % of the load), where the tracker sample at each end stands for
    /// wrench samples on both sides of the span's edge: the mean force of the span's wrench samples
    /// against the mean position of its tracker samples put a secant 1e-5 to 1e-4 off on noise-free
    /// data, by how the tracker's stamps fall among the wrench's.
    fn of<const M: usize>(a: &Aligned, span: Span, origin_ns: i64, axes: TaskAxes<'_>) -> Self {
        let n = span.len().max(1) as f64;
        let t_s = a.t_ns[span.start..span.end]
            .iter()
            .map(|t| t.saturating_sub(origin_ns) as f64 * 1e-9)
            .sum::<f64>()
            / n;
        let tracker = tracker_samples(a, span, axes);
        let (mut x_m, mut f_n) = ([0.0; M], [0.0; M]);
        for (x, f) in tracker.iter() {
            for (sum, x) in x_m.iter_mut().zip(x) {
                *sum += x;
            }
            for (sum, f) in f_n.iter_mut().zip(f) {
                *sum += f;
            }
        }
        let samples = tracker.len().max(1) as f64;
        let task =
            |sums: [f64; M], n: f64| DVector::from_fn(axes.dim(), |i, _| sums.get(i).map_or(0.0, |s| s / n));
        Self {
            t_s,
            x_m: task(x_m, samples),
            f_n: task(f_n, samples),
            tracker,
        }
    }
}

/// One load referenced to its zero plateaus: the load minus the reference interpolated in time.
struct Referenced {
    /// Index of the hold and of the zero plateaus among the posture's spans, with their weights in Δ.
    terms: Vec<(usize, f64)>,
}

/// The weight of the zero plateau after a load in its reference at time `t_s`: the reference runs
/// linearly from the plateau before (0) to the one after (1); 0 throughout without a plateau after.
fn weight_after(stats: &[SpanStats], before: usize, after: Option<usize>, t_s: f64) -> f64 {
    match after {
        Some(k) if stats[k].t_s > stats[before].t_s => {
            ((t_s - stats[before].t_s) / (stats[k].t_s - stats[before].t_s)).clamp(0.0, 1.0)
        }
        _ => 0.0,
    }
}

impl Referenced {
    fn new(stats: &[SpanStats], hold: usize, before: usize, after: Option<usize>) -> Self {
        let w_after = weight_after(stats, before, after, stats[hold].t_s);
        let mut terms = vec![(hold, 1.0), (before, -(1.0 - w_after))];
        if let Some(k) = after.filter(|_| w_after > 0.0) {
            terms.push((k, -w_after));
        }
        Self { terms }
    }

    fn apply(&self, value: impl Fn(usize) -> DVector<f64>) -> DVector<f64> {
        let mut out = value(self.terms[0].0) * self.terms[0].1;
        for &(k, w) in &self.terms[1..] {
            out += value(k) * w;
        }
        out
    }
}

/// Fits Kx at one posture: the means of each load's hold, referenced to its own zero plateaus, are
/// regressed on the design of the load set ([`LoadDesign`]) by generalised least squares, weighted by
/// the covariance of those means under the posture's noise.
pub fn fit_posture(a: &Aligned, segment: &PostureSegment, components: &[usize]) -> Result<PostureFit> {
    let m = components.len();
    let axes = TaskAxes(components);
    let origin_ns = segment
        .plateaus
        .first()
        .map_or(0, |p| a.t_ns.get(p.zero_before.start).copied().unwrap_or(0));
    // The posture's plateaus, each once: a zero plateau after one load is the one before the next.
    // Each with the transient its settling may have left (per base axis, m).
    let mut spans: Vec<Span> = Vec::new();
    let mut drifts: Vec<Vector3<f64>> = Vec::new();
    let mut index_of = |s: Span, drift: Vector3<f64>| match spans.iter().position(|&x| x == s) {
        Some(k) => k,
        None => {
            spans.push(s);
            drifts.push(drift);
            spans.len() - 1
        }
    };
    let mut layout = Vec::new();
    for p in &segment.plateaus {
        let hold = index_of(p.span, p.settling.hold.drift_m);
        let before = index_of(p.zero_before, p.settling.zero_before.drift_m);
        let after = p.zero_after.map(|s| index_of(s, p.settling.zero_after.drift_m));
        layout.push((hold, before, after));
    }
    let stats: Vec<SpanStats> = spans
        .iter()
        .map(|&s| SpanStats::new(a, s, origin_ns, axes))
        .collect();
    let referenced: Vec<Referenced> = layout
        .iter()
        .map(|&(h, b, af)| Referenced::new(&stats, h, b, af))
        .collect();
    let forces: Vec<DVector<f64>> = referenced
        .iter()
        .map(|r| r.apply(|k| stats[k].f_n.clone()))
        .collect();
    let displacements: Vec<DVector<f64>> = referenced
        .iter()
        .map(|r| r.apply(|k| stats[k].x_m.clone()))
        .collect();
    let timings = timing::load_timings(a, &segment.plateaus, origin_ns);
    let loads: Vec<LoadPoint> = segment
        .plateaus
        .iter()
        .zip(forces.iter().zip(&displacements))
        .zip(timings)
        .map(|((p, (f, x)), timing)| LoadPoint {
            label: p.label.clone(),
            force_n: f.clone(),
            displacement_m: x.clone(),
            samples: p.span.len(),
            settled_after_s: p.settling.hold.after_s,
            zero_settled_after_s: p.zero_after.map_or(0.0, |_| p.settling.zero_after.after_s),
            timing,
        })
        .collect();
    let load_condition = check_span(&forces, m, components, segment.index)?;
    let design = LoadDesign::new(&forces);
    let a_mat = design.matrix(&forces);
    let y = DVector::from_iterator(
        m * loads.len(),
        displacements.iter().flat_map(|d| d.iter().copied()),
    );
    let p = design.unknowns();
    let u = design.compliance_unknowns();
    let Some(mut theta) = design.fit(&forces, &displacements) else {
        return Err(AnalyzeError::LoadsDoNotSpan {
            posture: segment.index,
            missing: vec!["(the load set's design is rank-deficient)".into()],
            condition: load_condition,
        });
    };
    let mut cov = DMatrix::zeros(p, p);
    let mut noise = None;
    // Twice: the residual noise depends on C, and C on the weights the noise gives.
    for _ in 0..2 {
        let c = design.compliance(&theta);
        let series: Vec<Vec<f64>> = stats.iter().map(|s| s.tracker.residuals(&c)).collect();
        let Some(model) = NoiseModel::estimate(&series, m) else {
            break;
        };
        // What a plateau's settling left is bounded, not fitted (`segment::settle`): its bound is
        // added to the variance of the plateau's mean, as independent of the noise.
        let covariances: Vec<DMatrix<f64>> = stats
            .iter()
            .zip(&drifts)
            .map(|(s, drift)| {
                let mut covariance = model.mean_covariance(s.tracker.len());
                for (i, &axis) in components.iter().enumerate() {
                    covariance[(i, i)] += drift[axis] * drift[axis];
                }
                covariance
            })
            .collect();
        let k = loads.len();
        let mut sigma = DMatrix::<f64>::zeros(k * m, k * m);
        for (i, ri) in referenced.iter().enumerate() {
            for (j, rj) in referenced.iter().enumerate() {
                for &(si, wi) in &ri.terms {
                    for &(sj, wj) in &rj.terms {
                        if si == sj {
                            let mut block = sigma.view_mut((i * m, j * m), (m, m));
                            block += &covariances[si] * (wi * wj);
                        }
                    }
                }
            }
        }
        // A tiny ridge keeps noise-free data (σ = 0) solvable; it changes no realistic weight.
        let ridge = 1e-12 * sigma.diagonal().max().max(f64::MIN_POSITIVE);
        sigma += DMatrix::identity(k * m, k * m) * ridge;
        let Some(chol) = sigma.cholesky() else {
            break;
        };
        let w_a = chol.solve(&a_mat);
        let normal = a_mat.transpose() * &w_a;
        let Some(normal_inv) = normal.clone().try_inverse() else {
            break;
        };
        theta = &normal_inv * (w_a.transpose() * &y);
        cov = normal_inv;
        noise = Some(model);
    }
    let c = design.compliance(&theta);
    let kx = invert_spd(&c, "fitted compliance C").map_err(|_| AnalyzeError::NotPositiveDefinite {
        posture: segment.index,
    })?;
    let c_cov = cov.view((0, 0), (u, u)).into_owned();
    let kx_stderr = kx_stderr_of(&kx, &c_cov, &design);
    let c_stderr = DMatrix::from_fn(m, m, |i, j| {
        let k = design.compliance_index(i, j);
        cov[(k, k)].max(0.0).sqrt()
    });
    let (r2, residual_rms_m, samples) = Holds {
        a,
        origin_ns,
        segment,
        stats: &stats,
        layout: &layout,
        axes,
    }
    .goodness(&design, &theta);
    let names = ["x", "y", "z"];
    let even_order = design
        .even_order(&theta)
        .into_iter()
        .enumerate()
        .map(|(k, (axis, force_n, displacement_m))| {
            let first = u + k * m;
            EvenOrder {
                direction: names[components[axis]].to_string(),
                force_n,
                displacement_m,
                stderr_m: DVector::from_fn(m, |i, _| cov[(first + i, first + i)].max(0.0).sqrt()),
            }
        })
        .collect();
    let effective_samples = noise.as_ref().map_or(samples as f64, |model| {
        layout
            .iter()
            .map(|&(h, _, _)| model.effective_samples(stats[h].tracker.len()))
            .sum()
    });
    let tracker_noise = noise
        .as_ref()
        .zip(timing::tracker_rate_hz(a, &spans))
        .map(|(model, rate_hz)| TrackerNoise {
            sd_m: model.variance.map(|v| v.max(0.0).sqrt()),
            ar1: model.phi.clone(),
            rate_hz,
        });
    let (hysteresis, elastic_kx) = elastic(
        a,
        segment,
        &stats,
        &layout,
        &loads,
        axes,
        noise.as_ref(),
        (&kx, &kx_stderr),
    );
    Ok(PostureFit {
        index: segment.index,
        q: segment.q_rad.clone(),
        kx_ci95_low: &kx - &kx_stderr * Z95,
        kx_ci95_high: &kx + &kx_stderr * Z95,
        kx,
        kx_stderr,
        compliance_m_per_n: c,
        compliance_stderr: c_stderr,
        samples,
        r2,
        residual_rms_m,
        load_condition,
        protocol: protocol_of(&forces, &loads, &design, components),
        loads,
        compliance_covariance: c_cov,
        effective_samples,
        interval_method: INTERVAL_METHOD.to_string(),
        hysteresis,
        kx_elastic: elastic_kx.as_ref().map(|e| e.kx.clone()),
        kx_elastic_stderr: elastic_kx.as_ref().map(|e| e.stderr.clone()),
        elastic_compliance_covariance: elastic_kx.map(|e| e.compliance_covariance),
        even_order,
        tracker_noise,
    })
}

/// Refuses a load set that does not span the task space, naming the missing directions; returns the
/// load set's condition number.
fn check_span(forces: &[DVector<f64>], m: usize, components: &[usize], posture: usize) -> Result<f64> {
    let load_matrix = DMatrix::from_fn(forces.len(), m, |r, c| forces[r][c]);
    let svd = load_matrix.svd(false, true);
    let s = &svd.singular_values;
    let (smax, smin) = (s.max(), if s.len() < m { 0.0 } else { s.min() });
    let load_condition = if smin > 0.0 { smax / smin } else { f64::INFINITY };
    if forces.len() >= m && smin >= SPAN_RATIO * smax && smax > 0.0 {
        return Ok(load_condition);
    }
    let names = ["x", "y", "z"];
    let mut missing = Vec::new();
    if let Some(v_t) = &svd.v_t {
        for (k, &sk) in s.iter().enumerate() {
            if sk < SPAN_RATIO * smax {
                missing.push(direction_name(&v_t.row(k).transpose(), components, &names));
            }
        }
    }
    // Directions beyond the number of distinct loads are missing too.
    if missing.is_empty() || forces.len() < m {
        let covered: Vec<usize> = (0..m)
            .filter(|&c| forces.iter().any(|f| f[c].abs() > SPAN_RATIO * smax))
            .collect();
        for c in 0..m {
            if !covered.contains(&c) && !missing.contains(&names[components[c]].to_string()) {
                missing.push(names[components[c]].to_string());
            }
        }
    }
    Err(AnalyzeError::LoadsDoNotSpan {
        posture,
        missing,
        condition: load_condition,
    })
}

/// Standard errors of Kx by the delta method: dK = −K dC K for each unique compliance entry.
fn kx_stderr_of(kx: &DMatrix<f64>, c_cov: &DMatrix<f64>, design: &LoadDesign) -> DMatrix<f64> {
    let m = kx.nrows();
    let u = design.compliance_unknowns();
    let dk: Vec<DMatrix<f64>> = (0..u)
        .map(|k| {
            let e = DMatrix::from_fn(m, m, |i, j| {
                if design.compliance_index(i, j) == k {
                    1.0
                } else {
                    0.0
                }
            });
            -(kx * e * kx)
        })
        .collect();
    DMatrix::from_fn(m, m, |i, j| {
        let mut v = 0.0;
        for a in 0..u {
            for b in 0..u {
                v += dk[a][(i, j)] * c_cov[(a, b)] * dk[b][(i, j)];
            }
        }
        v.max(0.0).sqrt()
    })
}

/// The held wrench samples of a posture: its aligned rows, their time origin, its plateaus and their
/// statistics, which of them each load is referenced to, and the task's axes.
struct Holds<'h> {
    a: &'h Aligned,
    origin_ns: i64,
    segment: &'h PostureSegment,
    stats: &'h [SpanStats],
    layout: &'h [(usize, usize, Option<usize>)],
    axes: TaskAxes<'h>,
}

impl Holds<'_> {
    /// Each wrench sample of the holds, in order, as its force and displacement (task coordinates,
    /// `M` values each, `M` the task's dimension) referenced to its zero plateaus interpolated to its
    /// time.
    fn each<const M: usize>(&self, mut each: impl FnMut(&[f64; M], &[f64; M])) {
        let Holds {
            a,
            origin_ns,
            segment,
            stats,
            layout,
            axes,
        } = *self;
        let (mut f, mut dx) = ([0.0; M], [0.0; M]);
        // The zero plateaus' means of a load, on the stack.
        // Copied by zipping, not `copy_from_slice`: a task of another dimension than `M` (none
        // reaches here) gives wrong sums, not a panic.
        let means = |s: &SpanStats| {
            let (mut f, mut x) = ([0.0; M], [0.0; M]);
            f.iter_mut().zip(s.f_n.iter()).for_each(|(f, v)| *f = *v);
            x.iter_mut().zip(s.x_m.iter()).for_each(|(x, v)| *x = *v);
            (f, x)
        };
        for (p, &(_, before, after)) in segment.plateaus.iter().zip(layout) {
            let (zero_f, zero_x) = means(&stats[before]);
            let (after_f, after_x) = after.map_or(([0.0; M], [0.0; M]), |k| means(&stats[k]));
            for i in p.span.start..p.span.end {
                // The reference taken off in place (the same operations, in the same order, as
                // building it first).
                let w = weight_after(
                    stats,
                    before,
                    after,
                    a.t_ns[i].saturating_sub(origin_ns) as f64 * 1e-9,
                );
                let (force, position) = (&a.force_n[i], &a.position_m[i]);
                for (c, &axis) in axes.0.iter().enumerate().take(M) {
                    (f[c], dx[c]) = (force[axis], position[axis]);
                    match after {
                        Some(_) => {
                            f[c] -= zero_f[c] * (1.0 - w) + after_f[c] * w;
                            dx[c] -= zero_x[c] * (1.0 - w) + after_x[c] * w;
                        }
                        None => {
                            f[c] -= zero_f[c];
                            dx[c] -= zero_x[c];
                        }
                    }
                }
                each(&f, &dx);
            }
        }
    }

    /// R², residual RMS (m) and the number of wrench samples of the holds, sample by sample: the
    /// sums of the prediction's residuals and of the displacements, then the spread of the
    /// displacements (kept, m values a sample, rather than referenced again) about their mean.
    fn goodness(&self, design: &LoadDesign, theta: &DVector<f64>) -> (f64, f64, usize) {
        // The task's axes are some of x, y and z, each once (`task_components`): one to three.
        match self.axes.dim() {
            1 => self.goodness_of::<1>(design, theta),
            2 => self.goodness_of::<2>(design, theta),
            _ => self.goodness_of::<3>(design, theta),
        }
    }

    /// [`Holds::goodness`] of a task of `M` axes: `M` a constant, so that the prediction and the
    /// sums stay in registers.
    fn goodness_of<const M: usize>(&self, design: &LoadDesign, theta: &DVector<f64>) -> (f64, f64, usize) {
        // Squared norms as nalgebra sums them: from zero, component by component.
        let squared = |v: &[f64; M], w: &[f64; M]| {
            v.iter().zip(w).fold(0.0, |s, (v, w)| {
                let d = v - w;
                s + d * d
            })
        };
        let prediction = design.prediction(theta);
        let (mut n, mut rss, mut mean) = (0usize, 0.0, [0.0; M]);
        let held_samples = self.segment.plateaus.iter().map(|p| p.span.len()).sum();
        let mut held: Vec<[f64; M]> = Vec::with_capacity(held_samples);
        self.each::<M>(|f, dx| {
            rss += squared(dx, &prediction.predict(f));
            for (mean, dx) in mean.iter_mut().zip(dx) {
                *mean += dx;
            }
            held.push(*dx);
            n += 1;
        });
        // As nalgebra divides a vector by a scalar.
        let count = n.max(1) as f64;
        mean.iter_mut().for_each(|x| *x /= count);
        let tss = held.iter().fold(0.0, |tss, dx| tss + squared(dx, &mean));
        let r2 = if tss > 0.0 { 1.0 - rss / tss } else { 1.0 };
        (r2, (rss / (n * M).max(1) as f64).sqrt(), n)
    }
}

/// Which directions the loads push and what Kx therefore is.
fn protocol_of(
    forces: &[DVector<f64>],
    loads: &[LoadPoint],
    design: &LoadDesign,
    components: &[usize],
) -> LoadProtocol {
    let names = ["x", "y", "z"];
    let two_sided: Vec<String> = design
        .two_sided()
        .iter()
        .map(|&(a, _)| names[components[a]].to_string())
        .collect();
    let loaded = LoadDesign::loaded_directions(forces);
    let sides = match (two_sided.len(), loaded.len()) {
        (0, _) => LoadSides::OneSided,
        (t, l) if t >= l => LoadSides::TwoSided,
        _ => LoadSides::Mixed,
    };
    let one_sided: Vec<String> = loaded
        .iter()
        .map(|&a| names[components[a]].to_string())
        .filter(|n| !two_sided.contains(n))
        .collect();
    let kx_is = match sides {
        LoadSides::OneSided => "the secant at the applied loads: with loads one way only, the even-order \
            (loaded, CCT) part of the displacement is inside Kx"
            .to_string(),
        LoadSides::TwoSided => "the tangent at zero load: the even-order (loaded, CCT) part of the ± loads \
            is fitted separately (even_order)"
            .to_string(),
        LoadSides::Mixed => format!(
            "the tangent along {} (loaded both ways, even-order part separated) and the secant along {} \
             (loaded one way)",
            two_sided.join(", "),
            one_sided.join(", ")
        ),
    };
    LoadProtocol {
        sides,
        loads: loads.iter().map(|l| l.label.clone()).collect(),
        two_sided,
        kx_is,
    }
}

/// The elastic Kx from the loops' mid-lines.
struct ElasticKx {
    kx: DMatrix<f64>,
    stderr: DMatrix<f64>,
    /// Of the elastic compliance's unique entries.
    compliance_covariance: DMatrix<f64>,
}

/// Hysteresis of every load whose ramps allow it with its cause, and the elastic Kx where a play
/// makes it differ from the `secant` (with `secant_stderr`).
#[allow(clippy::too_many_arguments)]
fn elastic(
    a: &Aligned,
    segment: &PostureSegment,
    stats: &[SpanStats],
    layout: &[(usize, usize, Option<usize>)],
    loads: &[LoadPoint],
    axes: TaskAxes<'_>,
    noise: Option<&NoiseModel>,
    (secant, secant_stderr): (&DMatrix<f64>, &DMatrix<f64>),
) -> (Vec<Hysteresis>, Option<ElasticKx>) {
    let m = loads.first().map_or(0, |l| l.force_n.len());
    let mut hysteresis = Vec::new();
    let mut slopes: Vec<RampLoop> = Vec::new();
    for ((p, load), &(hold, before, after)) in segment.plateaus.iter().zip(loads).zip(layout) {
        let up = tracker_samples(
            a,
            Span {
                start: p.window.start,
                end: p.span.start,
            },
            axes,
        );
        let down = tracker_samples(
            a,
            Span {
                start: p.span.end,
                end: p.window.end,
            },
            axes,
        );
        let x_before = &stats[before].x_m;
        let f_before = &stats[before].f_n;
        let Some(measured) = RampLoop::measure(&up, &down, x_before, f_before, load, noise) else {
            continue;
        };
        let d = &measured.direction;
        let set = after.map(|k| {
            let set_m = (&stats[k].x_m - x_before).dot(d);
            let variance = noise.map_or(0.0, |model| {
                let cov = model.mean_covariance(stats[k].tracker.len())
                    + model.mean_covariance(stats[before].tracker.len());
                (d.transpose() * cov * d)[(0, 0)]
            });
            (set_m, variance.max(0.0).sqrt())
        });
        let unloading = after.map(|k| {
            let step = &stats[hold].x_m - &stats[k].x_m;
            let stderr = match noise {
                Some(model) => {
                    let cov = model.mean_covariance(stats[hold].tracker.len())
                        + model.mean_covariance(stats[k].tracker.len());
                    DVector::from_fn(step.len(), |i, _| cov[(i, i)].max(0.0).sqrt())
                }
                None => DVector::zeros(step.len()),
            };
            (step, stderr)
        });
        let hold_m = load.displacement_m.norm();
        let loop_width_stderr_m = measured.loop_width_variance.max(0.0).sqrt();
        hysteresis.push(Hysteresis {
            label: p.label.clone(),
            set_m: set.map_or(0.0, |s| s.0),
            set_stderr_m: set.map_or(0.0, |s| s.1),
            set_measured: set.is_some(),
            loop_width_m: measured.loop_width_m,
            loop_width_stderr_m,
            loop_fraction: if hold_m > 0.0 {
                measured.loop_width_m / hold_m
            } else {
                0.0
            },
            cause: cause_of(set, measured.loop_width_m, loop_width_stderr_m, hold_m),
            unloading_step_stderr_m: unloading.as_ref().map(|u| u.1.clone()),
            unloading_step_m: unloading.map(|u| u.0),
        });
        slopes.push(measured);
    }
    // Only a play makes the secant a biased estimate of the elastic stiffness; a rate-dependent loop's
    // mid-line is no elastic line, and the settled holds already give the static stiffness.
    if !hysteresis
        .iter()
        .any(|h| h.cause == HysteresisCause::FrictionOrBacklash)
    {
        return (hysteresis, None);
    }
    let design = LoadDesign::secant(m);
    let units: Vec<DVector<f64>> = slopes.iter().map(|s| s.unit.clone()).collect();
    if slopes.len() < m || !design.has_full_rank(&units) {
        return (hysteresis, None);
    }
    // Weighted least squares of the slopes C·u_k, each weighted by its variance.
    let a_mat = design.matrix(&units);
    let y = DVector::from_iterator(
        m * slopes.len(),
        slopes.iter().flat_map(|s| s.slope.iter().copied()),
    );
    let w = DVector::from_iterator(
        m * slopes.len(),
        slopes
            .iter()
            .flat_map(|s| s.slope_variance.iter().map(|&v| 1.0 / v.max(f64::MIN_POSITIVE))),
    );
    let w_a = DMatrix::from_fn(a_mat.nrows(), a_mat.ncols(), |r, c| a_mat[(r, c)] * w[r]);
    let Some(normal_inv) = (a_mat.transpose() * &w_a).try_inverse() else {
        return (hysteresis, None);
    };
    let theta = &normal_inv * (w_a.transpose() * &y);
    let c = design.compliance(&theta);
    let Ok(kx) = invert_spd(&c, "elastic compliance") else {
        return (hysteresis, None);
    };
    let stderr = kx_stderr_of(&kx, &normal_inv, &design);
    // Given only where its interval says it differs from the secant: elsewhere the secant, from the
    // holds' many more samples, is the better-defined estimate of the same stiffness.
    let differs = (0..m).any(|i| {
        let combined = (stderr[(i, i)].powi(2) + secant_stderr[(i, i)].powi(2)).sqrt();
        (secant[(i, i)] - kx[(i, i)]).abs() > Z95 * combined
    });
    if !differs {
        return (hysteresis, None);
    }
    (
        hysteresis,
        Some(ElasticKx {
            kx,
            stderr,
            compliance_covariance: normal_inv,
        }),
    )
}

fn direction_name(v: &DVector<f64>, components: &[usize], names: &[&str; 3]) -> String {
    if let Some((k, _)) = v.iter().enumerate().find(|(_, x)| x.abs() > 0.95) {
        return names[components[k]].to_string();
    }
    let parts: Vec<String> = v
        .iter()
        .zip(components)
        .map(|(x, &c)| format!("{x:+.2}{}", names[c]))
        .collect();
    parts.join(" ")
}

#[cfg(test)]
mod tests {
    use nalgebra::{DVector, Matrix3};

    use super::*;
    use crate::segment::Plateau;

    const ZERO: usize = 30;
    const HOLD: usize = 50;

    /// A posture of six loads (±10 N along x, y, z), each between zero plateaus, with displacement
    /// `c · (F − bias)` on top of a pose and a force bias that drift linearly in time.
    fn posture(c: &Matrix3<f64>) -> (Aligned, PostureSegment) {
        let loads = [
            Vector3::new(10.0, 0.0, 0.0),
            Vector3::new(-10.0, 0.0, 0.0),
            Vector3::new(0.0, 10.0, 0.0),
            Vector3::new(0.0, -10.0, 0.0),
            Vector3::new(0.0, 0.0, 10.0),
            Vector3::new(0.0, 0.0, -10.0),
        ];
        let (x0, x_drift) = (Vector3::new(0.5, 0.1, 0.3), Vector3::new(2e-6, -1e-6, 3e-6));
        let (f_bias, f_drift) = (Vector3::new(0.3, -0.2, 0.1), Vector3::new(0.01, 0.02, -0.01));
        let mut applied = Vec::new();
        let mut plateaus = Vec::new();
        let zero = |from: usize| Span {
            start: from,
            end: from + ZERO,
        };
        applied.extend(vec![Vector3::zeros(); ZERO]);
        for (k, load) in loads.iter().enumerate() {
            let start = applied.len();
            applied.extend((0..HOLD).map(|i| load * (1.0 + 0.02 * (i as f64).cos())));
            applied.extend(vec![Vector3::zeros(); ZERO]);
            plateaus.push(Plateau {
                label: format!("load {k}"),
                span: Span {
                    start,
                    end: start + HOLD,
                },
                window: Span {
                    start,
                    end: start + HOLD,
                },
                zero_before: zero(start - ZERO),
                zero_after: Some(zero(start + HOLD)),
                settling: Default::default(),
            });
        }
        let t_ns: Vec<i64> = (0..applied.len() as i64).map(|i| i * 1_000_000).collect();
        let seconds = |i: usize| t_ns[i] as f64 * 1e-9;
        let force_n: Vec<Vector3<f64>> = (0..applied.len())
            .map(|i| applied[i] + f_bias + f_drift * seconds(i))
            .collect();
        let position_m: Vec<Vector3<f64>> = (0..applied.len())
            .map(|i| x0 + x_drift * seconds(i) + c * applied[i])
            .collect();
        let aligned = Aligned {
            tracker_t_ns: t_ns.clone(),
            t_ns,
            force_n,
            position_m,
            q_rad: vec![vec![0.4; applied.len()], vec![-0.2; applied.len()]],
        };
        let segment = PostureSegment {
            index: 3,
            q_rad: DVector::from_vec(vec![0.4, -0.2]),
            plateaus,
            warnings: Vec::new(),
        };
        (aligned, segment)
    }

    fn kx_true() -> Matrix3<f64> {
        Matrix3::new(
            30_000.0, 4_000.0, -2_000.0, 4_000.0, 15_000.0, 1_000.0, -2_000.0, 1_000.0, 20_000.0,
        )
    }

    #[test]
    fn the_fit_recovers_a_known_compliance_through_drift_and_bias() {
        let kx = kx_true();
        let c = kx.try_inverse().unwrap();
        let (a, segment) = posture(&c);
        let fit = fit_posture(&a, &segment, &[0, 1, 2]).unwrap();
        assert_eq!(fit.index, 3);
        assert_eq!(fit.q.as_slice(), [0.4, -0.2]);
        assert_eq!(fit.samples, 6 * HOLD);
        assert_eq!(fit.loads.len(), 6);
        assert!(
            (fit.loads[0].force_n[0] - 10.0).abs() < 0.05,
            "{:?}",
            fit.loads[0]
        );
        for i in 0..3 {
            for j in 0..3 {
                let (got, want) = (fit.kx[(i, j)], kx[(i, j)]);
                assert!(
                    (got - want).abs() < 1e-6 * kx.norm(),
                    "Kx[{i}][{j}] = {got}, not {want}"
                );
                let (got, want) = (fit.compliance_m_per_n[(i, j)], c[(i, j)]);
                assert!((got - want).abs() < 1e-12, "C[{i}][{j}] = {got}, not {want}");
                assert!(
                    fit.kx_ci95_low[(i, j)] <= fit.kx[(i, j)] && fit.kx[(i, j)] <= fit.kx_ci95_high[(i, j)]
                );
            }
        }
        assert!(fit.r2 > 1.0 - 1e-9, "R² = {}", fit.r2);
        assert!(fit.residual_rms_m < 1e-12);
        assert!((fit.load_condition - 1.0).abs() < 0.05);
    }

    #[test]
    fn a_planar_task_fits_the_rows_it_names() {
        let kx = kx_true();
        let c = kx.try_inverse().unwrap();
        let (a, mut segment) = posture(&c);
        // x and z only, loaded along x and z: the fit is of C's x-z block.
        segment
            .plateaus
            .retain(|p| !matches!(p.label.as_str(), "load 2" | "load 3"));
        let fit = fit_posture(&a, &segment, &[0, 2]).unwrap();
        let c_xz = nalgebra::Matrix2::new(c[(0, 0)], c[(0, 2)], c[(2, 0)], c[(2, 2)]);
        let k_xz = c_xz.try_inverse().unwrap();
        assert!((fit.kx[(0, 1)] - k_xz[(0, 1)]).abs() < 1e-6 * k_xz.norm());
        assert!((fit.kx[(1, 1)] - k_xz[(1, 1)]).abs() < 1e-6 * k_xz.norm());
    }

    #[test]
    fn loads_along_one_axis_do_not_span_the_task_and_the_missing_directions_are_named() {
        let (a, mut segment) = posture(&kx_true().try_inverse().unwrap());
        // ±x and ±y: nothing along z.
        segment.plateaus.truncate(4);
        let err = fit_posture(&a, &segment, &[0, 1, 2]).unwrap_err();
        let AnalyzeError::LoadsDoNotSpan { posture, missing, .. } = err else {
            panic!("expected LoadsDoNotSpan, got {err}");
        };
        assert_eq!(posture, 3);
        assert_eq!(missing, ["z"]);
    }
    use super::simulate::{self, Noise, Schedule};

    /// The paper's protocol: +40 N along x, then along y.
    fn paper_loads() -> Vec<Vector3<f64>> {
        vec![Vector3::new(40.0, 0.0, 0.0), Vector3::new(0.0, 40.0, 0.0)]
    }

    fn pm_loads() -> Vec<Vector3<f64>> {
        vec![
            Vector3::new(40.0, 0.0, 0.0),
            Vector3::new(-40.0, 0.0, 0.0),
            Vector3::new(0.0, 40.0, 0.0),
            Vector3::new(0.0, -40.0, 0.0),
        ]
    }

    /// A planar Kx of 20–60 kN/m principal stiffnesses at a random angle.
    fn random_kx(rng: &mut rand_chacha::ChaCha8Rng) -> DMatrix<f64> {
        use rand::RngExt;
        let (k1, k2, angle) = (
            2e4 + 4e4 * rng.random::<f64>(),
            2e4 + 4e4 * rng.random::<f64>(),
            std::f64::consts::PI * rng.random::<f64>(),
        );
        let r = nalgebra::Matrix2::new(angle.cos(), -angle.sin(), angle.sin(), angle.cos());
        let k = r * nalgebra::Matrix2::new(k1, 0.0, 0.0, k2) * r.transpose();
        DMatrix::from_fn(2, 2, |i, j| k[(i, j)])
    }

    struct Calibration {
        coverage: f64,
        /// Mean 95 % half-width over the RMS error of the elements.
        width_over_rms: f64,
    }

    fn calibrate(loads: &[Vector3<f64>], noise: Noise, postures: usize) -> Calibration {
        use rand::SeedableRng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let (mut hits, mut total, mut sq, mut half) = (0usize, 0usize, 0.0, 0.0);
        for seed in 0..postures as u64 {
            let kx_true = random_kx(&mut rng);
            let c = kx_true.clone().try_inverse().unwrap();
            let (a, segment) = simulate::posture(&c, &[0, 1], loads, Schedule::default(), noise, seed);
            let fit = fit_posture(&a, &segment, &[0, 1]).unwrap();
            for (i, j) in [(0, 0), (0, 1), (1, 1)] {
                let t = kx_true[(i, j)];
                hits += usize::from(fit.kx_ci95_low[(i, j)] <= t && t <= fit.kx_ci95_high[(i, j)]);
                total += 1;
                sq += (fit.kx[(i, j)] - t).powi(2);
                half += (fit.kx_ci95_high[(i, j)] - fit.kx[(i, j)]).abs();
            }
        }
        Calibration {
            coverage: hits as f64 / total as f64,
            width_over_rms: (half / total as f64) / (sq / total as f64).sqrt(),
        }
    }

    /// The promise of the printed intervals, checked under the noise real rigs have: white, and AR(1)
    /// tracker and F/T noise of 0.95 and 0.98 per 4 ms sample, for the paper's one-sided protocol and
    /// the ± one. Each case runs 200 simulated postures.
    #[test]
    fn intervals_hold_their_coverage_under_white_and_correlated_noise() {
        for (name, loads) in [("paper", paper_loads()), ("±", pm_loads())] {
            for phi in [0.0, 0.95, 0.98] {
                let noise = Noise::rig(phi, 0.0);
                let c = calibrate(&loads, noise, 200);
                eprintln!(
                    "{name} protocol, φ = {phi}: coverage {:.1} %, half-width {:.2}× the RMS error",
                    100.0 * c.coverage,
                    c.width_over_rms
                );
                assert!(
                    c.coverage >= 0.90,
                    "{name} protocol, φ = {phi}: 95 % intervals cover {:.1} %",
                    100.0 * c.coverage
                );
                assert!(
                    c.width_over_rms <= 3.0 && c.width_over_rms >= 1.0,
                    "{name} protocol, φ = {phi}: half-width {:.2}× the RMS error",
                    c.width_over_rms
                );
            }
        }
    }

    #[test]
    fn the_papers_one_sided_protocol_fits_as_a_secant_and_says_so() {
        let kx = DMatrix::from_row_slice(2, 2, &[3e4, 4e3, 4e3, 1.5e4]);
        let c = kx.clone().try_inverse().unwrap();
        let quiet = Noise {
            tracker_sd_m: 0.0,
            force_sd_n: 0.0,
            phi: 0.0,
            play_m: 0.0,
        };
        let (a, segment) = simulate::posture(&c, &[0, 1], &paper_loads(), Schedule::default(), quiet, 1);
        let fit = fit_posture(&a, &segment, &[0, 1]).unwrap();
        assert!((&fit.kx - &kx).norm() < 1e-6 * kx.norm(), "{}", fit.kx);
        assert_eq!(fit.protocol.sides, LoadSides::OneSided);
        assert!(fit.protocol.kx_is.contains("secant"), "{}", fit.protocol.kx_is);
        assert!(fit.even_order.is_empty());
        let (a, segment) = simulate::posture(&c, &[0, 1], &pm_loads(), Schedule::default(), quiet, 1);
        let fit = fit_posture(&a, &segment, &[0, 1]).unwrap();
        assert_eq!(fit.protocol.sides, LoadSides::TwoSided);
        assert_eq!(fit.even_order.len(), 2);
        assert!(fit.even_order.iter().all(|e| e.displacement_m.norm() < 1e-12));
    }

    #[test]
    fn an_asymmetric_spanning_set_is_fitted_and_its_two_sided_direction_named() {
        let kx = DMatrix::from_row_slice(2, 2, &[3e4, 4e3, 4e3, 1.5e4]);
        let c = kx.clone().try_inverse().unwrap();
        let loads = [
            Vector3::new(40.0, 0.0, 0.0),
            Vector3::new(-20.0, 0.0, 0.0),
            Vector3::new(0.0, 30.0, 0.0),
        ];
        let noise = Noise::rig(0.95, 0.0);
        let (a, segment) = simulate::posture(&c, &[0, 1], &loads, Schedule::default(), noise, 3);
        let fit = fit_posture(&a, &segment, &[0, 1]).unwrap();
        assert_eq!(fit.protocol.sides, LoadSides::Mixed);
        assert_eq!(fit.protocol.two_sided, ["x"]);
        assert_eq!(fit.protocol.loads, ["load 0", "load 1", "load 2"]);
        for i in 0..2 {
            for j in 0..2 {
                let (got, want) = (fit.kx[(i, j)], kx[(i, j)]);
                assert!(
                    (got - want).abs() < 5.0 * fit.kx_stderr[(i, j)] + 1.0,
                    "Kx[{i}][{j}] {got} vs {want}"
                );
            }
        }
        assert!(
            fit.effective_samples > 10.0 && fit.effective_samples < 1500.0,
            "{}",
            fit.effective_samples
        );
    }

    /// The paper's protocol in 3-D (+x, +y, +z, as datasets' `paper` preset gives sia10f) fits as a
    /// secant within its intervals under AR(1) noise.
    #[test]
    fn a_one_sided_3d_set_fits_within_its_intervals() {
        let kx = DMatrix::from_row_slice(3, 3, &[3e4, 4e3, -2e3, 4e3, 1.5e4, 1e3, -2e3, 1e3, 2e4]);
        let c = kx.clone().try_inverse().unwrap();
        let loads = [
            Vector3::new(40.0, 0.0, 0.0),
            Vector3::new(0.0, 40.0, 0.0),
            Vector3::new(0.0, 0.0, 40.0),
        ];
        let noise = Noise::rig(0.95, 0.0);
        let (a, segment) = simulate::posture(&c, &[0, 1, 2], &loads, Schedule::default(), noise, 9);
        let fit = fit_posture(&a, &segment, &[0, 1, 2]).unwrap();
        assert_eq!(fit.protocol.sides, LoadSides::OneSided);
        assert_eq!(fit.compliance_covariance.shape(), (6, 6));
        for i in 0..3 {
            for j in 0..3 {
                let z = (fit.kx[(i, j)] - kx[(i, j)]).abs() / fit.kx_stderr[(i, j)];
                assert!(
                    z < 4.0,
                    "Kx[{i}][{j}] {} vs {}: {z:.1} σ",
                    fit.kx[(i, j)],
                    kx[(i, j)]
                );
            }
        }
    }

    /// Friction as a play on the displacement: the holds lag, the loop opens by twice the play, the
    /// unloaded plateau keeps a set, and the loop's mid-line gives back the elastic Kx.
    #[test]
    fn friction_shows_as_a_loop_and_the_mid_line_gives_the_elastic_stiffness() {
        let kx = DMatrix::from_row_slice(2, 2, &[3e4, 4e3, 4e3, 1.5e4]);
        let c = kx.clone().try_inverse().unwrap();
        // 40 N on 30 kN/m is 1.3 mm; a play of 80 µm is friction of about 6 % of the load.
        let play_m = 80e-6;
        let noise = Noise::rig(0.95, play_m);
        let (a, segment) = simulate::posture(&c, &[0, 1], &paper_loads(), Schedule::default(), noise, 5);
        let fit = fit_posture(&a, &segment, &[0, 1]).unwrap();
        assert_eq!(fit.hysteresis.len(), 2);
        for h in &fit.hysteresis {
            assert!((h.loop_width_m / (2.0 * play_m) - 1.0).abs() < 0.3, "{h:?}");
            assert!(h.set_m > 0.5 * play_m, "{h:?}");
            assert!(h.loop_fraction > 0.05, "{h:?}");
        }
        let elastic = fit.kx_elastic.as_ref().unwrap();
        let rel = (elastic - &kx).norm() / kx.norm();
        assert!(rel < 0.03, "elastic Kx {elastic} is {:.1} % off", 100.0 * rel);
        let secant_rel = (&fit.kx - &kx).norm() / kx.norm();
        assert!(
            secant_rel > rel,
            "the secant ({secant_rel}) should be the further off"
        );
        assert!(fit.kx_elastic_stderr.as_ref().unwrap().iter().all(|s| *s > 0.0));
    }
}
