//! Forward kinematics, the task Jacobian and its analytic derivatives ∂J/∂q_k.

use nalgebra::{DMatrix, DVector, Isometry3, Matrix6xX, Point3, Vector3, Vector6};

use crate::error::Result;
use crate::robot::{JointKind, Robot};

/// Everything the model needs at one posture: joint frames in the base, the TCP pose and the geometric
/// Jacobian. Computing it once per posture lets J, ∂J/∂q and the task error share one forward pass.
#[derive(Debug, Clone)]
pub struct KinematicState {
    /// Joint axis points in the base frame (m).
    pub joint_points_m: Vec<Point3<f64>>,
    /// Unit joint axes in the base frame.
    pub joint_axes: Vec<Vector3<f64>>,
    /// Whether each joint is revolute.
    revolute: Vec<bool>,
    /// Pose of the TCP in the base frame (`base_from_tcp * p_tcp = p_base`).
    pub base_from_tcp: Isometry3<f64>,
    /// Geometric Jacobian 6×n: rows vx, vy, vz (m/rad) of the TCP point, then ωx, ωy, ωz (rad/rad).
    pub geometric_jacobian: Matrix6xX<f64>,
    /// Rows of the geometric Jacobian that make up the task.
    task_rows: Vec<usize>,
}

impl Robot {
    /// Forward kinematics and Jacobian at `q`.
    pub fn kinematics(&self, q: &DVector<f64>) -> Result<KinematicState> {
        self.check_q(q)?;
        Ok(self.kinematics_unchecked(q))
    }

    /// Forward kinematics for a joint vector already known to have n finite entries.
    pub(crate) fn kinematics_unchecked(&self, q: &DVector<f64>) -> KinematicState {
        let n = self.dof();
        let mut joint_points_m = Vec::with_capacity(n);
        let mut joint_axes = Vec::with_capacity(n);
        let mut revolute = Vec::with_capacity(n);
        let mut base_from_link = Isometry3::identity();
        for (joint, &qi) in self.joints.iter().zip(q.iter()) {
            base_from_link *= joint.prev_from_joint;
            joint_points_m.push(Point3::from(base_from_link.translation.vector));
            joint_axes.push(base_from_link.rotation * joint.axis.into_inner());
            revolute.push(joint.kind == JointKind::Revolute);
            base_from_link *= joint.motion(qi);
        }
        let base_from_tcp = base_from_link * self.last_from_tcp;
        let p = Point3::from(base_from_tcp.translation.vector);
        let mut geometric_jacobian = Matrix6xX::zeros(n);
        for i in 0..n {
            let z = joint_axes[i];
            let col = if revolute[i] {
                let v = z.cross(&(p - joint_points_m[i]));
                Vector6::new(v.x, v.y, v.z, z.x, z.y, z.z)
            } else {
                Vector6::new(z.x, z.y, z.z, 0.0, 0.0, 0.0)
            };
            geometric_jacobian.set_column(i, &col);
        }
        let task_rows = self.task.axes().iter().map(|a| a.row()).collect();
        KinematicState {
            joint_points_m,
            joint_axes,
            revolute,
            base_from_tcp,
            geometric_jacobian,
            task_rows,
        }
    }
}

impl KinematicState {
    /// Number of joints n.
    pub fn dof(&self) -> usize {
        self.revolute.len()
    }

    /// Whether joint `i` is revolute (else prismatic).
    pub fn is_revolute(&self, i: usize) -> bool {
        self.revolute[i]
    }

    /// Number of task coordinates m.
    pub fn task_dim(&self) -> usize {
        self.task_rows.len()
    }

    /// The TCP position in the base frame (m).
    pub fn tcp_position_m(&self) -> Vector3<f64> {
        self.base_from_tcp.translation.vector
    }

    /// The task Jacobian J = ∂x/∂q (m×n), the task rows of the geometric Jacobian.
    pub fn jacobian(&self) -> DMatrix<f64> {
        DMatrix::from_fn(self.task_rows.len(), self.dof(), |r, c| {
            self.geometric_jacobian[(self.task_rows[r], c)]
        })
    }

