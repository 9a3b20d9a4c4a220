//! The interface of a learned null-space policy, in one place: the state it reads ([`StateKind`],
//! written by a [`StateWriter`]), the fixed scale of its network inputs ([`observation_scale`]), what its
//! action means ([`ActionKind`]) and how many control periods each decision is held for. The RL
//! environment, the trainer, the deployed model and the distillation all go through an [`Interface`],
//! so that a model reads in deployment exactly what it read in training.

use spacebot_dyn::GeneralizedJacobian;
use spacebot_dyn::math::{JointVector, Real, Vec2};

use crate::error::Result;
use crate::kind::{Coords, Planar, Point, RobotKind};
use crate::policy::Observation;

/// Which state a learned policy sees.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum StateKind {
    /// The paper's state of Eq. (13): `[q_m, q_m_dot, p_0, ..., p_n]`, `4n + 2` numbers.
    #[default]
    Paper,
    /// Eq. (13) followed by, for every component `i = 0..n`, the rate `n . grad_q d_i` (m/rad) at which its
    /// clearance changes along the unit null vector `n` of `J_f` (signed so that `det([J_f; n^T]) > 0`;
    /// zero with no obstacle): `4n + 2 + n + 1` numbers (18 for 3 joints). One redundant joint only; the
    /// natural state for [`ActionKind::NullSpeed`].
    NullSpaceRates,
    /// [`StateKind::NullSpaceRates`] followed by, for every component `i = 0..n`, its margin to the safe
    /// distance in units of it, `(||p_i|| - d_s) / d_s` (`p_i` saturated at the sensing range, so the
    /// margin is at most `range / d_s - 1`; `-1` on contact): `4n + 2 + 2 (n + 1)` numbers (22 for 3
    /// joints). The clearances are in Eq. (13) only as the norms of the `p_i`; with the margins and the
    /// rates side by side, how far a motion along the curve is from success is one division away.
    NullSpaceMargins,
    /// [`StateKind::NullSpaceMargins`] followed by, for every component `i = 0..n`, the rate (m/s) at
    /// which the obstacles' own motion changes its clearance, `u_i . v_j` (`u_i` the unit vector from
    /// the component's closest point to its nearest obstacle `j`, `v_j` that obstacle's velocity; zero
    /// with no obstacle or on contact), then the end-effector's progress along its line, the fraction
    /// of the task's time elapsed (0 for a held end-effector): `4n + 2 + 3 (n + 1) + 1` numbers (27 for
    /// 3 joints). For moving obstacles (issue 24): what is coming, and how much is left.
    NullSpaceMotion,
    /// [`StateKind::NullSpaceMotion`] followed by the relaxed regime's own numbers (issue 37): the tube's
    /// radius `delta` (m), the shift `s` of the tracked reference (2, m) and the rate `v_dev` it moved
    /// at over the last period (2, m/s); then, for every component `i = 0..n`, the closest approach of
    /// its nearest obstacle with the arm held: the time `t*` (s, in `[0, CLOSEST_APPROACH_HORIZON]`)
    /// at which that obstacle, moving on at its present velocity, comes nearest to the component's
    /// present closest point, then the miss distance there as a margin to `d_s` in its units,
    /// `(clamp(miss, 0, range) - d_s) / d_s` (`t* = 0` and the saturated margin with no obstacle in
    /// range): `4n + 2 + 3 (n + 1) + 1 + 5 + 2 (n + 1)` numbers (40 for 3 joints). The component's
    /// closest point is held, not its shape: the miss distance is the point's, exact for a point and
    /// an upper bound of the component's.
    RelaxedMotion,
}

/// How far ahead [`StateKind::RelaxedMotion`]'s closest approach looks, s.
pub const CLOSEST_APPROACH_HORIZON: Real = 10.0;

impl StateKind {
    /// Every kind, in a fixed order.
    pub const ALL: [Self; 5] =
        [Self::Paper, Self::NullSpaceRates, Self::NullSpaceMargins, Self::NullSpaceMotion, Self::RelaxedMotion];

