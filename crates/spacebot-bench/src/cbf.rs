//! Safety filters of the relaxed regime (issue 35): the discrete-time control-barrier-function filter
//! `cbf` (`cbf:P` around a nominal null-space policy `P`) and task priority, `priority`.
//!
//! Both choose the joint rates `q_dot` of the coming period, and through them the relaxed command of
//! [`spacebot_planner::relaxed`]: with `u = x_dot_des + K_e (x_des + s - x_e)` the task term of Eq. (4)
//! at the period's start, `v_dev = J_f q_dot - u` and `phi_dot = N_f q_dot`, so that the simulator's
//! mode (b) starts the period at `q_dot` exactly (where `J_f`'s pseudoinverse is not damped).
//!
//! The rows, all linear in `q_dot` (docs/decisions.md, "The relaxed regime", has the derivation):
//! * **hard barriers**, one per component and obstacle within the sensing range, on `h = d - d_min`:
//!   `h_next >= (1 - gamma) h`, linearized as `d + dt (-p_hat^T J_c q_dot + p_hat^T v_obs) >= (1 - gamma)
//!   (d - d_min) + d_min`, with `J_c` the generalized Jacobian of the component's closest point and
//!   `v_obs` the obstacle's velocity differenced from its last two observed positions. A clearance that
//!   starts below `d_min` (h < 0) must grow by `gamma |h|` in the period;
//! * **the recovery barrier**, the drive that makes the filter clear a static obstacle: the same row
//!   toward `d_r = d_s + recovery_margin`, soft, with one slack shared by its rows;
//! * **the tube**: the shift at the period's end `s + dt v_dev` in a regular polygon inscribed in the
//!   disc of radius `delta` less the present tracking error `|x_e - x_des - s|` and a margin (the
//!   closed loop tracks the shifted reference, whose shift moves on a straight segment in the
//!   period, so the polygon's corners bound every sub-step); soft, its slack weighted above tracking;
//! * `|v_dev| <= V_DEV_MAX` (an inscribed polygon), `|phi_dot_j| <= phi_max`; at `delta = 0`,
//!   `J_f q_dot = u` instead of both tube rows (no deviation).
//!
//! `cbf` minimises `1/2 (q_dot - q_nom)^T W (q_dot - q_nom)` with `W = w_t (I - N_f) + N_f`: leaving the
//! path costs `w_t` times what moving in the null space does. The nominal is the policy's `phi_dot`
//! with the return drive `v_dev = -k_return s`. When the nominal satisfies every row it is returned
//! unchanged. A period whose hard barriers cannot all be met is solved again with an L1 and quadratic
//! slack on every hard barrier, weighted far above the tube's; such periods are counted
//! ([`FilterCounts::slackened`]).
//!
//! `priority` solves the same rows as three levels, each a QP that keeps what the levels above
//! reached: the obstacle set (the hard and the recovery barriers' slack), then the tube set (its
//! slack), then the end-effector equality (the nominal, in `W`'s metric).

use spacebot_dyn::math::{JointVector, Matrix2xN, Real, Vec2};
use spacebot_dyn::{BodyId, MAX_JOINTS};
use spacebot_geom::{ComponentDistance, Obstacle, RobotGeometry};
use spacebot_planner::relaxed::V_DEV_MAX;
use spacebot_planner::{FilterCounts, NullSpacePolicy, Observation};
use spacebot_qp::{Kind, Problem, Solver, Status};

/// The most component-obstacle pairs a period's barriers take (the nearest ones).
pub const MAX_PAIRS: usize = 24;

/// Sides of the polygons that stand for the tube's disc and the rate's bound.
const SIDES: usize = 16;

