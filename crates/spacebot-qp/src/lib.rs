#![doc = include_str!("../README.md")]

use nalgebra::{DMatrix, DVector};

/// Everything that can go wrong in `spacebot-qp`. An infeasible problem is not an error: it is
/// [`Status::Infeasible`], with a certificate.
#[derive(Debug, thiserror::Error, PartialEq)]
#[non_exhaustive]
pub enum Error {
    /// A problem or a row of the wrong size for this solver.
    #[error("{what} has size {got}, expected {expected}")]
    DimensionMismatch {
        /// What was passed.
        what: &'static str,
        /// The size the solver was built for.
        expected: usize,
        /// The size received.
        got: usize,
    },
    /// More constraint rows than the problem's capacity.
    #[error("the problem holds at most {capacity} constraint rows")]
    CapacityExceeded {
        /// The capacity given to [`Problem::new`].
        capacity: usize,
    },
    /// A NaN or an infinity in the problem data.
    #[error("{what}[{index}] is not finite ({value})")]
    NonFinite {
        /// Which part of the problem.
        what: &'static str,
        /// The first offending index (row-major for matrices).
        index: usize,
        /// The value.
        value: f64,
    },
    /// The Hessian is not symmetric positive definite (its Cholesky factorisation broke down).
    #[error("the Hessian is not positive definite (Cholesky pivot {pivot} = {value:e})")]
    NotPositiveDefinite {
        /// The pivot's index.
        pivot: usize,
        /// The pivot's value before its square root.
        value: f64,
    },
    /// The active-set iteration did not finish within its limit (never seen on the tested problems).
    #[error("no solution within {iterations} active-set iterations")]
    IterationLimit {
        /// The limit.
        iterations: usize,
    },
}

/// The result type of `spacebot-qp`.
pub type Result<T> = std::result::Result<T, Error>;

/// What a constraint row says.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// `a^T x = b`.
    Equality,
    /// `a^T x >= b`.
    Inequality,
}

/// A dense strictly convex quadratic program, `minimise 1/2 x^T H x + g^T x` subject to rows
/// `a_i^T x = b_i` or `a_i^T x >= b_i`, in buffers sized once: fill it in place every control period.
#[derive(Debug, Clone)]
pub struct Problem {
    /// The Hessian `H` (n x n), symmetric positive definite; only its lower triangle is read.
    pub hessian: DMatrix<f64>,
    /// The linear term `g` (n).
    pub gradient: DVector<f64>,
    rows: DMatrix<f64>,
    bounds: Vec<f64>,
    kinds: Vec<Kind>,
}

impl Problem {
    /// An empty problem in `n` variables with room for `capacity` constraint rows (`H = I`, `g = 0`).
    pub fn new(n: usize, capacity: usize) -> Self {
        Self {
            hessian: DMatrix::identity(n, n),
            gradient: DVector::zeros(n),
            rows: DMatrix::zeros(capacity, n),
            bounds: Vec::with_capacity(capacity),
            kinds: Vec::with_capacity(capacity),
        }
    }

    /// The number of variables.
    pub fn variables(&self) -> usize {
        self.gradient.len()
    }

    /// The constraint rows in use.
    pub fn rows(&self) -> usize {
        self.bounds.len()
    }

    /// Removes every constraint row (keeps `H` and `g`).
    pub fn clear_rows(&mut self) {
        self.bounds.clear();
        self.kinds.clear();
    }

    /// Appends a row `row^T x = bound` or `row^T x >= bound`; returns its index.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] for a row of another length, [`Error::CapacityExceeded`].
    pub fn push(&mut self, row: &[f64], bound: f64, kind: Kind) -> Result<usize> {
        if row.len() != self.variables() {
            return Err(Error::DimensionMismatch {
                what: "constraint row",
                expected: self.variables(),
                got: row.len(),
            });
        }
        let i = self.bounds.len();
        if i == self.rows.nrows() {
            return Err(Error::CapacityExceeded { capacity: self.rows.nrows() });
        }
        for (c, v) in row.iter().enumerate() {
            self.rows[(i, c)] = *v;
        }
        self.bounds.push(bound);
        self.kinds.push(kind);
        Ok(i)
    }

