//! The feasibility oracle of SPEC section 9 for one redundant degree of freedom.
//!
//! With one redundant degree of freedom the null-space motion that keeps the end-effector fixed traces a
//! one-dimensional self-motion curve through the start state. The oracle walks it in both directions at
//! full speed (`phi_dot = +-phi_max sign(n)`, the largest motion the box bounds allow) for up to the
//! episode's step count, with the null direction recomputed several times per control period, and
//! reports whether, and after how many control steps, every clearance exceeds `d_s` before any collision.

use std::ops::ControlFlow;

use spacebot_dyn::math::{JointVector, Real, Vec3};
use spacebot_dyn::{FreeFloatingRobot, PropagationConfig};
use spacebot_geom::RobotGeometry;
use spacebot_planner::episodes::Episode;
use spacebot_planner::kind::{Planar, Point, RobotKind, Target};

use crate::error::{Error, Result};

/// Settings of the oracle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OracleConfig {
    /// Control steps to search in each direction (600 in the paper).
    pub steps: usize,
    /// Control period, s.
    pub dt: Real,
    /// How often per control period the null direction is recomputed.
    pub refinements: usize,
    /// Full speed: the bound of each component of `phi_dot`, rad/s.
    pub phi_max: Real,
}

impl Default for OracleConfig {
    fn default() -> Self {
        Self { steps: 600, dt: 0.1, refinements: 5, phi_max: 10f64.to_radians() }
    }
}

impl OracleConfig {
    /// The settings for a robot of any kind: `steps` control steps of the robot's period at its rate
    /// bound (the plane's 0.1 s and 10 deg/s: [`OracleConfig::default`]), five refinements a period.
    pub fn for_robot<K: RobotKind>(description: &K::Description, steps: usize) -> Self {
        Self { steps, dt: K::default_dt(description), refinements: 5, phi_max: K::default_phi_max(description) }
    }
}

/// The oracle's verdict.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Feasibility {
    /// Some motion along the self-motion curve clears every component within the step budget.
    Feasible {
        /// Control steps needed at full speed (0: the start is already clear).
        steps: usize,
        /// The direction along the curve: +1 along the null vector, -1 against it (0 for a clear start).
        direction: i8,
    },
    /// No motion that keeps the end-effector fixed can succeed.
    Infeasible,
}

/// How one way along the self-motion curve ends for the oracle's full-speed walk ([`Oracle::walk_way`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WayEnd {
    /// Every clearance exceeds `d_s` after this many control steps.
    Clear(usize),
    /// A component collides on the way.
    Collision,
    /// A joint limit stops the walk for a whole control period: the curve ends there in this direction.
    JointLimit,
    /// The step budget (or the bound searched) runs out first.
    Timeout,
    /// `J_f` loses rank on the way, so the null direction is undefined.
    Singular,
}

/// An episode that motion along the self-motion curve can clear and that is not clear at its start:
/// where a null-space method has a choice to make. See [`Oracle::episodes_to_clear`].
#[derive(Debug, Clone, Copy)]
pub struct ToClear<'a, K: RobotKind = Planar> {
    /// Index of the episode in the slice it came from.
    pub index: usize,
    /// The episode.
    pub episode: &'a Episode<K>,
    /// The oracle's way along the null vector, `+1` or `-1`.
    pub direction: i8,
    /// Control steps the oracle needs at full speed (at least 1).
    pub steps: usize,
}

impl Feasibility {
    /// Whether the episode can succeed at all.
    pub fn is_feasible(&self) -> bool {
        matches!(self, Feasibility::Feasible { .. })
    }
}

/// The oracle, with its buffers for one robot; generic over the kind of robot (planar by default):
/// the walk along the one-dimensional self-motion curve is the same in the plane (3 joints, a 2-D
/// task) and in space (7 joints, a 6-D pose task).
pub struct Oracle<K: RobotKind = Planar> {
    config: OracleConfig,
    geometry: K::Geometry,
    safe: Real,
    propagator: K::Propagator,
    clearances: K::Clearances,
    phi: JointVector,
}

