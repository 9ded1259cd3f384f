//! The per-posture fit of the TCP compliance C (and Kx = C⁻¹) from load plateaus: Δx = C F + offset.

use nalgebra::{DMatrix, DVector, Vector3};
use nullstiff_model::{Robot, TaskAxis, invert_spd};

use crate::error::{AnalyzeError, Result};
use crate::segment::{Aligned, PostureSegment, Span};

/// Two-sided 95 % normal quantile.
const Z95: f64 = 1.959_963_984_540_054;

/// Loads whose smallest singular value is below this fraction of the largest do not span the task.
const SPAN_RATIO: f64 = 0.05;

pub use nullstiff_schemas::results::{LoadPoint, PostureFit};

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

struct Reference {
    t0: f64,
    x0: Vector3<f64>,
    f0: Vector3<f64>,
    slope_x: Vector3<f64>,
    slope_f: Vector3<f64>,
}

impl Reference {
    fn new(a: &Aligned, before: Span, after: Option<Span>) -> Self {
        let mean = |s: Span| {
            let n = (s.end - s.start).max(1) as f64;
            let t = (s.start..s.end).map(|i| a.t_ns[i] as f64).sum::<f64>() / n;
            let x = (s.start..s.end).map(|i| a.position_m[i]).sum::<Vector3<f64>>() / n;
            let f = (s.start..s.end).map(|i| a.force_n[i]).sum::<Vector3<f64>>() / n;
            (t, x, f)
        };
        let (t0, x0, f0) = mean(before);
        // Drift and bias are interpolated linearly between the zero plateaus around the load.
        let (slope_x, slope_f) = match after {
            Some(s) if s.end > s.start => {
                let (t1, x1, f1) = mean(s);
                let dt = (t1 - t0).max(1.0);
                ((x1 - x0) / dt, (f1 - f0) / dt)
            }
            _ => (Vector3::zeros(), Vector3::zeros()),
        };
        Self {
            t0,
            x0,
            f0,
            slope_x,
            slope_f,
        }
    }

    fn at(&self, t: f64) -> (Vector3<f64>, Vector3<f64>) {
        (
            self.x0 + self.slope_x * (t - self.t0),
            self.f0 + self.slope_f * (t - self.t0),
        )
    }
}

fn unique_index(m: usize, i: usize, j: usize) -> usize {
    let (i, j) = if i <= j { (i, j) } else { (j, i) };
    // Row-major upper triangle: (0,0) (0,1) … (0,m−1) (1,1) …
    i * m - i * (i + 1) / 2 + j
}