/// The settings of the filters. The defaults were chosen on the development family
/// (docs/decisions.md, "The relaxed regime").
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CbfConfig {
    /// The hard barriers' floor `d_min`, m.
    pub d_min: Real,
    /// The hard barriers' `gamma` in (0, 1].
    pub gamma: Real,
    /// The recovery target above `d_s`, m: the drive pushes clearances to `d_s + recovery_margin`.
    pub recovery_margin: Real,
    /// The recovery barrier's `gamma` in (0, 1].
    pub recovery_gamma: Real,
    /// The weight `w_t` of leaving the path against moving in the null space.
    pub w_t: Real,
    /// The return drive's gain `k_return`, 1/s: the nominal `v_dev = -k_return s`.
    pub return_gain: Real,
    /// Linear and quadratic weights of the recovery slack (per mm of clearance).
    pub recovery_weight: (Real, Real),
    /// Linear and quadratic weights of the tube's slack (per mm).
    pub tube_weight: (Real, Real),
    /// Linear and quadratic weights of a hard barrier's slack (per mm) in a slackened period.
    pub hard_weight: (Real, Real),
    /// The margin the tube's polygon keeps inside `delta`, besides the tracking error, m.
    pub tube_margin: Real,
}

impl Default for CbfConfig {
    fn default() -> Self {
        Self {
            d_min: 0.002,
            gamma: 0.3,
            recovery_margin: 0.001,
            recovery_gamma: 0.5,
            w_t: 1e3,
            return_gain: 1.0,
            recovery_weight: (1.0, 1.0),
            tube_weight: (1e3, 1e3),
            hard_weight: (1e6, 1e6),
            tube_margin: 1e-5,
        }
    }
}

impl CbfConfig {
    /// Checks every setting.
    ///
    /// # Errors
    /// [`crate::Error::InvalidConfig`] naming the setting.
    pub fn validate(&self) -> crate::Result<()> {
        let bad = |what: &str, v: Real| {
            Err(crate::Error::InvalidConfig { message: format!("the filter's {what} = {v} is out of range") })
        };
        let positive = |v: Real| v.is_finite() && v > 0.0;
        let unit = |v: Real| v.is_finite() && v > 0.0 && v <= 1.0;
        if !(self.d_min.is_finite() && self.d_min >= 0.0) {
            return bad("d_min", self.d_min);
        }
        if !unit(self.gamma) {
            return bad("gamma", self.gamma);
        }
        if !unit(self.recovery_gamma) {
            return bad("recovery_gamma", self.recovery_gamma);
        }
        if !(self.recovery_margin.is_finite() && self.recovery_margin >= 0.0) {
            return bad("recovery_margin", self.recovery_margin);
        }
        if !positive(self.w_t) {
            return bad("w_t", self.w_t);
        }
        if !(self.return_gain.is_finite() && self.return_gain >= 0.0) {
            return bad("return_gain", self.return_gain);
        }
        for (what, (a, b)) in [
            ("recovery_weight", self.recovery_weight),
            ("tube_weight", self.tube_weight),
            ("hard_weight", self.hard_weight),
        ] {
            if !(a.is_finite() && a >= 0.0 && positive(b)) {
                return bad(what, a.min(b));
            }
        }
        if !(self.tube_margin.is_finite() && self.tube_margin >= 0.0) {
            return bad("tube_margin", self.tube_margin);
        }
        Ok(())
    }
}

/// Which method: the CBF filter, or the three-level task priority.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// One QP: the nominal in `W`'s metric, soft tube and recovery, hard barriers.
    Cbf,
    /// Three QPs: obstacles, then the tube, then the end-effector.
    Priority,
}

/// One barrier pair of a period: the clearance, the row `-p_hat^T J_c` and the obstacle's own rate.
#[derive(Debug, Clone, Copy)]
struct Pair {
    distance: Real,
    row: [Real; MAX_JOINTS],
    obstacle_rate: Real,
}

/// What a period's rows need, computed once.
struct Period {
    n: usize,
    dt: Real,
    delta: Real,
    phi_max: Real,
    /// `J_f` and `N_f` at the period's start.
    j: [[Real; MAX_JOINTS]; 2],
    null: [[Real; MAX_JOINTS]; MAX_JOINTS],
    /// The task term `u` and the shift `s`, m/s and m.
    u: Vec2,
    shift: Vec2,
    /// The tube polygon's face distance, m.
    tube_face: Real,
    /// The safe distance `d_s`, m.
    safe: Real,
}

