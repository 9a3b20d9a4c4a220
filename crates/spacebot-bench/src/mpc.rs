//! `mpc` (issue 37): the clairvoyant beam search made causal. Every control period it replans a few
//! decisions ahead ([`crate::clairvoyant::plan_horizon`]) from the observed state, in a model of the
//! scene where each obstacle goes on at its measured velocity, and applies the first relaxed command
//! of the best plan. Its searches are tried in turn ([`MpcConfig`]): by default the null-space search,
//! then, when that finds no way through its horizon, one with shift directions, which can leave the
//! tube before a collision it cannot avoid. It reads the present only: the robot's state, the end-effector's task (which the
//! flight computer is given), the shift, and the obstacles' positions now; their velocities are the
//! difference of the last two observed positions over the time between them (at the first period,
//! with one observation, at rest). It never reads the scenario's obstacle motions.
//!
//! Its model of the coming periods is the simulator itself, so where the obstacles do move at constant
//! velocity (the `moving` family's discs until their travel ends) and are static (the static
//! families), its predictions are exact; it differs from `relaxed-clairvoyant` by its horizon and its
//! beam, and by the first period's velocity guess.

use spacebot_dyn::math::{JointVector, Real, Vec2};
use spacebot_planner::lspb::ObstacleMotion;
use spacebot_planner::{NullSpacePolicy, Observation, RelaxedTrack, Scenario, Simulator, Snapshot};

use crate::clairvoyant::{ClairvoyantConfig, plan_horizon, relaxed_command};
use crate::error::{Error, Result};

/// One search of `mpc`'s period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MpcStage {
    /// Its decision interval, beam, bins and shift directions.
    pub search: ClairvoyantConfig,
    /// Decisions searched ahead: the horizon is `levels * search.interval` control periods.
    pub levels: usize,
}

/// Settings of `mpc`: its searches, tried in turn every period until one finds a plan that survives
/// its horizon; when none does, the last one's plan (which, in the relaxed regime, leaves the tube
/// rather than collide where it can: [`crate::clairvoyant::plan_horizon`]).
#[derive(Debug, Clone, PartialEq)]
pub struct MpcConfig {
    /// The searches, at least one.
    pub stages: Vec<MpcStage>,
}

impl Default for MpcConfig {
    /// The null-space search (no shift directions) 4 s ahead with a beam of 8, then, when it finds no
    /// way through, four shift directions 2 s ahead: the way out of the tube before a collision
    /// (chosen on the development family: docs/decisions.md, "The relaxed planners").
    fn default() -> Self {
        let search = ClairvoyantConfig { beam: 8, ..ClairvoyantConfig::default() };
        Self {
            stages: vec![
                MpcStage { search, levels: 8 },
                MpcStage { search: ClairvoyantConfig { directions: 4, ..search }, levels: 4 },
            ],
        }
    }
}

impl MpcConfig {
    /// One search.
    pub fn single(search: ClairvoyantConfig, levels: usize) -> Self {
        Self { stages: vec![MpcStage { search, levels }] }
    }

    /// Checks the settings.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] for no stage or a stage of no levels; the searches' own checks.
    pub fn validate(&self) -> Result<()> {
        if self.stages.is_empty() {
            return Err(Error::InvalidConfig { message: "mpc needs at least one search".into() });
        }
        for stage in &self.stages {
            if stage.levels == 0 {
                return Err(Error::InvalidConfig { message: "mpc levels must be >= 1".into() });
            }
            stage.search.validate()?;
        }
        Ok(())
    }
}

/// The `mpc` policy.
#[derive(Debug, Clone)]
pub struct Mpc {
    config: MpcConfig,
    /// The obstacles' positions and the time at the last period, to difference.
    last: Option<(Real, Vec<Vec2>)>,
}

impl Mpc {
    /// An `mpc` with `config`.
    ///
    /// # Errors
    /// [`MpcConfig::validate`]'s.
    pub fn new(config: MpcConfig) -> Result<Self> {
        config.validate()?;
        Ok(Self { config, last: None })
    }

    /// The settings.
    pub fn config(&self) -> &MpcConfig {
        &self.config
    }

    /// The model of the scene at `observation`: its scenario with every obstacle moving on from where it
    /// is now at `velocities[j]` (m/s) until after the scenario's end.
    fn extrapolate(observation: &Observation<'_>, velocities: &[Vec2]) -> Scenario {
        let mut model = observation.scenario.clone();
        let (t, end) = (observation.time, observation.scenario.steps as Real * observation.scenario.dt + 1.0);
        for ((spec, now), v) in model.obstacles.iter_mut().zip(observation.obstacles).zip(velocities) {
            let start = now.center - v * t;
            let stop = start + v * end;
            spec.motion = if v.norm() == 0.0 {
                ObstacleMotion::Static { position: [now.center.x, now.center.y] }
            } else {
                ObstacleMotion::Linear { start: [start.x, start.y], end: [stop.x, stop.y], duration: end }
            };
        }
        model
    }

    fn plan(&mut self, observation: &Observation<'_>) -> Result<(i8, u8, usize)> {
        let now: Vec<Vec2> = observation.obstacles.iter().map(|o| o.center).collect();
        let velocities: Vec<Vec2> = match &self.last {
            Some((t, before)) if observation.time > *t && before.len() == now.len() => {
                now.iter().zip(before).map(|(p, b)| (p - b) / (observation.time - t)).collect()
            }
            _ => vec![Vec2::zeros(); now.len()],
        };
        let model = Self::extrapolate(observation, &velocities);
        self.last = Some((observation.time, now));
        let dt = model.dt;
        let mut sim = Simulator::new(model)?;
        let start = Snapshot {
            state: observation.state.clone(),
            qdot: observation.qdot.clone(),
            time: observation.time,
            steps: (observation.time / dt).round() as usize,
            shift: observation.shift,
            track: RelaxedTrack::default(),
        };
        let mut plan = None;
        for stage in &self.config.stages {
            let found = plan_horizon(&mut sim, &start, &stage.search, stage.levels)?;
            let survives = found.success;
            plan = Some(found);
            if survives {
                break;
            }
        }
        let plan = plan.expect("validated: at least one stage");
        Ok((plan.decisions.first().copied().unwrap_or(0), plan.rates.first().copied().unwrap_or(0), plan.directions))
    }
}

impl NullSpacePolicy for Mpc {
    fn name(&self) -> &str {
        "mpc"
    }

    fn act(&mut self, observation: &Observation<'_>, phi_dot: &mut JointVector) -> spacebot_planner::Result<()> {
        let mut v_dev = Vec2::zeros();
        self.act_relaxed(observation, phi_dot, &mut v_dev)
    }

    fn act_relaxed(
        &mut self,
        observation: &Observation<'_>,
        phi_dot: &mut JointVector,
        v_dev: &mut Vec2,
    ) -> spacebot_planner::Result<()> {
        let (decision, rate, directions) = self
            .plan(observation)
            .map_err(|e| spacebot_planner::Error::Policy { policy: "mpc".into(), message: e.to_string() })?;
        relaxed_command(observation, decision, rate, directions, phi_dot, v_dev)
    }

    fn reset(&mut self) {
        self.last = None;
    }
}
