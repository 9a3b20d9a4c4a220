//! The strong classical baselines of SPEC section 9, beside [`crate::Gpm`]: full speed along the null
//! vector, the way a rule chooses.
//!
//! With one redundant degree of freedom every null-space motion is `N_f phi_dot = n (n . phi_dot)`, a
//! motion along the unit null vector `n` of `J_f`. Within the box `|phi_dot_j| <= phi_max` the fastest
//! one in the direction `s = +-1` is `phi_dot = s phi_max sign(n)` (componentwise), the corner that the
//! feasibility oracle walks ([`crate::Oracle`]): it moves along the curve at `phi_max ||n||_1` rad/s.
//! The baselines differ only in how they choose `s` over time:
//!
//! * [`GpmSteepest`]: `s = sign(n . grad_q H)` every step, the box-constrained steepest ascent of an
//!   objective `H`, either GPM's barrier ([`Potential::Barrier`], `gpm-steepest`) or the smallest
//!   clearance ([`Potential::MinClearance`], `gpm-steepest-min`);
//! * [`Sweep`]: the greedy way first, reversed once by a rule (`sweep`);
//! * [`OraclePlanner`]: the way the oracle finds to clear, planned once at the start from the exact
//!   model and obstacles (`oracle-planner`).

use spacebot_dyn::math::{JointVector, Real};
use spacebot_dyn::{FreeFloatingRobot, GeneralizedJacobian};
use spacebot_geom::{GeometryConfig, RobotGeometry};
use spacebot_planner::kind::{Planar, RobotKind};
use spacebot_planner::{ActionKind, NullSpacePolicy, Observation};

use crate::gpm::{Gpm, GpmConfig};
use crate::oracle::{Feasibility, Oracle, OracleConfig};

/// Writes `phi_dot = direction phi_max sign(n)`: full speed along the null vector (`direction = +1`)
/// or against it (`-1`); zero for `direction = 0` or at a singular state, where `n` is undefined.
///
/// # Errors
/// The Jacobian's errors other than a singular state.
pub fn full_speed(
    jacobian: &GeneralizedJacobian,
    direction: i8,
    phi_max: Real,
    phi_dot: &mut JointVector,
) -> spacebot_planner::Result<()> {
    full_speed_in::<Planar>(jacobian, direction, phi_max, phi_dot)
}

/// [`full_speed`] for a robot of any kind.
///
/// # Errors
/// As [`full_speed`].
pub fn full_speed_in<K: RobotKind>(
    jacobian: &K::Jacobian,
    direction: i8,
    phi_max: Real,
    phi_dot: &mut JointVector,
) -> spacebot_planner::Result<()> {
    // The discrete null-speed action is exactly this corner (sign(0) = 0: a joint the curve does not
    // move stays put; a singular state gives zero).
    ActionKind::NullSpeedDiscrete.phi_dot_in::<K>(jacobian, &[Real::from(direction.signum())], phi_max, phi_dot)
}

/// `n . grad_q d_i` for the component `i` of smallest clearance: the rate (m/rad) at which the smallest
/// clearance changes along the unit null vector; 0 with no obstacle or at a singular state.
///
/// # Errors
/// The Jacobian's errors other than a singular state.
pub fn min_clearance_rate<K: RobotKind>(
    observation: &Observation<'_, K>,
    point_jacobian: &mut K::PointJacobian,
    gradient: &mut JointVector,
) -> spacebot_planner::Result<Real> {
    let Some((i, c)) = nearest_component::<K>(observation.clearances) else { return Ok(0.0) };
    // grad_q d_i = -J_p^T u_i (the envelope theorem; see the GPM module).
    K::point_gradient(observation.jacobian, i, c.point, c.direction, -1.0, false, point_jacobian, gradient)?;
    null_rate::<K>(observation.jacobian, gradient)
}

/// `n . g` for a joint-space gradient `g`; 0 at a singular state.
fn null_rate<K: RobotKind>(jacobian: &K::Jacobian, gradient: &JointVector) -> spacebot_planner::Result<Real> {
    let rate = K::with_null_vector(jacobian, |n| nalgebra::DVectorView::from_slice(n, n.len()).dot(gradient))?;
    Ok(rate.unwrap_or(0.0))
}

/// The component of smallest clearance that has a nearest obstacle.
fn nearest_component<K: RobotKind>(
    clearances: &K::Clearances,
) -> Option<(usize, spacebot_planner::kind::Nearest<K::Point>)> {
    (0..K::components(clearances))
        .map(|i| (i, K::nearest(clearances, i)))
        .filter(|(_, c)| c.obstacle.is_some())
        .min_by(|a, b| a.1.clearance.total_cmp(&b.1.clearance))
}

/// The sign of `x` as a direction along the curve: 0 for 0 (and NaN).
fn direction_of(x: Real) -> i8 {
    if x > 0.0 {
        1
    } else if x < 0.0 {
        -1
    } else {
        0
    }
}

