//! The feasibility oracle as the training loop's ceiling hook ([`spacebot_rl::CeilingOracle`]): the
//! `test_ceiling` and `free_ceiling` columns of the training CSV.

use spacebot_dyn::FreeFloatingRobot;
use spacebot_geom::{GeometryConfig, RobotGeometry};
use spacebot_planner::episodes::Episode;

use crate::oracle::{Oracle, OracleConfig};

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
