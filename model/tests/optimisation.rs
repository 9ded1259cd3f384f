//! The paper's MRR-R1 reproduction and the self-motion optimiser.

use approx::assert_relative_eq;
use nalgebra::{DVector, dmatrix, dvector};
use nullstiff_model::paper::*;
use nullstiff_model::*;

#[test]
fn mrr_r1_reproduction_converges_stiffness_before_position() {
    let trajectory = reproduce_mrr_r1().unwrap();
    let stiffness = trajectory.stiffness_reached_at.expect("stiffness converges");
    let position = trajectory.position_reached_at.expect("position converges");
    println!(
        "MRR-R1 from q0 = {:?} (x0 = {:.3} m) to x_d = {:.3} m, gain {MRR_R1_GAIN}, β = 1: \
         kx = kxd at step {stiffness} (paper {PAPER_STIFFNESS_STEP}), x = x_d at step {position} (paper {PAPER_POSITION_STEP})",
        mrr_r1_start_q().as_slice(),
        mrr_r1_start_x_m(),
        mrr_r1_target_x_m()
    );
    assert!(
        stiffness < position,
        "the secondary task converges first, as in the paper"
    );
    // The exact steps the README documents for this gain and start posture (the paper: 241 and 359).
    assert_eq!(stiffness, 255);
    assert_eq!(position, PAPER_POSITION_STEP);
    let last = trajectory.steps.last().unwrap();
    assert_relative_eq!(last.x[0], mrr_r1_target_x_m(), epsilon = 1e-4);
    assert!(last.stiffness_mismatch < 1e-3);
    // α → 0 as the primary task completes.
    assert!(last.alpha < 1e-3 * trajectory.steps[1].alpha.max(1e-12) || last.alpha == 0.0);
    // The start really is on x = x0.
    assert_relative_eq!(trajectory.steps[0].x[0], mrr_r1_start_x_m(), epsilon = 1e-12);
}

#[test]
fn scheme_without_the_secondary_task_does_not_reach_the_stiffness() {
    // β = 0 switches the null-space motion off: the position converges, the stiffness does not.
    let robot = Robot::preset("mrr-r1").unwrap();
    let opts = SchemeOptions {
        beta: 0.0,
        ..mrr_r1_options()
    };
    let t = integrate_scheme(
        &robot,
        &mrr_r1_start_q(),
        &dvector![mrr_r1_target_x_m()],
        &mrr_r1_kxd(),
        &opts,
    )
    .unwrap();
    assert!(t.position_reached_at.is_some());
    assert!(t.stiffness_reached_at.is_none());
}

#[test]
fn curve_trace_finds_the_global_optimum_of_a_planar_3r_arm() {
    let robot = Robot::preset("sia10f-planar").unwrap();
    let q0 = dvector![0.2, 1.1, 0.9];
    let kxd = dmatrix![30000.0, 0.0; 0.0, 15000.0];
    let criterion = Criterion::OffDiagonal { kxd: kxd.clone() };
    let optimum = optimize_self_motion(&robot, &q0, &criterion, &SelfMotionOptions::default()).unwrap();
    assert_eq!(optimum.method, OptimumMethod::CurveTrace);
    let curve = optimum.curve.as_ref().unwrap();
    assert!(curve.len() > 100);
    // Global along the curve: no traced point is better.
    assert!(curve.iter().all(|&(_, v)| v >= optimum.value - 1e-9));
    assert!(optimum.value < optimum.start_value);
    // The optimum keeps the TCP where it was.
    let p0 = robot.kinematics(&q0).unwrap().tcp_position_m();
    let p = robot
        .kinematics(&DVector::from_vec(optimum.q.clone()))
        .unwrap()
        .tcp_position_m();
    assert_relative_eq!(p, p0, epsilon = 1e-9);
    // The mismatch criterion with the nominal joint stiffness works the same way.
    let mismatch = Criterion::Mismatch {
        kxd,
        joint_stiffness: JointStiffnessChoice::Given(robot.nominal_joint_stiffness.clone().unwrap()),
        map: StiffnessMap::SeriesCompliance,
    };
    let best = optimize_self_motion(&robot, &q0, &mismatch, &SelfMotionOptions::default()).unwrap();
    assert!(best.value <= best.start_value);
    assert!(best.curve.unwrap().iter().all(|&(_, v)| v >= best.value - 1e-9));
}

#[test]
fn mrr_r1_self_motion_curve_closes() {
    let robot = Robot::preset("mrr-r1").unwrap();
    let curve = trace_self_motion(&robot, &mrr_r1_start_q(), &SelfMotionOptions::default()).unwrap();
    assert!(
        curve.closed,
        "x = 0.153 m is a closed self-motion loop of the 2R arm"
    );
    for p in &curve.points {
        let x = robot
            .kinematics(&DVector::from_vec(p.q.clone()))
            .unwrap()
            .task_vector()[0];
        assert_relative_eq!(x, mrr_r1_start_x_m(), epsilon = 1e-10);
    }
    // The optimum of u on x = x0 is where u = kx|J11 J12| vanishes.
    let optimum = optimize_self_motion(
        &robot,
        &mrr_r1_start_q(),
        &Criterion::OffDiagonal { kxd: mrr_r1_kxd() },
        &SelfMotionOptions::default(),
    )
    .unwrap();
    assert!(
        optimum.value < 1e-6 * MRR_R1_KXD_N_PER_M,
        "u at optimum {}",
        optimum.value
    );
}

#[test]
fn multi_start_projected_gradient_improves_a_7dof_posture() {
    let robot = Robot::preset("sia10f").unwrap();
    let q0 = DVector::from_vec(vec![0.1, 0.6, 0.2, -1.2, 0.3, 0.8, 0.0]);
    let kxd = dmatrix![20000.0, 0.0, 0.0; 0.0, 20000.0, 0.0; 0.0, 0.0, 10000.0];
    let criterion = Criterion::OffDiagonal { kxd };
    let optimum = optimize_self_motion(&robot, &q0, &criterion, &SelfMotionOptions::default()).unwrap();
    assert_eq!(optimum.method, OptimumMethod::MultiStartProjectedGradient);
    assert!(
        optimum.value < 0.9 * optimum.start_value,
        "{} vs start {}",
        optimum.value,
        optimum.start_value
    );
    let q = DVector::from_vec(optimum.q.clone());
    // A stationary point on the manifold: the gradient has no component along the self-motion.
    let (_, grad) = criterion.value_gradient(&robot, &q).unwrap();
    let j = robot.kinematics(&q).unwrap().jacobian();
    let projected = null_projector(&j, &pinv(&j, &PinvOptions::default()).unwrap().matrix) * &grad;
    assert!(
        projected.norm() < 1e-5 * grad.norm(),
        "‖P∇u‖ = {:e}, ‖∇u‖ = {:e}",
        projected.norm(),
        grad.norm()
    );
    assert!(robot.within_limits(&q));
    assert_relative_eq!(
        robot.kinematics(&q).unwrap().tcp_position_m(),
        robot.kinematics(&q0).unwrap().tcp_position_m(),
        epsilon = 1e-9
    );
}