    /// The name in configuration files and reports.
    pub fn name(self) -> &'static str {
        match self {
            Self::Paper => "paper",
            Self::NullSpaceRates => "null-space-rates",
            Self::NullSpaceMargins => "null-space-margins",
            Self::NullSpaceMotion => "null-space-motion",
            Self::RelaxedMotion => "relaxed-motion",
        }
    }

    /// The kind of a name.
    ///
    /// # Errors
    /// [`crate::Error::InvalidScenario`] naming the known kinds.
    pub fn from_name(name: &str) -> Result<Self> {
        Self::ALL.into_iter().find(|k| k.name() == name).ok_or_else(|| crate::Error::InvalidScenario {
            message: format!(
                "unknown state kind `{name}` (known: paper, null-space-rates, null-space-margins, null-space-motion, \
                 relaxed-motion)"
            ),
        })
    }

    /// The state length for a planar robot with `joints` joints.
    pub fn len(self, joints: usize) -> usize {
        self.len_in(joints, 2)
    }

    /// The state length for a robot with `joints` joints whose points have `dim` coordinates (2 in the
    /// plane, 3 in space): Eq. (13)'s `2 n + dim (n + 1)`, then each kind's additions (the relaxed
    /// kind's shift and its rate have `dim` numbers each).
    pub fn len_in(self, joints: usize, dim: usize) -> usize {
        let paper = 2 * joints + dim * (joints + 1);
        match self {
            Self::Paper => paper,
            Self::NullSpaceRates => paper + joints + 1,
            Self::NullSpaceMargins => paper + 2 * (joints + 1),
            Self::NullSpaceMotion => paper + 3 * (joints + 1) + 1,
            Self::RelaxedMotion => paper + 5 * (joints + 1) + 2 + 2 * dim,
        }
    }
}

impl StateKind {
    /// The true bounds of every number of the state, `(low, high)`, for a robot whose joints are limited
    /// to `[q_min, q_max]`, a sensing range and a safe distance (m): the joint angles within their
    /// limits, each `p_i` component within the sensing range, each margin within `[-1, range / d_s - 1]`
    /// and the progress within `[0, 1]`; the rates (of the joints, of the clearances along the null
    /// vector and of the obstacles' motion) have no finite bound and read infinite.
    pub fn bounds(
        self,
        q_min: &[Real],
        q_max: &[Real],
        sensing_range: Real,
        safe_distance: Real,
    ) -> (Vec<Real>, Vec<Real>) {
        self.bounds_in(2, q_min, q_max, sensing_range, safe_distance)
    }

    /// [`StateKind::bounds`] for a robot whose points have `dim` coordinates.
    pub fn bounds_in(
        self,
        dim: usize,
        q_min: &[Real],
        q_max: &[Real],
        sensing_range: Real,
        safe_distance: Real,
    ) -> (Vec<Real>, Vec<Real>) {
        let n = q_min.len();
        let mut low = q_min.to_vec();
        let mut high = q_max.to_vec();
        low.extend(std::iter::repeat_n(Real::NEG_INFINITY, n));
        high.extend(std::iter::repeat_n(Real::INFINITY, n));
        // A saturated `p_i` is a unit direction times the range, so its components and norm may exceed
        // the range by a few units in the last place: the bounds of the `p_i` and the margins are
        // widened by 1e-12 relative.
        let widen = |v: Real| v + v.abs() * 1e-12;
        low.extend(std::iter::repeat_n(-widen(sensing_range), dim * (n + 1)));
        high.extend(std::iter::repeat_n(widen(sensing_range), dim * (n + 1)));
        if self != Self::Paper {
            low.extend(std::iter::repeat_n(Real::NEG_INFINITY, n + 1));
            high.extend(std::iter::repeat_n(Real::INFINITY, n + 1));
        }
        let margin_high = widen((sensing_range - safe_distance) / safe_distance);
        if matches!(self, Self::NullSpaceMargins | Self::NullSpaceMotion | Self::RelaxedMotion) {
            low.extend(std::iter::repeat_n(-1.0, n + 1));
            high.extend(std::iter::repeat_n(margin_high, n + 1));
        }
        if matches!(self, Self::NullSpaceMotion | Self::RelaxedMotion) {
            low.extend(std::iter::repeat_n(Real::NEG_INFINITY, n + 1));
            high.extend(std::iter::repeat_n(Real::INFINITY, n + 1));
            low.push(0.0);
            high.push(1.0);
        }
        if self == Self::RelaxedMotion {
            // delta, then the shift and its rate (bounded by the tube and V_DEV_MAX only up to the
            // period in which the episode ends: read as unbounded).
            low.push(0.0);
            high.push(crate::relaxed::MAX_DELTA);
            low.extend(std::iter::repeat_n(Real::NEG_INFINITY, 2 * dim));
            high.extend(std::iter::repeat_n(Real::INFINITY, 2 * dim));
            for _ in 0..=n {
                low.extend([0.0, -1.0]);
                high.extend([CLOSEST_APPROACH_HORIZON, margin_high]);
            }
        }
        (low, high)
    }
}