/// The solver buffers, made at the first period (they need the robot).
struct Work {
    geometry: RobotGeometry,
    pairs: Vec<Pair>,
    candidates: Vec<(usize, ComponentDistance)>,
    point_jacobian: Matrix2xN,
    /// The QP in `q_dot` and the two soft slacks (tube, recovery).
    problem: Problem,
    solver: Solver,
    /// The slackened QPs, one per number of hard barriers `k` (index `k - 1`): `k` slacks more.
    slackened: Vec<(Problem, Solver)>,
    q_nom: Vec<Real>,
    x: Vec<Real>,
    previous: Vec<Vec2>,
    previous_time: Option<Real>,
}

/// Rows per problem: tube and rate polygons, two equalities, the box, the slacks' signs, and two rows
/// per pair plus its slack's sign.
const ROWS: usize = 2 * SIDES + 2 + 2 * MAX_JOINTS + 2 + 3 * MAX_PAIRS + 2;

/// A safety filter around a nominal null-space policy (none: `phi_dot = 0`).
pub struct Filter<P> {
    nominal: Option<P>,
    method: Method,
    config: CbfConfig,
    name: String,
    work: Option<Box<Work>>,
    nominal_phi: JointVector,
    nominal_v: Vec2,
    counts: FilterCounts,
}

impl<P: NullSpacePolicy> Filter<P> {
    /// The filter `method` around `nominal` with `config`.
    ///
    /// # Errors
    /// [`crate::Error::InvalidConfig`] for a bad setting.
    pub fn new(nominal: Option<P>, method: Method, config: CbfConfig) -> crate::Result<Self> {
        config.validate()?;
        let prefix = match method {
            Method::Cbf => "cbf",
            Method::Priority => "priority",
        };
        let name = match &nominal {
            Some(p) => format!("{prefix}:{}", p.name()),
            None => prefix.to_owned(),
        };
        Ok(Self {
            nominal,
            method,
            config,
            name,
            work: None,
            nominal_phi: JointVector::zeros(0),
            nominal_v: Vec2::zeros(),
            counts: FilterCounts::default(),
        })
    }

    /// The settings.
    pub fn config(&self) -> &CbfConfig {
        &self.config
    }

    fn work(&mut self, observation: &Observation<'_>) -> crate::Result<&mut Work> {
        let n = observation.robot.joints();
        let fresh = match &self.work {
            Some(w) => w.point_jacobian.ncols() != n || w.geometry.config() != &observation.scenario.geometry,
            None => true,
        };
        if fresh {
            let base = n + 2;
            self.work = Some(Box::new(Work {
                geometry: RobotGeometry::new(observation.scenario.geometry)?,
                pairs: Vec::with_capacity(MAX_PAIRS),
                candidates: Vec::with_capacity((MAX_JOINTS + 1) * spacebot_planner::MAX_OBSTACLES),
                point_jacobian: Matrix2xN::zeros(n),
                problem: Problem::new(base, ROWS),
                solver: Solver::new(base, ROWS),
                slackened: (1..=MAX_PAIRS)
                    .map(|k| (Problem::new(base + k, ROWS), Solver::new(base + k, ROWS)))
                    .collect(),
                q_nom: vec![0.0; n],
                x: vec![0.0; base + MAX_PAIRS],
                previous: Vec::with_capacity(spacebot_planner::MAX_OBSTACLES),
                previous_time: None,
            }));
            self.nominal_phi = JointVector::zeros(n);
        }
        Ok(self.work.as_mut().expect("made above"))
    }
}

