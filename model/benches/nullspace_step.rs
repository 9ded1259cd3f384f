//! One step of the null-space scheme (J, J⁺, P = I − J⁺J, ∇u, ΔqP, ΔqN, α) for 3-DOF and 7-DOF arms,
//! with the analytic gradient and with central finite differences, and the full 7-DOF optimisation.
//!
//! Run: `cargo bench -p nullstiff-model --bench nullspace_step`. Medians measured on the 2-core Xeon
//! sandbox (2026-12-13): 3-DOF step 0.71 µs analytic / 2.07 µs finite differences; 7-DOF step 1.61 µs /
//! 7.66 µs; 7-DOF optimisation from one start 0.62 ms. bench/README.md keeps the table.
#![allow(clippy::unwrap_used)]

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{DMatrix, DVector, dmatrix, dvector};
use nullstiff_model::{
    Criterion as Cost, PinvOptions, Robot, SelfMotionOptions, null_space_step, null_space_step_fd,
    optimize_self_motion,
};

/// (name, robot, posture, Kxd, Δx)
type Case = (&'static str, Robot, DVector<f64>, DMatrix<f64>, DVector<f64>);

fn cases() -> Vec<Case> {
    vec![
        (
            "3dof",
            Robot::preset("sia10f-planar").unwrap(),
            dvector![0.2, 1.1, 0.9],
            dmatrix![30000.0, 0.0; 0.0, 15000.0],
            dvector![1e-4, -2e-4],
        ),
        (
            "7dof",
            Robot::preset("sia10f").unwrap(),
            dvector![0.1, 0.6, 0.2, -1.2, 0.3, 0.8, 0.0],
            dmatrix![20000.0, 0.0, 0.0; 0.0, 20000.0, 0.0; 0.0, 0.0, 10000.0],
            dvector![1e-4, -2e-4, 1e-4],
        ),
    ]
}

fn steps(c: &mut Criterion) {
    let pinv = PinvOptions::default();
    for (name, robot, q, kxd, dx) in cases() {
        c.bench_function(&format!("step_{name}_analytic"), |b| {
            b.iter(|| {
                let state = robot.kinematics(black_box(&q)).unwrap();
                black_box(null_space_step(&state, &dx, &kxd, 1.0, &pinv).unwrap())
            })
        });
        c.bench_function(&format!("step_{name}_finite_difference"), |b| {
            b.iter(|| black_box(null_space_step_fd(&robot, black_box(&q), &dx, &kxd, 1.0, &pinv).unwrap()))
        });
    }
}

fn optimisation(c: &mut Criterion) {
    let (_, robot, q, kxd, _) = cases().pop().unwrap();
    let cost = Cost::OffDiagonal { kxd };
    let one_start = SelfMotionOptions {
        starts: 1,
        gradient_tolerance: 1e-6,
        ..SelfMotionOptions::default()
    };
    c.bench_function("optimise_7dof_single_start", |b| {
        b.iter(|| black_box(optimize_self_motion(&robot, black_box(&q), &cost, &one_start).unwrap()))
    });
}

criterion_group!(benches, steps, optimisation);
criterion_main!(benches);
