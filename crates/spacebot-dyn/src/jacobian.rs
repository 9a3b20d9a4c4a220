//! The base coupling `J_bm`, the generalized Jacobian `J_f`, its pseudoinverse and the null-space projector.

use nalgebra::Matrix3;

use crate::error::{Error, Result, check_len};
use crate::math::{JointVector, Matrix2xN, Matrix3xN, MatrixN, MatrixNx2, Real, Vec2, cross, perp};
use crate::robot::{BodyId, Frames, FreeFloatingRobot, RobotState};
use crate::svd::PlanarSvd;

/// How the pseudoinverse of `J_f` treats small singular values.
///
/// * Rank decisions (the exact pseudoinverse `J_f^+` and the projector `N_f = I - J_f^+ J_f`) drop every
///   singular value below `relative_cutoff * sigma_max`, so `N_f` is always an exact orthogonal projector.
/// * The task term of Eq. (4) uses a damped pseudoinverse with variable damping (Nakamura and Hanafusa;
///   Chiaverini): `sigma / (sigma^2 + lambda^2)` with `lambda^2 = max_damping^2 (1 - (sigma / damping_threshold)^2)`
///   when `sigma < damping_threshold` and 0 otherwise. Away from singularities the two coincide; near one
///   the task gain is bounded by `max(1 / damping_threshold, 1 / (2 max_damping))` rad/m (100 rad/m with
///   the defaults), so no command explodes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PseudoinverseConfig {
    /// Singular values below `relative_cutoff * sigma_max` are treated as zero (dimensionless).
    pub relative_cutoff: Real,
    /// Below this singular value (m/rad) the task pseudoinverse is damped.
    pub damping_threshold: Real,
    /// The damping factor reached at a singular value of zero, m/rad.
    pub max_damping: Real,
}

impl Default for PseudoinverseConfig {
    fn default() -> Self {
        Self { relative_cutoff: 1e-10, damping_threshold: 1e-2, max_damping: 1e-2 }
    }
}

/// Workspace and results of the generalized-Jacobian computations for one robot state.
///
/// Allocate once with [`GeneralizedJacobian::new`], then call [`GeneralizedJacobian::update`] for each
/// state; nothing allocates after construction. All matrices are in SI units: `J_bm` maps joint rates
/// (rad/s) to base velocity (m/s, m/s, rad/s); `J_f` maps joint rates to end-effector velocity (m/s).
pub struct GeneralizedJacobian {
    config: PseudoinverseConfig,
    frames: Frames,
    h_b: Matrix3<Real>,
    h_bm: Matrix3xN,
    j_bm: Matrix3xN,
    j_f: Matrix2xN,
    pinv: MatrixNx2,
    task_pinv: MatrixNx2,
    null_projector: MatrixN,
    sigma: [Real; 2],
    rank: usize,
    svd: PlanarSvd,
}

impl GeneralizedJacobian {
    /// Buffers for `robot` with the default [`PseudoinverseConfig`].
    pub fn new(robot: &FreeFloatingRobot) -> Self {
        Self::with_config(robot, PseudoinverseConfig::default())
    }

    /// Buffers for `robot` with a given pseudoinverse configuration.
    pub fn with_config(robot: &FreeFloatingRobot, config: PseudoinverseConfig) -> Self {
        let n = robot.joints();
        Self {
            config,
            frames: Frames::new(robot),
            h_b: Matrix3::identity(),
            h_bm: Matrix3xN::zeros(n),
            j_bm: Matrix3xN::zeros(n),
            j_f: Matrix2xN::zeros(n),
            pinv: MatrixNx2::zeros(n),
            task_pinv: MatrixNx2::zeros(n),
            null_projector: MatrixN::identity(n, n),
            sigma: [0.0; 2],
            rank: 0,
            svd: PlanarSvd::new(n),
        }
    }

    /// The pseudoinverse configuration.
    pub fn config(&self) -> &PseudoinverseConfig {
        &self.config
    }

