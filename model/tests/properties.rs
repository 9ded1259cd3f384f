//! Property tests of the model's numerics against finite differences and algebraic identities.

mod strategies;

use approx::relative_eq;
use nalgebra::{DMatrix, DVector, UnitQuaternion};
use nullstiff_model::*;
use proptest::prelude::*;
use strategies::{joint_stiffness, robot_and_posture, robots, spd};

/// 64 cases per property in the suite; `PROPTEST_CASES=20000` runs a deep check once.
fn config() -> ProptestConfig {
    let cases = std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|c| c.parse().ok())
        .unwrap_or(64);
    ProptestConfig {
        cases,
        // Some properties hold only for some robots or away from singularities and reject the rest:
        // allow rejects in proportion to the cases, or a deep run aborts on the default 1024.
        max_global_rejects: cases.max(1024),
        ..ProptestConfig::default()
    }
}

/// Central-difference derivative of the TCP pose: linear velocity and angular velocity columns.
fn fd_geometric_column(robot: &Robot, q: &DVector<f64>, k: usize, h: f64) -> [f64; 6] {
    let mut qp = q.clone();
    let mut qm = q.clone();
    qp[k] += h;
    qm[k] -= h;
    let tp = robot.kinematics(&qp).unwrap().base_from_tcp;
    let tm = robot.kinematics(&qm).unwrap().base_from_tcp;
    let v = (tp.translation.vector - tm.translation.vector) / (2.0 * h);
    let w = (tp.rotation * tm.rotation.inverse()).scaled_axis() / (2.0 * h);
    [v.x, v.y, v.z, w.x, w.y, w.z]
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn jacobian_matches_finite_differences_of_fk((i, q) in robot_and_posture()) {
        let robot = &robots()[i];
        let state = robot.kinematics(&q).unwrap();
        for k in 0..robot.dof() {
            let fd = fd_geometric_column(robot, &q, k, 1e-6);
            for (r, fd_r) in fd.iter().enumerate() {
                let analytic = state.geometric_jacobian[(r, k)];
                prop_assert!((analytic - fd_r).abs() < 1e-8, "{} J[{r},{k}] = {analytic} vs fd {fd_r}", robot.name);
            }
        }
    }

    #[test]
    fn jacobian_derivative_matches_finite_differences((i, q) in robot_and_posture()) {
        let robot = &robots()[i];
        let state = robot.kinematics(&q).unwrap();
        let h = 1e-6;
        for k in 0..robot.dof() {
            let mut qp = q.clone();
            let mut qm = q.clone();
            qp[k] += h;
            qm[k] -= h;
            let fd = (robot.kinematics(&qp).unwrap().jacobian() - robot.kinematics(&qm).unwrap().jacobian()) / (2.0 * h);
            let analytic = state.jacobian_derivative(k);
            prop_assert!((&analytic - &fd).amax() < 1e-7, "{} dJ/dq{k}: max error {:e}", robot.name, (&analytic - &fd).amax());
        }
    }

    #[test]
    fn cost_gradient_matches_finite_differences((i, q) in robot_and_posture(), seed in 0u64..1000) {
        let robot = &robots()[i];
        let m = robot.task().dim();
        let kxd = spd_from_seed(m, seed);
        let state = robot.kinematics(&q).unwrap();
        let (u, grad) = offdiag_cost_gradient(&state, &kxd).unwrap();
        prop_assume!(u > 1e-3 * kxd.norm());
        let h = 1e-6;
        for k in 0..robot.dof() {
            let mut qp = q.clone();
            let mut qm = q.clone();
            qp[k] += h;
            qm[k] -= h;
            let fd = (offdiag_cost(&robot.kinematics(&qp).unwrap().jacobian(), &kxd)
                - offdiag_cost(&robot.kinematics(&qm).unwrap().jacobian(), &kxd)) / (2.0 * h);
            prop_assert!(relative_eq!(grad[k], fd, epsilon = 1e-6 * u, max_relative = 1e-5),
                "{} du/dq{k}: {} vs fd {}", robot.name, grad[k], fd);
        }
    }

    #[test]
    fn null_space_vectors_are_annihilated_by_j((i, q) in robot_and_posture()) {
        let robot = &robots()[i];
        let j = robot.kinematics(&q).unwrap().jacobian();
        let opts = PinvOptions::default();
        let p = pinv(&j, &opts).unwrap();
        prop_assume!(p.sigma_min > 1e-3);
        let basis = null_basis(&j, &opts).unwrap();
        prop_assert_eq!(basis.ncols(), robot.dof() - p.rank);
        prop_assert!((&j * &basis).amax() < 1e-10);
        let projector = null_projector(&j, &p.matrix);
        prop_assert!((&j * &projector).amax() < 1e-10);
        prop_assert!((&projector * &projector - &projector).amax() < 1e-10, "P is idempotent");
        prop_assert!(((&basis.transpose() * &basis) - DMatrix::identity(basis.ncols(), basis.ncols())).amax() < 1e-10);
    }

    #[test]
    fn pinv_matches_the_full_svd((i, q) in robot_and_posture()) {
        let robot = &robots()[i];
        let j = robot.kinematics(&q).unwrap().jacobian();
        let opts = PinvOptions::default();
        let fast = pinv(&j, &opts).unwrap();
        let svd = pinv_by_svd(&j, &opts).unwrap();
        prop_assert!((&fast.matrix - &svd.matrix).amax() <= 1e-9 * svd.matrix.amax().max(1.0), "{}", robot.name);
        prop_assert_eq!(fast.rank, svd.rank);
        prop_assert!((fast.sigma_min - svd.sigma_min).abs() <= 1e-9 * svd.sigma_max);
        // Moore–Penrose conditions where undamped.
        if svd.damping == 0.0 {
            prop_assert!((&j * &fast.matrix * &j - &j).amax() < 1e-10);
        }
    }

    #[test]
    fn congruent_stiffness_is_symmetric_psd_with_rank_at_most_m((i, q) in robot_and_posture(), kx in spd(3)) {
        let robot = &robots()[i];
        let m = robot.task().dim();
        let kx = kx.view((0, 0), (m.min(3), m.min(3))).into_owned();
        prop_assume!(m <= 3);
        let j = robot.kinematics(&q).unwrap().jacobian();
        let kq = congruent_joint_stiffness(&j, &kx).unwrap();
        prop_assert!((&kq - kq.transpose()).amax() <= 1e-9 * kq.amax());
        let eig = kq.symmetric_eigen().eigenvalues;
        let scale = eig.amax();
        prop_assert!(eig.iter().all(|&l| l >= -1e-9 * scale), "eigenvalues {eig}");
        let rank = eig.iter().filter(|&&l| l > 1e-9 * scale).count();
        prop_assert!(rank <= m, "rank {rank} > m = {m}");
    }

    #[test]
    fn series_compliance_equals_pseudo_inverse_congruence_when_n_equals_m(q in proptest::collection::vec(-2.5f64..2.5, 5), k in joint_stiffness(5)) {
        let mut checked = 0;
        for (robot, n) in square_robots() {
            let q = DVector::from_iterator(n, q.iter().copied().take(n));
            let k = DVector::from_iterator(n, k.iter().copied().take(n));
            let j = robot.kinematics(&q).unwrap().jacobian();
            if pinv(&j, &PinvOptions::default()).unwrap().condition() > 1e3 {
                continue;
            }
            let series = tcp_stiffness(&j, &k, StiffnessMap::SeriesCompliance).unwrap();
            let congruence = tcp_stiffness(&j, &k, StiffnessMap::PseudoInverseCongruence).unwrap();
            prop_assert!((&series - &congruence).amax() <= 1e-8 * series.amax(), "{}: {series} vs {congruence}", robot.name);
            checked += 1;
        }
        prop_assume!(checked > 0, "every square robot was ill-conditioned at this posture");
    }

    #[test]
    fn static_equilibrium_residual_is_below_1e_9((i, q) in position_robot_and_posture(), f in proptest::collection::vec(-40.0f64..40.0, 3), k in joint_stiffness(7)) {
        let robot = &robots()[i];
        let n = robot.dof();
        let k = DVector::from_iterator(n, k.iter().copied().take(n));
        let force = DVector::from_iterator(robot.task().dim(), f.iter().copied().take(robot.task().dim()));
        let eq = static_equilibrium(robot, &q, &k, &force, &EquilibriumOptions::default()).unwrap();
        let state = robot.kinematics(&eq.q).unwrap();
        let residual = (k.component_mul(&(&eq.q - &q)) - state.jacobian().transpose() * &force).amax();
        prop_assert!(residual < 1e-9, "residual {residual:e} after {} iterations", eq.iterations);
        prop_assert!(eq.residual_nm < 1e-9);
    }

    #[test]
    fn cct_compliance_matches_finite_difference_equilibria((i, q) in position_robot_and_posture(), f in proptest::collection::vec(-40.0f64..40.0, 3), k in joint_stiffness(7)) {
        let robot = &robots()[i];
        let n = robot.dof();
        let m = robot.task().dim();
        let k = DVector::from_iterator(n, k.iter().copied().take(n));
        let force = DVector::from_iterator(m, f.iter().copied().take(m));
        let opts = EquilibriumOptions::default();
        let loaded = static_equilibrium(robot, &q, &k, &force, &opts).unwrap();
        let state = robot.kinematics(&loaded.q).unwrap();
        let predicted = loaded_compliance(&state, &k, &force).unwrap();
        let delta = 0.5;
        let mut fd = DMatrix::zeros(m, m);
        for a in 0..m {
            let mut fp = force.clone();
            let mut fm = force.clone();
            fp[a] += delta;
            fm[a] -= delta;
            let xp = robot.kinematics(&static_equilibrium(robot, &q, &k, &fp, &opts).unwrap().q).unwrap().task_vector();
            let xm = robot.kinematics(&static_equilibrium(robot, &q, &k, &fm, &opts).unwrap().q).unwrap().task_vector();
            fd.set_column(a, &((xp - xm) / (2.0 * delta)));
        }
        prop_assert!((&predicted - &fd).norm() <= 1e-5 * fd.norm(), "{}: CCT {predicted} vs fd {fd}", robot.name);
        // The unloaded series compliance misses the K_g term, so it must differ by more at 40 N
        // loads than CCT does, whenever the correction is visible at all.
        let unloaded = series_compliance(&state.jacobian(), &k).unwrap();
        let cct_error = (&predicted - &fd).norm();
        let unloaded_error = (&unloaded - &fd).norm();
        prop_assert!(cct_error <= unloaded_error + 1e-12 * fd.norm());
    }
}

