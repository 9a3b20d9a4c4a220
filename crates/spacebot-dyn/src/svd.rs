//! Thin singular value decompositions of task Jacobians.
//!
//! A planar task has two rows, and its SVD has closed forms that are exact to rounding and an order of
//! magnitude faster than an iterative solver:
//!
//! * 2 x 3 (one redundant degree of freedom): the null vector is `n = r1 x r2 / |r1 x r2|`, with
//!   `sigma1 sigma2 = |r1 x r2|` and `sigma1^2 + sigma2^2 = |A|_F^2`; the left vectors are the eigenvectors
//!   of the 2 x 2 Gram matrix, the right ones `v1 = A^T u1 / sigma1` and `v2 = n x v1`. The small singular
//!   value comes from the cross product, never from a difference of squares, so it is accurate to
//!   rounding relative to `sigma1` however small it is.
//! * 2 x n: a Householder QR of `A^T = Q R`, then the closed-form SVD of the 2 x 2 triangle `R` (LAPACK's
//!   `dlasv2`, Demmel and Kahan), `A = (R_r D) (Q L^T)^T`.
//!
//! Any other row count goes through faer's SVD ([`ThinSvd`]). Every path writes singular values in
//! decreasing order, non-negative, with orthonormal singular vectors.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::svd::{self, ComputeSvdVectors};
use faer::{Mat, Par};
use nalgebra::{DMatrix, Matrix2, Vector3};

use crate::error::{Error, Result};
use crate::math::{Matrix2xN, MatrixNx2, Real};

/// The thin SVD of a 2 x n matrix `A = U diag(sigma) V^T`, in buffers sized once.
#[derive(Debug, Clone)]
pub struct PlanarSvd {
    /// The singular values, largest first (the second is 0 when n = 1).
    pub sigma: [Real; 2],
    /// The left singular vectors as columns (2 x 2).
    pub u: Matrix2<Real>,
    /// The right singular vectors as columns (n x 2; only the first column is meaningful when n = 1).
    pub v: MatrixNx2,
    /// For n = 3: `r1 x r2 / |r1 x r2|`, the unit null vector, zero where the rows are parallel.
    pub null_vector: Vector3<Real>,
    work: [Vec<Real>; 2],
}

impl PlanarSvd {
    /// Buffers for a 2 x `n` matrix.
    pub fn new(n: usize) -> Self {
        Self {
            sigma: [0.0; 2],
            u: Matrix2::identity(),
            v: MatrixNx2::zeros(n),
            null_vector: Vector3::zeros(),
            work: [vec![0.0; n], vec![0.0; n]],
        }
    }

    /// The SVD of `a`, by the cross-product closed form for n = 3 and by QR and `dlasv2` otherwise.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] if `a` is not 2 x n for this buffer's n, [`Error::SvdFailed`] if `a`
    /// has a non-finite entry.
    pub fn compute(&mut self, a: &Matrix2xN) -> Result<()> {
        if a.ncols() == 3 { self.compute_2x3(a) } else { self.compute_qr(a) }
    }

    fn check(&self, a: &Matrix2xN) -> Result<()> {
        crate::error::check_len("SVD columns", self.v.nrows(), a.ncols())?;
        if a.iter().any(|x| !x.is_finite()) {
            return Err(Error::SvdFailed);
        }
        Ok(())
    }

