//! The generalized inertia matrix of the free-floating system and its forward dynamics.
//!
//! Generalized coordinates are `s = [x_b, y_b, theta_b, q_1 .. q_n]` with velocities
//! `nu = [x_b_dot, y_b_dot, theta_b_dot, q_dot]`. With body velocities `v_k = J_vk nu`, `omega_k = J_wk nu`
//! the kinetic energy is `T = 1/2 nu^T M nu`, `M = sum_k m_k J_vk^T J_vk + I_k J_wk^T J_wk`, and
//! Lagrange's equations read `M nu_dot + c = [0, 0, 0, tau]` with `c = sum_k m_k J_vk^T (J_vk_dot nu)`:
//! the base is unactuated, so the joint torques are internal and the momentum is conserved.

use crate::error::{Result, check_finite, check_len};
use crate::math::{BasePose, JointVector, MatrixN, Real, Vec2};
use crate::robot::{Frames, FreeFloatingRobot, RobotState};

/// Buffers for the dynamics of one robot. Nothing allocates after [`Dynamics::new`].
#[derive(Debug, Clone)]
pub struct Dynamics {
    frames: Frames,
    mass_matrix: MatrixN,
    factor: MatrixN,
    bias: JointVector,
    rhs: JointVector,
    columns: Vec<Vec2>,
}

impl Dynamics {
    /// Buffers sized for `robot`.
    pub fn new(robot: &FreeFloatingRobot) -> Self {
        let dof = robot.joints() + 3;
        Self {
            frames: Frames::new(robot),
            mass_matrix: MatrixN::zeros(dof, dof),
            factor: MatrixN::zeros(dof, dof),
            bias: JointVector::zeros(dof),
            rhs: JointVector::zeros(dof),
            columns: vec![Vec2::zeros(); dof],
        }
    }

    /// The generalized inertia matrix `M(s)` ((3 + n) x (3 + n), SI units) at `state`.
    ///
    /// Its first three rows are the momentum map: `M[0..3] nu = [P_x, P_y, L_b]`, with `L_b` the angular
    /// momentum about the base frame origin.
    ///
    /// # Errors
    /// [`crate::Error::DimensionMismatch`] or [`crate::Error::NonFinite`] for a bad state.
    pub fn mass_matrix(&mut self, robot: &FreeFloatingRobot, state: &RobotState) -> Result<&MatrixN> {
        robot.update_frames(state, &mut self.frames)?;
        self.fill_mass_matrix(robot);
        Ok(&self.mass_matrix)
    }

    fn fill_mass_matrix(&mut self, robot: &FreeFloatingRobot) {
        let dof = robot.joints() + 3;
        self.mass_matrix.fill(0.0);
        for (k, body) in robot.bodies.iter().enumerate() {
            let r = self.frames.centroid[k];
            let moving = body.id.moving_joints();
            for c in 0..dof {
                self.columns[c] = FreeFloatingRobot::point_column(&self.frames, r, moving, c);
            }
            for a in 0..dof {
                let wa = angular_column(a, moving);
                for b in a..dof {
                    let wb = angular_column(b, moving);
                    let value = body.mass * self.columns[a].dot(&self.columns[b]) + body.inertia * wa * wb;
                    self.mass_matrix[(a, b)] += value;
                }
            }
        }
        for a in 0..dof {
            for b in 0..a {
                self.mass_matrix[(a, b)] = self.mass_matrix[(b, a)];
            }
        }
    }