fn spd_from_seed(m: usize, seed: u64) -> DMatrix<f64> {
    // A fixed-seed SPD matrix with a spread of eigenvalues (N/m).
    let rotation =
        UnitQuaternion::from_euler_angles(seed as f64 * 0.37, seed as f64 * 0.11, seed as f64 * 0.73);
    let r3 = rotation.to_rotation_matrix().into_inner();
    let r = DMatrix::from_fn(m, m, |i, j| {
        if i < 3 && j < 3 {
            r3[(i, j)]
        } else if i == j {
            1.0
        } else {
            0.0
        }
    });
    let d = DMatrix::from_diagonal(&DVector::from_fn(m, |i, _| {
        1000.0 * (1.0 + i as f64 + (seed % 7) as f64)
    }));
    &r * d * r.transpose()
}

fn square_robots() -> Vec<(Robot, usize)> {
    robots()
        .into_iter()
        .filter_map(|r| {
            let n = r.dof();
            let task = match n {
                2 => "xy",
                3 => "xyrz",
                5 => "xyzrxry",
                _ => return None,
            };
            Some((r.with_task(TaskSpace::parse(task).unwrap()), n))
        })
        .collect()
}

fn position_robot_and_posture() -> impl Strategy<Value = (usize, DVector<f64>)> {
    robot_and_posture().prop_filter("position-only task", |(i, _)| {
        robots()[*i].task().axes().iter().all(|a| !a.is_rotation())
    })
}