/// Writes the state of a [`StateKind`] for a kind of robot (the plane by default), allocation-free
/// after construction.
#[derive(Debug, Clone)]
pub struct StateWriter<K: RobotKind = Planar> {
    kind: StateKind,
    point_jacobian: K::PointJacobian,
    gradient: JointVector,
    null: JointVector,
}

impl StateWriter<Planar> {
    /// A writer for `kind` and a planar robot with `joints` joints.
    pub fn new(kind: StateKind, joints: usize) -> Self {
        Self::for_robot(kind, joints)
    }
}

impl<K: RobotKind> StateWriter<K> {
    /// A writer for `kind` and a robot of this kind with `joints` joints.
    pub fn for_robot(kind: StateKind, joints: usize) -> Self {
        Self {
            kind,
            point_jacobian: K::point_jacobian_buffer(joints),
            gradient: JointVector::zeros(joints),
            null: JointVector::zeros(joints),
        }
    }

    /// The kind.
    pub fn kind(&self) -> StateKind {
        self.kind
    }

    /// The state length.
    pub fn len(&self) -> usize {
        self.kind.len_in(self.gradient.len(), K::Point::DIM)
    }

    /// Always false: a state has at least the joint angles.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Writes the state of `observation` into `out`.
    ///
    /// # Errors
    /// [`crate::Error::Geom`] if `out` does not have [`StateWriter::len`] entries or the robot has another
    /// number of joints; the Jacobian's errors.
    pub fn write(&mut self, observation: &Observation<'_, K>, out: &mut [Real]) -> Result<()> {
        let n = self.gradient.len();
        if K::joints(observation.robot) != n || out.len() != self.len() {
            return Err(spacebot_geom::Error::DimensionMismatch { expected: self.len(), got: out.len() }.into());
        }
        let paper = observation.state_len();
        observation.write_state(&mut out[..paper])?;
        if self.kind == StateKind::Paper {
            return Ok(());
        }
        // At a singular state the null vector is undefined: no motion along it, every rate 0.
        let null = &mut self.null;
        let defined = K::with_null_vector(observation.jacobian, |v| null.copy_from_slice(v))?.is_some();
        let components = K::components(observation.clearances);
        for i in 0..components {
            let c = K::nearest(observation.clearances, i);
            if !defined || c.obstacle.is_none() {
                out[paper + i] = 0.0;
                continue;
            }
            // grad_q d_i = -J_p^T u_i (the envelope theorem, see spacebot-bench's GPM).
            K::point_gradient(
                observation.jacobian,
                i,
                c.point,
                c.direction,
                -1.0,
                false,
                &mut self.point_jacobian,
                &mut self.gradient,
            )?;
            out[paper + i] = (0..n).map(|j| self.null[j] * self.gradient[j]).sum();
        }
        if matches!(self.kind, StateKind::NullSpaceMargins | StateKind::NullSpaceMotion | StateKind::RelaxedMotion) {
            let d_s = observation.safe_distance;
            if !(d_s.is_finite() && d_s > 0.0) {
                return Err(spacebot_geom::Error::InvalidConfig {
                    field: "safe_distance",
                    value: d_s,
                    reason: "must be finite and > 0",
                }
                .into());
            }
            let margins = paper + n + 1;
            for i in 0..components {
                out[margins + i] = (K::nearest(observation.clearances, i).p.length() - d_s) / d_s;
            }
        }
        if matches!(self.kind, StateKind::NullSpaceMotion | StateKind::RelaxedMotion) {
            let (rates, progress) = (paper + 2 * (n + 1), paper + 3 * (n + 1));
            let t = observation.time;
            let specs = &observation.scenario.obstacles;
            for i in 0..components {
                let c = K::nearest(observation.clearances, i);
                out[rates + i] = match c.obstacle.and_then(|j| specs.get(j)) {
                    Some(spec) if !c.collides => c.direction.dot(&spec.motion.velocity(t)),
                    _ => 0.0,
                };
            }
            out[progress] = match observation.scenario.task {
                crate::TaskSpec::Line { duration, .. } => (t / duration).clamp(0.0, 1.0),
                crate::TaskSpec::Hold => 0.0,
            };
        }
        if self.kind == StateKind::RelaxedMotion {
            let dim = K::Point::DIM;
            let tube = StateKind::NullSpaceMotion.len_in(n, dim);
            out[tube] = observation.tube;
            out[tube + 1..tube + 1 + dim].copy_from_slice(observation.shift.coords());
            out[tube + 1 + dim..tube + 1 + 2 * dim].copy_from_slice(observation.v_dev.coords());
            let approach = tube + 1 + 2 * dim;
            let (d_s, range, t) =
                (observation.safe_distance, observation.scenario.geometry.sensing_range, observation.time);
            for i in 0..components {
                let c = K::nearest(observation.clearances, i);
                let nearest = c
                    .obstacle
                    .and_then(|j| Some((observation.obstacles.get(j)?, observation.scenario.obstacles.get(j)?)));
                let (time, miss) = match nearest {
                    Some((obstacle, spec)) => {
                        closest_approach_of(c.point, K::center(obstacle), spec.motion.velocity(t), K::radius(obstacle))
                    }
                    None => (0.0, range),
                };
                out[approach + 2 * i] = time;
                out[approach + 1 + 2 * i] = (miss.clamp(0.0, range) - d_s) / d_s;
            }
        }
        Ok(())
    }
}

