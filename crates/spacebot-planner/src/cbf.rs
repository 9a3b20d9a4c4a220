//! Safety filters of the relaxed regime (issue 35): the discrete-time control-barrier-function filter
//! `cbf` (`cbf:P` around a nominal null-space policy `P`) and task priority, `priority`.
//!
//! Both choose the relaxed command of [`crate::relaxed`] itself, `phi_dot` and `v_dev`:
//! with `u = x_dot_des + K_e (x_des + s - x_e)` the task term of Eq. (4) at the period's start and `A`
//! the task pseudoinverse the simulator uses, the period starts at `q_dot = A (u + v_dev) + N_f phi_dot`
//! exactly, so the box on `phi_dot`, the rate bound and every row see the command the simulator runs.
//!
//! The rows, all linear in the command (docs/decisions.md, "The relaxed regime"):
//! * **hard barriers**, one per component and obstacle within the sensing range, on `h = d - d_min`:
//!   `h_next >= (1 - gamma) h`, linearized as `d + dt (-p_hat^T J_c q_dot + p_hat^T v_obs) >= (1 - gamma)
//!   (d - d_min) + d_min`, with `J_c` the generalized Jacobian of the component's closest point and
//!   `v_obs` the obstacle's velocity differenced from its last two observed positions. A clearance that
//!   starts below `d_min` (h < 0) must grow by `gamma |h|` in the period;
//! * **the recovery barrier**, the drive that makes the filter clear a static obstacle: the same row
//!   toward `d_r = d_s + recovery_margin`, soft, with one slack shared by its rows; for the hold task
//!   only (a task that moves has only to come through untouched, and the drive would push the
//!   end-effector out of its tube whenever an obstacle passes);
//! * **the tube**: the shift at the period's end `s + dt v_dev` in a polytope inscribed in the ball
//!   of radius `delta` less the present tracking error `|x_e - x_des - s|` and a margin (the closed
//!   loop tracks the shifted reference, whose shift moves on a straight segment in the period, so the
//!   polytope's corners bound every sub-step); soft, its slack weighted above tracking. The polytope
//!   is [`crate::kind::Point::ball_normals`]'s: a regular 16-gon in the plane, 42 faces in space;
//! * `|v_dev| <= V_DEV_MAX` (an inscribed polytope) and `|phi_dot_j| <= phi_max`; at `delta = 0`,
//!   `v_dev = 0` instead of both (no deviation: a null-space CBF).
//!
//! Both kinds of robot run the same filter ([`Filter::for_kind`]): in space `v_dev` is a 3-D shift of
//! the position (the orientation is tracked as the task holds it), the barrier rows take the
//! translation rows of each closest point's generalized Jacobian, and `u` is the 6-D task rate.
//!
//! `cbf` minimises `1/2 |q_dot - q_nom|_W^2` with `W = w_t (I - N_f) + N_f`: leaving the path costs
//! `w_t` times what moving in the null space does. The nominal is the policy's `phi_dot` with the
//! return drive `v_dev = -k_return s`. When the nominal satisfies every row it is returned unchanged.
//! A period whose hard barriers cannot all be met is solved again with an L1 and quadratic slack on
//! every hard barrier, weighted far above the tube's; such periods are counted
//! ([`FilterCounts::slackened`]). Every solution is then checked by a one-period look-ahead through the
//! model (the simulator's integrator, the obstacles moved at their differenced velocities): when a
//! clearance would fall below the barriers' floor, the hard rows are tightened by the shortfall and the
//! period solved again ([`FilterCounts::corrected`]), at most [`LOOKAHEAD_RETRIES`] times.
//!
//! `priority` solves the same rows as a hierarchy of set-based tasks, each level a QP that keeps what
//! the levels above reached: the obstacle sets (the hard barriers, as constraints), then the tube set
//! (its slack minimised), then the recovery set toward `d_r` (its slack minimised), then the
//! end-effector equality (the nominal, in `W`'s metric). The recovery sits below the tube: with it
//! above, most static episodes drove the end-effector out of its tube (71 of 100 development
//! episodes at 10 mm, docs/decisions.md).

