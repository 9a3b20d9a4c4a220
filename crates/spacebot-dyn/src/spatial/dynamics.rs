//! The generalized inertia matrix of a spatial free-floating robot and its forward dynamics.
//!
//! Generalized velocities are `nu = [v_b, omega_b, q_dot]` (6 + n): the base link frame origin's
//! velocity and the base's angular velocity in world axes, then the joint rates. With the centroid
//! velocity `v_k = J_vk nu` and angular velocity `omega_k = J_wk nu` of every body, the kinetic energy is
//! `T = 1/2 nu^T M nu` with `M = sum_k m_k J_vk^T J_vk + J_wk^T I_k J_wk`, and the principle of virtual
//! power gives `M nu_dot + c = [0; tau]`, `c = sum_k J_vk^T m_k a_k + J_wk^T (I_k alpha_k + omega_k x I_k omega_k)`
//! with `a_k`, `alpha_k` the accelerations at `nu_dot = 0`. The first six rows of `M` are the momentum
//! map `[H_b, H_bm]` of [`super::SpatialJacobian`], formed here by another formulation.

use super::model::{SpatialFrames, SpatialRobot, SpatialState};
use crate::dynamics::cholesky_solve_in_place;
use crate::error::{Result, check_finite, check_len};
use crate::math::{JointVector, Mat3, MatrixN, Real, Vec3};

/// Buffers for the spatial dynamics of one robot; nothing allocates after [`SpatialDynamics::new`].
#[derive(Debug, Clone)]
pub struct SpatialDynamics {
    frames: SpatialFrames,
    mass_matrix: MatrixN,
    factor: MatrixN,
    bias: JointVector,
    rhs: JointVector,
    linear: Vec<Vec3>,
    angular: Vec<Vec3>,
}

impl SpatialDynamics {
    /// Buffers sized for `robot`.
    pub fn new(robot: &SpatialRobot) -> Self {
        let dof = robot.joints() + 6;
        Self {
            frames: SpatialFrames::new(robot),
            mass_matrix: MatrixN::zeros(dof, dof),
            factor: MatrixN::zeros(dof, dof),
            bias: JointVector::zeros(dof),
            rhs: JointVector::zeros(dof),
            linear: vec![Vec3::zeros(); dof],
            angular: vec![Vec3::zeros(); dof],
        }
    }

    /// The generalized inertia matrix `M` ((6 + n) square, SI units) at `state`.
    ///
    /// # Errors
    /// [`crate::Error::DimensionMismatch`] or [`crate::Error::NonFinite`] for a bad state.
    pub fn mass_matrix(&mut self, robot: &SpatialRobot, state: &SpatialState) -> Result<&MatrixN> {
        robot.update_frames(state, &mut self.frames)?;
        self.fill_mass_matrix(robot);
        Ok(&self.mass_matrix)
    }

    /// Columns of `J_vk` and `J_wk` for body `k` into the buffers.
    fn body_columns(&mut self, k: usize) {
        let f = &self.frames;
        let c = f.centroid[k];
        let d = c - f.base_position();
        for axis in 0..3 {
            let e = Vec3::ith(axis, 1.0);
            self.linear[axis] = e;
            self.angular[axis] = Vec3::zeros();
            self.linear[axis + 3] = e.cross(&d);
            self.angular[axis + 3] = e;
        }
        for j in 0..(self.linear.len() - 6) {
            let (v, w) = if j < k {
                let z = f.joint_axis[j];
                (z.cross(&(c - f.joint_origin[j])), z)
            } else {
                (Vec3::zeros(), Vec3::zeros())
            };
            self.linear[j + 6] = v;
            self.angular[j + 6] = w;
        }
    }

    fn fill_mass_matrix(&mut self, robot: &SpatialRobot) {
        let dof = robot.joints() + 6;
        self.mass_matrix.fill(0.0);
        for k in 0..robot.bodies() {
            self.body_columns(k);
            let (m, inertia): (Real, Mat3) = (robot.inertials[k].mass, self.frames.inertia[k]);
            for a in 0..dof {
                let iw = inertia * self.angular[a];
                for b in a..dof {
                    self.mass_matrix[(a, b)] += m * self.linear[a].dot(&self.linear[b]) + iw.dot(&self.angular[b]);
                }
            }
        }
        for a in 0..dof {
            for b in 0..a {
                self.mass_matrix[(a, b)] = self.mass_matrix[(b, a)];
            }
        }
    }

    /// The velocity-product term `c(s, nu)`.
    fn fill_bias(&mut self, robot: &SpatialRobot, omega_b: &Vec3, qdot: &[Real]) {
        let dof = robot.joints() + 6;
        self.bias.fill(0.0);
        // Accelerations at nu_dot = 0, outwards: the base origin does not accelerate; joint j's origin
        // rides on body j - 1, and its axis turns with it, so alpha_j = alpha_{j-1} + omega_{j-1} x z_j qdot_j.
        let mut omega = *omega_b;
        let mut alpha = Vec3::zeros();
        let mut origin = self.frames.base_position();
        let mut origin_acc = Vec3::zeros();
        for k in 0..robot.bodies() {
            if k > 0 {
                let j = k - 1;
                let p = self.frames.joint_origin[j];
                origin_acc += alpha.cross(&(p - origin)) + omega.cross(&omega.cross(&(p - origin)));
                origin = p;
                let z = self.frames.joint_axis[j] * qdot[j];
                alpha += omega.cross(&z);
                omega += z;
            }
            let r = self.frames.centroid[k] - origin;
            let acc = origin_acc + alpha.cross(&r) + omega.cross(&omega.cross(&r));
            let inertia = self.frames.inertia[k];
            let force = acc * robot.inertials[k].mass;
            let torque = inertia * alpha + omega.cross(&(inertia * omega));
            self.body_columns(k);
            for c in 0..dof {
                self.bias[c] += self.linear[c].dot(&force) + self.angular[c].dot(&torque);
            }
        }
    }

    /// Forward dynamics: the generalized accelerations `[v_b_dot, omega_b_dot, q_ddot]` for joint
    /// torques `tau` (N m) with an unactuated base, written into `acc` (6 + n).
    ///
    /// # Errors
    /// [`crate::Error::DimensionMismatch`] or [`crate::Error::NonFinite`] for bad inputs.
    pub fn forward_dynamics(
        &mut self,
        robot: &SpatialRobot,
        state: &SpatialState,
        nu: &JointVector,
        tau: &JointVector,
        acc: &mut JointVector,
    ) -> Result<()> {
        let n = robot.joints();
        check_len("nu", n + 6, nu.len())?;
        check_len("tau", n, tau.len())?;
        check_len("acc", n + 6, acc.len())?;
        check_finite("nu", nu.as_slice())?;
        check_finite("tau", tau.as_slice())?;
        robot.update_frames(state, &mut self.frames)?;
        self.fill_mass_matrix(robot);
        // The base origin's velocity enters only through M: at nu_dot = 0 the base origin does not accelerate.
        let omega_b = Vec3::new(nu[3], nu[4], nu[5]);
        self.fill_bias(robot, &omega_b, &nu.as_slice()[6..]);
        for i in 0..(n + 6) {
            let generalized_force = if i < 6 { 0.0 } else { tau[i - 6] };
            self.rhs[i] = generalized_force - self.bias[i];
        }
        cholesky_solve_in_place(&self.mass_matrix, &mut self.factor, &mut self.rhs);
        acc.copy_from(&self.rhs);
        Ok(())
    }
}