/// Issue 12: at this 7-DOF posture σ_min is above the damping threshold but the condition is in the
/// hundreds; the eigen path of J⁺ (through J Jᵀ, error ≈ cond²·ε) broke P² = P at 1e-10.
#[test]
fn issue_12_projector_is_idempotent_at_an_ill_conditioned_7dof_posture() {
    let q = DVector::from_vec(vec![-0.539, 2.183, -0.968, -0.0127, 1.856, -1.279, 0.0]);
    let opts = PinvOptions::default();
    let mut worst_condition = 0.0f64;
    for robot in robots().iter().filter(|r| r.dof() == 7) {
        let j = robot.kinematics(&q).unwrap().jacobian();
        let p = pinv(&j, &opts).unwrap();
        assert!(p.sigma_min > opts.damping_threshold, "{}: damped", robot.name);
        worst_condition = worst_condition.max(p.condition());
        let projector = null_projector(&j, &p.matrix);
        let idempotence = (&projector * &projector - &projector).amax();
        assert!(idempotence < 1e-10, "{}: ‖P² − P‖ = {idempotence:e}", robot.name);
        assert!((&j * &projector).amax() < 1e-10, "{}", robot.name);
    }
    // The posture must stay a hard case, or this test pins nothing.
    assert!(worst_condition > 100.0, "condition {worst_condition}");
}