    /// Row `i`'s coefficients, bound and kind.
    pub fn row(
        &self,
        i: usize,
    ) -> (nalgebra::MatrixView<'_, f64, nalgebra::U1, nalgebra::Dyn, nalgebra::U1, nalgebra::Dyn>, f64, Kind) {
        (self.rows.row(i), self.bounds[i], self.kinds[i])
    }

    fn dot_row(&self, i: usize, x: &DVector<f64>) -> f64 {
        (0..x.len()).map(|c| self.rows[(i, c)] * x[c]).sum()
    }

    fn row_norm(&self, i: usize) -> f64 {
        (0..self.variables()).map(|c| self.rows[(i, c)].powi(2)).sum::<f64>().sqrt()
    }

    fn check(&self) -> Result<()> {
        let n = self.variables();
        let nonfinite =
            |what, values: &mut dyn Iterator<Item = f64>| match values.enumerate().find(|(_, v)| !v.is_finite()) {
                Some((index, value)) => Err(Error::NonFinite { what, index, value }),
                None => Ok(()),
            };
        if self.hessian.nrows() != n || self.hessian.ncols() != n {
            return Err(Error::DimensionMismatch {
                what: "Hessian",
                expected: n,
                got: self.hessian.nrows().max(self.hessian.ncols()),
            });
        }
        nonfinite("Hessian", &mut (0..n * n).map(|k| self.hessian[(k / n, k % n)]))?;
        nonfinite("gradient", &mut self.gradient.iter().copied())?;
        nonfinite("constraint rows", &mut (0..self.rows() * n).map(|k| self.rows[(k / n, k % n)]))?;
        nonfinite("bounds", &mut self.bounds.iter().copied())
    }
}

/// Tolerances of the solver (documented defaults).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerances {
    /// A row counts as violated when `a^T x - b < -feasibility (1 + |b| + |a| |x|)`.
    pub feasibility: f64,
    /// A row is linearly dependent on the active ones when the part of its transformed normal outside
    /// their span is below `dependence` times the whole.
    pub dependence: f64,
}

impl Default for Tolerances {
    fn default() -> Self {
        Self { feasibility: 1e-12, dependence: 1e-12 }
    }
}

/// How a solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    /// The minimiser is [`Solver::x`], its multipliers [`Solver::multipliers`].
    Optimal,
    /// No `x` satisfies the rows; [`Solver::certificate`] holds a Farkas certificate `y` (one entry per
    /// row, `y_i >= 0` on inequalities) with `sum_i y_i a_i = 0` and `sum_i y_i b_i > 0`.
    Infeasible,
}

/// The Goldfarb-Idnani dual active-set method for [`Problem`], with every buffer allocated by
/// [`Solver::new`]: a solve allocates nothing.
///
/// The method (Goldfarb and Idnani, Math. Programming 27, 1983) starts at the unconstrained minimiser
/// `-H^-1 g` and adds the most violated row (normalised by its norm) one at a time, keeping the active
/// normals' factorisation `J = L^-T Q`, `R` up to date by Givens rotations and dropping an active
/// inequality whenever its multiplier would turn negative. Every iterate is dual feasible, so the
/// first primal-feasible iterate is optimal. A violated row that no step can satisfy proves the
/// problem infeasible; the dual direction at that moment is the Farkas certificate.
#[derive(Debug, Clone)]
pub struct Solver {
    n: usize,
    capacity: usize,
    tolerances: Tolerances,
    l: DMatrix<f64>,
    j: DMatrix<f64>,
    r: DMatrix<f64>,
    x: DVector<f64>,
    d: DVector<f64>,
    z: DVector<f64>,
    step: DVector<f64>,
    active: Vec<usize>,
    u: Vec<f64>,
    is_active: Vec<bool>,
    multipliers: DVector<f64>,
    certificate: DVector<f64>,
    rows: usize,
    iterations: usize,
    objective: f64,
}

impl Solver {
    /// A solver for problems in `n` variables with up to `capacity` rows.
    pub fn new(n: usize, capacity: usize) -> Self {
        Self::with_tolerances(n, capacity, Tolerances::default())
    }