    /// Computes frames, `J_bm`, `J_f`, its SVD, `J_f^+`, the damped task pseudoinverse and `N_f` at `state`.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] or [`Error::NonFinite`] for a bad state, [`Error::SvdFailed`] if the
    /// SVD does not converge.
    pub fn update(&mut self, robot: &FreeFloatingRobot, state: &RobotState) -> Result<()> {
        robot.check_state(state)?;
        self.update_unchecked(robot, state)
    }

    pub(crate) fn update_unchecked(&mut self, robot: &FreeFloatingRobot, state: &RobotState) -> Result<()> {
        self.update_coupling_unchecked(robot, state);
        self.update_end_effector_jacobian(robot);
        self.update_pseudoinverse()
    }

    /// Computes only the frames and the base coupling `J_bm` (no SVD): all that mode (a) of the propagation
    /// needs.
    pub(crate) fn update_coupling_unchecked(&mut self, robot: &FreeFloatingRobot, state: &RobotState) {
        robot.update_frames_unchecked(&state.base, state.q.as_slice(), &mut self.frames);
        self.update_momentum_map(robot);
        // Eq. (2): H_b x_b_dot + H_bm q_dot = 0, so J_bm = -H_b^{-1} H_bm, solved column by column.
        // H_b = [M I, a; a^T, c] with a = [-S_y, S_x] (S the first moment of mass about the base
        // origin): eliminate the translation, leaving the Schur complement s = c - |a|^2 / M, the
        // locked system's inertia about its centre of mass (positive for any robot with mass).
        let m = self.h_b[(0, 0)];
        let (a0, a1, c) = (self.h_b[(0, 2)], self.h_b[(1, 2)], self.h_b[(2, 2)]);
        let schur = c - (a0 * a0 + a1 * a1) / m;
        for j in 0..robot.joints() {
            let (b0, b1, b2) = (-self.h_bm[(0, j)], -self.h_bm[(1, j)], -self.h_bm[(2, j)]);
            let w = (b2 - (a0 * b0 + a1 * b1) / m) / schur;
            self.j_bm[(0, j)] = (b0 - a0 * w) / m;
            self.j_bm[(1, j)] = (b1 - a1 * w) / m;
            self.j_bm[(2, j)] = w;
        }
    }

    /// The momentum map: rows of `[P; L_b] = H_b x_b_dot + H_bm q_dot`, with `L_b` the angular momentum
    /// about the base frame origin (equal to that about the centre of mass whenever `P = 0`).
    fn update_momentum_map(&mut self, robot: &FreeFloatingRobot) {
        let frames = &self.frames;
        let rb = frames.base_position();
        let mut h_b = Matrix3::zeros();
        self.h_bm.fill(0.0);
        for (k, body) in robot.bodies.iter().enumerate() {
            let d = frames.centroid[k] - rb;
            let m = body.mass;
            // Base columns: v = [x_dot, y_dot] + theta_dot perp(d), omega = theta_dot.
            h_b[(0, 0)] += m;
            h_b[(1, 1)] += m;
            h_b[(0, 2)] -= m * d.y;
            h_b[(1, 2)] += m * d.x;
            h_b[(2, 0)] -= m * d.y;
            h_b[(2, 1)] += m * d.x;
            h_b[(2, 2)] += m * d.norm_squared() + body.inertia;
            for j in 0..body.id.moving_joints() {
                let col = perp(frames.centroid[k] - frames.joint_origin[j]);
                self.h_bm[(0, j)] += m * col.x;
                self.h_bm[(1, j)] += m * col.y;
                self.h_bm[(2, j)] += m * cross(d, col) + body.inertia;
            }
        }
        self.h_b = h_b;
    }

    fn update_end_effector_jacobian(&mut self, robot: &FreeFloatingRobot) {
        let pe = self.frames.end_effector;
        let n = robot.joints();
        point_jacobian_into(&self.frames, &self.j_bm, pe, n, &mut self.j_f);
    }