    /// ∂(column i of the geometric Jacobian)/∂q_k, as a 6-vector.
    ///
    /// A joint k before i rotates the whole column i with it; a joint k at or after i moves only the TCP,
    /// so the lever arm of joint i changes by joint k's TCP velocity.
    pub fn geometric_column_derivative(&self, i: usize, k: usize) -> Vector6<f64> {
        let col = self.geometric_jacobian.column(i);
        if k < i {
            if !self.revolute[k] {
                return Vector6::zeros();
            }
            let w = self.joint_axes[k];
            let v = w.cross(&Vector3::new(col[0], col[1], col[2]));
            let a = w.cross(&Vector3::new(col[3], col[4], col[5]));
            Vector6::new(v.x, v.y, v.z, a.x, a.y, a.z)
        } else if self.revolute[i] {
            let vk = self.geometric_jacobian.column(k);
            let v = self.joint_axes[i].cross(&Vector3::new(vk[0], vk[1], vk[2]));
            Vector6::new(v.x, v.y, v.z, 0.0, 0.0, 0.0)
        } else {
            Vector6::zeros()
        }
    }

    /// The task Jacobian's derivative ∂J/∂q_k (m×n).
    pub fn jacobian_derivative(&self, k: usize) -> DMatrix<f64> {
        let mut d = DMatrix::zeros(self.task_rows.len(), self.dof());
        for i in 0..self.dof() {
            let col = self.geometric_column_derivative(i, k);
            for (r, &row) in self.task_rows.iter().enumerate() {
                d[(r, i)] = col[row];
            }
        }
        d
    }

    /// All n derivatives ∂J/∂q_k, k = 0..n.
    pub fn jacobian_derivatives(&self) -> Vec<DMatrix<f64>> {
        (0..self.dof()).map(|k| self.jacobian_derivative(k)).collect()
    }

    /// Task coordinates x: positions (m) and, for rotation axes, the rotation vector of the TCP (rad).
    pub fn task_vector(&self) -> DVector<f64> {
        let full = full_pose_vector(&self.base_from_tcp);
        DVector::from_iterator(self.task_rows.len(), self.task_rows.iter().map(|&r| full[r]))
    }

    /// Task error `target − x(q)` towards a TCP pose, with rotations as the base-frame rotation vector
    /// of `R_target Rᵀ`, so that a Newton step `J⁺ e` converges for large rotations too.
    pub fn task_error_to(&self, target: &Isometry3<f64>) -> DVector<f64> {
        let dp = target.translation.vector - self.base_from_tcp.translation.vector;
        let dr = (target.rotation * self.base_from_tcp.rotation.inverse()).scaled_axis();
        let full = Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z);
        DVector::from_iterator(self.task_rows.len(), self.task_rows.iter().map(|&r| full[r]))
    }

    /// Task error `x_d − x(q)` towards task coordinates (m, and rad for rotation axes).
    ///
    /// Rotation axes outside the task keep their current value, so the error is exact for planar robots
    /// and for small rotations.
    pub fn task_error_to_coordinates(&self, x_desired: &DVector<f64>) -> DVector<f64> {
        let mut full = full_pose_vector(&self.base_from_tcp);
        for (i, &r) in self.task_rows.iter().enumerate() {
            full[r] = x_desired[i];
        }
        let rotation = nalgebra::UnitQuaternion::from_scaled_axis(Vector3::new(full[3], full[4], full[5]));
        let target = Isometry3::from_parts(Vector3::new(full[0], full[1], full[2]).into(), rotation);
        self.task_error_to(&target)
    }

    /// Rows of the geometric Jacobian that make up the task.
    pub fn task_rows(&self) -> &[usize] {
        &self.task_rows
    }
}

fn full_pose_vector(pose: &Isometry3<f64>) -> Vector6<f64> {
    let p = pose.translation.vector;
    let r = pose.rotation.scaled_axis();
    Vector6::new(p.x, p.y, p.z, r.x, r.y, r.z)
}