/// The closest approach of a disc of radius `radius` at `center` moving at `velocity` (m, m/s) to the
/// fixed point `point`, within [`CLOSEST_APPROACH_HORIZON`]: the time `t*` (s) and the distance from
/// the point to the disc then (m, negative inside it). `t* = 0` for a disc at rest or moving away.
pub fn closest_approach(point: Vec2, center: Vec2, velocity: Vec2, radius: Real) -> (Real, Real) {
    closest_approach_of(point, center, velocity, radius)
}

/// [`closest_approach`] of a disc or a sphere (any kind's points).
pub fn closest_approach_of<P: Point>(point: P, center: P, velocity: P, radius: Real) -> (Real, Real) {
    let relative = center - point;
    let speed2 = velocity.length_squared();
    let time =
        if speed2 > 0.0 { (-relative.dot(&velocity) / speed2).clamp(0.0, CLOSEST_APPROACH_HORIZON) } else { 0.0 };
    (time, (relative + velocity * time).length() - radius)
}

/// What a learned policy's action means.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ActionKind {
    /// The paper's Eq. (7): `a` in `[-1, 1]^n`, `phi_dot = phi_max a`, projected by `N_f`.
    #[default]
    Joint,
    /// One number `s` in `[-1, 1]`: `phi_dot = phi_max s n / ||n||_inf` with `n` the unit null vector of
    /// `J_f` (one redundant joint only). The fastest motion along the self-motion curve allowed by the
    /// bounds, in the direction and at the fraction `s` the policy chooses; `N_f phi_dot = phi_dot`. A
    /// subset of the paper's actions: the ones that do not waste speed outside the null space.
    NullSpeed,
    /// One of three decisions `s` in `{-1, 0, +1}` (the number given is rounded to the nearest):
    /// `phi_dot = s phi_max sign(n)` componentwise, full speed along the null vector (the box corner
    /// the feasibility oracle walks, `phi_max ||n||_1` along `n`), against it, or standing still.
    /// A learner of it outputs one score per decision ([`ActionKind::head_len`]); one redundant joint only.
    NullSpeedDiscrete,
    /// The relaxed command on the relaxed planners' grid (issue 37): one of 15 decisions, given as its
    /// index `k` in `0..15` (the number given is rounded to the nearest and clipped). The null decision
    /// is [`DISCRETE_SPEEDS`]`[k % 3]`, moved as [`ActionKind::NullSpeedDiscrete`] moves it; the shift
    /// rate is [`crate::relaxed::shift_rate`]`(k / 3, RELAXED_DIRECTIONS, s, dt)`: 0 the return drive
    /// toward the path, 1 to 4 the bound's rate toward +x, +y, -x and -y. At `delta = 0` the simulator
    /// ignores the rate. One redundant joint only.
    RelaxedDiscrete,
}