impl Work {
    /// The barrier pairs of this period (the nearest [`MAX_PAIRS`] within the sensing range) and the
    /// obstacles' differenced velocities.
    fn pairs(&mut self, observation: &Observation<'_>) -> crate::Result<()> {
        let frames = observation.jacobian.frames();
        let range = observation.scenario.geometry.sensing_range;
        let obstacles: &[Obstacle] = observation.obstacles;
        let t = observation.time;
        // The obstacles' velocities from their last two observed positions (zero at the first period).
        let dt_seen = self.previous_time.map(|p| t - p).filter(|d| *d > 0.0);
        let same = self.previous.len() == obstacles.len();
        self.candidates.clear();
        for i in 0..=observation.robot.joints() {
            for (k, o) in obstacles.iter().enumerate() {
                let c = self.geometry.pair_distance(frames, i, o, k);
                if c.signed_distance < range && self.candidates.len() < self.candidates.capacity() {
                    self.candidates.push((i, c));
                }
            }
        }
        self.candidates.sort_unstable_by(|a, b| a.1.signed_distance.total_cmp(&b.1.signed_distance));
        self.pairs.clear();
        for (component, c) in self.candidates.iter().take(MAX_PAIRS) {
            let component = *component;
            let k = c.nearest.unwrap_or(0);
            observation.jacobian.point_jacobian(
                BodyId::from_component(component),
                c.robot_point,
                &mut self.point_jacobian,
            )?;
            let mut row = [0.0; MAX_JOINTS];
            for (j, r) in row.iter_mut().enumerate().take(self.point_jacobian.ncols()) {
                *r = -(c.direction.x * self.point_jacobian[(0, j)] + c.direction.y * self.point_jacobian[(1, j)]);
            }
            let velocity = match (dt_seen, same) {
                (Some(d), true) => (obstacles[k].center - self.previous[k]) / d,
                _ => Vec2::zeros(),
            };
            self.pairs.push(Pair { distance: c.signed_distance, row, obstacle_rate: c.direction.dot(&velocity) });
        }
        self.previous.clear();
        self.previous.extend(obstacles.iter().map(|o| o.center));
        self.previous_time = Some(t);
        Ok(())
    }
}

/// The unit normal of side `k` of the polygons.
fn normal(k: usize) -> Vec2 {
    let a = 2.0 * std::f64::consts::PI * k as Real / SIDES as Real;
    Vec2::new(a.cos(), a.sin())
}

/// What the objective of a problem is.
#[derive(Clone, Copy)]
enum Objective {
    /// The nominal in `W`'s metric, with the soft slacks' weights.
    Nominal,
    /// Priority level 1: the recovery slack, the nominal only as a tie-breaker.
    Obstacles,
    /// Priority level 2: the tube's slack.
    Tube,
}