use spacebot_dyn::MAX_JOINTS;
use spacebot_dyn::PropagationConfig;
use spacebot_dyn::math::{JointVector, Real};
use spacebot_geom::GeometryConfig;
use spacebot_qp::{Kind, Problem, Solver, Status};

use crate::kind::{PairDistance, Planar, Point, RobotKind, Target};
use crate::relaxed::V_DEV_MAX;
use crate::{FilterCounts, NullSpacePolicy, Observation};

/// The most component-obstacle pairs a period's barriers take (the nearest ones).
pub const MAX_PAIRS: usize = 24;

/// The radius of the ball inside the filters' polytope of the rate bound for points `P`, m/s:
/// `V_DEV_MAX` times the polytope's face distance ([`Point::ball_face`]): `V_DEV_MAX cos(pi / 16)`,
/// 98% of [`V_DEV_MAX`], in the plane, 93% in space. A nominal rate longer than this is taken at this
/// length before the filter checks it ([`within_rate_bound`]), so that a rate at the bound is not an
/// intervention.
pub fn rate_bound<P: Point>() -> Real {
    V_DEV_MAX * P::ball_face()
}

/// `v` scaled down to [`rate_bound`] if it is longer: a rate the filter's rate rows pass unchanged.
pub fn within_rate_bound<P: Point>(v: P) -> P {
    let (norm, bound) = (v.length(), rate_bound::<P>());
    if norm > bound { v * (bound / norm) } else { v }
}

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
    /// The margin the tube's polytope keeps inside `delta`, besides the tracking error, m.
    pub tube_margin: Real,
    /// Whether the recovery barrier drives the clearances up in the hold task (true: the filter
    /// clears a static obstacle itself). False leaves a safety layer only: the hard barriers, the
    /// tube and the bounds, so that the nominal's progress is its own (the RL environment's filter).
    pub recover: bool,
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
            recover: true,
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

/// What a period's rows need, computed once. The variables are `x = [phi_dot (n), v_dev (D), sigma_t,
/// sigma_r, sigma_h (one per hard barrier, slackened problems only)]`, `D` the task's translations (2
/// in the plane, 3 in space); the joint rates they give at the period's start are `q_dot = A u + A_p
/// v_dev + N phi_dot`, `A` the task pseudoinverse the simulator uses (damped near a singularity), `u`
/// the task rate with its error term (the orientation's too in space) and `A_p` the columns of `A`
/// the position's rate enters by, so that the rows see exactly the command the simulator runs.
struct Period<P> {
    n: usize,
    dt: Real,
    delta: Real,
    phi_max: Real,
    /// `A_p` (n x D) and `N_f` (n x n) at the period's start.
    pinv: [[Real; 3]; MAX_JOINTS],
    null: [[Real; MAX_JOINTS]; MAX_JOINTS],
    /// The task term's joint rates `A u`, rad/s.
    task: [Real; MAX_JOINTS],
    /// The shift `s`, m.
    shift: P,
    /// The tube polytope's face distance, m.
    tube_face: Real,
    /// The safe distance `d_s`, m.
    safe: Real,
    /// Whether the recovery barrier drives the clearances up (the hold task).
    recover: bool,
    /// How much the hard barriers are tightened, m (the look-ahead's correction).
    margin: Real,
    /// The joint angles and their limits, rad.
    q: [Real; MAX_JOINTS],
    q_min: [Real; MAX_JOINTS],
    q_max: [Real; MAX_JOINTS],
}

impl<P: Point> Period<P> {
    /// A pair's row `g^T q_dot` (`g = -J_c^T p_hat`) in the variables: the coefficients of `phi_dot`
    /// (`N g`) and of `v_dev` (`A_p^T g`), and the constant `g^T A u`.
    fn barrier(&self, g: &[Real; MAX_JOINTS], row: &mut [Real]) -> Real {
        let n = self.n;
        for a in 0..n {
            row[a] = (0..n).map(|b| self.null[b][a] * g[b]).sum();
        }
        for axis in 0..P::DIM {
            row[n + axis] = (0..n).map(|b| self.pinv[b][axis] * g[b]).sum();
        }
        (0..n).map(|b| g[b] * self.task[b]).sum::<Real>()
    }
}

