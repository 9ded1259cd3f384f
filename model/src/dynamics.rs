//! Rigid-body dynamics of the chain from its links' inertials (URDF `<inertial>`): inverse dynamics by
//! recursive Newton–Euler, the mass matrix, the bias and gravity torques, and gravity's own joint
//! stiffness ∂g/∂q.
//!
//! The convention is Pinocchio's and the textbooks': M(q) q̈ + b(q, q̇) + g(q) = τ, with τ the torques
//! the joints apply. A position servo K (q_c − q) holding the arm still against a TCP force F therefore
//! satisfies K (q − q_c) + g(q) = Jᵀ F, and the arm's tangent joint stiffness is K + ∂g/∂q − ∂(JᵀF)/∂q.

use nalgebra::{DMatrix, DVector, Isometry3, Matrix3, Vector3};

use crate::error::{ModelError, Result};
use crate::robot::{JointKind, Robot};

/// Gravity in the base frame when a description does not say otherwise (m/s²): base z up, and 9.81 as
/// Pinocchio's default, so that both give the same torques.
pub const DEFAULT_GRAVITY_M_S2: [f64; 3] = [0.0, 0.0, -9.81];

/// The mass properties of the body a joint moves (its child link and every link fixed to it), in that
/// joint's frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyInertia {
    /// Mass (kg).
    pub mass_kg: f64,
    /// Centre of mass in the joint's frame (m).
    pub com_m: Vector3<f64>,
    /// Rotational inertia about the centre of mass, in the joint frame's axes (kg·m²).
    pub inertia_kg_m2: Matrix3<f64>,
}

impl BodyInertia {
    /// No mass.
    pub const ZERO: Self = Self {
        mass_kg: 0.0,
        com_m: Vector3::new(0.0, 0.0, 0.0),
        inertia_kg_m2: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };

    /// The same body described in another frame: `frame_from_body` maps the body's frame into it.
    pub fn transformed(&self, frame_from_body: &Isometry3<f64>) -> Self {
        let r = frame_from_body.rotation.to_rotation_matrix().into_inner();
        Self {
            mass_kg: self.mass_kg,
            com_m: frame_from_body.transform_point(&self.com_m.into()).coords,
            inertia_kg_m2: r * self.inertia_kg_m2 * r.transpose(),
        }
    }

    /// Two bodies in one frame, rigidly joined: their mass, centre of mass and inertia about it.
    pub fn combined(&self, other: &Self) -> Self {
        let mass_kg = self.mass_kg + other.mass_kg;
        if mass_kg <= 0.0 {
            return Self::ZERO;
        }
        let com_m = (self.com_m * self.mass_kg + other.com_m * other.mass_kg) / mass_kg;
        // Parallel axes: each inertia moved from its own centre of mass to the joint one.
        let shifted = |b: &Self| {
            let d = b.com_m - com_m;
            b.inertia_kg_m2 + (Matrix3::identity() * d.norm_squared() - d * d.transpose()) * b.mass_kg
        };
        Self {
            mass_kg,
            com_m,
            inertia_kg_m2: shifted(self) + shifted(other),
        }
    }

    /// Checks that the body is physical: finite, a mass ≥ 0, a symmetric inertia with non-negative
    /// principal moments that satisfy the triangle inequality.
    pub fn check(&self, body: &str) -> Result<()> {
        let bad = |cause: String| ModelError::BadInertial {
            body: body.into(),
            cause,
        };
        let values = std::iter::once(&self.mass_kg)
            .chain(self.com_m.iter())
            .chain(self.inertia_kg_m2.iter());
        crate::error::check_finite("a link inertial", values)
            .map_err(|_| bad("a value is not finite".into()))?;
        if self.mass_kg < 0.0 {
            return Err(bad(format!("mass {} kg is negative", self.mass_kg)));
        }
        let i = &self.inertia_kg_m2;
        let scale = i.abs().max().max(f64::MIN_POSITIVE);
        if (i - i.transpose()).abs().max() > 1e-9 * scale {
            return Err(bad("the inertia tensor is not symmetric".into()));
        }
        let moments = i.symmetric_eigenvalues();
        let tol = 1e-9 * scale;
        let (a, b, c) = (moments[0], moments[1], moments[2]);
        if moments.iter().any(|&m| m < -tol) || a + b < c - tol || a + c < b - tol || b + c < a - tol {
            return Err(bad(format!(
                "principal moments {a:.4e}, {b:.4e}, {c:.4e} kg·m² are not those of a rigid body"
            )));
        }
        Ok(())
    }
}