impl Oracle<Planar> {
    /// An oracle for `robot`.
    ///
    /// # Errors
    /// [`Error::TooManyRedundantDofs`] unless the robot has exactly one redundant degree of freedom
    /// for the 2-D task (3 joints); [`Error::InvalidConfig`] for zero refinements.
    pub fn new(robot: &FreeFloatingRobot, geometry: RobotGeometry, config: OracleConfig) -> Result<Self> {
        let safe = geometry.config().safe_distance;
        Self::for_robot(robot, geometry, safe, config)
    }
}

impl<K: RobotKind> Oracle<K> {
    /// An oracle for a robot of any kind that clears the safe distance `safe` (m). `config.phi_max` is
    /// the full speed (a spatial robot's is its settings' `max_joint_rate_deg`:
    /// [`OracleConfig::for_robot`]).
    ///
    /// # Errors
    /// [`Error::TooManyRedundantDofs`] unless the robot has exactly one redundant degree of freedom
    /// for its task; [`Error::InvalidConfig`] for zero refinements or steps.
    pub fn for_robot(robot: &K::Robot, geometry: K::Geometry, safe: Real, config: OracleConfig) -> Result<Self> {
        let joints = K::joints(robot);
        if joints != K::TASK_RANK + 1 {
            return Err(Error::TooManyRedundantDofs { joints, redundancy: joints.saturating_sub(K::TASK_RANK) });
        }
        if config.refinements == 0 || config.steps == 0 {
            return Err(Error::InvalidConfig { message: "oracle refinements and steps must be >= 1".into() });
        }
        Ok(Self {
            config,
            geometry,
            safe,
            propagator: K::propagator(robot, PropagationConfig { substeps: 1, k_e: 2.0 }),
            clearances: K::clearances(robot),
            phi: JointVector::zeros(joints),
        })
    }

    /// The safe distance `d_s` the oracle clears, m.
    pub fn safe_distance(&self) -> Real {
        self.safe
    }

    /// Decides whether the episode (start `state`, static `obstacles`) can succeed.
    ///
    /// # Errors
    /// Numerical errors of the layers below.
    pub fn decide(&mut self, robot: &K::Robot, state: &K::State, obstacles: &[K::Obstacle]) -> Result<Feasibility> {
        let Some(target) = self.start(robot, state, obstacles)? else {
            return Ok(Feasibility::Infeasible);
        };
        if K::all_clear(&self.clearances, self.safe) {
            return Ok(Feasibility::Feasible { steps: 0, direction: 0 });
        }
        let mut best: Option<(usize, i8)> = None;
        for direction in [1i8, -1] {
            let found = self.walk(robot, state, obstacles, &target, direction, best.map(|b| b.0))?;
            if let WayEnd::Clear(steps) = found
                && best.is_none_or(|b| steps < b.0)
            {
                best = Some((steps, direction));
            }
        }
        Ok(match best {
            Some((steps, direction)) => Feasibility::Feasible { steps, direction },
            None => Feasibility::Infeasible,
        })
    }

