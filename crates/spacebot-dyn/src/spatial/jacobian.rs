//! The spatial momentum map `H_b`, `H_bm` (composite rigid bodies), the base coupling `J_bm`, the
//! generalized Jacobian `J*` of the end-effector and of any point, its pseudoinverse, the null-space
//! projector and the null vector.
//!
//! Conventions (SPEC section 12): velocities are in world axes. `J_bm` (6 x n) maps joint rates to the
//! base link frame origin's linear velocity (rows 0-2) and the base's angular velocity (rows 3-5) under
//! zero total momentum; `J*` (6 x n) maps them to the end-effector frame's linear and angular velocity.
//!
//! The rank rule: rows in m/rad and in rad/rad mix, so rank decisions and the relative cut-off apply to
//! the scaled `A = diag(I_3, L I_3) J*`, with `L` the arm's reach ([`super::SpatialRobot::reach`]). For a
//! matrix of full row rank the pseudoinverse and the null space do not depend on the row scaling, so
//! `J*^+ = A^+ diag(I_3, L I_3)` is the minimum-norm inverse of `J*` itself.
//!
//! The factorisation: with `n >= 6` joints, a Householder QR of `A^T = Q R`. When the Frobenius bounds
//! `1 / |R^-1|_F <= sigma_min` and `sigma_max <= |R|_F` prove that `A` has full row rank under the
//! relative cut-off and that no singular value is small enough to be damped, the QR gives everything
//! exactly: `A^+ = Q_1 R^-T`, `N = Q_2 Q_2^T`, the null vector `+-q_7`. Otherwise (near a singularity,
//! or fewer than six joints) faer's SVD decides the rank and damps the task pseudoinverse as the planar
//! [`crate::PseudoinverseConfig`] documents. Both paths are tested against each other.

use nalgebra::{Matrix3, Matrix6, Vector6};

use super::model::{SpatialFrames, SpatialRobot, SpatialState};
use crate::error::{Error, Result};
use crate::jacobian::PseudoinverseConfig;
use crate::math::{JointVector, Matrix6xN, MatrixN, MatrixNx6, Real, Vec3, skew};
use crate::svd::ThinSvd;

/// Which factorisation produced the last pseudoinverse.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Factorisation {
    /// The Householder QR of `A^T`, proven well-conditioned by its Frobenius bounds.
    Qr,
    /// faer's SVD.
    Svd,
}

/// Workspace and results of the spatial generalized-Jacobian computations for one state. Allocate once
/// with [`SpatialJacobian::new`]; [`SpatialJacobian::update`] does not allocate.
pub struct SpatialJacobian {
    config: PseudoinverseConfig,
    frames: SpatialFrames,
    h_b: Matrix6<Real>,
    h_bm: Matrix6xN,
    j_bm: Matrix6xN,
    j_f: Matrix6xN,
    pinv: MatrixNx6,
    task_pinv: MatrixNx6,
    null_projector: MatrixN,
    null_vector: JointVector,
    null_defined: bool,
    rank: usize,
    factorisation: Factorisation,
    sigma_bounds: (Real, Real),
    /// Householder vectors of the QR (column k holds v_k from row k), the triangle and its inverse.
    house: MatrixNx6,
    r: Matrix6<Real>,
    r_inv: Matrix6<Real>,
    q: MatrixN,
    square: MatrixN,
    svd_in: nalgebra::DMatrix<Real>,
    svd: ThinSvd,
    sigma: Vec<Real>,
    sigma_current: bool,
    reach: Real,
}

impl SpatialJacobian {
    /// Buffers for `robot` with the default [`PseudoinverseConfig`] (cut-off relative, damping in m/rad
    /// of the scaled matrix).
    pub fn new(robot: &SpatialRobot) -> Self {
        Self::with_config(robot, PseudoinverseConfig::default())
    }