/// Every body's pose at one posture, in the base frame.
struct BodyFrames {
    /// Origin of each joint's frame after its motion (m).
    origin_m: Vec<Vector3<f64>>,
    /// Unit joint axes.
    axis: Vec<Vector3<f64>>,
    revolute: Vec<bool>,
    /// Each body's inertia in the base frame.
    bodies: Vec<BodyInertia>,
}

impl Robot {
    /// Whether the description carries link inertials, so that the dynamics below can be computed.
    pub fn has_inertials(&self) -> bool {
        self.bodies.is_some()
    }

    /// The bodies the joints move, in their joints' frames, when the description has inertials.
    pub fn bodies(&self) -> Option<&[BodyInertia]> {
        self.bodies.as_deref()
    }

    /// Sets the link inertials: one body per joint, in that joint's frame.
    pub fn with_bodies(mut self, bodies: Vec<BodyInertia>) -> Result<Self> {
        crate::error::check_len("link inertials", self.dof(), bodies.len())?;
        for (joint, body) in self.joints.iter().zip(&bodies) {
            body.check(&joint.name)?;
        }
        self.bodies = Some(bodies);
        Ok(self)
    }

    /// Sets gravity in the base frame (m/s²).
    pub fn with_gravity(mut self, gravity_m_s2: Vector3<f64>) -> Result<Self> {
        crate::error::check_finite("gravity", gravity_m_s2.iter())?;
        self.gravity_m_s2 = gravity_m_s2;
        Ok(self)
    }

    /// Gravity in the base frame (m/s²).
    pub fn gravity_m_s2(&self) -> Vector3<f64> {
        self.gravity_m_s2
    }

    fn body_frames(&self, q: &DVector<f64>) -> Result<BodyFrames> {
        self.check_q(q)?;
        let bodies = self.bodies.as_deref().ok_or_else(|| ModelError::NoInertials {
            robot: self.name.clone(),
        })?;
        let n = self.dof();
        let mut frames = BodyFrames {
            origin_m: Vec::with_capacity(n),
            axis: Vec::with_capacity(n),
            revolute: Vec::with_capacity(n),
            bodies: Vec::with_capacity(n),
        };
        let mut base_from_link = Isometry3::identity();
        for ((joint, &qi), body) in self.joints.iter().zip(q.iter()).zip(bodies) {
            base_from_link *= joint.prev_from_joint;
            frames
                .axis
                .push(base_from_link.rotation * joint.axis.into_inner());
            base_from_link *= joint.motion(qi);
            frames.origin_m.push(base_from_link.translation.vector);
            frames.revolute.push(joint.kind == JointKind::Revolute);
            frames.bodies.push(body.transformed(&base_from_link));
        }
        Ok(frames)
    }

    /// Inverse dynamics by recursive Newton–Euler: the joint torques τ (N·m, N for prismatic joints)
    /// that give the accelerations `qdd` at `q`, `qd`, with `gravity` on (the bias and gravity
    /// torques are in τ).
    pub fn inverse_dynamics(
        &self,
        q: &DVector<f64>,
        qd: &DVector<f64>,
        qdd: &DVector<f64>,
        gravity: bool,
    ) -> Result<DVector<f64>> {
        let frames = self.body_frames(q)?;
        for (what, v) in [("joint velocity", qd), ("joint acceleration", qdd)] {
            crate::error::check_len(what, self.dof(), v.len())?;
            crate::error::check_finite(what, v.iter())?;
        }
        let base_accel = if gravity {
            -self.gravity_m_s2
        } else {
            Vector3::zeros()
        };
        Ok(rnea(&frames, qd, qdd, base_accel))
    }

