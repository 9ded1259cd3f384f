//! The model side: predicted Kx at the measured postures, and joint stiffness identified from all of
//! them (Cx(q) = Σᵢ cᵢ Jᵢ Jᵢᵀ is linear in the joint compliances cᵢ = 1/kᵢ).

use nalgebra::{DMatrix, DVector};
use nullstiff_model::{Robot, invert_spd, loaded_compliance, static_equilibrium};
pub use nullstiff_schemas::results::{Identifiability, JointStiffness, StiffnessOrigin};

use crate::error::{AnalyzeError, Result};
use crate::fit::PostureFit;

/// A joint whose relative standard error exceeds this is reported as poorly observed.
pub const POORLY_OBSERVED_REL_STDERR: f64 = 0.05;

/// Identifies the diagonal joint stiffness from the fitted compliances of every posture, by weighted
/// least squares with non-negative compliances.
pub fn identify(robot: &Robot, fits: &[PostureFit]) -> Result<JointStiffness> {
    let n = robot.dof();
    let mut rows: Vec<Vec<f64>> = Vec::new();
    let mut b: Vec<f64> = Vec::new();
    for fit in fits {
        let j = robot.kinematics(&fit.q)?.jacobian();
        let (c, se) = (&fit.compliance_m_per_n, &fit.compliance_stderr);
        let m = j.nrows();
        for r in 0..m {
            for s in r..m {
                let w = 1.0 / se[(r, s)].max(1e-6 * c.amax()).max(f64::MIN_POSITIVE);
                rows.push((0..n).map(|i| w * j[(r, i)] * j[(s, i)]).collect());
                b.push(w * c[(r, s)]);
            }
        }
    }
    let a = DMatrix::from_fn(rows.len(), n, |r, c| rows[r][c]);
    let b = DVector::from_vec(b);
    let norms: Vec<f64> = a.column_iter().map(|c| c.norm()).collect();
    let max_norm = norms.iter().copied().fold(0.0, f64::max);
    let observed: Vec<bool> = norms.iter().map(|&v| v > 1e-9 * max_norm).collect();
    let scaled = DMatrix::from_fn(
        a.nrows(),
        n,
        |r, c| if observed[c] { a[(r, c)] / norms[c] } else { 0.0 },
    );
    let sv = scaled.singular_values();
    let rank = sv.iter().filter(|&&s| s > 1e-8 * sv.max()).count();
    let nonzero: Vec<f64> = sv.iter().copied().filter(|&s| s > 1e-8 * sv.max()).collect();
    let condition = if rank == observed.iter().filter(|&&o| o).count() {
        nonzero.iter().copied().fold(0.0, f64::max) / nonzero.iter().copied().fold(f64::INFINITY, f64::min)
    } else {
        f64::INFINITY
    };
    // Active-set non-negative least squares: drop the most negative compliance until all are ≥ 0.
    let mut free: Vec<usize> = (0..n).filter(|&i| observed[i]).collect();
    let (c, cov) = loop {
        let sub = DMatrix::from_fn(a.nrows(), free.len(), |r, k| a[(r, free[k])]);
        let ata = sub.transpose() * &sub;
        let Some(inv) = ata.clone().try_inverse() else {
            return Err(AnalyzeError::Unidentifiable {
                rank,
                joints: n,
                condition,
            });
        };
        let x = &inv * sub.transpose() * &b;
        match x
            .iter()
            .enumerate()
            .filter(|(_, v)| **v < 0.0)
            .min_by(|p, q| p.1.total_cmp(q.1))
        {
            Some((k, _)) => {
                free.remove(k);
            }
            None => {
                let residual = &b - &sub * &x;
                let dof = a.nrows().saturating_sub(free.len());
                let chi2 = if dof > 0 {
                    residual.norm_squared() / dof as f64
                } else {
                    1.0
                };
                let mut c = DVector::zeros(n);
                let mut cov = DMatrix::zeros(n, n);
                for (k, &i) in free.iter().enumerate() {
                    c[i] = x[k];
                    for (l, &j) in free.iter().enumerate() {
                        cov[(i, j)] = inv[(k, l)] * chi2;
                    }
                }
                break (c, cov);
            }
        }
    };
    let names: Vec<String> = robot.joints().iter().map(|j| j.name.clone()).collect();
    let mut values = Vec::with_capacity(n);
    let mut stderr = Vec::with_capacity(n);
    let mut rel = Vec::with_capacity(n);
    let mut poorly = Vec::new();
    for i in 0..n {
        let known = free.contains(&i) && c[i] > 0.0;
        let se_c = cov[(i, i)].max(0.0).sqrt();
        let r = if known { se_c / c[i] } else { f64::INFINITY };
        values.push(known.then(|| 1.0 / c[i]));
        stderr.push(known.then(|| se_c / (c[i] * c[i])));
        rel.push(r);
        if r.is_nan() || r > POORLY_OBSERVED_REL_STDERR {
            poorly.push(names[i].clone());
        }
    }
    Ok(JointStiffness {
        values,
        stderr,
        source: StiffnessOrigin::Identified,
        identifiability: Some(Identifiability {
            rank,
            condition,
            relative_stderr: rel,
            poorly_observed: poorly,
        }),
    })
}

