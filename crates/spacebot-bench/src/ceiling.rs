//! The feasibility oracle as the training loop's hooks: its ceiling ([`spacebot_rl::CeilingOracle`]:
//! the `test_ceiling` and `free_ceiling` columns of the training CSV) and its way as the guide of a
//! guided run ([`spacebot_rl::Relabel`]).

use spacebot_dyn::math::Real;
use spacebot_geom::GeometryConfig;
use spacebot_planner::Observation;
use spacebot_planner::episodes::Episode;
use spacebot_planner::kind::{Planar, RobotKind};

use crate::oracle::{Feasibility, Oracle, OracleConfig, WayEnd};

/// The oracle in `slot`, built at the first call for the observation's robot and safe distance
/// (the robot's full speed and control period: [`OracleConfig::for_robot`]).
fn oracle_for<'a, K: RobotKind>(
    slot: &'a mut Option<Oracle<K>>,
    observation: &Observation<'_, K>,
    steps: usize,
) -> crate::Result<&'a mut Oracle<K>> {
    if slot.is_none() {
        let safe = observation.safe_distance;
        let geometry =
            K::geometry(observation.robot, &GeometryConfig { safe_distance: safe, ..GeometryConfig::default() })?;
        let config = OracleConfig::for_robot::<K>(K::description(observation.robot), steps);
        *slot = Some(Oracle::for_robot(observation.robot, geometry, safe, config)?);
    }
    Ok(slot.as_mut().expect("built above"))
}

/// Counts feasible episodes with the [`Oracle`] (600 steps, both directions, full speed), for any
/// kind of robot.
pub struct OracleCeiling<K: RobotKind = Planar> {
    oracle: Option<Oracle<K>>,
    steps: usize,
}

impl OracleCeiling<Planar> {
    /// An oracle over `steps` control steps (the episodes' step budget).
    pub fn new(steps: usize) -> Self {
        Self::for_kind(steps)
    }
}

impl<K: RobotKind> OracleCeiling<K> {
    /// An oracle for a robot of this kind over `steps` control steps at the robot's full speed and
    /// control period ([`OracleConfig::for_robot`]).
    pub fn for_kind(steps: usize) -> Self {
        Self { oracle: None, steps }
    }
}

impl<K: RobotKind> spacebot_rl::CeilingOracle<K> for OracleCeiling<K> {
    fn feasible(&mut self, robot: &K::Robot, episodes: &[Episode<K>]) -> spacebot_rl::Result<usize> {
        let to_rl = |e: crate::Error| spacebot_rl::Error::InvalidConfig { message: format!("oracle: {e}") };
        let description = K::description(robot);
        if self.oracle.is_none() {
            let config = K::geometry_config(description);
            let geometry = K::geometry(robot, &config).map_err(|e| to_rl(e.into()))?;
            let oracle_config = OracleConfig::for_robot::<K>(description, self.steps);
            self.oracle = Some(Oracle::for_robot(robot, geometry, config.safe_distance, oracle_config).map_err(to_rl)?);
        }
        let oracle = self.oracle.as_mut().expect("built above");
        let mut feasible = 0;
        for e in episodes {
            let obstacles = e.obstacles_at_start(description);
            feasible += usize::from(oracle.decide(robot, &e.state(), &obstacles).map_err(to_rl)?.is_feasible());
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
pub struct OracleRelabel<K: RobotKind = Planar> {
    oracle: Option<Oracle<K>>,
    steps: usize,
    min_speed: f32,
}

impl OracleRelabel<Planar> {
    /// A correction that treats labels below `min_speed` as standing still, walking up to `steps`
    /// control steps each way.
    pub fn new(min_speed: Real, steps: usize) -> Self {
        Self::for_kind(min_speed, steps)
    }
}

impl<K: spacebot_rl::TrainKind> OracleRelabel<K> {
    /// [`OracleRelabel::new`] for a robot of this kind.
    pub fn for_kind(min_speed: Real, steps: usize) -> Self {
        Self { oracle: None, steps, min_speed: min_speed as f32 }
    }

    /// Attaches this correction to `trainer` as its guide when its configuration asks for guidance
    /// (`guide.fraction > 0`, with its `guide.min_speed` and `max_steps`); nothing otherwise.
    pub fn attach(trainer: &mut spacebot_rl::Trainer<K>) {
        let config = trainer.config();
        if config.guided() {
            let guide = Self::for_kind(config.guide.min_speed, config.max_steps);
            trainer.set_guide(Box::new(guide));
        }
    }
}

impl<K: RobotKind> spacebot_rl::Relabel<K> for OracleRelabel<K> {
    fn relabel(&mut self, observation: &Observation<'_, K>, label: &mut [f32]) -> spacebot_rl::Result<bool> {
        let to_rl = |e: crate::Error| spacebot_rl::Error::InvalidConfig { message: format!("oracle relabel: {e}") };
        if label.len() != 1 {
            return Err(spacebot_rl::Error::InvalidConfig {
                message: format!(
                    "oracle relabel: the correction is for null-speed actors (1 action), not {} actions",
                    label.len()
                ),
            });
        }
        let oracle = oracle_for(&mut self.oracle, observation, self.steps).map_err(to_rl)?;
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
