//! The feasibility oracle as the training loop's hooks: its ceiling ([`spacebot_rl::CeilingOracle`]:
//! the `test_ceiling` and `free_ceiling` columns of the training CSV) and its distance to success as a
//! shaping potential ([`spacebot_rl::Potential`]).

use spacebot_dyn::FreeFloatingRobot;
use spacebot_dyn::math::Real;
use spacebot_geom::{GeometryConfig, RobotGeometry};
use spacebot_planner::Observation;
use spacebot_planner::episodes::Episode;

use crate::oracle::{Feasibility, Oracle, OracleConfig};

/// `Phi(s) = -min(D(s), H)`: minus the control steps the oracle needs from `s` to clear every
/// component at full speed along the self-motion curve (the better way), capped at the horizon `H`
/// (also for infeasible states and collisions, so that the potential never rewards a collision).
/// Holding still keeps `Phi`; moving the right way at full speed raises it by about one per period.
///
/// One call walks at most `2 H` control steps with the null direction recomputed once per period (the
/// ceiling's oracle: five times, for a fifth of the cost; over 200 `free` starts the two counts have
/// the median ratio 1.000).
pub struct OraclePotential {
    oracle: Option<Oracle>,
    config: OracleConfig,
}

impl OraclePotential {
    /// A potential with horizon `horizon` control steps.
    pub fn new(horizon: usize) -> Self {
        Self { oracle: None, config: OracleConfig { steps: horizon, refinements: 1, ..OracleConfig::default() } }
    }

    /// Attaches an `OraclePotential` of the configured horizon to `trainer` when its configuration asks
    /// for shaping (`reward.progress_shaping != 0`); nothing otherwise.
    pub fn attach(trainer: &mut spacebot_rl::Trainer) {
        let reward = trainer.config().reward;
        if reward.progress_shaping != 0.0 {
            trainer.set_potential(Box::new(Self::new(reward.shaping_horizon)));
        }
    }
}

impl spacebot_rl::Potential for OraclePotential {
    fn value(&mut self, observation: &Observation<'_>) -> spacebot_rl::Result<Real> {
        let to_rl = |e: crate::Error| spacebot_rl::Error::InvalidConfig { message: format!("oracle potential: {e}") };
        if self.oracle.is_none() {
            let geometry = RobotGeometry::new(GeometryConfig {
                safe_distance: observation.safe_distance,
                ..GeometryConfig::default()
            })?;
            self.oracle = Some(Oracle::new(observation.robot, geometry, self.config).map_err(to_rl)?);
        }
        let oracle = self.oracle.as_mut().expect("built above");
        let horizon = self.config.steps as Real;
        Ok(match oracle.decide(observation.robot, observation.state, observation.obstacles).map_err(to_rl)? {
            Feasibility::Feasible { steps, .. } => -(steps as Real).min(horizon),
            Feasibility::Infeasible => -horizon,
        })
    }
}

/// Counts feasible episodes with the [`Oracle`] (600 steps, both directions, full speed).
pub struct OracleCeiling {
    oracle: Option<Oracle>,
    config: OracleConfig,
}

impl OracleCeiling {
    /// An oracle over `steps` control steps (the episodes' step budget).
    pub fn new(steps: usize) -> Self {
        Self { oracle: None, config: OracleConfig { steps, ..OracleConfig::default() } }
    }
}

impl spacebot_rl::CeilingOracle for OracleCeiling {
    fn feasible(&mut self, robot: &FreeFloatingRobot, episodes: &[Episode]) -> spacebot_rl::Result<usize> {
        let to_rl = |e: crate::Error| spacebot_rl::Error::InvalidConfig { message: format!("oracle: {e}") };
        if self.oracle.is_none() {
            let geometry = RobotGeometry::new(GeometryConfig::default())?;
            self.oracle = Some(Oracle::new(robot, geometry, self.config).map_err(to_rl)?);
        }
        let oracle = self.oracle.as_mut().expect("built above");
        let mut feasible = 0;
        for e in episodes {
            feasible += usize::from(oracle.decide(robot, &e.state(), &e.discs()).map_err(to_rl)?.is_feasible());
        }
        Ok(feasible)
    }
}