/// The solver buffers, made at the first period (they need the robot).
struct Work<K: RobotKind> {
    joints: usize,
    geometry: K::Geometry,
    /// The settings the geometry and the look-ahead's propagator were made with.
    geometry_config: GeometryConfig,
    propagation: PropagationConfig,
    pairs: Vec<Pair>,
    candidates: Vec<(usize, usize, PairDistance<K::Point>)>,
    point_jacobian: K::PointJacobian,
    gradient: JointVector,
    /// The QP in (`phi_dot`, `v_dev`) and the two soft slacks (tube, recovery).
    problem: Problem,
    solver: Solver,
    /// The slackened QPs, one per number of hard barriers `k` (index `k - 1`): `k` slacks more.
    slackened: Vec<(Problem, Solver)>,
    x: Vec<Real>,
    previous: Vec<K::Point>,
    previous_time: Option<Real>,
    /// Each obstacle's differenced velocity, m/s.
    velocities: Vec<K::Point>,
    probe_phi: JointVector,
    /// The look-ahead: the simulator's integrator, a probe state and the obstacles moved along.
    propagator: K::Propagator,
    probe: K::State,
    moved: Vec<K::Obstacle>,
}

/// Rows per problem for points `P`: the tube's and the rate's polytopes, `D` equalities, the box, the
/// joint limits, the slacks' signs and caps, and two rows per pair plus its slack's sign.
fn rows<P: Point>() -> usize {
    2 * P::ball_normals().len() + P::DIM + 4 * MAX_JOINTS + 4 + 3 * MAX_PAIRS
}

/// A safety filter around a nominal null-space policy (none: `phi_dot = 0`), for a robot of kind `K`.
pub struct Filter<P, K: RobotKind = Planar> {
    nominal: Option<P>,
    method: Method,
    config: CbfConfig,
    name: String,
    work: Option<Box<Work<K>>>,
    nominal_phi: JointVector,
    counts: FilterCounts,
}

impl<P: NullSpacePolicy> Filter<P> {
    /// The filter `method` around `nominal` with `config`, for the planar robot ([`Filter::for_kind`]
    /// for either kind).
    ///
    /// # Errors
    /// [`crate::Error::InvalidConfig`] for a bad setting.
    pub fn new(nominal: Option<P>, method: Method, config: CbfConfig) -> crate::Result<Self> {
        Self::for_kind(nominal, method, config)
    }
}

impl<K: RobotKind, P: NullSpacePolicy<K>> Filter<P, K> {
    /// The filter `method` around `nominal` with `config`, for a robot of kind `K`.
    ///
    /// # Errors
    /// [`crate::Error::InvalidConfig`] for a bad setting.
    pub fn for_kind(nominal: Option<P>, method: Method, config: CbfConfig) -> crate::Result<Self> {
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
            counts: FilterCounts::default(),
        })
    }

    /// The settings.
    pub fn config(&self) -> &CbfConfig {
        &self.config
    }

    /// The same filter reported as `name` (a deployed agent trained inside the filter keeps its own
    /// name).
    pub fn named(self, name: impl Into<String>) -> Self {
        Self { name: name.into(), ..self }
    }

    /// The nominal policy, to be changed between periods (the RL environment sets the agent's command
    /// in it).
    pub fn nominal_mut(&mut self) -> Option<&mut P> {
        self.nominal.as_mut()
    }

    fn work(&mut self, observation: &Observation<'_, K>) -> crate::Result<&mut Work<K>> {
        let n = K::joints(observation.robot);
        let fresh = match &self.work {
            Some(w) => {
                w.joints != n
                    || w.geometry_config != observation.scenario.geometry
                    || w.propagation != observation.step.propagation
            }
            None => true,
        };
        if fresh {
            let base = n + K::Point::DIM + 2;
            let rows = rows::<K::Point>();
            self.work = Some(Box::new(Work {
                joints: n,
                geometry: K::geometry(observation.robot, &observation.scenario.geometry)?,
                geometry_config: observation.scenario.geometry,
                propagation: observation.step.propagation,
                pairs: Vec::with_capacity(MAX_PAIRS),
                candidates: Vec::with_capacity((MAX_JOINTS + 1) * crate::MAX_OBSTACLES),
                point_jacobian: K::point_jacobian_buffer(n),
                gradient: JointVector::zeros(n),
                problem: Problem::new(base, rows),
                solver: Solver::new(base, rows),
                slackened: (1..=MAX_PAIRS)
                    .map(|k| (Problem::new(base + k, rows), Solver::new(base + k, rows)))
                    .collect(),
                x: vec![0.0; base + MAX_PAIRS],
                previous: Vec::with_capacity(crate::MAX_OBSTACLES),
                previous_time: None,
                velocities: Vec::with_capacity(crate::MAX_OBSTACLES),
                probe_phi: JointVector::zeros(n),
                propagator: K::propagator(observation.robot, observation.step.propagation),
                probe: observation.state.clone(),
                moved: Vec::with_capacity(crate::MAX_OBSTACLES),
            }));
            self.nominal_phi = JointVector::zeros(n);
        }
        Ok(self.work.as_mut().expect("made above"))
    }
}