/// Fits Kx at one posture.
pub fn fit_posture(a: &Aligned, segment: &PostureSegment, components: &[usize]) -> Result<PostureFit> {
    let m = components.len();
    let u = m * (m + 1) / 2;
    let p = u + m;
    let take = |v: &Vector3<f64>| DVector::from_iterator(m, components.iter().map(|&c| v[c]));
    // Per-plateau means decide whether the loads span the task space.
    let mut loads = Vec::new();
    let mut samples: Vec<(f64, DVector<f64>, DVector<f64>, i64)> = Vec::new();
    for plateau in &segment.plateaus {
        let reference = Reference::new(a, plateau.zero_before, plateau.zero_after);
        let (mut fsum, mut xsum) = (DVector::zeros(m), DVector::zeros(m));
        for i in plateau.span.start..plateau.span.end {
            let t = a.t_ns[i] as f64;
            let (x_ref, f_ref) = reference.at(t);
            let f = take(&(a.force_n[i] - f_ref));
            let dx = take(&(a.position_m[i] - x_ref));
            fsum += &f;
            xsum += &dx;
            samples.push((t, f, dx, a.tracker_t_ns[i]));
        }
        let n = (plateau.span.end - plateau.span.start).max(1) as f64;
        loads.push(LoadPoint {
            label: plateau.label.clone(),
            force_n: fsum / n,
            displacement_m: xsum / n,
            samples: plateau.span.end - plateau.span.start,
        });
    }
    let load_matrix = DMatrix::from_fn(loads.len(), m, |r, c| loads[r].force_n[c]);
    let svd = load_matrix.clone().svd(false, true);
    let s = &svd.singular_values;
    let (smax, smin) = (s.max(), if s.len() < m { 0.0 } else { s.min() });
    let load_condition = if smin > 0.0 { smax / smin } else { f64::INFINITY };
    if loads.len() < m || smin < SPAN_RATIO * smax {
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
        if missing.is_empty() || loads.len() < m {
            let covered: Vec<usize> = (0..m)
                .filter(|&c| loads.iter().any(|l| l.force_n[c].abs() > SPAN_RATIO * smax))
                .collect();
            for c in 0..m {
                if !covered.contains(&c) && !missing.contains(&names[components[c]].to_string()) {
                    missing.push(names[components[c]].to_string());
                }
            }
        }
        return Err(AnalyzeError::LoadsDoNotSpan {
            posture: segment.index,
            missing,
            condition: load_condition,
        });
    }
    // Normal equations of the stacked samples: unknowns are C's upper triangle, then the offsets.
    let mut ata = DMatrix::<f64>::zeros(p, p);
    let mut aty = DVector::<f64>::zeros(p);
    let mut row = DVector::<f64>::zeros(p);
    for (_, f, dx, _) in &samples {
        for axis in 0..m {
            row.fill(0.0);
            for b in 0..m {
                row[unique_index(m, axis, b)] += f[b];
            }
            row[u + axis] = 1.0;
            ata.syger(1.0, &row, &row, 1.0);
            aty.axpy(dx[axis], &row, 1.0);
        }
    }
    let ata = DMatrix::from_fn(p, p, |r, c| if r >= c { ata[(r, c)] } else { ata[(c, r)] });
    let Some(cholesky) = ata.clone().cholesky() else {
        return Err(AnalyzeError::LoadsDoNotSpan {
            posture: segment.index,
            missing: vec!["(singular normal equations)".into()],
            condition: load_condition,
        });
    };
    let theta = cholesky.solve(&aty);
    let c = DMatrix::from_fn(m, m, |i, j| theta[unique_index(m, i, j)]);
    // Residuals, R², σ².
    let (mut rss, mut tss) = (0.0, 0.0);
    let mut means = DVector::zeros(m);
    for (_, _, dx, _) in &samples {
        means += dx;
    }
    means /= samples.len().max(1) as f64;
    for (_, f, dx, _) in &samples {
        let predicted = &c * f + theta.rows(u, m);
        rss += (dx - predicted).norm_squared();
        tss += (dx - &means).norm_squared();
    }
    let observations = samples.len() * m;
    let dof = observations.saturating_sub(p).max(1);
    let sigma2 = rss / dof as f64;
    // Wrench samples outnumber tracker samples; repeated tracker samples are not independent.
    let mut tracker_stamps: Vec<i64> = samples.iter().map(|s| s.3).collect();
    tracker_stamps.dedup();
    let duplication = samples.len() as f64 / tracker_stamps.len().max(1) as f64;
    let cov = cholesky.inverse() * (sigma2 * duplication.max(1.0));
    let kx = invert_spd(&c, "fitted compliance C").map_err(|_| AnalyzeError::NotPositiveDefinite {
        posture: segment.index,
    })?;
    // Delta method: dK = −K dC K for each unique compliance entry.
    let basis: Vec<DMatrix<f64>> = (0..u)
        .map(|k| DMatrix::from_fn(m, m, |i, j| if unique_index(m, i, j) == k { 1.0 } else { 0.0 }))
        .collect();
    let dk: Vec<DMatrix<f64>> = basis.iter().map(|e| -(&kx * e * &kx)).collect();
    let kx_var = DMatrix::from_fn(m, m, |i, j| {
        let mut v = 0.0;
        for a in 0..u {
            for b in 0..u {
                v += dk[a][(i, j)] * cov[(a, b)] * dk[b][(i, j)];
            }
        }
        v.max(0.0)
    });
    let kx_stderr = kx_var.map(f64::sqrt);
    let c_stderr = DMatrix::from_fn(m, m, |i, j| {
        cov[(unique_index(m, i, j), unique_index(m, i, j))]
            .max(0.0)
            .sqrt()
    });
    Ok(PostureFit {
        index: segment.index,
        q: segment.q_rad.clone(),
        kx_ci95_low: &kx - &kx_stderr * Z95,
        kx_ci95_high: &kx + &kx_stderr * Z95,
        kx,
        kx_stderr,
        compliance_m_per_n: c,
        compliance_stderr: c_stderr,
        samples: samples.len(),
        r2: if tss > 0.0 { 1.0 - rss / tss } else { 1.0 },
        residual_rms_m: (rss / observations.max(1) as f64).sqrt(),
        load_condition,
        loads,
        compliance_covariance: cov.view((0, 0), (u, u)).into_owned(),
        ..PostureFit::default()
    })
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
                zero_before: zero(start - ZERO),
                zero_after: Some(zero(start + HOLD)),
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
}
