//! Proptest generators shared by the model's property tests.

use nalgebra::{DMatrix, DVector};
use nullstiff_model::Robot;
use proptest::prelude::*;

/// The robots every property is checked on: the presets, a DH arm with a prismatic joint, and a
/// spatial task with rotations.
pub(crate) fn robots() -> Vec<Robot> {
    use nullstiff_model::{DhConvention, DhRow, JointKind, TaskSpace};
    let row = |a_m, alpha_rad, d_m, kind| DhRow {
        a_m,
        alpha_rad,
        d_m,
        theta_rad: 0.1,
        kind,
        lower: None,
        upper: None,
    };
    let dh_rows = [
        row(0.1, std::f64::consts::FRAC_PI_2, 0.3, JointKind::Revolute),
        row(0.4, 0.0, 0.0, JointKind::Revolute),
        row(0.05, -std::f64::consts::FRAC_PI_2, 0.2, JointKind::Prismatic),
        row(0.0, std::f64::consts::FRAC_PI_2, 0.35, JointKind::Revolute),
        row(0.0, 0.3, 0.1, JointKind::Revolute),
    ];
    vec![
        Robot::preset("mrr-r1").unwrap(),
        Robot::preset("sia10f-planar").unwrap(),
        Robot::preset("sia10f").unwrap(),
        Robot::preset("sia10f")
            .unwrap()
            .with_task(TaskSpace::parse("xyzrxryrz").unwrap()),
        Robot::dh(
            "dh-std",
            &dh_rows,
            DhConvention::Standard,
            TaskSpace::parse("xyz").unwrap(),
        )
        .unwrap(),
        Robot::dh(
            "dh-mod",
            &dh_rows,
            DhConvention::Modified,
            TaskSpace::parse("xyrz").unwrap(),
        )
        .unwrap(),
    ]
}

/// A robot index and a posture for it, away from joint limits.
pub(crate) fn robot_and_posture() -> impl Strategy<Value = (usize, DVector<f64>)> {
    let n_robots = robots().len();
    (0..n_robots).prop_flat_map(|i| {
        let n = robots()[i].dof();
        (
            Just(i),
            proptest::collection::vec(-2.5f64..2.5, n).prop_map(DVector::from_vec),
        )
    })
}

/// A symmetric positive-definite m×m matrix with eigenvalues in [1e2, 1e5] (N/m).
pub(crate) fn spd(m: usize) -> impl Strategy<Value = DMatrix<f64>> {
    (
        proptest::collection::vec(-1.0f64..1.0, m * m),
        proptest::collection::vec(2.0f64..5.0, m),
    )
        .prop_map(move |(a, logs)| {
            let q = DMatrix::from_vec(m, m, a).qr().q();
            let d = DMatrix::from_diagonal(&DVector::from_iterator(m, logs.iter().map(|l| 10f64.powf(*l))));
            let k = &q * d * q.transpose();
            (&k + k.transpose()) * 0.5
        })
}

/// A positive diagonal joint stiffness (N·m/rad), n entries in [1e3, 1e5].
pub(crate) fn joint_stiffness(n: usize) -> impl Strategy<Value = DVector<f64>> {
    proptest::collection::vec(3.0f64..5.0, n)
        .prop_map(|v| DVector::from_iterator(v.len(), v.iter().map(|l| 10f64.powf(*l))))
}