/// The decisions of [`ActionKind::NullSpeedDiscrete`], in the order of a discrete learner's outputs.
pub const DISCRETE_SPEEDS: [Real; 3] = [-1.0, 0.0, 1.0];

/// The shift directions of [`ActionKind::RelaxedDiscrete`] (those of the relaxed planners' default
/// grid).
pub const RELAXED_DIRECTIONS: usize = 4;

/// The decisions of [`ActionKind::RelaxedDiscrete`]: three null decisions times the return drive and
/// [`RELAXED_DIRECTIONS`] rates.
pub const RELAXED_DECISIONS: usize = DISCRETE_SPEEDS.len() * (RELAXED_DIRECTIONS + 1);

impl ActionKind {
    /// Every kind, in a fixed order.
    pub const ALL: [Self; 4] = [Self::Joint, Self::NullSpeed, Self::NullSpeedDiscrete, Self::RelaxedDiscrete];

    /// The name in configuration files and reports.
    pub fn name(self) -> &'static str {
        match self {
            Self::Joint => "joint",
            Self::NullSpeed => "null-speed",
            Self::NullSpeedDiscrete => "null-speed-discrete",
            Self::RelaxedDiscrete => "relaxed-discrete",
        }
    }

    /// The kind of a name.
    ///
    /// # Errors
    /// [`crate::Error::InvalidScenario`] naming the known kinds.
    pub fn from_name(name: &str) -> Result<Self> {
        Self::ALL.into_iter().find(|k| k.name() == name).ok_or_else(|| crate::Error::InvalidScenario {
            message: format!(
                "unknown action kind `{name}` (known: joint, null-speed, null-speed-discrete, relaxed-discrete)"
            ),
        })
    }

    /// The action length for a robot with `joints` joints.
    pub fn len(self, joints: usize) -> usize {
        match self {
            Self::Joint => joints,
            Self::NullSpeed | Self::NullSpeedDiscrete | Self::RelaxedDiscrete => 1,
        }
    }

    /// Whether the action is one of finitely many decisions ([`ActionKind::NullSpeedDiscrete`],
    /// [`ActionKind::RelaxedDiscrete`]).
    pub fn is_discrete(self) -> bool {
        self.decisions() > 0
    }

    /// How many decisions a discrete kind has (3 or [`RELAXED_DECISIONS`]); 0 for a continuous one.
    pub fn decisions(self) -> usize {
        match self {
            Self::NullSpeedDiscrete => DISCRETE_SPEEDS.len(),
            Self::RelaxedDiscrete => RELAXED_DECISIONS,
            Self::Joint | Self::NullSpeed => 0,
        }
    }

    /// The discrete kind with `decisions` decisions, if there is one.
    pub fn with_decisions(decisions: usize) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.is_discrete() && k.decisions() == decisions)
    }

    /// The index (`0..decisions`) of the action value `a` a discrete kind is given: `round(s) + 1` for
    /// the null speed `s`, the rounded index itself for the relaxed kind, each clipped to its range
    /// (0 for a continuous kind).
    pub fn decision_index(self, a: Real) -> usize {
        match self {
            Self::NullSpeedDiscrete => (a.clamp(-1.0, 1.0).round() + 1.0) as usize,
            Self::RelaxedDiscrete => a.clamp(0.0, (RELAXED_DECISIONS - 1) as Real).round() as usize,
            Self::Joint | Self::NullSpeed => 0,
        }
    }

    /// The action value of decision `index` of a discrete kind, the inverse of
    /// [`ActionKind::decision_index`]: the null speed `s`, or the index (0 for a continuous kind).
    pub fn decision_value(self, index: usize) -> Real {
        match self {
            Self::NullSpeedDiscrete => DISCRETE_SPEEDS[index.min(DISCRETE_SPEEDS.len() - 1)],
            Self::RelaxedDiscrete => index.min(RELAXED_DECISIONS - 1) as Real,
            Self::Joint | Self::NullSpeed => 0.0,
        }
    }

    /// The relaxed kind's index of the planners' decision: null decision `null` in `{-1, 0, 1}` and
    /// rate index `rate` in `0..=RELAXED_DIRECTIONS` (as [`crate::relaxed::shift_rate`] numbers them).
    pub fn relaxed_index(null: i8, rate: u8) -> usize {
        let null = usize::from((null.clamp(-1, 1) + 1) as u8);
        usize::from(rate.min(RELAXED_DIRECTIONS as u8)) * DISCRETE_SPEEDS.len() + null
    }

    /// The width of a learned actor's output for this kind: a Gaussian's mean and log standard
    /// deviation per action component (`2 len`), or one score per decision.
    pub fn head_len(self, joints: usize) -> usize {
        if self.is_discrete() { self.decisions() } else { 2 * self.len(joints) }
    }

    /// The shift rate `v_dev` (m/s) of `action` at the shift `shift` (m) for a control period of `dt`
    /// s: [`crate::relaxed::shift_rate`] of the relaxed kind's rate index, zero for every other kind
    /// (they command `phi_dot` only).
    pub fn v_dev(self, action: &[Real], shift: Vec2, dt: Real) -> Vec2 {
        match (self, action.first()) {
            (Self::RelaxedDiscrete, Some(a)) => {
                let rate = (self.decision_index(*a) / DISCRETE_SPEEDS.len()) as u8;
                crate::relaxed::shift_rate(rate, RELAXED_DIRECTIONS, shift, dt)
            }
            _ => Vec2::zeros(),
        }
    }

    /// [`ActionKind::v_dev`] for a kind of robot: the relaxed decisions' grid of shift directions is
    /// the plane's ([`RELAXED_DIRECTIONS`] directions in the plane).
    ///
    /// # Errors
    /// [`crate::Error::InvalidScenario`] for [`ActionKind::RelaxedDiscrete`] on a robot whose points
    /// are not planar (no spatial grid is defined yet).
    pub fn v_dev_in<K: RobotKind>(self, action: &[Real], shift: K::Point, dt: Real) -> Result<K::Point> {
        if self != Self::RelaxedDiscrete {
            return Ok(K::Point::origin());
        }
        let c = shift.coords();
        if c.len() != 2 {
            return Err(crate::Error::InvalidScenario {
                message: format!(
                    "the action `{}` shifts the reference on the plane's grid; a {} robot has no grid of shift \
                     directions yet",
                    self.name(),
                    K::NAME
                ),
            });
        }
        let rate = self.v_dev(action, Vec2::new(c[0], c[1]), dt);
        Ok(K::Coords::from_slice(rate.as_slice()).map_or_else(K::Point::origin, |r| r.point()))
    }

    /// The deterministic action of an actor's output `head` ([`ActionKind::head_len`] numbers) into
    /// `out` ([`ActionKind::len`]): `tanh(mean)` per component, or the value
    /// ([`ActionKind::decision_value`]) of the decision of the highest score (the first of equal
    /// ones). Allocation-free.
    pub fn deterministic(self, head: &[f32], out: &mut [f32]) {
        if self.is_discrete() {
            let best = head.iter().enumerate().fold(0, |best, (k, v)| if *v > head[best] { k } else { best });
            out[0] = self.decision_value(best) as f32;
        } else {
            for (o, mean) in out.iter_mut().zip(head) {
                *o = mean.tanh();
            }
        }
    }

    /// `phi_dot` (rad/s) for `action` (each entry clipped to `[-1, 1]`, the relaxed index to its
    /// range) at the state of `jacobian`; the relaxed kind's shift rate is [`ActionKind::v_dev`].
    ///
    /// # Errors
    /// [`crate::Error::Geom`] for a wrong action or `phi_dot` length; for [`ActionKind::NullSpeed`] on a
    /// robot with more than one redundant joint, the null vector's error. At a singular `J_f` (rank
    /// below 2) a null speed gives `phi_dot = 0`.
    pub fn phi_dot(
        self,
        jacobian: &GeneralizedJacobian,
        action: &[Real],
        phi_max: Real,
        phi_dot: &mut JointVector,
    ) -> Result<()> {
        self.phi_dot_in::<Planar>(jacobian, action, phi_max, phi_dot)
    }

    /// [`ActionKind::phi_dot`] at the state of a Jacobian of any kind of robot.
    ///
    /// # Errors
    /// As [`ActionKind::phi_dot`].
    pub fn phi_dot_in<K: RobotKind>(
        self,
        jacobian: &K::Jacobian,
        action: &[Real],
        phi_max: Real,
        phi_dot: &mut JointVector,
    ) -> Result<()> {
        let n = phi_dot.len();
        if action.len() != self.len(n) {
            return Err(spacebot_geom::Error::DimensionMismatch { expected: self.len(n), got: action.len() }.into());
        }
        match self {
            Self::Joint => {
                for j in 0..n {
                    phi_dot[j] = phi_max * action[j].clamp(-1.0, 1.0);
                }
            }
            Self::NullSpeed | Self::NullSpeedDiscrete | Self::RelaxedDiscrete => {
                let kind = self;
                let moved = K::with_null_vector(jacobian, |v| -> Result<()> {
                    if v.len() != n {
                        return Err(spacebot_geom::Error::DimensionMismatch { expected: v.len(), got: n }.into());
                    }
                    if kind == Self::NullSpeed {
                        let largest = v.iter().fold(0.0, |m: Real, x| m.max(x.abs()));
                        let scale = phi_max * action[0].clamp(-1.0, 1.0) / largest;
                        for j in 0..n {
                            phi_dot[j] = scale * v[j];
                        }
                    } else {
                        let s = if kind == Self::RelaxedDiscrete {
                            DISCRETE_SPEEDS[kind.decision_index(action[0]) % DISCRETE_SPEEDS.len()]
                        } else {
                            action[0].clamp(-1.0, 1.0).round()
                        };
                        for j in 0..n {
                            let sign = if v[j] > 0.0 {
                                1.0
                            } else if v[j] < 0.0 {
                                -1.0
                            } else {
                                0.0
                            };
                            phi_dot[j] = s * phi_max * sign;
                        }
                    }
                    Ok(())
                })?;
                match moved {
                    Some(result) => result?,
                    // A singular state: the null vector is undefined, so no null-space motion (the
                    // simulator's `Outcome::singular_steps` counts these periods).
                    None => phi_dot.fill(0.0),
                }
            }
        }
        Ok(())
    }
}