    /// The episodes of `episodes` that are feasible and not clear at their start, in order, with the
    /// oracle's way and step count: the set that the failure analyses of a policy study.
    ///
    /// # Errors
    /// As [`Oracle::decide`].
    pub fn episodes_to_clear<'a>(
        &mut self,
        robot: &K::Robot,
        episodes: &'a [Episode<K>],
    ) -> Result<Vec<ToClear<'a, K>>> {
        let mut out = Vec::new();
        for (index, episode) in episodes.iter().enumerate() {
            let obstacles = episode.obstacles_at_start(K::description(robot));
            if let Feasibility::Feasible { steps, direction } = self.decide(robot, &episode.state(), &obstacles)?
                && direction != 0
            {
                out.push(ToClear { index, episode, direction, steps });
            }
        }
        Ok(out)
    }

    /// Walks the curve from `state` in one `direction` (`+1` along the null vector, `-1` against it) at
    /// full speed for up to the configured step count, as [`Oracle::decide`] does, and says how that way
    /// ends. A start that is already clear reads `Clear(0)`, one in collision `Collision`.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] for a direction other than `+-1`; numerical errors of the layers below.
    pub fn walk_way(
        &mut self,
        robot: &K::Robot,
        state: &K::State,
        obstacles: &[K::Obstacle],
        direction: i8,
    ) -> Result<WayEnd> {
        if direction.abs() != 1 {
            return Err(Error::InvalidConfig {
                message: format!("a way along the curve is +1 or -1, not {direction}"),
            });
        }
        let Some(target) = self.start(robot, state, obstacles)? else {
            return Ok(WayEnd::Collision);
        };
        if K::all_clear(&self.clearances, self.safe) {
            return Ok(WayEnd::Clear(0));
        }
        self.walk(robot, state, obstacles, &target, direction, None)
    }

    /// The distances at the start into the buffer, and the pose to hold: none if the start collides.
    fn start(&mut self, robot: &K::Robot, state: &K::State, obstacles: &[K::Obstacle]) -> Result<Option<Target<K>>> {
        let jacobian = K::evaluate(&mut self.propagator, robot, state)?;
        let frames = K::frames(jacobian);
        K::compute(&self.geometry, robot, frames, obstacles, &mut self.clearances)?;
        if K::colliding_component(&self.clearances).is_some() {
            return Ok(None);
        }
        Ok(Some(Target {
            position: K::end_effector(frames),
            velocity: K::Point::origin(),
            orientation: K::orientation(frames),
            angular_velocity: Vec3::zeros(),
        }))
    }

    /// Walks the curve in one direction for up to `better_than` (or the configured) steps, holding the
    /// end-effector at `target`.
    fn walk(
        &mut self,
        robot: &K::Robot,
        start: &K::State,
        obstacles: &[K::Obstacle],
        target: &Target<K>,
        direction: i8,
        better_than: Option<usize>,
    ) -> Result<WayEnd> {
        let h = self.config.dt / self.config.refinements as Real;
        let limit = better_than.unwrap_or(self.config.steps).min(self.config.steps);
        let mut state = start.clone();
        let sign = Real::from(direction);
        let full = self.config.phi_max;
        for step in 1..=limit {
            let mut collided = false;
            let mut stuck = true;
            for _ in 0..self.config.refinements {
                let jacobian = K::evaluate(&mut self.propagator, robot, &state)?;
                let phi = &mut self.phi;
                let along = K::with_null_vector(jacobian, |n| {
                    for (p, v) in phi.iter_mut().zip(n) {
                        *p = sign * full * v.signum();
                    }
                })?;
                if along.is_none() {
                    return Ok(WayEnd::Singular);
                }
                let (geometry, clearances) = (&self.geometry, &mut self.clearances);
                let report = K::step(&mut self.propagator, robot, &mut state, target, &self.phi, h, |_, frames| {
                    if K::compute(geometry, robot, frames, obstacles, clearances).is_err()
                        || K::colliding_component(clearances).is_some()
                    {
                        collided = true;
                        ControlFlow::Break(())
                    } else {
                        ControlFlow::Continue(())
                    }
                })?;
                stuck &= report.null_scale == 0.0;
                if collided {
                    return Ok(WayEnd::Collision);
                }
            }
            let jacobian = K::evaluate(&mut self.propagator, robot, &state)?;
            K::compute(&self.geometry, robot, K::frames(jacobian), obstacles, &mut self.clearances)?;
            if K::all_clear(&self.clearances, self.safe) {
                return Ok(WayEnd::Clear(step));
            }
            if stuck {
                // The curve ends at a joint limit in this direction.
                return Ok(WayEnd::JointLimit);
            }
        }
        Ok(WayEnd::Timeout)
    }
}