impl<K: RobotKind> Work<K> {
    /// The barrier pairs of this period (the nearest [`MAX_PAIRS`] within the sensing range) and the
    /// obstacles' differenced velocities.
    fn pairs(&mut self, observation: &Observation<'_, K>) -> crate::Result<()> {
        let frames = K::frames(observation.jacobian);
        let range = observation.scenario.geometry.sensing_range;
        let obstacles: &[K::Obstacle] = observation.obstacles;
        let t = observation.time;
        // The obstacles' velocities from their last two observed positions (zero at the first period).
        let dt_seen = self.previous_time.map(|p| t - p).filter(|d| *d > 0.0);
        let same = self.previous.len() == obstacles.len();
        self.velocities.clear();
        for (k, o) in obstacles.iter().enumerate() {
            self.velocities.push(match (dt_seen, same) {
                (Some(d), true) => (K::center(o) - self.previous[k]) / d,
                _ => K::Point::origin(),
            });
        }
        self.candidates.clear();
        for i in 0..=self.joints {
            for (k, o) in obstacles.iter().enumerate() {
                let c = K::pair_distance(&self.geometry, observation.robot, frames, i, o, k)?;
                if c.signed_distance < range && self.candidates.len() < self.candidates.capacity() {
                    self.candidates.push((i, k, c));
                }
            }
        }
        self.candidates.sort_unstable_by(|a, b| a.2.signed_distance.total_cmp(&b.2.signed_distance));
        self.pairs.clear();
        for &(component, k, c) in self.candidates.iter().take(MAX_PAIRS) {
            // The row -J_c^T p_hat.
            K::point_gradient(
                observation.jacobian,
                component,
                c.point,
                c.direction,
                -1.0,
                false,
                &mut self.point_jacobian,
                &mut self.gradient,
            )?;
            let mut row = [0.0; MAX_JOINTS];
            row[..self.joints].copy_from_slice(self.gradient.as_slice());
            let velocity = self.velocities[k];
            self.pairs.push(Pair { distance: c.signed_distance, row, obstacle_rate: c.direction.dot(&velocity) });
        }
        self.previous.clear();
        self.previous.extend(obstacles.iter().map(K::center));
        self.previous_time = Some(t);
        Ok(())
    }
}

/// What the objective of a problem is.
#[derive(Clone, Copy)]
enum Objective {
    /// The nominal in `W`'s metric, with the soft slacks' weights.
    Nominal,
    /// Priority level 2: the recovery slack, the nominal only as a tie-breaker.
    Obstacles,
    /// Priority level 1: the tube's slack.
    Tube,
}

/// The weight of the regularisation that makes the QP strictly convex in `phi_dot`'s part outside
/// the null space (which moves nothing) and in `v_dev` near a singularity.
const REGULARISATION: Real = 1e-6;