    /// A solver with given tolerances.
    pub fn with_tolerances(n: usize, capacity: usize, tolerances: Tolerances) -> Self {
        Self {
            n,
            capacity,
            tolerances,
            l: DMatrix::zeros(n, n),
            j: DMatrix::zeros(n, n),
            r: DMatrix::zeros(n, n),
            x: DVector::zeros(n),
            d: DVector::zeros(n),
            z: DVector::zeros(n),
            step: DVector::zeros(n),
            active: Vec::with_capacity(n),
            u: Vec::with_capacity(n),
            is_active: vec![false; capacity],
            multipliers: DVector::zeros(capacity),
            certificate: DVector::zeros(capacity),
            rows: 0,
            iterations: 0,
            objective: 0.0,
        }
    }

    /// The last solution (the last iterate after an infeasible or failed solve).
    pub fn x(&self) -> &DVector<f64> {
        &self.x
    }

    /// The multipliers of the last solve, one per row (0 for inactive rows, `>= 0` for inequalities):
    /// `H x + g = sum_i u_i a_i`.
    pub fn multipliers(&self) -> &[f64] {
        &self.multipliers.as_slice()[..self.rows]
    }

    /// The Farkas certificate of the last infeasible solve, one entry per row.
    pub fn certificate(&self) -> &[f64] {
        &self.certificate.as_slice()[..self.rows]
    }

    /// The rows active at the last solution, in the order they were added.
    pub fn active(&self) -> &[usize] {
        &self.active
    }

    /// Active-set iterations (rows added and dropped) of the last solve.
    pub fn iterations(&self) -> usize {
        self.iterations
    }

    /// The objective `1/2 x^T H x + g^T x` at the last solution.
    pub fn objective(&self) -> f64 {
        self.objective
    }

    /// Solves `problem`.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] for a problem of another size, [`Error::NonFinite`],
    /// [`Error::NotPositiveDefinite`], [`Error::IterationLimit`]. Infeasibility is [`Status::Infeasible`].
    pub fn solve(&mut self, problem: &Problem) -> Result<Status> {
        let n = self.n;
        if problem.variables() != n {
            return Err(Error::DimensionMismatch { what: "problem variables", expected: n, got: problem.variables() });
        }
        let m = problem.rows();
        if m > self.capacity {
            return Err(Error::DimensionMismatch { what: "problem rows", expected: self.capacity, got: m });
        }
        problem.check()?;
        self.rows = m;
        self.iterations = 0;
        self.active.clear();
        self.u.clear();
        self.is_active[..m].fill(false);
        self.multipliers.fill(0.0);
        self.certificate.fill(0.0);
        self.factor_hessian(&problem.hessian)?;
        // x = -H^-1 g = -J J^T g.
        self.d.gemv_tr(1.0, &self.j, &problem.gradient, 0.0);
        self.x.gemv(-1.0, &self.j, &self.d, 0.0);
        // Equalities first, in order; then the most violated inequality, until none is.
        let limit = 50 * (m + n) + 10;
        for p in 0..m {
            if problem.kinds[p] == Kind::Equality && self.add_row(problem, p, limit)? == Status::Infeasible {
                return self.finish(problem, Status::Infeasible);
            }
        }
        loop {
            let mut worst: Option<(usize, f64)> = None;
            let scale_x = self.x.norm();
            for p in 0..m {
                if problem.kinds[p] != Kind::Inequality || self.is_active[p] {
                    continue;
                }
                let norm = problem.row_norm(p);
                let s = problem.dot_row(p, &self.x) - problem.bounds[p];
                let tol = self.tolerances.feasibility * (1.0 + problem.bounds[p].abs() + norm * scale_x);
                if s < -tol {
                    let violation = -s / norm.max(f64::MIN_POSITIVE);
                    if worst.is_none_or(|(_, w)| violation > w) {
                        worst = Some((p, violation));
                    }
                }
            }
            let Some((p, _)) = worst else {
                return self.finish(problem, Status::Optimal);
            };
            if self.add_row(problem, p, limit)? == Status::Infeasible {
                return self.finish(problem, Status::Infeasible);
            }
        }
    }