/// The fixed input normalisation of SPEC section 5: the network sees `x_k * scale_k` of the state of
/// Eq. (13): joint angles over `pi`, joint rates over `phi_max`, the `p_i` over the sensing range, so
/// that every input lies in about `[-1, 1]`; the null-space clearance rates of
/// [`StateKind::NullSpaceRates`] (m/rad, at most the arm's reach) and the margins of
/// [`StateKind::NullSpaceMargins`] (already in units of `d_s`) are taken as they are, the obstacles'
/// clearance rates of [`StateKind::NullSpaceMotion`] in units of 10 mm/s ([`MOTION_RATE_SCALE`]).
pub fn observation_scale(joints: usize, phi_max: Real, sensing_range: Real, state: StateKind) -> Vec<f32> {
    observation_scale_in(joints, 2, phi_max, sensing_range, state)
}

/// [`observation_scale`] for a robot whose points have `dim` coordinates (2 in the plane, 3 in space).
pub fn observation_scale_in(
    joints: usize,
    dim: usize,
    phi_max: Real,
    sensing_range: Real,
    state: StateKind,
) -> Vec<f32> {
    let mut scale = vec![(1.0 / std::f64::consts::PI) as f32; joints];
    scale.extend(std::iter::repeat_n((1.0 / phi_max) as f32, joints));
    scale.extend(std::iter::repeat_n((1.0 / sensing_range) as f32, dim * (joints + 1)));
    scale.resize(state.len_in(joints, dim), 1.0);
    if matches!(state, StateKind::NullSpaceMotion | StateKind::RelaxedMotion) {
        // The obstacles' clearance rates (m/s, a few mm/s) in units of 10 mm/s; the progress as it is.
        let rates = StateKind::NullSpaceMargins.len_in(joints, dim);
        scale[rates..rates + joints + 1].fill(MOTION_RATE_SCALE);
    }
    if state == StateKind::RelaxedMotion {
        // delta and the shift in cm, the shift's rate in units of its bound, t* in units of the
        // horizon; the miss margins as they are.
        let tube = StateKind::NullSpaceMotion.len_in(joints, dim);
        scale[tube..tube + 1 + dim].fill(TUBE_SCALE);
        scale[tube + 1 + dim..tube + 1 + 2 * dim].fill((1.0 / crate::relaxed::V_DEV_MAX) as f32);
        for i in 0..=joints {
            scale[tube + 1 + 2 * dim + 2 * i] = (1.0 / CLOSEST_APPROACH_HORIZON) as f32;
        }
    }
    scale
}