    /// The 2 x 3 closed form (see the module documentation).
    ///
    /// # Errors
    /// As [`PlanarSvd::compute`]; [`Error::DimensionMismatch`] unless n = 3.
    pub fn compute_2x3(&mut self, a: &Matrix2xN) -> Result<()> {
        self.check(a)?;
        crate::error::check_len("2 x 3 SVD columns", 3, a.ncols())?;
        let r1 = Vector3::new(a[(0, 0)], a[(0, 1)], a[(0, 2)]);
        let r2 = Vector3::new(a[(1, 0)], a[(1, 1)], a[(1, 2)]);
        let c = r1.cross(&r2);
        let c_norm = c.norm();
        let (g11, g22, g12) = (r1.norm_squared(), r2.norm_squared(), r1.dot(&r2));
        let half = 0.5 * (g11 - g22);
        // The Gram entries are squares already, so plain square roots lose nothing to hypot.
        let h = (half * half + g12 * g12).sqrt();
        let sigma1 = (0.5 * (g11 + g22) + h).sqrt();
        if sigma1 == 0.0 {
            self.sigma = [0.0; 2];
            self.u = Matrix2::identity();
            self.v.fill(0.0);
            self.v[(0, 0)] = 1.0;
            self.v[(1, 1)] = 1.0;
            self.null_vector = Vector3::zeros();
            return Ok(());
        }
        // The eigenvector of the Gram matrix for sigma1^2, from the row whose sum has no cancellation.
        let (x, y) = if g11 >= g22 { (half + h, g12) } else { (g12, h - half) };
        let norm = (x * x + y * y).sqrt();
        let u1 = if norm > 0.0 { nalgebra::Vector2::new(x / norm, y / norm) } else { nalgebra::Vector2::new(1.0, 0.0) };
        let u2 = nalgebra::Vector2::new(-u1.y, u1.x);
        // |A^T u1| = sigma1. (n x v1 is normalised below: near a singularity n is orthogonal to v1 only
        // to rounding relative to sigma2.)
        let v1 = (r1 * u1.x + r2 * u1.y) * (1.0 / sigma1);
        let sigma2 = c_norm / sigma1;
        let v2 = if c_norm > 0.0 {
            self.null_vector = c * (1.0 / c_norm);
            let mut v2 = self.null_vector.cross(&v1);
            v2 /= v2.norm();
            // `n x v1` spans the second right vector up to sign; its image must point along +u2.
            let image = nalgebra::Vector2::new(r1.dot(&v2), r2.dot(&v2));
            if image.dot(&u2) < 0.0 { -v2 } else { v2 }
        } else {
            self.null_vector = Vector3::zeros();
            // Rank at most one: any unit vector orthogonal to v1.
            let k = v1.iamin();
            let mut e = Vector3::zeros();
            e[k] = 1.0;
            let w = e - v1 * v1[k];
            w / w.norm()
        };
        self.sigma = [sigma1, sigma2];
        self.u = Matrix2::from_columns(&[u1, u2]);
        for r in 0..3 {
            self.v[(r, 0)] = v1[r];
            self.v[(r, 1)] = v2[r];
        }
        Ok(())
    }

    /// The 2 x n path: Householder QR of `A^T`, then [`dlasv2`] of the 2 x 2 triangle.
    ///
    /// # Errors
    /// As [`PlanarSvd::compute`].
    pub fn compute_qr(&mut self, a: &Matrix2xN) -> Result<()> {
        self.check(a)?;
        let n = a.ncols();
        self.null_vector = Vector3::zeros();
        if n == 1 {
            let col = nalgebra::Vector2::new(a[(0, 0)], a[(1, 0)]);
            let s = col.norm();
            let u1 = if s > 0.0 { col / s } else { nalgebra::Vector2::new(1.0, 0.0) };
            self.sigma = [s, 0.0];
            self.u = Matrix2::from_columns(&[u1, nalgebra::Vector2::new(-u1.y, u1.x)]);
            self.v[(0, 0)] = 1.0;
            self.v[(0, 1)] = 0.0;
            return Ok(());
        }
        let [w1, w2] = &mut self.work;
        // First reflection: H1 = I - 2 w1 w1^T / |w1|^2 maps the first row of A onto r11 e1.
        for j in 0..n {
            w1[j] = a[(0, j)];
        }
        let (r11, w1_sq) = householder(w1);
        // H1 applied to the second row of A gives [r12, b].
        let mut dot = 0.0;
        for j in 0..n {
            dot += w1[j] * a[(1, j)];
        }
        let f1 = if w1_sq > 0.0 { 2.0 * dot / w1_sq } else { 0.0 };
        for j in 0..n {
            w2[j] = a[(1, j)] - f1 * w1[j];
        }
        let r12 = w2[0];
        w2[0] = 0.0;
        // Second reflection on entries 1..n.
        let (r22, w2_sq) = householder(&mut w2[1..]);
        let (ssmin, ssmax, snr, csr, snl, csl) = dlasv2(r11, r12, r22);
        // Q's two columns: q1 = H1 e1, q2 = H1 H2 e2.
        let mut d1 = 0.0;
        let f2 = if w2_sq > 0.0 { 2.0 * w2[1] / w2_sq } else { 0.0 };
        for j in 0..n {
            let e2 = if j == 1 { 1.0 } else { 0.0 };
            let h2e2 = e2 - f2 * w2[j];
            self.v[(j, 1)] = h2e2;
            d1 += w1[j] * h2e2;
        }
        let g1 = if w1_sq > 0.0 { 2.0 * w1[0] / w1_sq } else { 0.0 };
        let g2 = if w1_sq > 0.0 { 2.0 * d1 / w1_sq } else { 0.0 };
        // V = Q L^T: columns (csl q1 + snl q2) and (-snl q1 + csl q2), with q1 = H1 e1, q2 = H1 (H2 e2).
        for j in 0..n {
            let e1 = if j == 0 { 1.0 } else { 0.0 };
            let q1 = e1 - g1 * w1[j];
            let q2 = self.v[(j, 1)] - g2 * w1[j];
            self.v[(j, 0)] = csl * q1 + snl * q2;
            self.v[(j, 1)] = -snl * q1 + csl * q2;
        }
        // U = R_r with the signs of D moved into its columns.
        let (s1, s2) = (ssmax.signum(), ssmin.signum());
        self.u = Matrix2::new(csr * s1, -snr * s2, snr * s1, csr * s2);
        self.sigma = [ssmax.abs(), ssmin.abs()];
        Ok(())
    }
}