    fn finish(&mut self, problem: &Problem, status: Status) -> Result<Status> {
        if status == Status::Optimal {
            for (k, &row) in self.active.iter().enumerate() {
                self.multipliers[row] = self.u[k];
            }
        }
        // 1/2 x^T H x + g^T x, with H's lower triangle.
        let n = self.n;
        let mut quad = 0.0;
        for a in 0..n {
            for b in 0..n {
                let h = if a >= b { problem.hessian[(a, b)] } else { problem.hessian[(b, a)] };
                quad += self.x[a] * h * self.x[b];
            }
        }
        self.objective = 0.5 * quad + problem.gradient.dot(&self.x);
        Ok(status)
    }

    /// Cholesky `H = L L^T` of the lower triangle, then `J = L^-T`.
    fn factor_hessian(&mut self, h: &DMatrix<f64>) -> Result<()> {
        let n = self.n;
        self.l.fill(0.0);
        for c in 0..n {
            let mut diag = h[(c, c)];
            for k in 0..c {
                diag -= self.l[(c, k)] * self.l[(c, k)];
            }
            if diag.is_nan() || diag <= 0.0 {
                return Err(Error::NotPositiveDefinite { pivot: c, value: diag });
            }
            let diag = diag.sqrt();
            self.l[(c, c)] = diag;
            for r in (c + 1)..n {
                let mut s = h[(r, c)];
                for k in 0..c {
                    s -= self.l[(r, k)] * self.l[(c, k)];
                }
                self.l[(r, c)] = s / diag;
            }
        }
        // L^-1 column by column (forward substitution), then J = (L^-1)^T.
        self.j.fill(0.0);
        for c in 0..n {
            for r in c..n {
                let mut s = if r == c { 1.0 } else { 0.0 };
                for k in c..r {
                    s -= self.l[(r, k)] * self.j[(c, k)];
                }
                // j[(c, r)] holds (L^-1)[(r, c)].
                self.j[(c, r)] = s / self.l[(r, r)];
            }
        }
        self.r.fill(0.0);
        Ok(())
    }

    /// Adds row `p` (violated, or an equality), dropping active inequalities on the way as the dual
    /// steps require. Returns `Infeasible` when no step can satisfy it.
    fn add_row(&mut self, problem: &Problem, p: usize, limit: usize) -> Result<Status> {
        let n = self.n;
        let equality = problem.kinds[p] == Kind::Equality;
        let mut u_p = 0.0;
        loop {
            self.iterations += 1;
            if self.iterations > limit {
                return Err(Error::IterationLimit { iterations: limit });
            }
            let q = self.active.len();
            // d = J^T a_p; z = J_2 d_2 (the primal direction); step = R^-1 d_1 (the dual one).
            for c in 0..n {
                self.d[c] = (0..n).map(|r| self.j[(r, c)] * problem.rows[(p, r)]).sum();
            }
            self.z.fill(0.0);
            for c in q..n {
                let dc = self.d[c];
                for r in 0..n {
                    self.z[r] += self.j[(r, c)] * dc;
                }
            }
            for i in (0..q).rev() {
                let mut s = self.d[i];
                for k in (i + 1)..q {
                    s -= self.r[(i, k)] * self.step[k];
                }
                self.step[i] = s / self.r[(i, i)];
            }
            let d_norm = self.d.norm();
            let d2: f64 = (q..n).map(|c| self.d[c] * self.d[c]).sum::<f64>().sqrt();
            let s_p = problem.dot_row(p, &self.x) - problem.bounds[p];
            let dependent = d2 <= self.tolerances.dependence * d_norm || d_norm == 0.0;
            // The full step t2 satisfies the row; the partial step t1 is the largest that keeps every
            // active inequality's multiplier non-negative.
            let t2 = if dependent { f64::INFINITY } else { -s_p / (d2 * d2) };
            let mut t1 = f64::INFINITY;
            let mut drop = None;
            for k in 0..q {
                if problem.kinds[self.active[k]] == Kind::Inequality && self.step[k] > 0.0 {
                    let t = self.u[k] / self.step[k];
                    if t < t1 {
                        t1 = t;
                        drop = Some(k);
                    }
                }
            }
            if equality && dependent {
                // A dependent equality: consistent with the active rows (then nothing to add) or not.
                let tol =
                    self.tolerances.feasibility * (1.0 + problem.bounds[p].abs() + problem.row_norm(p) * self.x.norm());
                if s_p.abs() <= tol {
                    return Ok(Status::Optimal);
                }
                self.write_certificate(p, s_p);
                return Ok(Status::Infeasible);
            }
            // An equality's multiplier has either sign: it takes the full step, moving towards its
            // bound from either side (t2 may be negative); only inequalities take partial steps.
            let t = if equality { t2 } else { t1.min(t2) };
            if !t.is_finite() {
                self.write_certificate(p, s_p);
                return Ok(Status::Infeasible);
            }
            if t2.is_finite() && (equality || t2 <= t1) {
                // Full step: the row becomes active.
                self.x.axpy(t, &self.z, 1.0);
                for k in 0..q {
                    self.u[k] -= t * self.step[k];
                }
                u_p += t;
                self.add_active(p, u_p);
                return Ok(Status::Optimal);
            }
            // Partial (or, for a dependent row, purely dual) step: drop the blocking inequality.
            if !dependent {
                self.x.axpy(t, &self.z, 1.0);
            }
            for k in 0..q {
                self.u[k] -= t * self.step[k];
            }
            u_p += t;
            if let Some(k) = drop {
                self.drop_active(k);
            }
        }
    }