/// Fills `problem` with the period's objective and rows; `hard_slacks` adds a slack to each hard
/// barrier; `caps` bounds the tube's and the recovery's slacks from above (priority's fixed levels).
fn build(
    problem: &mut Problem,
    period: &Period,
    pairs: &[Pair],
    q_nom: &[Real],
    config: &CbfConfig,
    objective: Objective,
    hard_slacks: bool,
    caps: (Option<Real>, Option<Real>),
) -> crate::Result<()> {
    let n = period.n;
    let (tube, rec) = (n, n + 1);
    let vars = problem.variables();
    let mut row = [0.0; MAX_JOINTS + 2 + MAX_PAIRS];
    let row = &mut row[..vars];
    problem.hessian.fill(0.0);
    problem.gradient.fill(0.0);
    // W = w_t (I - N) + N = w_t I - (w_t - 1) N.
    let w_t = config.w_t;
    let scale = match objective {
        Objective::Nominal => 1.0,
        Objective::Obstacles | Objective::Tube => 1e-6,
    };
    for a in 0..n {
        for b in 0..n {
            let w = if a == b { w_t } else { 0.0 } - (w_t - 1.0) * period.null[a][b];
            problem.hessian[(a, b)] = scale * w;
        }
    }
    for a in 0..n {
        problem.gradient[a] = -(0..n).map(|b| problem.hessian[(a, b)] * q_nom[b]).sum::<Real>();
    }
    let (tube_w, rec_w) = match objective {
        Objective::Nominal => (config.tube_weight, config.recovery_weight),
        Objective::Obstacles => ((1e-6, 1e-6), (1.0, 1.0)),
        Objective::Tube => ((1.0, 1.0), (1e-6, 1e-6)),
    };
    problem.hessian[(tube, tube)] = tube_w.1;
    problem.gradient[tube] = tube_w.0;
    problem.hessian[(rec, rec)] = rec_w.1;
    problem.gradient[rec] = rec_w.0;
    for k in 0..vars - n - 2 {
        problem.hessian[(n + 2 + k, n + 2 + k)] = config.hard_weight.1;
        problem.gradient[n + 2 + k] = config.hard_weight.0;
    }
    problem.clear_rows();
    let push = |problem: &mut Problem, row: &mut [Real], bound: Real, kind: Kind| -> crate::Result<()> {
        problem.push(row, bound, kind).map_err(qp_error)?;
        row.fill(0.0);
        Ok(())
    };
    row.fill(0.0);
    let (dt, u, s) = (period.dt, period.u, period.shift);
    if period.delta == 0.0 {
        for axis in 0..2 {
            row[..n].copy_from_slice(&period.j[axis][..n]);
            push(problem, row, u[axis], Kind::Equality)?;
        }
    } else {
        let rate_face = V_DEV_MAX * (std::f64::consts::PI / SIDES as Real).cos();
        for k in 0..SIDES {
            let m = normal(k);
            // n^T J q = n^T (v_dev + u): the rate `-n^T J q >= -n^T u - V cos`.
            for j in 0..n {
                row[j] = -(m.x * period.j[0][j] + m.y * period.j[1][j]);
            }
            push(problem, row, -m.dot(&u) - rate_face, Kind::Inequality)?;
            // The tube: n^T (s + dt (J q - u)) <= face + 1e-3 sigma_t.
            for j in 0..n {
                row[j] = -dt * (m.x * period.j[0][j] + m.y * period.j[1][j]);
            }
            row[tube] = 1e-3;
            push(problem, row, m.dot(&(s - u * dt)) - period.tube_face, Kind::Inequality)?;
        }
    }
    for a in 0..n {
        for sign in [1.0, -1.0] {
            for b in 0..n {
                row[b] = sign * period.null[a][b];
            }
            push(problem, row, -period.phi_max, Kind::Inequality)?;
        }
    }
    for (slot, cap) in [(tube, caps.0), (rec, caps.1)] {
        row[slot] = 1.0;
        push(problem, row, 0.0, Kind::Inequality)?;
        if let Some(cap) = cap {
            row[slot] = -1.0;
            push(problem, row, -cap, Kind::Inequality)?;
        }
    }
    let d_r_margin = config.recovery_margin;
    for (p, pair) in pairs.iter().enumerate() {
        // Hard: -p^T J q >= -gamma (d - d_min) / dt - p^T v_obs.
        row[..n].copy_from_slice(&pair.row[..n]);
        if hard_slacks {
            row[n + 2 + p] = 1e-3 / dt;
        }
        push(problem, row, -config.gamma * (pair.distance - config.d_min) / dt - pair.obstacle_rate, Kind::Inequality)?;
        if hard_slacks {
            row[n + 2 + p] = 1.0;
            push(problem, row, 0.0, Kind::Inequality)?;
        }
        // Recovery toward d_r = d_s + margin, soft.
        row[..n].copy_from_slice(&pair.row[..n]);
        row[rec] = 1e-3 / dt;
        let d_r = period.safe + d_r_margin;
        push(problem, row, -config.recovery_gamma * (pair.distance - d_r) / dt - pair.obstacle_rate, Kind::Inequality)?;
    }
    Ok(())
}

