//! Robot descriptions: presets, equivalences between chain formats, and typed errors on bad input.

use approx::assert_relative_eq;
use nalgebra::{DVector, dvector};
use nullstiff_model::*;
use std::f64::consts::FRAC_PI_2;

#[test]
fn presets_have_the_documented_shapes() {
    for (name, n, task) in [
        ("mrr-r1", 2, "x"),
        ("sia10f-planar", 3, "xy"),
        ("sia10f", 7, "xyz"),
    ] {
        let robot = Robot::preset(name).unwrap();
        assert_eq!(robot.dof(), n, "{name}");
        assert_eq!(robot.task().name(), task, "{name}");
        assert_eq!(
            robot.nominal_joint_stiffness.as_ref().map(|k| k.len()),
            Some(n),
            "{name}"
        );
    }
    let sia = Robot::preset("sia10f").unwrap();
    assert_relative_eq!(sia.joints()[1].upper, 1.9198);
    assert_eq!(sia.joints()[0].name, "joint_1_s");
}

#[test]
fn locked_sia10f_reproduces_the_planar_preset_in_x_and_y() {
    let sia = Robot::preset("sia10f").unwrap();
    let planar = Robot::preset("sia10f-planar").unwrap();
    for (qs, qu, qb) in [
        (0.0, 0.0, 0.0),
        (0.3, 1.2, -0.9),
        (-1.1, -0.7, 1.5),
        (2.0, 0.4, 0.1),
    ] {
        let q7 = dvector![qs, FRAC_PI_2, -FRAC_PI_2, qu, 0.0, qb, 0.77];
        let q3 = dvector![qs, qu, qb];
        let p7 = sia.kinematics(&q7).unwrap().tcp_position_m();
        let p3 = planar.kinematics(&q3).unwrap().tcp_position_m();
        assert_relative_eq!(p7.x, p3.x, epsilon = 1e-4);
        assert_relative_eq!(p7.y, p3.y, epsilon = 1e-4);
        assert_relative_eq!(p7.z, 0.36, epsilon = 1e-4);
        // The xy Jacobian columns of S, U, B are the planar chain's.
        let j7 = sia.kinematics(&q7).unwrap().geometric_jacobian;
        let j3 = planar.kinematics(&q3).unwrap().geometric_jacobian;
        for (c7, c3) in [(0, 0), (3, 1), (5, 2)] {
            assert_relative_eq!(j7[(0, c7)], j3[(0, c3)], epsilon = 1e-4);
            assert_relative_eq!(j7[(1, c7)], j3[(1, c3)], epsilon = 1e-4);
        }
    }
}

#[test]
fn dh_and_planar_descriptions_of_one_arm_agree() {
    let rows: Vec<DhRow> = [0.36, 0.36, 0.155]
        .iter()
        .map(|&a_m| DhRow {
            a_m,
            alpha_rad: 0.0,
            d_m: 0.0,
            theta_rad: 0.0,
            kind: JointKind::Revolute,
            lower: None,
            upper: None,
        })
        .collect();
    let task = TaskSpace::parse("xy").unwrap();
    let dh = Robot::dh("dh", &rows, DhConvention::Standard, task.clone()).unwrap();
    let planar = Robot::preset("sia10f-planar").unwrap();
    let q = dvector![0.4, -0.8, 1.3];
    assert_relative_eq!(
        dh.kinematics(&q).unwrap().jacobian(),
        planar.kinematics(&q).unwrap().jacobian(),
        epsilon = 1e-12
    );
    // The same arm in modified DH: the link lengths move to the next row.
    let modified: Vec<DhRow> = [0.0, 0.36, 0.36]
        .iter()
        .map(|&a_m| DhRow {
            a_m,
            alpha_rad: 0.0,
            d_m: 0.0,
            theta_rad: 0.0,
            kind: JointKind::Revolute,
            lower: None,
            upper: None,
        })
        .collect();
    let md = Robot::dh("mdh", &modified, DhConvention::Modified, task)
        .unwrap()
        .with_tool(nalgebra::Isometry3::translation(0.155, 0.0, 0.0));
    assert_relative_eq!(
        md.kinematics(&q).unwrap().tcp_position_m(),
        planar.kinematics(&q).unwrap().tcp_position_m(),
        epsilon = 1e-12
    );
}