    /// Buffers for `robot` with a given pseudoinverse configuration.
    pub fn with_config(robot: &SpatialRobot, config: PseudoinverseConfig) -> Self {
        let n = robot.joints();
        Self {
            config,
            frames: SpatialFrames::new(robot),
            h_b: Matrix6::identity(),
            h_bm: Matrix6xN::zeros(n),
            j_bm: Matrix6xN::zeros(n),
            j_f: Matrix6xN::zeros(n),
            pinv: MatrixNx6::zeros(n),
            task_pinv: MatrixNx6::zeros(n),
            null_projector: MatrixN::identity(n, n),
            null_vector: JointVector::zeros(n),
            null_defined: false,
            rank: 0,
            factorisation: Factorisation::Svd,
            sigma_bounds: (0.0, 0.0),
            house: MatrixNx6::zeros(n),
            r: Matrix6::zeros(),
            r_inv: Matrix6::zeros(),
            q: MatrixN::zeros(n, n),
            square: MatrixN::zeros(n, n),
            svd_in: nalgebra::DMatrix::zeros(6, n),
            svd: ThinSvd::general(6, n),
            sigma: vec![0.0; n.min(6)],
            sigma_current: false,
            reach: robot.reach(),
        }
    }

    /// Frames, the momentum map, `J_bm`, `J*`, its factorisation, `J*^+`, the task pseudoinverse, `N_f`
    /// and, for seven joints, the null vector, at `state`.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] or [`Error::NonFinite`] for a bad state, [`Error::SvdFailed`].
    pub fn update(&mut self, robot: &SpatialRobot, state: &SpatialState) -> Result<()> {
        robot.check_state(state)?;
        self.update_unchecked(robot, state)
    }

    pub(crate) fn update_unchecked(&mut self, robot: &SpatialRobot, state: &SpatialState) -> Result<()> {
        self.update_coupling_unchecked(robot, state);
        let (body, point) = (robot.description().end_effector_body, self.frames.end_effector_position());
        Self::point_jacobian_into(&self.frames, &self.j_bm, body, &point, &mut self.j_f);
        self.reach = robot.reach();
        self.factorise(self.reach)
    }

    /// Frames, the momentum map and `J_bm` only (no factorisation): what a held joint-rate command needs.
    pub(crate) fn update_coupling_unchecked(&mut self, robot: &SpatialRobot, state: &SpatialState) {
        robot.update_frames_unchecked(&state.base, state.q.as_slice(), &mut self.frames);
        self.update_momentum_map(robot);
        // Eq. (2): H_b [v_b; omega_b] + H_bm q_dot = 0 with H_b = [M I, -[S]x; [S]x, I_b]. Eliminating
        // v_b = ([S]x omega_b - h_lin) / M leaves (I_b + [S]x [S]x / M) omega_b = [S]x h_lin / M - h_ang,
        // whose matrix is the locked system's inertia about its centre of mass: positive definite,
        // solved by Cholesky, never inverted.
        let m = self.h_b[(0, 0)];
        let s = Vec3::new(self.h_b[(5, 1)], self.h_b[(3, 2)], self.h_b[(4, 0)]);
        let s_cross = skew(&s);
        let i_b: Matrix3<Real> = self.h_b.fixed_view::<3, 3>(3, 3).into_owned();
        let locked = i_b + s_cross * s_cross / m;
        let cholesky = nalgebra::Cholesky::new_unchecked(locked);
        for j in 0..self.h_bm.ncols() {
            let h_lin = Vec3::new(self.h_bm[(0, j)], self.h_bm[(1, j)], self.h_bm[(2, j)]);
            let h_ang = Vec3::new(self.h_bm[(3, j)], self.h_bm[(4, j)], self.h_bm[(5, j)]);
            let omega = cholesky.solve(&(s_cross * h_lin / m - h_ang));
            let v = (s_cross * omega - h_lin) / m;
            for r in 0..3 {
                self.j_bm[(r, j)] = v[r];
                self.j_bm[(r + 3, j)] = omega[r];
            }
        }
    }