    /// The joint-space mass matrix M(q) (symmetric positive definite), column by column from
    /// inverse dynamics with unit accelerations.
    pub fn mass_matrix(&self, q: &DVector<f64>) -> Result<DMatrix<f64>> {
        let frames = self.body_frames(q)?;
        let n = self.dof();
        let zero = DVector::zeros(n);
        let mut m = DMatrix::zeros(n, n);
        for j in 0..n {
            let mut unit = DVector::zeros(n);
            unit[j] = 1.0;
            m.set_column(j, &rnea(&frames, &zero, &unit, Vector3::zeros()));
        }
        // The columns agree to rounding; this makes M exactly symmetric for the factorisations.
        Ok((&m + m.transpose()) * 0.5)
    }

    /// The bias torques C(q, q̇) q̇ + g(q): Pinocchio's non-linear effects.
    pub fn nonlinear_effects(&self, q: &DVector<f64>, qd: &DVector<f64>) -> Result<DVector<f64>> {
        self.inverse_dynamics(q, qd, &DVector::zeros(self.dof()), true)
    }

    /// The gravity torques g(q): what the joints must apply to hold the arm still.
    pub fn gravity_torques(&self, q: &DVector<f64>) -> Result<DVector<f64>> {
        let frames = self.body_frames(q)?;
        let zero = DVector::zeros(self.dof());
        Ok(rnea(&frames, &zero, &zero, -self.gravity_m_s2))
    }

    /// Gravity's joint stiffness ∂g/∂q (n×n; row i is ∂g_i/∂q), analytic.
    ///
    /// g_i = z_i · (s_i × a) for a revolute joint, with a = −gravity and s_i = Σ_{k≥i} m_k (c_k − o_i)
    /// the first moment of the bodies it carries about its origin. Joint j ≤ i turns z_i and s_i with
    /// it; joint j > i turns only the bodies beyond it, which changes s_i by z_j × s_j.
    pub fn gravity_stiffness(&self, q: &DVector<f64>) -> Result<DMatrix<f64>> {
        let f = self.body_frames(q)?;
        let n = self.dof();
        let a = -self.gravity_m_s2;
        // Suffix sums: the mass each joint carries, and its first moment about that joint's origin.
        let mut mass_from = vec![0.0; n + 1];
        let mut moment_from = vec![Vector3::zeros(); n + 1];
        for k in (0..n).rev() {
            mass_from[k] = mass_from[k + 1] + f.bodies[k].mass_kg;
            moment_from[k] = moment_from[k + 1] + f.bodies[k].com_m * f.bodies[k].mass_kg;
        }
        let s: Vec<Vector3<f64>> = (0..n)
            .map(|i| moment_from[i] - f.origin_m[i] * mass_from[i])
            .collect();
        let mut dg = DMatrix::zeros(n, n);
        for i in 0..n {
            let zi = f.axis[i];
            for j in 0..n {
                let zj = f.axis[j];
                dg[(i, j)] = match (f.revolute[i], f.revolute[j]) {
                    (true, true) if j <= i => {
                        zj.cross(&zi).dot(&s[i].cross(&a)) + zi.dot(&zj.cross(&s[i]).cross(&a))
                    }
                    (true, true) => zi.dot(&zj.cross(&s[j]).cross(&a)),
                    // A slide beyond i moves the mass it carries along z_j.
                    (true, false) if j > i => zi.dot(&(zj * mass_from[j]).cross(&a)),
                    (true, false) => 0.0,
                    // A prismatic joint holds the weight it carries along its axis, which joints
                    // before it turn.
                    (false, true) if j < i => zj.cross(&zi).dot(&(a * mass_from[i])),
                    (false, _) => 0.0,
                };
            }
        }
        Ok(dg)
    }
}