fn qp_error(e: spacebot_qp::Error) -> crate::Error {
    crate::Error::InvalidConfig { message: format!("the safety filter's QP: {e}") }
}

fn policy_error(name: &str, e: crate::Error) -> spacebot_planner::Error {
    spacebot_planner::Error::Policy { policy: name.to_owned(), message: e.to_string() }
}

impl<P: NullSpacePolicy> Filter<P> {
    /// The filtered relaxed command into `phi_dot` and `v_dev`.
    fn filter(
        &mut self,
        observation: &Observation<'_>,
        phi_dot: &mut JointVector,
        v_dev: &mut Vec2,
    ) -> crate::Result<()> {
        let n = observation.robot.joints();
        self.work(observation)?;
        // The nominal: the policy's command (or standing still) and the return drive.
        let mut v_nom = Vec2::zeros();
        match self.nominal.as_mut() {
            Some(p) => p.act_relaxed(observation, &mut self.nominal_phi, &mut v_nom).map_err(crate::Error::from)?,
            None => self.nominal_phi.fill(0.0),
        }
        let relaxed = observation.tube > 0.0;
        if relaxed {
            v_nom = spacebot_planner::relaxed::clamp_rate(v_nom - observation.shift * self.config.return_gain);
        } else {
            v_nom = Vec2::zeros();
        }
        self.nominal_v = v_nom;
        let config = self.config;
        let method = self.method;
        let work = self.work.as_mut().expect("made by work()");
        work.pairs(observation)?;
        let jac = observation.jacobian;
        let frames = jac.frames();
        let step = observation.step;
        let u = step.xdot_des + (step.x_des - frames.end_effector) * step.propagation.k_e;
        let mut null = [[0.0; MAX_JOINTS]; MAX_JOINTS];
        for (a, row) in null.iter_mut().enumerate().take(n) {
            for (b, v) in row.iter_mut().enumerate().take(n) {
                *v = jac.null_projector()[(a, b)];
            }
        }
        let mut j = [[0.0; MAX_JOINTS]; 2];
        for (axis, row) in j.iter_mut().enumerate() {
            for (b, v) in row.iter_mut().enumerate().take(n) {
                *v = jac.j_f()[(axis, b)];
            }
        }
        let tracking = (frames.end_effector - step.x_des).norm();
        let tube_face =
            (observation.tube - tracking - config.tube_margin).max(0.0) * (std::f64::consts::PI / SIDES as Real).cos();
        let period = Period {
            n,
            dt: step.dt,
            delta: observation.tube,
            phi_max: observation.phi_max,
            j,
            null,
            u,
            shift: observation.shift,
            tube_face,
            safe: observation.safe_distance,
        };
        // q_nom = J^+ (u + v_nom) + N phi_nom: what the simulator would run from the nominal.
        let pinv = jac.task_pinv();
        let task = u + v_nom;
        for a in 0..n {
            work.q_nom[a] = pinv[(a, 0)] * task.x
                + pinv[(a, 1)] * task.y
                + (0..n).map(|b| null[a][b] * self.nominal_phi[b]).sum::<Real>();
        }
        self.counts.periods += 1;
        let pairs = &work.pairs[..];
        build(&mut work.problem, &period, pairs, &work.q_nom, &config, Objective::Nominal, false, (None, None))?;
        // The nominal passes through unchanged when it meets every row (its slacks at zero).
        work.x[..n].copy_from_slice(&work.q_nom);
        work.x[n] = 0.0;
        work.x[n + 1] = 0.0;
        if satisfies(&work.problem, &work.x[..n + 2]) {
            phi_dot.copy_from(&self.nominal_phi);
            *v_dev = v_nom;
            return Ok(());
        }
        self.counts.interventions += 1;
        let solved = match method {
            Method::Cbf => solve(&mut work.solver, &work.problem)?,
            Method::Priority => {
                let mut ok = false;
                let mut caps = (None, None);
                for (level, objective) in
                    [Objective::Obstacles, Objective::Tube, Objective::Nominal].into_iter().enumerate()
                {
                    build(&mut work.problem, &period, pairs, &work.q_nom, &config, objective, false, caps)?;
                    ok = solve(&mut work.solver, &work.problem)?;
                    if !ok {
                        break;
                    }
                    let x = work.solver.x();
                    // Keep what this level reached (with a hair of room for rounding).
                    match level {
                        0 => caps.1 = Some(x[n + 1] * (1.0 + 1e-9) + 1e-9),
                        1 => caps.0 = Some(x[n] * (1.0 + 1e-9) + 1e-9),
                        _ => {}
                    }
                }
                ok
            }
        };
        let x_from = if solved {
            work.x[..n].copy_from_slice(&work.solver.x().as_slice()[..n]);
            true
        } else if !pairs.is_empty() {
            // The hard barriers conflict: every one gets a slack, weighted far above the tube's.
            self.counts.slackened += 1;
            let (problem, solver) = &mut work.slackened[pairs.len() - 1];
            build(problem, &period, pairs, &work.q_nom, &config, Objective::Nominal, true, (None, None))?;
            let ok = solve(solver, problem)?;
            if ok {
                work.x[..n].copy_from_slice(&solver.x().as_slice()[..n]);
            }
            ok
        } else {
            false
        };
        if !x_from {
            // Nothing solved (never seen): stand still in the null space, no deviation.
            self.counts.failed += 1;
            phi_dot.fill(0.0);
            *v_dev = Vec2::zeros();
            return Ok(());
        }
        let q = &work.x[..n];
        for a in 0..n {
            phi_dot[a] = (0..n).map(|b| null[a][b] * q[b]).sum::<Real>();
        }
        *v_dev = if relaxed {
            let jq = Vec2::new(
                (0..n).map(|b| period.j[0][b] * q[b]).sum::<Real>(),
                (0..n).map(|b| period.j[1][b] * q[b]).sum::<Real>(),
            );
            jq - u
        } else {
            Vec2::zeros()
        };
        Ok(())
    }
}