    /// A Farkas certificate when row `p` (violated by `s_p`) is a combination of the active rows whose
    /// inequality coefficients are all non-positive: `y_p = 1`, `y_active = -step`.
    fn write_certificate(&mut self, p: usize, s_p: f64) {
        self.certificate.fill(0.0);
        // For an equality violated from above, the certificate takes the row with the opposite sign.
        let sign = if s_p > 0.0 { -1.0 } else { 1.0 };
        self.certificate[p] = sign;
        for (k, &row) in self.active.iter().enumerate() {
            self.certificate[row] = -sign * self.step[k];
        }
    }

    /// Appends row `p` with multiplier `u_p` to the active set: Givens rotations zero `d` below the
    /// active count (rotating `J`'s columns alike), and `d`'s head becomes `R`'s new column.
    fn add_active(&mut self, p: usize, u_p: f64) {
        let n = self.n;
        let q = self.active.len();
        for c in ((q + 1)..n).rev() {
            let (a, b) = (self.d[c - 1], self.d[c]);
            if b == 0.0 {
                continue;
            }
            let h = a.hypot(b);
            let (cos, sin) = (a / h, b / h);
            self.d[c - 1] = h;
            self.d[c] = 0.0;
            for r in 0..n {
                let (x, y) = (self.j[(r, c - 1)], self.j[(r, c)]);
                self.j[(r, c - 1)] = cos * x + sin * y;
                self.j[(r, c)] = -sin * x + cos * y;
            }
        }
        for i in 0..=q {
            self.r[(i, q)] = self.d[i];
        }
        self.active.push(p);
        self.u.push(u_p);
        self.is_active[p] = true;
    }

    /// Removes the active row at position `k`: `R` loses its column and is made triangular again by
    /// Givens rotations of its rows, applied to `J`'s columns alike.
    fn drop_active(&mut self, k: usize) {
        let n = self.n;
        let q = self.active.len();
        self.is_active[self.active[k]] = false;
        self.active.remove(k);
        self.u.remove(k);
        for c in k..(q - 1) {
            for i in 0..n {
                self.r[(i, c)] = self.r[(i, c + 1)];
            }
        }
        for i in 0..n {
            self.r[(i, q - 1)] = 0.0;
        }
        for c in k..(q - 1) {
            let (a, b) = (self.r[(c, c)], self.r[(c + 1, c)]);
            if b == 0.0 {
                continue;
            }
            let h = a.hypot(b);
            let (cos, sin) = (a / h, b / h);
            for col in c..(q - 1) {
                let (x, y) = (self.r[(c, col)], self.r[(c + 1, col)]);
                self.r[(c, col)] = cos * x + sin * y;
                self.r[(c + 1, col)] = -sin * x + cos * y;
            }
            self.r[(c + 1, c)] = 0.0;
            for r in 0..n {
                let (x, y) = (self.j[(r, c)], self.j[(r, c + 1)]);
                self.j[(r, c)] = cos * x + sin * y;
                self.j[(r, c + 1)] = -sin * x + cos * y;
            }
        }
    }
}