    /// The velocity-product term `c(s, nu)` of `M nu_dot + c = Q`: centrifugal and Coriolis forces.
    fn fill_bias(&mut self, robot: &FreeFloatingRobot, base_velocity: &BasePose, qdot: &JointVector) {
        let dof = robot.joints() + 3;
        self.bias.fill(0.0);
        let rb = self.frames.base_position();
        for (k, body) in robot.bodies.iter().enumerate() {
            let r = self.frames.centroid[k];
            let moving = body.id.moving_joints();
            // r - r_b is a chain of vectors, each rigid in one frame; with zero accelerations the point's
            // acceleration is -sum Omega_f^2 w_f (centripetal terms of every rotating piece).
            let mut acc = Vec2::zeros();
            let mut omega = base_velocity.z;
            let mut from = rb;
            for j in 0..moving {
                let to = self.frames.joint_origin[j];
                acc -= omega * omega * (to - from);
                omega += qdot[j];
                from = to;
            }
            acc -= omega * omega * (r - from);
            for c in 0..dof {
                let col = FreeFloatingRobot::point_column(&self.frames, r, moving, c);
                self.bias[c] += body.mass * col.dot(&acc);
            }
        }
    }

    /// Forward dynamics: the generalized accelerations for joint torques `tau` (N m) with an unactuated
    /// base. Returns `(base acceleration [m/s^2, m/s^2, rad/s^2], joint accelerations rad/s^2)` through
    /// `base_acc` and `qddot`.
    ///
    /// # Errors
    /// [`crate::Error::DimensionMismatch`] or [`crate::Error::NonFinite`] for bad inputs.
    pub fn forward_dynamics(
        &mut self,
        robot: &FreeFloatingRobot,
        state: &RobotState,
        base_velocity: &BasePose,
        qdot: &JointVector,
        tau: &JointVector,
        base_acc: &mut BasePose,
        qddot: &mut JointVector,
    ) -> Result<()> {
        let n = robot.joints();
        check_len("qdot", n, qdot.len())?;
        check_len("tau", n, tau.len())?;
        check_len("qddot", n, qddot.len())?;
        check_finite("qdot", qdot.as_slice())?;
        check_finite("tau", tau.as_slice())?;
        check_finite("base velocity", base_velocity.as_slice())?;
        robot.update_frames(state, &mut self.frames)?;
        self.fill_mass_matrix(robot);
        self.fill_bias(robot, base_velocity, qdot);
        let dof = n + 3;
        for i in 0..dof {
            let generalized_force = if i < 3 { 0.0 } else { tau[i - 3] };
            self.rhs[i] = generalized_force - self.bias[i];
        }
        cholesky_solve_in_place(&self.mass_matrix, &mut self.factor, &mut self.rhs);
        for i in 0..3 {
            base_acc[i] = self.rhs[i];
        }
        for j in 0..n {
            qddot[j] = self.rhs[j + 3];
        }
        Ok(())
    }
}

/// d omega_k / d nu_c for a body moved by the first `moving` joints.
#[inline]
fn angular_column(c: usize, moving: usize) -> Real {
    match c {
        0 | 1 => 0.0,
        2 => 1.0,
        _ => {
            if c - 3 < moving {
                1.0
            } else {
                0.0
            }
        }
    }
}

/// Solves `a x = b` for a symmetric positive-definite `a` by an in-place Cholesky factorisation into
/// `factor`, overwriting `b` with `x`. `M` of a physical robot is positive definite (every body has
/// positive mass and inertia), so the factorisation exists.
pub(crate) fn cholesky_solve_in_place(a: &MatrixN, factor: &mut MatrixN, b: &mut JointVector) {
    let n = a.nrows();
    for j in 0..n {
        let mut d = a[(j, j)];
        for k in 0..j {
            d -= factor[(j, k)] * factor[(j, k)];
        }
        let d = d.max(Real::MIN_POSITIVE).sqrt();
        factor[(j, j)] = d;
        for i in (j + 1)..n {
            let mut s = a[(i, j)];
            for k in 0..j {
                s -= factor[(i, k)] * factor[(j, k)];
            }
            factor[(i, j)] = s / d;
        }
    }
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= factor[(i, k)] * b[k];
        }
        b[i] = s / factor[(i, i)];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in (i + 1)..n {
            s -= factor[(k, i)] * b[k];
        }
        b[i] = s / factor[(i, i)];
    }
}