/// Recursive Newton–Euler in the base frame; `base_accel` is the base's acceleration (−gravity
/// stands in for gravity on every body).
fn rnea(f: &BodyFrames, qd: &DVector<f64>, qdd: &DVector<f64>, base_accel: Vector3<f64>) -> DVector<f64> {
    let n = f.bodies.len();
    let mut force_n = vec![Vector3::zeros(); n];
    let mut moment_nm = vec![Vector3::zeros(); n];
    let (mut w, mut dw) = (Vector3::zeros(), Vector3::zeros());
    let (mut origin, mut accel) = (Vector3::zeros(), base_accel);
    for i in 0..n {
        let z = f.axis[i];
        let r = f.origin_m[i] - origin;
        // The point of the previous body where this body's origin is.
        let mut a_i = accel + dw.cross(&r) + w.cross(&w.cross(&r));
        if f.revolute[i] {
            dw += z * qdd[i] + w.cross(&(z * qd[i]));
            w += z * qd[i];
        } else {
            a_i += z * qdd[i] + w.cross(&(z * qd[i])) * 2.0;
        }
        let body = &f.bodies[i];
        let c = body.com_m - f.origin_m[i];
        let a_com = a_i + dw.cross(&c) + w.cross(&w.cross(&c));
        force_n[i] = a_com * body.mass_kg;
        let iw = body.inertia_kg_m2 * w;
        // About the body's own origin: the moment of its inertia force included.
        moment_nm[i] = body.inertia_kg_m2 * dw + w.cross(&iw) + c.cross(&force_n[i]);
        origin = f.origin_m[i];
        accel = a_i;
    }
    let mut tau = DVector::zeros(n);
    let (mut f_next, mut n_next) = (Vector3::zeros(), Vector3::zeros());
    for i in (0..n).rev() {
        let lever = if i + 1 < n {
            f.origin_m[i + 1] - f.origin_m[i]
        } else {
            Vector3::zeros()
        };
        let fi = force_n[i] + f_next;
        let ni = moment_nm[i] + n_next + lever.cross(&f_next);
        tau[i] = if f.revolute[i] {
            f.axis[i].dot(&ni)
        } else {
            f.axis[i].dot(&fi)
        };
        (f_next, n_next) = (fi, ni);
    }
    tau
}

#[cfg(test)]
mod tests {
    use approx::assert_relative_eq;
    use nalgebra::dvector;

    use super::*;

    fn iiwa() -> Robot {
        Robot::preset("iiwa14").unwrap()
    }