/// The model's Kx at a posture from joint compliances, by series compliance: Cx = Σ cᵢ Jᵢ Jᵢᵀ.
pub fn predict_series(robot: &Robot, q: &DVector<f64>, compliances: &DVector<f64>) -> Result<DMatrix<f64>> {
    let j = robot.kinematics(q)?.jacobian();
    let mut jc = j.clone();
    for (mut col, &c) in jc.column_iter_mut().zip(compliances.iter()) {
        col *= c;
    }
    Ok(invert_spd(&(jc * j.transpose()), "predicted compliance J C Jᵀ")?)
}

/// The loaded (CCT) prediction of what a ± load fit measures: the mean over the applied loads of the
/// secant compliance C + ½(C_CCT(F) − C), with C_CCT from the exact equilibrium posture under F.
pub fn predict_cct(
    robot: &Robot,
    q: &DVector<f64>,
    k_joint: &DVector<f64>,
    loads: &[DVector<f64>],
) -> Result<DMatrix<f64>> {
    let j = robot.kinematics(q)?.jacobian();
    let c0 = nullstiff_model::series_compliance(&j, k_joint)?;
    if loads.is_empty() {
        return Ok(invert_spd(&c0, "predicted compliance")?);
    }
    let mut sum = DMatrix::zeros(c0.nrows(), c0.ncols());
    for f in loads {
        let eq = static_equilibrium(robot, q, k_joint, f, &Default::default())?;
        let state = robot.kinematics(&eq.q)?;
        let cl = loaded_compliance(&state, k_joint, f)?;
        sum += &c0 + (cl - &c0) * 0.5;
    }
    Ok(invert_spd(&(sum / loads.len() as f64), "CCT compliance")?)
}

/// Stiffness usable in the CCT: identified where observed, otherwise nominal (or very stiff).
pub fn stiffness_for_cct(js: &JointStiffness, nominal: Option<&DVector<f64>>) -> DVector<f64> {
    let known_max = js.values.iter().flatten().copied().fold(0.0, f64::max).max(1.0);
    DVector::from_iterator(
        js.values.len(),
        js.values
            .iter()
            .enumerate()
            .map(|(i, v)| v.unwrap_or_else(|| nominal.map_or(1e3 * known_max, |k| k[i]))),
    )
}

/// Relative Frobenius error ‖A − B‖ / ‖B‖.
pub fn relative_error(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    (a - b).norm() / b.norm()
}

#[cfg(test)]
mod tests {
    use approx::assert_relative_eq;
    use nalgebra::{DVector, dmatrix, dvector};
    use nullstiff_model::{Robot, StiffnessMap, series_compliance, tcp_stiffness};

    use super::*;

    const POSTURES: [[f64; 3]; 4] = [
        [0.3, 1.2, -0.9],
        [0.5, 0.8, 0.4],
        [-0.2, 1.5, 1.0],
        [0.9, -0.7, 0.6],
    ];

    /// The fits a perfect measurement of `k` would give at [`POSTURES`]: C = J K⁻¹ Jᵀ exactly.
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
        let robot = Robot::preset("sia10f-planar").unwrap();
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
        let robot = Robot::preset("sia10f-planar").unwrap();
        let k = dvector![4.4e4, 2.2e4, 1.3e4];
        let js = identify(&robot, &exact_fits(&robot, &k)).unwrap();
        assert_eq!(js.source, StiffnessOrigin::Identified);
        for (value, truth) in js.values.iter().zip(k.iter()) {
            assert_relative_eq!(value.unwrap(), *truth, max_relative = 1e-8);
        }
        let id = js.identifiability.unwrap();
        assert_eq!(id.rank, 3);
        assert!(id.poorly_observed.is_empty(), "{id}");
        // The identified stiffness predicts the fits back.
        let fits = exact_fits(&robot, &k);
        let compliances = JointStiffness::nominal(&k).compliances();
        for f in &fits {
            let predicted = predict_series(&robot, &f.q, &compliances).unwrap();
            assert!(relative_error(&f.kx, &predicted) < 1e-9);
        }
    }

    #[test]
    fn stiffness_for_cct_fills_unobserved_joints_with_the_nominal_one() {
        let js = JointStiffness {
            values: vec![Some(10.0), None],
            ..JointStiffness::default()
        };
        assert_eq!(
            stiffness_for_cct(&js, Some(&dvector![1.0, 2.0])),
            dvector![10.0, 2.0]
        );
        assert_eq!(stiffness_for_cct(&js, None), dvector![10.0, 1e4]);
    }
}