    /// The momentum map by composite rigid bodies: `[P; L_b] = H_b [v_b; omega_b] + H_bm q_dot`, with
    /// `L_b` the angular momentum about the base frame origin (equal to that about the centre of mass
    /// whenever `P = 0`).
    fn update_momentum_map(&mut self, robot: &SpatialRobot) {
        let f = &self.frames;
        let rb = f.base_position();
        // Accumulated from the tip: mass, first moment about r_b and rotational inertia about r_b of the
        // bodies k >= j, the composite that joint j turns.
        let (mut mass, mut moment, mut inertia) = (0.0, Vec3::zeros(), Matrix3::zeros());
        for k in (0..robot.bodies()).rev() {
            let m = robot.inertials[k].mass;
            let d = f.centroid[k] - rb;
            mass += m;
            moment += d * m;
            inertia += f.inertia[k] + (Matrix3::identity() * d.norm_squared() - d * d.transpose()) * m;
            if k == 0 {
                break;
            }
            let j = k - 1;
            let z = f.joint_axis[j];
            let p = f.joint_origin[j] - rb;
            // The composite turning at unit rate about z through p: P = z x (S - M p) and
            // L_b = I_b z - S x (z x p).
            let lin = z.cross(&(moment - p * mass));
            let ang = inertia * z - moment.cross(&z.cross(&p));
            for r in 0..3 {
                self.h_bm[(r, j)] = lin[r];
                self.h_bm[(r + 3, j)] = ang[r];
            }
        }
        let s_cross = skew(&moment);
        self.h_b.fill(0.0);
        self.h_b.fixed_view_mut::<3, 3>(0, 0).copy_from(&(Matrix3::identity() * mass));
        self.h_b.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-s_cross));
        self.h_b.fixed_view_mut::<3, 3>(3, 0).copy_from(&s_cross);
        self.h_b.fixed_view_mut::<3, 3>(3, 3).copy_from(&inertia);
    }

    /// `J*` of a world point rigid on body `body` into `out` (6 x n): the point's linear velocity and the
    /// body's angular velocity under zero momentum.
    fn point_jacobian_into(frames: &SpatialFrames, j_bm: &Matrix6xN, body: usize, point: &Vec3, out: &mut Matrix6xN) {
        let d = point - frames.base_position();
        for j in 0..j_bm.ncols() {
            let v_b = Vec3::new(j_bm[(0, j)], j_bm[(1, j)], j_bm[(2, j)]);
            let w_b = Vec3::new(j_bm[(3, j)], j_bm[(4, j)], j_bm[(5, j)]);
            let (mut v, mut w) = (v_b + w_b.cross(&d), w_b);
            if j < body {
                let z = frames.joint_axis[j];
                v += z.cross(&(point - frames.joint_origin[j]));
                w += z;
            }
            for r in 0..3 {
                out[(r, j)] = v[r];
                out[(r + 3, j)] = w[r];
            }
        }
    }

    /// `J*` (6 x n) of a world point `point` rigid on body `body` (0 the base, `i` the body of joint
    /// `i`) at the last updated state: rows 0-2 the point's velocity, rows 3-5 the body's angular velocity.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] for a body out of range or an output of another width,
    /// [`Error::NonFinite`] for a non-finite point.
    pub fn point_jacobian(&self, body: usize, point: &Vec3, out: &mut Matrix6xN) -> Result<()> {
        if body > self.j_bm.ncols() {
            return Err(Error::DimensionMismatch { what: "body index", expected: self.j_bm.ncols(), got: body });
        }
        crate::error::check_len("point Jacobian columns", self.j_bm.ncols(), out.ncols())?;
        crate::error::check_finite("point", point.as_slice())?;
        Self::point_jacobian_into(&self.frames, &self.j_bm, body, point, out);
        Ok(())
    }

    fn factorise(&mut self, reach: Real) -> Result<()> {
        let n = self.j_f.ncols();
        if self.j_f.iter().any(|x| !x.is_finite()) {
            return Err(Error::SvdFailed);
        }
        self.sigma_current = false;
        self.null_defined = false;
        if n >= 6 && self.factorise_qr(reach) {
            self.factorisation = Factorisation::Qr;
        } else {
            self.factorise_svd(reach)?;
            self.factorisation = Factorisation::Svd;
        }
        if n == 7 && self.rank == 6 && self.factorisation == Factorisation::Svd {
            self.orient_null_vector();
        }
        Ok(())
    }

    /// The QR path; false (nothing final written) when its bounds do not prove it exact.
    fn factorise_qr(&mut self, reach: Real) -> bool {
        let n = self.j_f.ncols();
        // house = A^T (n x 6, column-major), A = diag(I, L I) J*; column c of A^T is row c of A.
        let scale = |c: usize| if c < 3 { 1.0 } else { reach };
        {
            let house = self.house.as_mut_slice();
            for c in 0..6 {
                for r in 0..n {
                    house[c * n + r] = self.j_f[(c, r)] * scale(c);
                }
            }
        }
        self.r.fill(0.0);
        let house = self.house.as_mut_slice();
        for k in 0..6 {
            let (done, rest) = house.split_at_mut((k + 1) * n);
            let v = &mut done[k * n + k..(k + 1) * n];
            let norm2: Real = v.iter().map(|x| x * x).sum();
            let norm = norm2.sqrt();
            if norm == 0.0 {
                return false;
            }
            let x0 = v[0];
            let alpha = if x0 >= 0.0 { -norm } else { norm };
            // v = x - alpha e_1, normalised; H = I - 2 v v^T maps x to alpha e_1.
            v[0] = x0 - alpha;
            let v_norm = (norm2 - x0 * x0 + v[0] * v[0]).sqrt();
            v.iter_mut().for_each(|x| *x /= v_norm);
            self.r[(k, k)] = alpha;
            for (j, column) in rest.chunks_exact_mut(n).enumerate() {
                let column = &mut column[k..];
                let dot: Real = v.iter().zip(column.iter()).map(|(a, b)| a * b).sum();
                column.iter_mut().zip(v.iter()).for_each(|(x, a)| *x -= 2.0 * dot * a);
                self.r[(k, k + 1 + j)] = column[0];
            }
        }
        // R^-1 by back substitution, then the Frobenius bounds on the singular values of A.
        self.r_inv.fill(0.0);
        for c in 0..6 {
            for i in (0..=c).rev() {
                let mut s = if i == c { 1.0 } else { 0.0 };
                for k in (i + 1)..=c {
                    s -= self.r[(i, k)] * self.r_inv[(k, c)];
                }
                self.r_inv[(i, c)] = s / self.r[(i, i)];
            }
        }
        let (lower, upper) = (1.0 / self.r_inv.norm(), self.r.norm());
        self.sigma_bounds = (lower, upper);
        if !(lower.is_finite() && lower > self.config.relative_cutoff * upper && lower >= self.config.damping_threshold)
        {
            return false;
        }
        // A^T = Q_1 R, so Q_1 = A^T R^-1, and A^+ = Q_1 R^-T = A^T R^-1 R^-T (accurate to kappa eps, and
        // kappa is bounded by the test above); then J*^+ = A^+ diag(I, L I).
        let mut w = Matrix6::<Real>::zeros();
        for a in 0..6 {
            for b in a..6 {
                let mut sum = 0.0;
                for k in b..6 {
                    sum += self.r_inv[(a, k)] * self.r_inv[(b, k)];
                }
                w[(a, b)] = sum;
                w[(b, a)] = sum;
            }
        }
        for r in 0..n {
            let row = Vector6::new(
                self.j_f[(0, r)],
                self.j_f[(1, r)],
                self.j_f[(2, r)],
                self.j_f[(3, r)] * reach,
                self.j_f[(4, r)] * reach,
                self.j_f[(5, r)] * reach,
            );
            let out = w * row;
            for c in 0..6 {
                self.pinv[(r, c)] = out[c] * scale(c);
            }
        }
        self.task_pinv.copy_from(&self.pinv);
        // Q_2 = H_0 .. H_5 [0; I]: the null space's orthonormal basis, applied reflector by reflector.
        let house = self.house.as_slice();
        let q = self.q.as_mut_slice();
        for (j, column) in q.chunks_exact_mut(n).enumerate().take(n - 6) {
            column.fill(0.0);
            column[6 + j] = 1.0;
            for k in (0..6).rev() {
                let v = &house[k * n + k..(k + 1) * n];
                let tail = &mut column[k..];
                let dot: Real = v.iter().zip(tail.iter()).map(|(a, b)| a * b).sum();
                tail.iter_mut().zip(v.iter()).for_each(|(x, a)| *x -= 2.0 * dot * a);
            }
        }
        // N = Q_2 Q_2^T.
        for a in 0..n {
            for b in a..n {
                let mut sum = 0.0;
                for j in 0..(n - 6) {
                    sum += q[j * n + a] * q[j * n + b];
                }
                self.null_projector[(a, b)] = sum;
                self.null_projector[(b, a)] = sum;
            }
        }
        self.rank = 6;
        if n == 7 {
            // det([J*; q^T]) has the sign of det(Q) prod(R_kk) with det(Q) = +1 (six reflections), so
            // the null vector is q_7 signed by the diagonal of R (derivation in docs/decisions.md).
            let sign: Real = (0..6).map(|k| self.r[(k, k)].signum()).product();
            for r in 0..7 {
                self.null_vector[r] = sign * q[r];
            }
            self.null_defined = true;
        }
        true
    }

    /// faer's SVD of the scaled `A = diag(I, L I) J*` into `self.svd` and `self.sigma`.
    fn svd_of_scaled(&mut self, reach: Real) -> Result<()> {
        for r in 0..6 {
            let scale = if r < 3 { 1.0 } else { reach };
            for c in 0..self.j_f.ncols() {
                self.svd_in[(r, c)] = self.j_f[(r, c)] * scale;
            }
        }
        self.svd.compute(&self.svd_in)?;
        self.sigma.copy_from_slice(self.svd.singular_values());
        self.sigma_current = true;
        Ok(())
    }

    fn factorise_svd(&mut self, reach: Real) -> Result<()> {
        let n = self.j_f.ncols();
        self.svd_of_scaled(reach)?;
        let k = self.sigma.len();
        let sigma_max = self.sigma.first().copied().unwrap_or(0.0);
        let cutoff = self.config.relative_cutoff * sigma_max;
        self.sigma_bounds = (self.sigma.last().copied().unwrap_or(0.0), sigma_max);
        self.pinv.fill(0.0);
        self.task_pinv.fill(0.0);
        self.null_projector.fill_with_identity();
        self.rank = 0;
        for i in 0..k {
            let s = self.sigma[i];
            if !(s > cutoff && s > 0.0) {
                continue;
            }
            self.rank += 1;
            let eps = self.config.damping_threshold;
            let lambda2 = if s < eps { self.config.max_damping.powi(2) * (1.0 - (s / eps).powi(2)) } else { 0.0 };
            let (exact, damped) = (1.0 / s, s / (s * s + lambda2));
            for c in 0..6 {
                let u = self.svd.u(c, i) * if c < 3 { 1.0 } else { reach };
                for r in 0..n {
                    let v = self.svd.v(r, i);
                    self.pinv[(r, c)] += v * exact * u;
                    self.task_pinv[(r, c)] += v * damped * u;
                }
            }
            for a in 0..n {
                let va = self.svd.v(a, i);
                for b in 0..n {
                    self.null_projector[(a, b)] -= va * self.svd.v(b, i);
                }
            }
        }
        if n == 7 && self.rank == 6 {
            // N = n n^T: its largest diagonal entry's column, normalised, is +-n.
            let mut best = 0;
            for i in 1..n {
                if self.null_projector[(i, i)] > self.null_projector[(best, best)] {
                    best = i;
                }
            }
            let norm = self.null_projector[(best, best)].sqrt();
            for r in 0..n {
                self.null_vector[r] = self.null_projector[(r, best)] / norm;
            }
        }
        Ok(())
    }

    /// Signs the null vector so that `det([J*; n^T]) > 0` (LU with partial pivoting, in place).
    fn orient_null_vector(&mut self) {
        let n = self.null_vector.len();
        for c in 0..n {
            for r in 0..6 {
                self.square[(r, c)] = self.j_f[(r, c)];
            }
            self.square[(6, c)] = self.null_vector[c];
        }
        let mut sign = 1.0;
        for k in 0..n {
            let mut p = k;
            for r in (k + 1)..n {
                if self.square[(r, k)].abs() > self.square[(p, k)].abs() {
                    p = r;
                }
            }
            let pivot = self.square[(p, k)];
            if pivot == 0.0 {
                break;
            }
            if p != k {
                self.square.swap_rows(p, k);
                sign = -sign;
            }
            if pivot < 0.0 {
                sign = -sign;
            }
            for r in (k + 1)..n {
                let f = self.square[(r, k)] / pivot;
                for c in k..n {
                    self.square[(r, c)] -= f * self.square[(k, c)];
                }
            }
        }
        if sign < 0.0 {
            self.null_vector.neg_mut();
        }
        self.null_defined = true;
    }

    /// The frames of the last updated state.
    pub fn frames(&self) -> &SpatialFrames {
        &self.frames
    }

    /// `H_b` (6 x 6): the momentum of a base twist `[v_b; omega_b]`, linear then angular about the base origin.
    pub fn h_b(&self) -> &Matrix6<Real> {
        &self.h_b
    }

    /// `H_bm` (6 x n): the momentum of joint rates with the base at rest.
    pub fn h_bm(&self) -> &Matrix6xN {
        &self.h_bm
    }

    /// `J_bm` (6 x n): the base twist `[v_b; omega_b]` that joint rates cause under zero momentum.
    pub fn j_bm(&self) -> &Matrix6xN {
        &self.j_bm
    }

    /// `J*` (6 x n) of the end-effector frame: its linear and angular velocity under zero momentum.
    pub fn j_f(&self) -> &Matrix6xN {
        &self.j_f
    }

    /// `J*^+` (n x 6), the exact pseudoinverse under the rank rule of the module documentation.
    pub fn pinv(&self) -> &MatrixNx6 {
        &self.pinv
    }

    /// The damped pseudoinverse used for the task term of Eq. (4) (equal to `pinv` away from singularities).
    pub fn task_pinv(&self) -> &MatrixNx6 {
        &self.task_pinv
    }

    /// `N_f = I - J*^+ J*` (n x n), an orthogonal projector onto the null space.
    pub fn null_projector(&self) -> &MatrixN {
        &self.null_projector
    }

    /// The rank of `J*` under the rank rule.
    pub fn rank(&self) -> usize {
        self.rank
    }

    /// Which factorisation the last update used.
    pub fn factorisation(&self) -> Factorisation {
        self.factorisation
    }

    /// A lower bound of the smallest and an upper bound of the largest singular value of the scaled `A`
    /// (m/rad): exact values after the SVD path, the Frobenius bounds after the QR path.
    pub fn singular_value_bounds(&self) -> (Real, Real) {
        self.sigma_bounds
    }

    /// The singular values of the scaled `A = diag(I, L I) J*` (m/rad), largest first, by faer's SVD
    /// (computed here when the last update took the QR path; no allocation).
    ///
    /// # Errors
    /// [`Error::SvdFailed`].
    pub fn singular_values(&mut self) -> Result<&[Real]> {
        if !self.sigma_current {
            self.svd_of_scaled(self.reach)?;
        }
        Ok(&self.sigma)
    }

    /// The unit null vector `n` of `J*`, signed so that `det([J*; n^T]) > 0`.
    ///
    /// # Errors
    /// [`Error::NotOneRedundantDof`] unless the robot has 7 joints, [`Error::Singular`] when `J*` has
    /// lost rank (the null space is then more than one-dimensional).
    pub fn null_vector(&self) -> Result<&JointVector> {
        let n = self.j_f.ncols();
        if n != 7 {
            return Err(Error::NotOneRedundantDof { joints: n, task: 6 });
        }
        if !self.null_defined {
            return Err(Error::Singular { sigma_min: self.sigma_bounds.0 });
        }
        Ok(&self.null_vector)
    }

    /// Splits Eq. (4) into its task part `J*^+ xdot` (damped) and null part `N_f phi_dot`, joint rates.
    pub(crate) fn split_command(
        &self,
        xdot: &Vector6<Real>,
        phi_dot: &JointVector,
        task: &mut JointVector,
        null: &mut JointVector,
    ) {
        task.gemv(1.0, &self.task_pinv, xdot, 0.0);
        null.gemv(1.0, &self.null_projector, phi_dot, 0.0);
    }
}
