//! The feasibility oracle as the training loop's hooks: its ceiling ([`spacebot_rl::CeilingOracle`]:
//! the `test_ceiling` and `free_ceiling` columns of the training CSV) and its way as the guide of a
//! guided run ([`spacebot_rl::Relabel`]).

use spacebot_dyn::FreeFloatingRobot;
use spacebot_dyn::math::Real;
use spacebot_geom::{GeometryConfig, RobotGeometry};
use spacebot_planner::Observation;
use spacebot_planner::episodes::Episode;

use crate::oracle::{Feasibility, Oracle, OracleConfig, WayEnd};

/// The oracle in `slot`, built at the first call for the observation's robot and safe distance.
fn oracle_for<'a>(
    slot: &'a mut Option<Oracle>,
    observation: &Observation<'_>,
    config: OracleConfig,
) -> crate::Result<&'a mut Oracle> {
    if slot.is_none() {
        let geometry = RobotGeometry::new(GeometryConfig {
            safe_distance: observation.safe_distance,
            ..GeometryConfig::default()
        })?;
        *slot = Some(Oracle::new(observation.robot, geometry, config)?);
    }
    Ok(slot.as_mut().expect("built above"))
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

/// Corrects an actor's null-speed action by the oracle (the guide of a run with
/// [`spacebot_rl::GuideConfig::fraction`] above 0): an action that stands still (`|a|` below the
/// minimum speed) becomes full speed the oracle's way (the quicker one to clear) wherever some way
/// clears; an action that heads a way whose full-speed walk does not clear becomes full speed the other
/// way when that one does. Every other action, and every action in a state no way clears, stays.
///
/// One call walks at most two ways of up to the oracle's step budget (the ceiling's settings).
pub struct OracleRelabel {
    oracle: Option<Oracle>,
    config: OracleConfig,
    min_speed: f32,
}

impl OracleRelabel {
    /// A correction that treats labels below `min_speed` as standing still, walking up to `steps`
    /// control steps each way.
    pub fn new(min_speed: Real, steps: usize) -> Self {
        Self { oracle: None, config: OracleConfig { steps, ..OracleConfig::default() }, min_speed: min_speed as f32 }
    }

    /// Attaches this correction to `trainer` as its guide when its configuration asks for guidance
    /// (`guide.fraction > 0`, with its `guide.min_speed` and `max_steps`); nothing otherwise.
    pub fn attach(trainer: &mut spacebot_rl::Trainer) {
        let config = trainer.config();
        if config.guided() {
            let guide = Self::new(config.guide.min_speed, config.max_steps);
            trainer.set_guide(Box::new(guide));
        }
    }
}

impl spacebot_rl::Relabel for OracleRelabel {
    fn relabel(&mut self, observation: &Observation<'_>, label: &mut [f32]) -> spacebot_rl::Result<bool> {
        let to_rl = |e: crate::Error| spacebot_rl::Error::InvalidConfig { message: format!("oracle relabel: {e}") };
        if label.len() != 1 {
            return Err(spacebot_rl::Error::InvalidConfig {
                message: format!(
                    "oracle relabel: the correction is for null-speed actors (1 action), not {} actions",
                    label.len()
                ),
            });
        }
        let oracle = oracle_for(&mut self.oracle, observation, self.config).map_err(to_rl)?;
        let (robot, state, obstacles) = (observation.robot, observation.state, observation.obstacles);
        let way = if label[0].abs() < self.min_speed {
            match oracle.decide(robot, state, obstacles).map_err(to_rl)? {
                Feasibility::Feasible { direction, .. } if direction != 0 => direction,
                _ => return Ok(false),
            }
        } else {
            let teacher = if label[0] > 0.0 { 1 } else { -1 };
            if matches!(oracle.walk_way(robot, state, obstacles, teacher).map_err(to_rl)?, WayEnd::Clear(_)) {
                return Ok(false);
            }
            match oracle.walk_way(robot, state, obstacles, -teacher).map_err(to_rl)? {
                WayEnd::Clear(_) => -teacher,
                _ => return Ok(false),
            }
        };
        label[0] = f32::from(way);
        Ok(true)
    }
}