/// The input scale of [`StateKind::NullSpaceMotion`]'s clearance rates, s/m: 10 mm/s reads 1.
pub const MOTION_RATE_SCALE: f32 = 100.0;

/// The input scale of [`StateKind::RelaxedMotion`]'s tube radius and shift, 1/m: 10 mm reads 1.
pub const TUBE_SCALE: f32 = 100.0;

/// Multiplies a raw state by the fixed normalisation, into f32 (the network's input). Allocation-free.
pub fn scale_into(raw: &[Real], scale: &[f32], out: &mut [f32]) {
    for ((o, r), s) in out.iter_mut().zip(raw).zip(scale) {
        *o = (*r as f32) * s;
    }
}

/// What a learned policy reads and writes: the robot's joint count, the state and the action kind, and
/// the decision period (the action repeat).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Interface {
    /// Joints of the robot the model drives.
    pub joints: usize,
    /// The state it reads.
    pub state: StateKind,
    /// What its action means.
    pub action: ActionKind,
    /// Control periods each decision is held for (1: the paper's, a decision every period).
    pub action_repeat: usize,
}

impl Interface {
    /// The paper's: Eq. (13) in, joint-space `phi_dot` out, a decision every control period.
    pub fn paper(joints: usize) -> Self {
        Self { joints, state: StateKind::Paper, action: ActionKind::Joint, action_repeat: 1 }
    }