#[test]
fn robot_file_with_tool_offset_and_dh_rows_parses() {
    let text = r#"
        name = "dh-arm"
        task = "x,y,z"
        nominal_joint_stiffness = [1e4, 1e4]
        [chain]
        type = "dh"
        convention = "modified"
        rows = [ { a_m = 0.0, alpha_rad = 0.0, d_m = 0.1 }, { a_m = 0.5, alpha_rad = 0.0, d_m = 0.0, kind = "prismatic" } ]
        [tool]
        xyz_m = [0.1, 0.0, 0.0]
    "#;
    let robot = RobotFile::parse(text).unwrap().build(None).unwrap();
    assert_eq!(robot.dof(), 2);
    assert_eq!(robot.joints()[1].kind, JointKind::Prismatic);
    let p = robot.kinematics(&dvector![0.0, 0.0]).unwrap().tcp_position_m();
    assert_relative_eq!(p, nalgebra::Vector3::new(0.6, 0.0, 0.1), epsilon = 1e-12);
}

const URDF_HEAD: &str =
    r#"<robot name="bad"><link name="base"/><link name="a"/><link name="b"/><link name="c"/>"#;

fn urdf(joints: &str) -> String {
    format!("{URDF_HEAD}{joints}</robot>")
}

fn joint(name: &str, kind: &str, parent: &str, child: &str) -> String {
    format!(
        r#"<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/><origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="0" velocity="1"/></joint>"#
    )
}

#[test]
fn bad_robot_descriptions_return_typed_errors() {
    let task = || TaskSpace::parse("xyz").unwrap();
    let floating = urdf(&(joint("j1", "revolute", "base", "a") + &joint("j2", "floating", "a", "b")));
    assert!(matches!(
        Robot::urdf(&floating, "base", "b", task()),
        Err(ModelError::UnsupportedJoint { joint, kind }) if joint == "j2" && kind == "floating"
    ));
    let broken = urdf(&(joint("j1", "revolute", "base", "a") + &joint("j2", "revolute", "c", "b")));
    assert!(matches!(
        Robot::urdf(&broken, "base", "b", task()),
        Err(ModelError::BrokenChain { broken_at, .. }) if broken_at == "c"
    ));
    let fine = urdf(&joint("j1", "revolute", "base", "a"));
    let missing = Robot::urdf(&fine, "base", "tool0", task()).unwrap_err();
    assert!(matches!(&missing, ModelError::MissingLink { link, .. } if link == "tool0"));
    assert!(missing.to_string().contains("links: base, a, b, c"), "{missing}");
    let only_fixed = urdf(&joint("j1", "fixed", "base", "a"));
    assert!(matches!(
        Robot::urdf(&only_fixed, "base", "a", task()),
        Err(ModelError::ZeroJoints { .. })
    ));
    assert!(matches!(
        Robot::urdf("<robot", "base", "a", task()),
        Err(ModelError::Urdf(_))
    ));
    assert!(matches!(
        Robot::planar("p", &[], task()),
        Err(ModelError::ZeroJoints { .. })
    ));
    assert!(
        matches!(Robot::preset("ur5"), Err(ModelError::UnknownPreset { known, .. }) if known.contains("sia10f-planar"))
    );
    assert!(matches!(
        RobotFile::parse("name = 1"),
        Err(ModelError::RobotFile(_))
    ));
    let needs_urdf = RobotFile::parse(Preset::find("sia10f").unwrap().robot_file).unwrap();
    assert!(matches!(needs_urdf.build(None), Err(ModelError::RobotFile(m)) if m.contains("sia10f.urdf")));
}

