//! The feasibility oracle as the training loop's hooks: its ceiling ([`spacebot_rl::CeilingOracle`]:
//! the `test_ceiling` and `free_ceiling` columns of the training CSV), its distance to success as a
//! shaping potential ([`spacebot_rl::Potential`]) and its way as a correction of a distillation
//! teacher's labels ([`spacebot_rl::distil::Relabel`]).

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
        let oracle = oracle_for(&mut self.oracle, observation, self.config).map_err(to_rl)?;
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

/// Corrects a distillation teacher's null-speed labels by the oracle (`oracle_correction` of a
/// [`spacebot_rl::DistilConfig`]): a label that stands still (`|a|` below the minimum speed) becomes
/// full speed the oracle's way (the quicker one to clear) wherever some way clears; a label that
/// heads a way whose full-speed walk does not clear becomes full speed the other way when that one
/// does. Every other label, and every label in a state no way clears, stays the teacher's.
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
    /// (`guide_fraction > 0`, with its `guide_min_speed` and `max_steps`); nothing otherwise.
    pub fn attach(trainer: &mut spacebot_rl::Trainer) {
        let config = trainer.config();
        if config.guided() {
            let guide = Self::new(config.guide_min_speed, config.max_steps);
            trainer.set_guide(Box::new(guide));
        }
    }

    /// The correction `config` asks for: `None` unless `oracle_correction` is set.
    pub fn for_config(config: &spacebot_rl::DistilConfig) -> Option<Box<dyn spacebot_rl::distil::Relabel>> {
        config.oracle_correction.then(|| Box::new(Self::new(config.correction_min_speed, config.max_steps)) as Box<_>)
    }
}

impl spacebot_rl::distil::Relabel for OracleRelabel {
    fn relabel(&mut self, observation: &Observation<'_>, label: &mut [f32]) -> spacebot_rl::Result<bool> {
        let to_rl = |e: crate::Error| spacebot_rl::Error::InvalidConfig { message: format!("oracle relabel: {e}") };
        if label.len() != 1 {
            return Err(spacebot_rl::Error::InvalidConfig {
                message: format!(
                    "oracle relabel: the correction is for null-speed teachers (1 action), not {} actions",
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