    /// The network's input width.
    pub fn obs_dim(&self) -> usize {
        self.state.len(self.joints)
    }

    /// The action width.
    pub fn act_dim(&self) -> usize {
        self.action.len(self.joints)
    }

    /// The network's input width for a robot whose points have `dim` coordinates.
    pub fn obs_dim_in(&self, dim: usize) -> usize {
        self.state.len_in(self.joints, dim)
    }

    /// The state writer of this interface (for the kind of robot its use names).
    pub fn writer<K: RobotKind>(&self) -> StateWriter<K> {
        StateWriter::for_robot(self.state, self.joints)
    }

    /// The input normalisation of this interface for a bound `phi_max` (rad/s) and a sensing range (m).
    pub fn observation_scale(&self, phi_max: Real, sensing_range: Real) -> Vec<f32> {
        observation_scale(self.joints, phi_max, sensing_range, self.state)
    }

    /// `phi_dot` for `action` ([`ActionKind::phi_dot`]).
    ///
    /// # Errors
    /// As [`ActionKind::phi_dot`].
    pub fn phi_dot(
        &self,
        jacobian: &GeneralizedJacobian,
        action: &[Real],
        phi_max: Real,
        phi_dot: &mut JointVector,
    ) -> Result<()> {
        self.action.phi_dot(jacobian, action, phi_max, phi_dot)
    }

    /// The relaxed command of `action` at `observation`: `phi_dot` into `phi_dot` and the shift rate
    /// `v_dev` returned ([`ActionKind::phi_dot`], [`ActionKind::v_dev`]).
    ///
    /// # Errors
    /// As [`ActionKind::phi_dot`].
    pub fn command<K: RobotKind>(
        &self,
        observation: &Observation<'_, K>,
        action: &[Real],
        phi_dot: &mut JointVector,
    ) -> Result<K::Point> {
        self.action.phi_dot_in::<K>(observation.jacobian, action, observation.phi_max, phi_dot)?;
        self.action.v_dev_in::<K>(action, observation.shift, observation.step.dt)
    }
}
