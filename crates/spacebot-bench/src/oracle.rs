//! The feasibility oracle of SPEC section 9 for one redundant degree of freedom.
//!
//! With one redundant degree of freedom the null-space motion that keeps the end-effector fixed traces a
//! one-dimensional self-motion curve through the start state. The oracle walks it in both directions at
//! full speed (`phi_dot = +-phi_max sign(n)`, the largest motion the box bounds allow) for up to the
//! episode's step count, with the null direction recomputed several times per control period, and
//! reports whether, and after how many control steps, every clearance exceeds `d_s` before any collision.

use std::ops::ControlFlow;

use spacebot_dyn::math::{JointVector, Real, Vec2};
use spacebot_dyn::{Command, FreeFloatingRobot, GeneralizedJacobian, PropagationConfig, Propagator, RobotState};
use spacebot_geom::{Clearances, Obstacle, RobotGeometry};
use spacebot_planner::episodes::Episode;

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
pub struct ToClear<'a> {
    /// Index of the episode in the slice it came from.
    pub index: usize,
    /// The episode.
    pub episode: &'a Episode,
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

/// The oracle, with its buffers for one robot.
pub struct Oracle {
    config: OracleConfig,
    geometry: RobotGeometry,
    jacobian: GeneralizedJacobian,
    propagator: Propagator,
    clearances: Clearances,
    phi: JointVector,
}

impl Oracle {
    /// An oracle for `robot`.
    ///
    /// # Errors
    /// [`Error::TooManyRedundantDofs`] unless the robot has exactly one redundant degree of freedom
    /// for the 2-D task (3 joints); [`Error::InvalidConfig`] for zero refinements.
    pub fn new(robot: &FreeFloatingRobot, geometry: RobotGeometry, config: OracleConfig) -> Result<Self> {
        if robot.redundancy() != 1 {
            return Err(Error::TooManyRedundantDofs { joints: robot.joints(), redundancy: robot.redundancy() });
        }
        if config.refinements == 0 || config.steps == 0 {
            return Err(Error::InvalidConfig { message: "oracle refinements and steps must be >= 1".into() });
        }
        Ok(Self {
            config,
            geometry,
            jacobian: GeneralizedJacobian::new(robot),
            propagator: Propagator::new(robot, PropagationConfig { substeps: 1, k_e: 2.0 }),
            clearances: Clearances::new(robot),
            phi: JointVector::zeros(robot.joints()),
        })
    }

    /// The safe distance `d_s` the oracle clears, m.
    pub fn safe_distance(&self) -> Real {
        self.geometry.config().safe_distance
    }

    /// Decides whether the episode (start `state`, static `obstacles`) can succeed.
    ///
    /// # Errors
    /// Numerical errors of the layers below.
    pub fn decide(
        &mut self,
        robot: &FreeFloatingRobot,
        state: &RobotState,
        obstacles: &[Obstacle],
    ) -> Result<Feasibility> {
        self.jacobian.update(robot, state)?;
        self.geometry.compute(self.jacobian.frames(), obstacles, &mut self.clearances)?;
        let safe = self.geometry.config().safe_distance;
        if self.clearances.collision() {
            return Ok(Feasibility::Infeasible);
        }
        if self.clearances.all_clear(safe) {
            return Ok(Feasibility::Feasible { steps: 0, direction: 0 });
        }
        let x0 = self.jacobian.frames().end_effector;
        let mut best: Option<(usize, i8)> = None;
        for direction in [1i8, -1] {
            let found = self.walk(robot, state, obstacles, x0, direction, best.map(|b| b.0))?;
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
        robot: &FreeFloatingRobot,
        episodes: &'a [Episode],
    ) -> Result<Vec<ToClear<'a>>> {
        let mut out = Vec::new();
        for (index, episode) in episodes.iter().enumerate() {
            if let Feasibility::Feasible { steps, direction } =
                self.decide(robot, &episode.state(), &episode.discs())?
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
        robot: &FreeFloatingRobot,
        state: &RobotState,
        obstacles: &[Obstacle],
        direction: i8,
    ) -> Result<WayEnd> {
        if direction.abs() != 1 {
            return Err(Error::InvalidConfig {
                message: format!("a way along the curve is +1 or -1, not {direction}"),
            });
        }
        self.jacobian.update(robot, state)?;
        self.geometry.compute(self.jacobian.frames(), obstacles, &mut self.clearances)?;
        if self.clearances.collision() {
            return Ok(WayEnd::Collision);
        }
        if self.clearances.all_clear(self.geometry.config().safe_distance) {
            return Ok(WayEnd::Clear(0));
        }
        let x0 = self.jacobian.frames().end_effector;
        self.walk(robot, state, obstacles, x0, direction, None)
    }

    /// Walks the curve in one direction for up to `better_than` (or the configured) steps.
    fn walk(
        &mut self,
        robot: &FreeFloatingRobot,
        start: &RobotState,
        obstacles: &[Obstacle],
        x0: Vec2,
        direction: i8,
        better_than: Option<usize>,
    ) -> Result<WayEnd> {
        let safe = self.geometry.config().safe_distance;
        let h = self.config.dt / self.config.refinements as Real;
        let limit = better_than.unwrap_or(self.config.steps).min(self.config.steps);
        let mut state = start.clone();
        let sign = Real::from(direction);
        for step in 1..=limit {
            let mut collided = false;
            let mut stuck = true;
            for _ in 0..self.config.refinements {
                self.jacobian.update(robot, &state)?;
                let Ok(n) = self.jacobian.null_vector() else { return Ok(WayEnd::Singular) };
                for j in 0..3 {
                    self.phi[j] = sign * self.config.phi_max * n[j].signum();
                }
                let geometry = &self.geometry;
                let clearances = &mut self.clearances;
                let report = self.propagator.step(
                    robot,
                    &mut state,
                    Command::NullSpace { x_des: x0, xdot_des: Vec2::zeros(), phi_dot: &self.phi },
                    h,
                    |sub| {
                        if geometry.compute(sub.frames, obstacles, clearances).is_err() || clearances.collision() {
                            collided = true;
                            ControlFlow::Break(())
                        } else {
                            ControlFlow::Continue(())
                        }
                    },
                )?;
                stuck &= report.null_scale == 0.0;
                if collided {
                    return Ok(WayEnd::Collision);
                }
            }
            self.jacobian.update(robot, &state)?;
            self.geometry.compute(self.jacobian.frames(), obstacles, &mut self.clearances)?;
            if self.clearances.all_clear(safe) {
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
