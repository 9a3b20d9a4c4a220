//! `mpc` (issue 37): the clairvoyant beam search made causal. Every control period it replans a few
//! decisions ahead ([`crate::clairvoyant::first_command`], the horizon search) from the observed state, in a model of the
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

use spacebot_dyn::math::{JointVector, Real};
use spacebot_planner::kind::{Coords, Planar, Point, RobotKind};
use spacebot_planner::lspb::ObstacleMotion;
use spacebot_planner::{NullSpacePolicy, Observation, RelaxedTrack, Simulator, Snapshot};

use crate::clairvoyant::{ClairvoyantConfig, SearchWork, first_command, relaxed_command};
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
    /// The default settings for a robot of kind `K`: in space the second search takes the six axis
    /// directions ([`spacebot_planner::relaxed::directions_for`]).
    pub fn default_for<K: RobotKind>() -> Self {
        let mut config = Self::default();
        for stage in &mut config.stages {
            stage.search.directions = spacebot_planner::relaxed::directions_for::<K>(stage.search.directions);
        }
        config
    }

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

/// The `mpc` policy, for any kind of robot (the plane by default).
pub struct Mpc<K: RobotKind = Planar> {
    config: MpcConfig,
    /// The model of the scene, made at an episode's first period; the obstacles' motions are set anew
    /// every period.
    model: Option<Simulator<K>>,
    /// The search's buffers, reserved for the largest stage.
    work: SearchWork<K>,
    /// The observed start of every search.
    start: Option<Snapshot<K>>,
    /// The obstacles' positions at the last period, and its time.
    before: Vec<K::Point>,
    last_time: Option<Real>,
}

impl<K: RobotKind> std::fmt::Debug for Mpc<K> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Mpc").field("config", &self.config).finish_non_exhaustive()
    }
}

impl Mpc<Planar> {
    /// An `mpc` with `config`.
    ///
    /// # Errors
    /// [`MpcConfig::validate`]'s.
    pub fn new(config: MpcConfig) -> Result<Self> {
        Self::for_kind(config)
    }
}

impl<K: RobotKind> Mpc<K> {
    /// An `mpc` with `config` for a robot of this kind.
    ///
    /// # Errors
    /// [`MpcConfig::validate`]'s.
    pub fn for_kind(config: MpcConfig) -> Result<Self> {
        config.validate()?;
        Ok(Self { config, model: None, work: SearchWork::default(), start: None, before: Vec::new(), last_time: None })
    }

    /// The settings.
    pub fn config(&self) -> &MpcConfig {
        &self.config
    }

    /// Moves every obstacle of the model on from where it is now at the velocity of its last two
    /// observed positions (at rest with one observation), until after the scenario's end.
    fn extrapolate(&mut self, observation: &Observation<'_, K>) -> Result<()> {
        let model = self.model.as_mut().expect("made before");
        let (t, end) = (observation.time, observation.scenario.steps as Real * observation.scenario.dt + 1.0);
        let obstacles = observation.obstacles;
        let elapsed =
            self.last_time.map(|last| t - last).filter(|dt| *dt > 0.0 && self.before.len() == obstacles.len());
        for (j, now) in obstacles.iter().map(K::center).enumerate() {
            let v = elapsed.map_or(K::Point::origin(), |dt| (now - self.before[j]) / dt);
            let start = now - v * t;
            let stop = start + v * end;
            let motion = if v.length() == 0.0 {
                ObstacleMotion::Static { position: K::Coords::from_point(now) }
            } else {
                let (start, end_at) = (K::Coords::from_point(start), K::Coords::from_point(stop));
                ObstacleMotion::Linear { start, end: end_at, duration: end }
            };
            model.set_obstacle_motion(j, motion)?;
        }
        self.before.clear();
        self.before.extend(obstacles.iter().map(K::center));
        self.last_time = Some(t);
        Ok(())
    }

    fn plan(&mut self, observation: &Observation<'_, K>) -> Result<(i8, u8, usize)> {
        if self.model.is_none() {
            // An episode's first period: the model and every buffer (this period allocates).
            let model = Simulator::new(observation.scenario.clone())?;
            let start = model.snapshot();
            for stage in &self.config.stages {
                self.work.reserve(&start, &stage.search, stage.levels);
            }
            self.before.reserve(observation.obstacles.len());
            (self.model, self.start) = (Some(model), Some(start));
        }
        self.extrapolate(observation)?;
        let (model, start) = (self.model.as_mut().expect("made above"), self.start.as_mut().expect("made above"));
        K::copy_state(observation.state, &mut start.state);
        start.qdot.copy_from(observation.qdot);
        start.time = observation.time;
        start.steps = (observation.time / observation.scenario.dt).round() as usize;
        start.shift = observation.shift;
        start.track = RelaxedTrack::default();
        let mut chosen = (0, 0, 0);
        for stage in &self.config.stages {
            let (decision, rate, survives) = first_command(&mut self.work, model, start, &stage.search, stage.levels)?;
            chosen = (decision, rate, stage.search.directions);
            if survives {
                break;
            }
        }
        Ok(chosen)
    }
}

impl<K: RobotKind> NullSpacePolicy<K> for Mpc<K> {
    fn name(&self) -> &str {
        "mpc"
    }

    fn act(&mut self, observation: &Observation<'_, K>, phi_dot: &mut JointVector) -> spacebot_planner::Result<()> {
        let mut v_dev = K::Point::origin();
        self.act_relaxed(observation, phi_dot, &mut v_dev)
    }

    fn act_relaxed(
        &mut self,
        observation: &Observation<'_, K>,
        phi_dot: &mut JointVector,
        v_dev: &mut K::Point,
    ) -> spacebot_planner::Result<()> {
        let (decision, rate, directions) = self
            .plan(observation)
            .map_err(|e| spacebot_planner::Error::Policy { policy: "mpc".into(), message: e.to_string() })?;
        relaxed_command(observation, decision, rate, directions, phi_dot, v_dev)
    }

    fn reset(&mut self) {
        (self.model, self.start, self.last_time) = (None, None, None);
    }
}