/// The objective whose steepest ascent [`GpmSteepest`] follows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Potential {
    /// GPM's clearance barrier `H` (the [`crate::gpm`] module docs): every component within `d_s +
    /// margin` pushes, the nearest hardest.
    Barrier,
    /// The smallest clearance over all components.
    MinClearance,
}

/// The box-constrained steepest ascent of an objective along the null vector:
/// `phi_dot = phi_max sign(n) sign(n . grad_q H)`. Memoryless; zero where the gradient has no
/// component along the curve (and, for the barrier, where every clearance is beyond its influence).
#[derive(Debug, Clone)]
pub struct GpmSteepest<K: RobotKind = Planar> {
    potential: Potential,
    gpm: Gpm<K>,
    point_jacobian: K::PointJacobian,
    gradient: JointVector,
}

impl GpmSteepest<Planar> {
    /// The steepest ascent of `potential` for a planar robot with `joints` joints (GPM's default
    /// barrier).
    pub fn new(potential: Potential, joints: usize) -> Self {
        Self::for_kind(potential, joints)
    }
}

impl<K: RobotKind> GpmSteepest<K> {
    /// The steepest ascent of `potential` for a robot of any kind with `joints` joints (GPM's default
    /// barrier with its analytic gradient).
    pub fn for_kind(potential: Potential, joints: usize) -> Self {
        Self {
            potential,
            gpm: Gpm::<K>::analytic(GpmConfig::default(), joints),
            point_jacobian: K::point_jacobian_buffer(joints),
            gradient: JointVector::zeros(joints),
        }
    }

    /// The objective it ascends.
    pub fn potential(&self) -> Potential {
        self.potential
    }
}

impl<K: RobotKind> NullSpacePolicy<K> for GpmSteepest<K> {
    fn name(&self) -> &str {
        match self.potential {
            Potential::Barrier => "gpm-steepest",
            Potential::MinClearance => "gpm-steepest-min",
        }
    }

    fn act(&mut self, observation: &Observation<'_, K>, phi_dot: &mut JointVector) -> spacebot_planner::Result<()> {
        let rate = match self.potential {
            Potential::Barrier => {
                self.gpm.analytic_gradient(observation)?;
                null_rate::<K>(observation.jacobian, self.gpm.gradient())?
            }
            Potential::MinClearance => min_clearance_rate(observation, &mut self.point_jacobian, &mut self.gradient)?,
        };
        full_speed_in::<K>(observation.jacobian, direction_of(rate), observation.phi_max, phi_dot)
    }
}

/// The two constants of [`Sweep`] (and the stall test, which is not tuned).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SweepConfig {
    /// Reverse when the smallest clearance is falling and below this fraction of its value at the start.
    pub fall_fraction: Real,
    /// Reverse when the summed clearance term has not risen for this many control steps.
    pub patience: usize,
    /// A step whose largest joint motion is below this fraction of `phi_max dt` counts as stopped by
    /// the joint-limit rule (a free step moves some joint by at least `phi_max dt / sqrt(3)`).
    pub stall_fraction: Real,
}

impl Default for SweepConfig {
    /// The constants chosen on the development family (docs/decisions.md, "Baselines").
    fn default() -> Self {
        Self { fall_fraction: 0.5, patience: 80, stall_fraction: 0.1 }
    }
}

/// Why [`Sweep`] reversed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reversal {
    /// The joint-limit rule stopped the motion.
    JointLimit,
    /// The smallest clearance was falling and below `fall_fraction` of its start value.
    Falling,
    /// The summed clearance term had not risen for `patience` steps.
    Stalled,
}

/// A reactive controller with one bit of memory: full speed along the curve the greedy way (the way
/// the smallest clearance rises), reversed once when the joint-limit rule stops it, when the smallest
/// clearance is falling and below `fall_fraction` of its start value, or when the summed clearance
/// term `sum_i min(d_i, d_s)` has not risen for `patience` steps; after the reversal it keeps going.
#[derive(Debug, Clone)]
pub struct Sweep<K: RobotKind = Planar> {
    config: SweepConfig,
    direction: i8,
    reversal: Option<Reversal>,
    start_min: Real,
    last_min: Real,
    best_sum: Real,
    since_best: usize,
    last_q: JointVector,
    point_jacobian: K::PointJacobian,
    gradient: JointVector,
}

impl Sweep<Planar> {
    /// A sweep for a planar robot with `joints` joints.
    pub fn new(config: SweepConfig, joints: usize) -> Self {
        Self::for_kind(config, joints)
    }
}

impl<K: RobotKind> Sweep<K> {
    /// A sweep for a robot of any kind with `joints` joints.
    pub fn for_kind(config: SweepConfig, joints: usize) -> Self {
        Self {
            config,
            direction: 0,
            reversal: None,
            start_min: 0.0,
            last_min: 0.0,
            best_sum: 0.0,
            since_best: 0,
            last_q: JointVector::zeros(joints),
            point_jacobian: K::point_jacobian_buffer(joints),
            gradient: JointVector::zeros(joints),
        }
    }

    /// The current way along the curve (`+1` along the null vector, `-1` against it; 0 before the
    /// first step).
    pub fn direction(&self) -> i8 {
        self.direction
    }