#[test]
fn bad_tasks_and_inputs_return_typed_errors() {
    assert!(matches!(TaskSpace::parse(""), Err(ModelError::BadTask(_))));
    assert!(matches!(TaskSpace::parse("xx"), Err(ModelError::BadTask(m)) if m.contains("twice")));
    assert!(matches!(TaskSpace::parse("xw"), Err(ModelError::BadTask(_))));
    assert!(matches!(TaskSpace::parse("rq"), Err(ModelError::BadTask(_))));
    assert_eq!(TaskSpace::parse("x, y, rz").unwrap().name(), "xyrz");
    let robot = Robot::preset("sia10f-planar").unwrap();
    assert!(matches!(
        robot.kinematics(&dvector![0.0, 0.0]),
        Err(ModelError::DimensionMismatch {
            expected: 3,
            found: 2,
            ..
        })
    ));
    assert!(matches!(
        robot.kinematics(&dvector![0.0, f64::NAN, 0.0]),
        Err(ModelError::NonFinite { .. })
    ));
    let j = robot.kinematics(&dvector![0.1, 0.2, 0.3]).unwrap().jacobian();
    assert!(matches!(
        series_compliance(&j, &dvector![1e4, 0.0, 1e4]),
        Err(ModelError::NonPositiveStiffness { index: 1, .. })
    ));
    // A stretched-out planar arm is singular in xy: series compliance has rank 1 and cannot be inverted.
    let straight = robot.kinematics(&dvector![0.0, 0.0, 0.0]).unwrap().jacobian();
    assert!(matches!(
        tcp_stiffness(
            &straight,
            &dvector![1e4, 1e4, 1e4],
            StiffnessMap::SeriesCompliance
        ),
        Err(ModelError::IllConditioned { .. })
    ));
    let p = pinv(&straight, &PinvOptions::default()).unwrap();
    assert_eq!(p.rank, 1);
    assert!(p.damping > 0.0 && p.matrix.iter().all(|v| v.is_finite()));
    // A 2R arm has no self-motion for an xy task.
    let square = Robot::preset("mrr-r1")
        .unwrap()
        .with_task(TaskSpace::parse("xy").unwrap());
    assert!(matches!(
        trace_self_motion(&square, &dvector![0.3, 1.0], &SelfMotionOptions::default()),
        Err(ModelError::NoRedundancy {
            joints: 2,
            task_dims: 2
        })
    ));
    // A solver out of iterations reports it, with the residual, instead of returning a wrong posture.
    let one_step = EquilibriumOptions {
        max_iterations: 1,
        ..EquilibriumOptions::default()
    };
    let soft = dvector![10.0, 10.0, 10.0];
    assert!(matches!(
        static_equilibrium(&robot, &dvector![0.1, 0.2, 0.3], &soft, &dvector![40.0, -40.0], &one_step),
        Err(ModelError::EquilibriumNotConverged { iterations: 1, residual_nm }) if residual_nm > 1e-9
    ));
}

#[test]
fn series_compliance_and_pinv_congruence_differ_as_theory_says_for_mrr_r1() {
    // THEORY.md: with K_j = diag(Jᵀ kxd J), series compliance gives kxd/2 and the pseudo-inverse
    // congruence kxd (J₁₁⁴ + J₁₂⁴)/(J₁₁² + J₁₂²)².
    let robot = Robot::preset("mrr-r1").unwrap();
    let kxd = nalgebra::dmatrix![1000.0];
    for q in [dvector![0.3, 1.1], dvector![-0.5, 2.0], dvector![1.2, -0.4]] {
        let j = robot.kinematics(&q).unwrap().jacobian();
        let (a, b) = (j[(0, 0)], j[(0, 1)]);
        let series = achieved_stiffness(
            &j,
            &kxd,
            &JointStiffnessChoice::RequiredDiagonal,
            StiffnessMap::SeriesCompliance,
        )
        .unwrap();
        let pinv_map = achieved_stiffness(
            &j,
            &kxd,
            &JointStiffnessChoice::RequiredDiagonal,
            StiffnessMap::PseudoInverseCongruence,
        )
        .unwrap();
        assert_relative_eq!(series[(0, 0)], 500.0, max_relative = 1e-12);
        assert_relative_eq!(
            pinv_map[(0, 0)],
            1000.0 * (a.powi(4) + b.powi(4)) / (a * a + b * b).powi(2),
            max_relative = 1e-12
        );
        // And the cost is the paper's eq. 34, u = kx |J11 J12|.
        assert_relative_eq!(
            offdiag_cost(&j, &kxd),
            1000.0 * (a * b).abs(),
            max_relative = 1e-12
        );
    }
}

#[test]
fn self_motion_coordinates_follow_the_robot_kind() {
    let planar = Robot::preset("sia10f-planar").unwrap();
    assert_eq!(
        self_motion_coordinate_kind(&planar),
        SelfMotionCoordinateKind::EndLinkAngle
    );
    assert_relative_eq!(
        self_motion_coordinate(&planar, &dvector![0.1, 0.2, 0.3])
            .unwrap()
            .unwrap(),
        0.6
    );
    let sia = Robot::preset("sia10f").unwrap();
    assert_eq!(
        self_motion_coordinate_kind(&sia),
        SelfMotionCoordinateKind::ElbowSwivel
    );
    // Self-motion that rotates the elbow about the shoulder–wrist line changes the swivel angle;
    // the swivel angle of an elbow lying in the vertical plane through the S–W line is 0 or π.
    let q = DVector::from_vec(vec![0.0, 0.5, 0.0, -1.0, 0.0, 0.6, 0.0]);
    let psi = self_motion_coordinate(&sia, &q).unwrap().unwrap();
    assert!(
        psi.abs() < 1e-9 || (psi.abs() - std::f64::consts::PI).abs() < 1e-9,
        "ψ = {psi}"
    );
    let q2 = DVector::from_vec(vec![0.0, 0.5, 0.4, -1.0, 0.0, 0.6, 0.0]);
    assert!((self_motion_coordinate(&sia, &q2).unwrap().unwrap() - psi).abs() > 0.05);
}