/// Fills `problem` with the period's objective and rows; `hard_slacks` adds a slack to each hard
/// barrier; `caps` bounds the tube's and the recovery's slacks from above (priority's fixed levels).
#[allow(clippy::too_many_arguments)]
fn build<P: Point>(
    problem: &mut Problem,
    period: &Period<P>,
    pairs: &[Pair],
    nominal: (&JointVector, P),
    config: &CbfConfig,
    objective: Objective,
    hard_slacks: bool,
    caps: (Option<Real>, Option<Real>),
) -> crate::Result<()> {
    let (n, dim) = (period.n, P::DIM);
    let (v0, tube, rec, hard0) = (n, n + dim, n + dim + 1, n + dim + 2);
    let vars = problem.variables();
    problem.hessian.fill(0.0);
    problem.gradient.fill(0.0);
    // 1/2 |q - q_nom|_W^2 with W = w_t (I - N) + N and q - q_nom = A dv + N dphi (A^T N = 0):
    // w_t |A dv|^2 + |N dphi|^2, plus the regularisation.
    let scale = match objective {
        Objective::Nominal => 1.0,
        Objective::Obstacles | Objective::Tube => 1e-6,
    };
    for a in 0..n {
        for b in 0..n {
            let reg = if a == b { REGULARISATION } else { 0.0 };
            problem.hessian[(a, b)] = scale * (period.null[a][b] + reg);
        }
    }
    for a in 0..dim {
        for b in 0..dim {
            let ata: Real = (0..n).map(|k| period.pinv[k][a] * period.pinv[k][b]).sum();
            let reg = if a == b { REGULARISATION } else { 0.0 };
            problem.hessian[(v0 + a, v0 + b)] = scale * (config.w_t * ata + reg);
        }
    }
    let (phi_nom, v_nom) = nominal;
    for a in 0..n + dim {
        let x_nom = |b: usize| if b < n { phi_nom[b] } else { v_nom.coords()[b - n] };
        problem.gradient[a] = -(0..n + dim).map(|b| problem.hessian[(a, b)] * x_nom(b)).sum::<Real>();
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
    for k in hard0..vars {
        problem.hessian[(k, k)] = config.hard_weight.1;
        problem.gradient[k] = config.hard_weight.0;
    }
    problem.clear_rows();
    let mut buffer = [0.0; MAX_JOINTS + 5 + MAX_PAIRS];
    let row = &mut buffer[..vars];
    let push = |problem: &mut Problem, row: &mut [Real], bound: Real, kind: Kind| -> crate::Result<()> {
        problem.push(row, bound, kind).map_err(qp_error)?;
        row.fill(0.0);
        Ok(())
    };
    let (dt, s) = (period.dt, period.shift);
    if period.delta == 0.0 {
        // The null-space regime: no deviation.
        for axis in 0..dim {
            row[v0 + axis] = 1.0;
            push(problem, row, 0.0, Kind::Equality)?;
        }
    } else {
        let face = P::ball_face();
        for m in P::ball_normals() {
            // The rate: m^T v <= V c, the polytope inscribed in the ball of radius V.
            for (axis, c) in m.coords().iter().enumerate() {
                row[v0 + axis] = -c;
            }
            push(problem, row, -V_DEV_MAX * face, Kind::Inequality)?;
            // The tube: m^T (s + dt v) <= face + 1e-3 sigma_t.
            for (axis, c) in m.coords().iter().enumerate() {
                row[v0 + axis] = -dt * c;
            }
            row[tube] = 1e-3;
            push(problem, row, m.dot(&s) - period.tube_face, Kind::Inequality)?;
        }
    }
    for a in 0..n {
        for sign in [1.0, -1.0] {
            row[a] = sign;
            push(problem, row, -period.phi_max, Kind::Inequality)?;
        }
    }
    // The joint limits, on the tube's slack (a joint stopped at its limit takes the end-effector off
    // its path): `dt q_dot_j <= gamma (q_max - margin - q_j)` and its mirror, `q_dot_j = row . x + c`.
    for j in 0..n {
        let mut g = [0.0; MAX_JOINTS];
        for sign in [-1.0, 1.0] {
            g[j] = sign * dt;
            let constant = period.barrier(&g, row);
            row[tube] = 1e-3;
            let room = if sign < 0.0 {
                period.q_max[j] - LIMIT_MARGIN - period.q[j]
            } else {
                period.q[j] - period.q_min[j] - LIMIT_MARGIN
            };
            push(problem, row, -LIMIT_GAMMA * room - constant, Kind::Inequality)?;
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
    for (p, pair) in pairs.iter().enumerate() {
        // Hard: g^T q >= -gamma (d - d_min) / dt - p^T v_obs, with g^T q = coefficients . x + g^T A u.
        let constant = period.barrier(&pair.row, row);
        if hard_slacks {
            row[hard0 + p] = 1e-3 / dt;
        }
        let bound =
            -config.gamma * (pair.distance - config.d_min) / dt - pair.obstacle_rate - constant + period.margin / dt;
        push(problem, row, bound, Kind::Inequality)?;
        if hard_slacks {
            row[hard0 + p] = 1.0;
            push(problem, row, 0.0, Kind::Inequality)?;
        }
        // Recovery toward d_r = d_s + margin, soft: the hold task's drive (a task that moves only has
        // to come through without touching anything).
        if !period.recover {
            continue;
        }
        let constant = period.barrier(&pair.row, row);
        row[rec] = 1e-3 / dt;
        let d_r = period.safe + config.recovery_margin;
        let bound = -config.recovery_gamma * (pair.distance - d_r) / dt - pair.obstacle_rate - constant;
        push(problem, row, bound, Kind::Inequality)?;
    }
    Ok(())
}

fn qp_error(e: spacebot_qp::Error) -> crate::Error {
    crate::Error::InvalidConfig { message: format!("the safety filter's QP: {e}") }
}

fn policy_error(name: &str, e: crate::Error) -> crate::Error {
    crate::Error::Policy { policy: name.to_owned(), message: e.to_string() }
}

impl<K: RobotKind, P: NullSpacePolicy<K>> Filter<P, K> {
    /// The filtered relaxed command into `phi_dot` and `v_dev`.
    fn filter(
        &mut self,
        observation: &Observation<'_, K>,
        phi_dot: &mut JointVector,
        v_dev: &mut K::Point,
    ) -> crate::Result<()> {
        let n = K::joints(observation.robot);
        let dim = K::Point::DIM;
        self.work(observation)?;
        // The nominal: the policy's command (or standing still) and the return drive.
        let mut v_nom = K::Point::origin();
        match self.nominal.as_mut() {
            Some(p) => p.act_relaxed(observation, &mut self.nominal_phi, &mut v_nom)?,
            None => self.nominal_phi.fill(0.0),
        }
        let relaxed = observation.tube > 0.0;
        // A nominal rate at the bound is taken at the polytope's ([`rate_bound`]), not changed by the QP: a
        // relaxed policy's rate passes whole when it is safe (zero, and so unchanged, for the others).
        v_nom = within_rate_bound(v_nom);
        v_nom = if relaxed {
            crate::relaxed::clamp_rate(v_nom - observation.shift * self.config.return_gain)
        } else {
            K::Point::origin()
        };
        let config = self.config;
        let method = self.method;
        let work = self.work.as_mut().expect("made by work()");
        work.pairs(observation)?;
        let jac = observation.jacobian;
        let frames = K::frames(jac);
        let step = observation.step;
        let mut null = [[0.0; MAX_JOINTS]; MAX_JOINTS];
        for a in 0..n {
            for b in 0..n {
                null[a][b] = K::null_projector(jac)[(a, b)];
            }
        }
        let (mut pinv, mut task) = ([[0.0; 3]; MAX_JOINTS], [0.0; MAX_JOINTS]);
        let target = Target::<K> {
            position: step.x_des,
            velocity: step.xdot_des,
            orientation: step.orientation,
            angular_velocity: step.angular_velocity,
        };
        K::task_term(jac, &target, step.propagation.k_e, &mut task[..n], &mut pinv[..n]);
        let tracking = (K::end_effector(frames) - step.x_des).length();
        let tube_face = (observation.tube - tracking - config.tube_margin).max(0.0) * K::Point::ball_face();
        let (q_min, q_max) = K::joint_limits(observation.robot);
        let mut period = Period {
            n,
            dt: step.dt,
            delta: observation.tube,
            phi_max: observation.phi_max,
            pinv,
            null,
            task,
            shift: observation.shift,
            tube_face,
            safe: observation.safe_distance,
            recover: config.recover && matches!(observation.scenario.task, crate::TaskSpec::Hold),
            margin: 0.0,
            q: fixed(K::q(observation.state).as_slice()),
            q_min: fixed(q_min.as_slice()),
            q_max: fixed(q_max.as_slice()),
        };
        self.counts.periods += 1;
        let pairs = &work.pairs[..];
        let nominal = (&self.nominal_phi, v_nom);
        build(&mut work.problem, &period, pairs, nominal, &config, Objective::Nominal, false, (None, None))?;
        // The nominal passes through unchanged when it meets every row (its slacks at zero).
        for a in 0..n {
            work.x[a] = self.nominal_phi[a];
        }
        work.x[n..n + dim].copy_from_slice(v_nom.coords());
        work.x[n + dim] = 0.0;
        work.x[n + dim + 1] = 0.0;
        if satisfies(&work.problem, &work.x[..n + dim + 2]) {
            phi_dot.copy_from(&self.nominal_phi);
            *v_dev = v_nom;
            return Ok(());
        }
        self.counts.interventions += 1;
        let Self { work, nominal_phi, counts, .. } = self;
        let work = work.as_mut().expect("made by work()");
        // The floor no clearance may fall through in this period: the barriers' envelope
        // `(1 - gamma) (d - d_min) + d_min` of the nearest pair (a clearance below d_min may not fall).
        let floor = work
            .pairs
            .iter()
            .map(|p| (1.0 - config.gamma) * (p.distance - config.d_min) + config.d_min)
            .fold(Real::INFINITY, Real::min)
            .min(work.pairs.iter().map(|p| p.distance).fold(Real::INFINITY, Real::min));
        let mut best: Option<(Real, [Real; MAX_JOINTS + 3])> = None;
        for attempt in 0..=LOOKAHEAD_RETRIES {
            let Some(mut candidate) = solve_period(work, counts, &period, nominal_phi, v_nom, method, &config)? else {
                break;
            };
            if !relaxed {
                candidate[n..n + dim].fill(0.0);
            }
            if work.pairs.is_empty() {
                best = Some((Real::INFINITY, candidate));
                break;
            }
            let predicted = work.lookahead(observation, &candidate[..n + dim], period.phi_max);
            if best.is_none_or(|(b, _)| predicted > b) {
                best = Some((predicted, candidate));
            }
            if predicted >= floor - 1e-9 {
                break;
            }
            if attempt < LOOKAHEAD_RETRIES {
                // The linearization let the clearance fall by this much more than the barrier allows.
                counts.corrected += 1;
                period.margin += floor - predicted + 1e-5;
            }
        }
        let Some((predicted, x)) = best else {
            // Nothing solved (never seen): stand still in the null space, no deviation.
            counts.failed += 1;
            phi_dot.fill(0.0);
            *v_dev = K::Point::origin();
            return Ok(());
        };
        // If every solution still falls through the floor, standing still may be safer.
        let mut x = x;
        if predicted < floor - 1e-9 {
            let still = [0.0; MAX_JOINTS + 3];
            if work.lookahead(observation, &still[..n + dim], period.phi_max) > predicted {
                x = still;
            }
        }
        for a in 0..n {
            phi_dot[a] = x[a].clamp(-period.phi_max, period.phi_max);
        }
        *v_dev = if relaxed { K::Point::from_fn(|d| x[n + d]) } else { K::Point::origin() };
        Ok(())
    }
}

/// Solves the period's problem by the filter's method, falling back to the slackened problem
/// (counted in `counts`); the solution's `phi_dot` and `v_dev`, or `None` when nothing solved.
fn solve_period<K: RobotKind>(
    work: &mut Work<K>,
    counts: &mut FilterCounts,
    period: &Period<K::Point>,
    phi_nom: &JointVector,
    v_nom: K::Point,
    method: Method,
    config: &CbfConfig,
) -> crate::Result<Option<[Real; MAX_JOINTS + 3]>> {
    let (n, dim) = (period.n, K::Point::DIM);
    let pairs = &work.pairs[..];
    let nominal = (phi_nom, v_nom);
    let mut out = [0.0; MAX_JOINTS + 3];
    let solved = match method {
        Method::Cbf => {
            build(&mut work.problem, period, pairs, nominal, config, Objective::Nominal, false, (None, None))?;
            solve(&mut work.solver, &work.problem)?
        }
        Method::Priority => {
            let mut ok = false;
            let mut caps = (None, None);
            let levels = [Objective::Tube, Objective::Obstacles, Objective::Nominal];
            for (level, objective) in levels.into_iter().enumerate() {
                build(&mut work.problem, period, pairs, nominal, config, objective, false, caps)?;
                ok = solve(&mut work.solver, &work.problem)?;
                if !ok {
                    break;
                }
                let x = work.solver.x();
                // Keep what this level reached (with a hair of room for rounding).
                match level {
                    0 => caps.0 = Some(x[n + dim] * (1.0 + 1e-9) + 1e-9),
                    1 => caps.1 = Some(x[n + dim + 1] * (1.0 + 1e-9) + 1e-9),
                    _ => {}
                }
            }
            ok
        }
    };
    if solved {
        out[..n + dim].copy_from_slice(&work.solver.x().as_slice()[..n + dim]);
        return Ok(Some(out));
    }
    if pairs.is_empty() {
        return Ok(None);
    }
    // The hard barriers conflict: every one gets a slack, weighted far above the tube's.
    counts.slackened += 1;
    let (problem, solver) = &mut work.slackened[pairs.len() - 1];
    build(problem, period, pairs, nominal, config, Objective::Nominal, true, (None, None))?;
    if !solve(solver, problem)? {
        return Ok(None);
    }
    out[..n + dim].copy_from_slice(&solver.x().as_slice()[..n + dim]);
    Ok(Some(out))
}

/// The first `n` entries of `values` in a fixed array.
fn fixed(values: &[Real]) -> [Real; MAX_JOINTS] {
    let mut out = [0.0; MAX_JOINTS];
    out[..values.len()].copy_from_slice(values);
    out
}

/// How far from its limits the joint-limit barriers keep each joint, rad (1 degree).
const LIMIT_MARGIN: Real = 0.017453292519943295;

/// The joint-limit barriers' `gamma`.
const LIMIT_GAMMA: Real = 0.3;

/// Times the look-ahead may send a period back with tighter barriers.
pub const LOOKAHEAD_RETRIES: usize = 3;

impl<K: RobotKind> Work<K> {
    /// The smallest signed distance over the coming period's sub-steps under the command `x`
    /// (`phi_dot`, then `v_dev`), simulated through the model with the obstacles moving at their
    /// differenced velocities, m; `-inf` if the look-ahead fails.
    fn lookahead(&mut self, observation: &Observation<'_, K>, x: &[Real], phi_max: Real) -> Real {
        let n = self.joints;
        let mut phi = [0.0; MAX_JOINTS];
        for a in 0..n {
            phi[a] = x[a].clamp(-phi_max, phi_max);
        }
        let phi_dot = &mut self.probe_phi;
        phi_dot.as_mut_slice().copy_from_slice(&phi[..n]);
        let v = K::Point::from_fn(|d| x[n + d]);
        let step = observation.step;
        K::copy_state(observation.state, &mut self.probe);
        let (geometry, moved, velocities) = (&self.geometry, &mut self.moved, &self.velocities);
        moved.clear();
        moved.extend_from_slice(observation.obstacles);
        let mut min = Real::INFINITY;
        let robot = observation.robot;
        let report =
            K::step(&mut self.propagator, robot, &mut self.probe, &step.target(v), phi_dot, step.dt, |time, frames| {
                for ((o, seen), v) in moved.iter_mut().zip(observation.obstacles).zip(velocities) {
                    K::set_center(o, K::center(seen) + *v * time);
                }
                match K::min_signed_distance(geometry, robot, frames, moved) {
                    Ok(d) => {
                        min = min.min(d);
                        std::ops::ControlFlow::Continue(())
                    }
                    Err(_) => {
                        min = Real::NEG_INFINITY;
                        std::ops::ControlFlow::Break(())
                    }
                }
            });
        if report.is_err() { Real::NEG_INFINITY } else { min }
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

impl<K: RobotKind, P: NullSpacePolicy<K>> NullSpacePolicy<K> for Filter<P, K> {
    fn name(&self) -> &str {
        &self.name
    }

    fn act(&mut self, observation: &Observation<'_, K>, phi_dot: &mut JointVector) -> crate::Result<()> {
        let mut v_dev = K::Point::origin();
        self.act_relaxed(observation, phi_dot, &mut v_dev)
    }

    fn act_relaxed(
        &mut self,
        observation: &Observation<'_, K>,
        phi_dot: &mut JointVector,
        v_dev: &mut K::Point,
    ) -> crate::Result<()> {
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
}