    fn update_pseudoinverse(&mut self) -> Result<()> {
        let n = self.j_f.ncols();
        let k = n.min(2);
        // The planar closed forms of `crate::svd`: the cross product for 2 x 3, QR and dlasv2 otherwise.
        self.svd.compute(&self.j_f)?;
        self.sigma = self.svd.sigma;
        let sigma_max = self.sigma[0];
        let cutoff = self.config.relative_cutoff * sigma_max;
        self.pinv.fill(0.0);
        self.task_pinv.fill(0.0);
        self.rank = 0;
        for i in 0..k {
            let s = self.sigma[i];
            if !(s > cutoff && s > 0.0) {
                continue;
            }
            self.rank += 1;
            let eps = self.config.damping_threshold;
            let lambda2 = if s < eps { self.config.max_damping.powi(2) * (1.0 - (s / eps).powi(2)) } else { 0.0 };
            let exact = 1.0 / s;
            let damped = s / (s * s + lambda2);
            let (u0, u1) = (self.svd.u[(0, i)], self.svd.u[(1, i)]);
            for r in 0..n {
                let v = self.svd.v[(r, i)];
                self.pinv[(r, 0)] += v * exact * u0;
                self.pinv[(r, 1)] += v * exact * u1;
                self.task_pinv[(r, 0)] += v * damped * u0;
                self.task_pinv[(r, 1)] += v * damped * u1;
            }
        }
        if n == 3 && self.rank == 2 {
            // One redundant degree of freedom: N_f = n n^T with n the unit cross product of the rows.
            let nv = self.svd.null_vector;
            for r in 0..3 {
                for c in 0..3 {
                    self.null_projector[(r, c)] = nv[r] * nv[c];
                }
            }
        } else {
            self.null_projector.fill_with_identity();
            for i in 0..self.rank {
                for r in 0..n {
                    let v = self.svd.v[(r, i)];
                    for c in 0..n {
                        self.null_projector[(r, c)] -= v * self.svd.v[(c, i)];
                    }
                }
            }
        }
        Ok(())
    }

    /// The frames of the last update.
    pub fn frames(&self) -> &Frames {
        &self.frames
    }

    /// `H_b`, the 3 x 3 block of the momentum map for the base velocity.
    pub fn h_b(&self) -> &Matrix3<Real> {
        &self.h_b
    }

    /// `H_bm`, the 3 x n block of the momentum map for the joint rates.
    pub fn h_bm(&self) -> &Matrix3xN {
        &self.h_bm
    }

    /// `J_bm` of Eq. (2): base velocity `[x_b_dot, y_b_dot, theta_b_dot] = J_bm q_dot` under zero momentum.
    pub fn j_bm(&self) -> &Matrix3xN {
        &self.j_bm
    }

    /// `J_b`, the 2 x 3 Jacobian of the end-effector position with respect to the base pose (Eq. (1)).
    pub fn j_b(&self) -> nalgebra::Matrix2x3<Real> {
        let d = perp(self.frames.end_effector - self.frames.base_position());
        nalgebra::Matrix2x3::new(1.0, 0.0, d.x, 0.0, 1.0, d.y)
    }

    /// `J_m`, the 2 x n Jacobian of the end-effector position with respect to the joints for a fixed base.
    pub fn j_m(&self) -> Matrix2xN {
        let n = self.j_f.ncols();
        Matrix2xN::from_fn(n, |r, j| perp(self.frames.end_effector - self.frames.joint_origin[j])[r])
    }

    /// `J_f = J_b J_bm + J_m` (Eq. (3)), 2 x n.
    pub fn j_f(&self) -> &Matrix2xN {
        &self.j_f
    }

    /// The Moore-Penrose pseudoinverse `J_f^+` with the singular-value cut-off of [`PseudoinverseConfig`].
    pub fn pinv(&self) -> &MatrixNx2 {
        &self.pinv
    }