/// A Householder vector in place: `x` becomes `w` with `(I - 2 w w^T / |w|^2) x = beta e1`; returns
/// `(beta, |w|^2)` (`|w|^2 = 0` means no reflection: `x` was zero below its first entry and is kept).
fn householder(x: &mut [Real]) -> (Real, Real) {
    let tail: Real = x[1..].iter().map(|v| v * v).sum();
    if tail == 0.0 {
        let beta = x[0];
        x.fill(0.0);
        return (beta, 0.0);
    }
    let norm = (x[0] * x[0] + tail).sqrt();
    let beta = if x[0] >= 0.0 { -norm } else { norm };
    x[0] -= beta;
    (beta, x[0] * x[0] + tail)
}

/// The SVD of the upper triangle `[f g; 0 h]` (LAPACK's `dlasv2`): returns
/// `(ssmin, ssmax, snr, csr, snl, csl)` with
/// `[csl snl; -snl csl] [f g; 0 h] [csr -snr; snr csr] = diag(ssmax, ssmin)`, `|ssmax| >= |ssmin|`.
/// The signs of `ssmax` and `ssmin` carry the signs the rotations leave.
pub fn dlasv2(f: Real, g: Real, h: Real) -> (Real, Real, Real, Real, Real, Real) {
    let mut ft = f;
    let mut fa = ft.abs();
    let mut ht = h;
    let mut ha = h.abs();
    // pmax: 1 when f is largest in magnitude, 2 for g, 3 for h.
    let mut pmax = 1;
    let swap = ha > fa;
    if swap {
        pmax = 3;
        std::mem::swap(&mut ft, &mut ht);
        std::mem::swap(&mut fa, &mut ha);
    }
    let gt = g;
    let ga = gt.abs();
    let (mut ssmin, mut ssmax, mut clt, mut crt, mut slt, mut srt);
    if ga == 0.0 {
        ssmin = ha;
        ssmax = fa;
        clt = 1.0;
        crt = 1.0;
        slt = 0.0;
        srt = 0.0;
    } else {
        let mut gasmal = true;
        (ssmin, ssmax, clt, crt, slt, srt) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        if ga > fa {
            pmax = 2;
            if fa / ga < Real::EPSILON {
                // A very large g.
                gasmal = false;
                ssmax = ga;
                ssmin = if ha > 1.0 { fa / (ga / ha) } else { (fa / ga) * ha };
                clt = 1.0;
                slt = ht / gt;
                srt = 1.0;
                crt = ft / gt;
            }
        }
        if gasmal {
            let d = fa - ha;
            let mut l = if d == fa { 1.0 } else { d / fa };
            let m = gt / ft;
            let mut t = 2.0 - l;
            let mm = m * m;
            let tt = t * t;
            let s = (tt + mm).sqrt();
            let r = if l == 0.0 { m.abs() } else { (l * l + mm).sqrt() };
            let a = 0.5 * (s + r);
            ssmin = ha / a;
            ssmax = fa * a;
            if mm == 0.0 {
                t = if l == 0.0 { 2.0_f64.copysign(ft) * 1.0_f64.copysign(gt) } else { gt / d.copysign(ft) + m / t };
            } else {
                t = (m / (s + t) + m / (r + l)) * (1.0 + a);
            }
            l = (t * t + 4.0).sqrt();
            crt = 2.0 / l;
            srt = t / l;
            clt = (crt + srt * m) / a;
            slt = (ht / ft) * srt / a;
        }
    }
    let (csl, snl, csr, snr) = if swap { (srt, crt, slt, clt) } else { (clt, slt, crt, srt) };
    let sign = |x: Real| 1.0_f64.copysign(x);
    let tsign = match pmax {
        1 => sign(csr) * sign(csl) * sign(f),
        2 => sign(snr) * sign(csl) * sign(g),
        _ => sign(snr) * sign(snl) * sign(h),
    };
    let ssmax = ssmax.copysign(tsign);
    let ssmin = ssmin.copysign(tsign * sign(f) * sign(h));
    (ssmin, ssmax, snr, csr, snl, csl)
}