/// Whether `x` meets every row of `problem` (to 1e-10 in the row's units).
fn satisfies(problem: &Problem, x: &[Real]) -> bool {
    (0..problem.rows()).all(|i| {
        let (row, bound, kind) = problem.row(i);
        let value: Real = row.iter().zip(x).map(|(a, b)| a * b).sum();
        match kind {
            Kind::Equality => (value - bound).abs() <= 1e-10,
            Kind::Inequality => value >= bound - 1e-10,
        }
    })
}

/// Solves; `false` when infeasible.
fn solve(solver: &mut Solver, problem: &Problem) -> crate::Result<bool> {
    Ok(solver.solve(problem).map_err(qp_error)? == Status::Optimal)
}

impl<P: NullSpacePolicy> NullSpacePolicy for Filter<P> {
    fn name(&self) -> &str {
        &self.name
    }

    fn act(&mut self, observation: &Observation<'_>, phi_dot: &mut JointVector) -> spacebot_planner::Result<()> {
        let mut v_dev = Vec2::zeros();
        self.act_relaxed(observation, phi_dot, &mut v_dev)
    }

    fn act_relaxed(
        &mut self,
        observation: &Observation<'_>,
        phi_dot: &mut JointVector,
        v_dev: &mut Vec2,
    ) -> spacebot_planner::Result<()> {
        self.filter(observation, phi_dot, v_dev).map_err(|e| policy_error(&self.name, e))
    }

    fn filter_counts(&self) -> FilterCounts {
        self.counts
    }

    fn reset(&mut self) {
        if let Some(p) = self.nominal.as_mut() {
            p.reset();
        }
        if let Some(w) = self.work.as_mut() {
            w.previous.clear();
            w.previous_time = None;
        }
        self.counts = FilterCounts::default();
    }

    fn decision_period(&self) -> usize {
        1
    }
}