    /// The damped pseudoinverse used for the task term of Eq. (4) (see [`PseudoinverseConfig`]).
    pub fn task_pinv(&self) -> &MatrixNx2 {
        &self.task_pinv
    }

    /// The null-space projector `N_f = I - J_f^+ J_f`, n x n, symmetric and idempotent.
    pub fn null_projector(&self) -> &MatrixN {
        &self.null_projector
    }

    /// The singular values of `J_f`, largest first (m/rad); the second is 0 for a one-joint robot.
    pub fn singular_values(&self) -> [Real; 2] {
        self.sigma
    }

    /// The numerical rank of `J_f` under the cut-off.
    pub fn rank(&self) -> usize {
        self.rank
    }

    /// The absolute singular-value cut-off `relative_cutoff * sigma_max`, m/rad.
    pub fn cutoff(&self) -> Real {
        self.config.relative_cutoff * self.sigma[0]
    }

    /// The unit null vector of `J_f` for a robot with exactly one redundant degree of freedom (3 joints),
    /// signed so that `det([J_f; n^T]) > 0`: the normalised cross product of the rows of `J_f`.
    ///
    /// # Errors
    /// [`Error::NotOneRedundantDof`] unless the robot has 3 joints; [`Error::Singular`] when `J_f` has
    /// rank below 2 (the null space is then two-dimensional).
    pub fn null_vector(&self) -> Result<nalgebra::Vector3<Real>> {
        if self.j_f.ncols() != 3 {
            return Err(Error::NotOneRedundantDof { joints: self.j_f.ncols(), task: 2 });
        }
        if self.rank < 2 {
            return Err(Error::Singular { sigma_min: self.sigma[1] });
        }
        let c = self.svd.null_vector;
        if c == nalgebra::Vector3::zeros() {
            return Err(Error::Singular { sigma_min: self.sigma[1] });
        }
        Ok(c)
    }

    /// The generalized (free-floating) Jacobian of a point fixed on `body` whose current world position is
    /// `point`: `J_p = J_b(p) J_bm + J_m(p)`, written into `out` (2 x n). Base coupling included.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] if `out` does not have n columns or `body` is not a link of this robot.
    pub fn point_jacobian(&self, body: BodyId, point: Vec2, out: &mut Matrix2xN) -> Result<()> {
        let n = self.j_f.ncols();
        check_len("point Jacobian columns", n, out.ncols())?;
        if body.moving_joints() > n {
            return Err(Error::DimensionMismatch { what: "link index", expected: n, got: body.moving_joints() });
        }
        point_jacobian_into(&self.frames, &self.j_bm, point, body.moving_joints(), out);
        Ok(())
    }

    /// The task part and null part of Eq. (4) for an end-effector velocity `xdot` (m/s) and a null-space
    /// velocity `phi_dot` (rad/s): `task = J_f^+ xdot` (damped) and `null = N_f phi_dot`.
    pub(crate) fn split_command(
        &self,
        xdot: Vec2,
        phi_dot: &JointVector,
        task: &mut JointVector,
        null: &mut JointVector,
    ) {
        task.gemv(1.0, &self.task_pinv, &xdot, 0.0);
        null.gemv(1.0, &self.null_projector, phi_dot, 0.0);
    }
}

/// `J_p = J_b(p) J_bm + J_m(p)` for a point moved by the first `moving` joints.
fn point_jacobian_into(frames: &Frames, j_bm: &Matrix3xN, p: Vec2, moving: usize, out: &mut Matrix2xN) {
    let d = perp(p - frames.base_position());
    for j in 0..j_bm.ncols() {
        let base = Vec2::new(j_bm[(0, j)], j_bm[(1, j)]) + d * j_bm[(2, j)];
        let own = if j < moving { perp(p - frames.joint_origin[j]) } else { Vec2::zeros() };
        let col = base + own;
        out[(0, j)] = col.x;
        out[(1, j)] = col.y;
    }
}