    fn postures() -> Vec<DVector<f64>> {
        vec![
            dvector![0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            dvector![0.3, 0.7, -0.4, -1.2, 0.5, 0.9, -0.2],
            dvector![-1.1, -0.5, 1.4, 1.6, -2.0, -0.8, 2.5],
        ]
    }

    #[test]
    fn gravity_stiffness_is_the_derivative_of_the_gravity_torques() {
        let robot = iiwa();
        let h = 1e-6;
        for q in postures() {
            let dg = robot.gravity_stiffness(&q).unwrap();
            for j in 0..7 {
                let (mut up, mut down) = (q.clone(), q.clone());
                up[j] += h;
                down[j] -= h;
                let fd =
                    (robot.gravity_torques(&up).unwrap() - robot.gravity_torques(&down).unwrap()) / (2.0 * h);
                for i in 0..7 {
                    assert_relative_eq!(dg[(i, j)], fd[i], epsilon = 1e-6, max_relative = 1e-6);
                }
            }
        }
    }

    #[test]
    fn the_mass_matrix_is_positive_definite_and_the_inverse_dynamics_at_rest() {
        let robot = iiwa();
        for q in postures() {
            let m = robot.mass_matrix(&q).unwrap();
            assert!(m.clone().cholesky().is_some());
            // At rest and without gravity, inverse dynamics is M q̈ itself.
            let qdd = dvector![0.1, -0.2, 0.3, 0.4, -0.5, 0.6, -0.7];
            let tau = robot
                .inverse_dynamics(&q, &DVector::zeros(7), &qdd, false)
                .unwrap();
            assert_relative_eq!(tau, &m * &qdd, epsilon = 1e-12, max_relative = 1e-10);
        }
    }

    #[test]
    fn coriolis_forces_do_no_work() {
        // qdᵀ (b(q, qd) − g(q)) = qdᵀ C qd = ½ qdᵀ Ṁ qd: checked with Ṁ by finite differences.
        let robot = iiwa();
        let qd = dvector![0.4, -0.3, 0.8, 0.2, -0.6, 1.0, 0.5];
        let h = 1e-6;
        for q in postures() {
            let bias = robot.nonlinear_effects(&q, &qd).unwrap() - robot.gravity_torques(&q).unwrap();
            let m_dot = (robot.mass_matrix(&(&q + &qd * h)).unwrap()
                - robot.mass_matrix(&(&q - &qd * h)).unwrap())
                / (2.0 * h);
            assert_relative_eq!(
                qd.dot(&bias),
                0.5 * qd.dot(&(&m_dot * &qd)),
                epsilon = 1e-7,
                max_relative = 1e-6
            );
        }
    }

    #[test]
    fn a_point_mass_on_a_horizontal_link_weighs_m_g_l() {
        let robot = Robot::planar("one", &[0.5], crate::TaskSpace::parse("x").unwrap())
            .unwrap()
            .with_gravity(Vector3::new(0.0, -9.81, 0.0))
            .unwrap()
            .with_bodies(vec![BodyInertia {
                mass_kg: 2.0,
                com_m: Vector3::new(0.5, 0.0, 0.0),
                inertia_kg_m2: Matrix3::zeros(),
            }])
            .unwrap();
        let g = robot.gravity_torques(&dvector![0.0]).unwrap();
        assert_relative_eq!(g[0], 2.0 * 9.81 * 0.5, epsilon = 1e-12);
        // Turned by 90° the weight passes through the axis; its stiffness is then −m g l.
        let dg = robot
            .gravity_stiffness(&dvector![std::f64::consts::FRAC_PI_2])
            .unwrap();
        assert_relative_eq!(dg[(0, 0)], -2.0 * 9.81 * 0.5, epsilon = 1e-12);
        assert_relative_eq!(
            robot.mass_matrix(&dvector![0.3]).unwrap()[(0, 0)],
            2.0 * 0.25,
            epsilon = 1e-12
        );
    }

    #[test]
    fn a_kinematic_skeleton_has_no_dynamics_and_says_so() {
        let robot = Robot::preset("sia10f").unwrap();
        assert!(!robot.has_inertials());
        let err = robot.gravity_torques(&DVector::zeros(7)).unwrap_err();
        assert!(err.to_string().contains("no link inertials"), "{err}");
    }

    #[test]
    fn an_unphysical_inertia_is_refused() {
        let body = BodyInertia {
            mass_kg: 1.0,
            com_m: Vector3::zeros(),
            inertia_kg_m2: Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, 3.0)),
        };
        let err = body.check("link_3").unwrap_err().to_string();
        assert!(
            err.contains("link_3") && err.contains("principal moments"),
            "{err}"
        );
    }

    #[test]
    fn combined_bodies_keep_mass_centre_and_inertia() {
        // Two point masses 1 m apart: I about the joint centre is m d²/2 across the line.
        let point = |x: f64| BodyInertia {
            mass_kg: 1.0,
            com_m: Vector3::new(x, 0.0, 0.0),
            inertia_kg_m2: Matrix3::zeros(),
        };
        let both = point(0.0).combined(&point(1.0));
        assert_relative_eq!(both.com_m, Vector3::new(0.5, 0.0, 0.0));
        assert_relative_eq!(
            both.inertia_kg_m2,
            Matrix3::from_diagonal(&Vector3::new(0.0, 0.5, 0.5))
        );
    }

    #[test]
    fn the_rest_stiffness_with_gravity_is_the_equilibriums_tangent() {
        // Kx from K + ∂g/∂q against central differences of the exact equilibrium under small forces.
        let robot = iiwa();
        let k = robot.nominal_joint_stiffness.clone().unwrap();
        let q = postures()[1].clone();
        let kx = crate::rest_stiffness(&robot, &q, &k).unwrap();
        let x0 = robot.kinematics(&q).unwrap().tcp_position_m();
        let h = 1e-3;
        let mut c = DMatrix::zeros(3, 3);
        for a in 0..3 {
            let displaced = |sign: f64| {
                let mut f = DVector::zeros(3);
                f[a] = sign * h;
                let eq = crate::static_equilibrium(&robot, &q, &k, &f, &Default::default()).unwrap();
                robot.kinematics(&eq.q).unwrap().tcp_position_m() - x0
            };
            c.set_column(a, &((displaced(1.0) - displaced(-1.0)) / (2.0 * h)));
        }
        let c_model = kx.clone().try_inverse().unwrap();
        assert_relative_eq!(c, c_model, max_relative = 1e-5, epsilon = 1e-12);
        // And gravity's stiffness matters at this posture: series compliance alone differs.
        let series = crate::tcp_stiffness(
            &robot.kinematics(&q).unwrap().jacobian(),
            &k,
            crate::StiffnessMap::SeriesCompliance,
        )
        .unwrap();
        assert!((&series - &kx).norm() / kx.norm() > 1e-4);
    }
}