    /// Why it reversed, once it has.
    pub fn reversal(&self) -> Option<Reversal> {
        self.reversal
    }

    fn summed_clearance(clearances: &K::Clearances, safe: Real) -> Real {
        K::component_clearances(clearances).map(|c| c.min(safe)).sum()
    }

    /// The rule that reverses, checked at every step after the first until it fires.
    fn reason(&self, observation: &Observation<'_, K>, min: Real) -> Option<Reversal> {
        let moved =
            K::q(observation.state).iter().zip(self.last_q.iter()).map(|(a, b)| (a - b).abs()).fold(0.0, Real::max);
        if moved < self.config.stall_fraction * observation.phi_max * observation.step.dt {
            return Some(Reversal::JointLimit);
        }
        if min < self.last_min && min < self.config.fall_fraction * self.start_min {
            return Some(Reversal::Falling);
        }
        if self.since_best >= self.config.patience {
            return Some(Reversal::Stalled);
        }
        None
    }
}

impl<K: RobotKind> NullSpacePolicy<K> for Sweep<K> {
    fn name(&self) -> &str {
        "sweep"
    }

    fn act(&mut self, observation: &Observation<'_, K>, phi_dot: &mut JointVector) -> spacebot_planner::Result<()> {
        let min = K::min_clearance(observation.clearances);
        let sum = Self::summed_clearance(observation.clearances, observation.safe_distance);
        if self.direction == 0 {
            let rate = min_clearance_rate(observation, &mut self.point_jacobian, &mut self.gradient)?;
            self.direction = if rate < 0.0 { -1 } else { 1 };
            self.start_min = min;
            self.best_sum = sum;
            self.since_best = 0;
        } else {
            if sum > self.best_sum + 1e-9 {
                self.best_sum = sum;
                self.since_best = 0;
            } else {
                self.since_best += 1;
            }
            if self.reversal.is_none()
                && let Some(reason) = self.reason(observation, min)
            {
                self.reversal = Some(reason);
                self.direction = -self.direction;
            }
        }
        self.last_min = min;
        self.last_q.copy_from(K::q(observation.state));
        full_speed_in::<K>(observation.jacobian, self.direction, observation.phi_max, phi_dot)
    }

    fn reset(&mut self) {
        self.direction = 0;
        self.reversal = None;
        self.since_best = 0;
    }
}

/// The feasibility oracle used as a planner: at the first step of an episode it walks the self-motion
/// curve both ways through the exact model and the observed obstacles (held static), then executes
/// the quicker way that clears at full speed, recomputing `sign(n)` once per control period (the
/// oracle recomputes it five times per period, so the executed motion leaves the walked curve by a
/// hair and may rarely miss an episode the oracle calls feasible). Stands still when no way clears.
/// Its first step carries the whole planning time (the episode's first policy time).
pub struct OraclePlanner {
    config: OracleConfig,
    oracle: Option<Oracle>,
    planned: bool,
    direction: i8,
}

impl OraclePlanner {
    /// A planner whose oracle searches `config.steps` control steps each way.
    pub fn new(config: OracleConfig) -> Self {
        Self { config, oracle: None, planned: false, direction: 0 }
    }

    /// The planned way (`+-1`; 0 for a clear start or no way that clears), once planned.
    pub fn plan(&self) -> Option<i8> {
        self.planned.then_some(self.direction)
    }

    fn oracle(&mut self, robot: &FreeFloatingRobot, safe_distance: Real) -> crate::Result<&mut Oracle> {
        let stale = self.oracle.as_ref().is_none_or(|o| o.safe_distance() != safe_distance);
        if stale {
            let geometry = RobotGeometry::new(GeometryConfig { safe_distance, ..GeometryConfig::default() })?;
            self.oracle = Some(Oracle::new(robot, geometry, self.config)?);
        }
        Ok(self.oracle.as_mut().expect("made above"))
    }
}

impl Clone for OraclePlanner {
    /// A fresh planner of the same configuration (the oracle's buffers are made on first use).
    fn clone(&self) -> Self {
        Self::new(self.config)
    }
}

impl NullSpacePolicy for OraclePlanner {
    fn name(&self) -> &str {
        "oracle-planner"
    }

    fn act(&mut self, observation: &Observation<'_>, phi_dot: &mut JointVector) -> spacebot_planner::Result<()> {
        if !self.planned {
            let policy_error = |e: crate::Error| spacebot_planner::Error::Policy {
                policy: "oracle-planner".into(),
                message: e.to_string(),
            };
            let oracle = self.oracle(observation.robot, observation.safe_distance).map_err(policy_error)?;
            let verdict =
                oracle.decide(observation.robot, observation.state, observation.obstacles).map_err(policy_error)?;
            self.direction = match verdict {
                Feasibility::Feasible { direction, .. } => direction,
                Feasibility::Infeasible => 0,
            };
            self.planned = true;
        }
        full_speed(observation.jacobian, self.direction, observation.phi_max, phi_dot)
    }

    fn reset(&mut self) {
        self.planned = false;
        self.direction = 0;
    }
}