/// The thin SVD of any m x n matrix: the planar closed forms for two rows, faer's SVD otherwise; buffers
/// sized once, no allocation per call.
pub struct ThinSvd {
    rows: usize,
    cols: usize,
    planar: Option<(PlanarSvd, Matrix2xN)>,
    a: Mat<Real>,
    u: Mat<Real>,
    v: Mat<Real>,
    s: faer::Col<Real>,
    buffer: MemBuffer,
    sigma: Vec<Real>,
}

impl ThinSvd {
    /// Buffers for an m x n matrix: the planar closed forms when m = 2, faer's SVD otherwise.
    pub fn new(rows: usize, cols: usize) -> Self {
        if rows == 2 { Self::build(rows, cols, true) } else { Self::general(rows, cols) }
    }

    /// Buffers for an m x n matrix decomposed by faer's SVD whatever its shape (the reference the planar
    /// closed forms are tested against).
    pub fn general(rows: usize, cols: usize) -> Self {
        Self::build(rows, cols, false)
    }

    fn build(rows: usize, cols: usize, planar: bool) -> Self {
        let k = rows.min(cols);
        let planar = planar.then(|| (PlanarSvd::new(cols), Matrix2xN::zeros(cols)));
        let (fr, fc) = if planar.is_some() { (0, 0) } else { (rows, cols) };
        let fk = fr.min(fc);
        let req = svd::svd_scratch::<Real>(
            fr,
            fc,
            ComputeSvdVectors::Thin,
            ComputeSvdVectors::Thin,
            Par::Seq,
            Default::default(),
        );
        Self {
            rows,
            cols,
            planar,
            a: Mat::zeros(fr, fc),
            u: Mat::zeros(fr, fk),
            v: Mat::zeros(fc, fk),
            s: faer::Col::zeros(fk),
            buffer: MemBuffer::new(req),
            sigma: vec![0.0; k],
        }
    }

    /// Decomposes `a`; read the result with [`ThinSvd::singular_values`], [`ThinSvd::u`], [`ThinSvd::v`].
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] for another shape, [`Error::SvdFailed`] for a non-finite entry or
    /// when faer's iteration does not converge.
    pub fn compute(&mut self, a: &DMatrix<Real>) -> Result<()> {
        crate::error::check_len("SVD rows", self.rows, a.nrows())?;
        crate::error::check_len("SVD columns", self.cols, a.ncols())?;
        if a.iter().any(|x| !x.is_finite()) {
            return Err(Error::SvdFailed);
        }
        if let Some((planar, buffer)) = &mut self.planar {
            buffer.copy_from(a);
            planar.compute(buffer)?;
            let k = self.sigma.len();
            self.sigma.copy_from_slice(&planar.sigma[..k]);
            return Ok(());
        }
        for r in 0..self.rows {
            for c in 0..self.cols {
                self.a[(r, c)] = a[(r, c)];
            }
        }
        svd::svd(
            self.a.as_ref(),
            self.s.as_mut().as_diagonal_mut(),
            Some(self.u.as_mut()),
            Some(self.v.as_mut()),
            Par::Seq,
            MemStack::new(&mut self.buffer),
            Default::default(),
        )
        .map_err(|_| Error::SvdFailed)?;
        for i in 0..self.sigma.len() {
            self.sigma[i] = self.s[i];
        }
        Ok(())
    }

    /// The singular values, largest first (`min(m, n)` of them).
    pub fn singular_values(&self) -> &[Real] {
        &self.sigma
    }

    /// Entry `(r, i)` of the left singular vectors (m x min(m, n)).
    pub fn u(&self, r: usize, i: usize) -> Real {
        match &self.planar {
            Some((p, _)) => p.u[(r, i)],
            None => self.u[(r, i)],
        }
    }

    /// Entry `(r, i)` of the right singular vectors (n x min(m, n)).
    pub fn v(&self, r: usize, i: usize) -> Real {
        match &self.planar {
            Some((p, _)) => p.v[(r, i)],
            None => self.v[(r, i)],
        }
    }
}
