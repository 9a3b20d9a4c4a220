//! The null-space obstacle-avoidance environment of SPEC section 5 on top of the planner's simulator.
//!
//! * State (Eq. (13)): `[q_m (n), q_m_dot (n), p_0, ..., p_n (2 each)]`, 14 numbers for 3 joints, in rad,
//!   rad/s and m, unnormalised (normalisation belongs to the learner and is saved with its model);
//!   [`EnvConfig::state`] can append the null-space clearance rates and margins ([`StateKind`]).
//! * Action (Eq. (7)): `a` in `[-1, 1]^n`, the tanh-squashed output of a policy; the environment applies
//!   `phi_dot = phi_max a` (SPEC section 2: `phi_max` = 10 deg/s); [`EnvConfig::action`] can make it one
//!   speed along the null vector instead ([`ActionKind`]).
//! * Reward (Eq. (14)-(17)): `r = lambda_1 r_o + lambda_2 r_a + c r_c`, see [`RewardConfig`] (which can
//!   add a reward for the step that ends in success, 0 in the paper).
//! * Termination: success when every component's clearance exceeds `d_s`, failure on collision;
//!   truncation (not termination, for bootstrapping) after `max_steps` steps.
//! * Action repeat ([`EnvConfig::action_repeat`], 1 in the paper): one environment step holds the action
//!   for that many control periods and returns the sum of their rewards; it ends early on termination
//!   or truncation, and `max_steps` still counts control periods.
//!
//! The state, the action map and the action repeat are the planner's [`Interface`]; episodes end by the
//! simulator's one rule ([`Simulator::termination`]).

use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use spacebot_dyn::math::{JointVector, Real, Vec2};
use spacebot_dyn::{FreeFloatingRobot, RobotDescription, RobotState};
use spacebot_geom::RobotGeometry;
use spacebot_planner::cbf::{CbfConfig, Filter, Method};
use spacebot_planner::episodes::{Distribution, Episode};
use spacebot_planner::kind::{Coords, Planar, Point, RobotKind, Spatial};
use spacebot_planner::{
    ActionKind, Interface, NullSpacePolicy, Observation, ObstacleMotion, Scenario, Simulator, StateKind, StateWriter,
    TaskSpec, Termination, Trace,
};

use crate::error::{Error, Result};

/// The reward of Eq. (14)-(16) with the paper's constants (Table 4) as defaults.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RewardConfig {
    /// `lambda_1`, the weight of the obstacle term `r_o`.
    pub lambda_1: Real,
    /// `lambda_2`, the weight of the motion term `r_a`.
    pub lambda_2: Real,
    /// `r_c`, the collision penalty, paid in the step in which a collision happens.
    pub collision_penalty: Real,
    /// A reward paid in the step that ends the episode in success (0 in the paper, whose episodes end on
    /// success without one).
    pub success_reward: Real,
    /// The scoping value `a` of Eq. (15).
    pub a: Real,
    /// The scoping value `b` of Eq. (15).
    pub b: Real,
    /// Sum `r_o` over links 1..n only (the literal Eq. (15)) instead of every component, base included
    /// (the text: "the base or the links").
    pub links_only: bool,
    /// Paid in every control period in which the safety filter ([`EnvConfig::filter`]) changed the
    /// agent's command (0 by default; a cost is negative).
    pub intervention_penalty: Real,
    /// Paid in every control period in the relaxed regime times the end-effector's deviation from
    /// its path in units of the tube's radius, `deviation / delta` (0 by default; a cost is negative).
    pub deviation_penalty: Real,
}

impl Default for RewardConfig {
    fn default() -> Self {
        Self {
            lambda_1: 10.0,
            lambda_2: 0.3,
            collision_penalty: -100.0,
            success_reward: 0.0,
            a: -1.0,
            b: 0.0,
            links_only: false,
            intervention_penalty: 0.0,
            deviation_penalty: 0.0,
        }
    }
}

impl RewardConfig {
    /// Checks that every constant is finite and `a < b` (Eq. (15) is defined).
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] naming the constant.
    pub fn validate(&self) -> Result<()> {
        let constants = [
            ("lambda_1", self.lambda_1),
            ("lambda_2", self.lambda_2),
            ("collision_penalty", self.collision_penalty),
            ("success_reward", self.success_reward),
            ("intervention_penalty", self.intervention_penalty),
            ("deviation_penalty", self.deviation_penalty),
            ("a", self.a),
            ("b", self.b),
        ];
        if let Some((name, value)) = constants.into_iter().find(|(_, v)| !v.is_finite()) {
            return Err(Error::InvalidConfig { message: format!("reward.{name} = {value} must be finite") });
        }
        if self.a >= self.b {
            return Err(Error::InvalidConfig {
                message: format!("reward.a = {} must be below reward.b = {}", self.a, self.b),
            });
        }
        Ok(())
    }

    /// One component's term of Eq. (15) for clearance `d` (m) and safe distance `d_s`:
    /// `min(ln(((e^b - e^a) / d_s) d + e^a) - b, 0)`: `a - b` at contact, 0 from `d_s` on.
    pub fn obstacle_term(&self, d: Real, safe_distance: Real) -> Real {
        let (ea, eb) = (self.a.exp(), self.b.exp());
        (((eb - ea) / safe_distance * d.max(0.0) + ea).ln() - self.b).min(0.0)
    }

    /// `r_o` of Eq. (15) over the components of `clearances` (of any kind of robot).
    pub fn obstacle_reward<K: RobotKind>(&self, clearances: &K::Clearances, safe_distance: Real) -> Real {
        let skip = usize::from(self.links_only);
        K::component_clearances(clearances).skip(skip).map(|d| self.obstacle_term(d, safe_distance)).sum()
    }
}

/// Settings of the environment, for a kind of robot (the plane by default).
#[derive(Debug, Clone, PartialEq)]
pub struct EnvConfig<K: RobotKind = Planar> {
    /// The robot (in the plane either parameter set, any payload or base mass; in space a URDF's).
    pub robot: K::Description,
    /// Steps before truncation (600 in the paper).
    pub max_steps: usize,
    /// The reward.
    pub reward: RewardConfig,
    /// The state the policy sees (the paper's Eq. (13) by default).
    pub state: StateKind,
    /// What an action means (the paper's joint-space `phi_dot` by default).
    pub action: ActionKind,
    /// Control periods one action is held for (1: the paper's, a decision every period). With the
    /// null-speed action the held value is the speed `s`, so the motion stays in the null space.
    pub action_repeat: usize,
    /// The tube's radius `delta`, m (SPEC section 11; 0, the default, is the null-space regime): the
    /// episodes run in the relaxed regime and end by its success rule
    /// ([`spacebot_planner::relaxed`]). Only [`ActionKind::RelaxedDiscrete`] moves the shift; the
    /// other actions are `phi_dot` only (`v_dev = 0`).
    pub delta: Real,
    /// Runs every command through the CBF safety filter (`spacebot_planner::cbf`, Dalal et al. 2018's
    /// safety layer) before the simulator takes it: the agent's command is the filter's nominal, passed
    /// through unchanged when it keeps every barrier and the tube, else replaced by the nearest command
    /// that does. The filter adds no drive of its own ([`env_filter`]): the agent's actions clear the
    /// obstacles and return the shift. Inside the filter a shift rate moves at most at
    /// [`spacebot_planner::cbf::rate_bound`], 98% of the bound in the plane and 93% in space. Its interventions are counted in [`StepInfo::interventions`] and paid
    /// [`RewardConfig::intervention_penalty`].
    pub filter: bool,
}

/// The filter's settings in the environment: the defaults of the benchmark's `cbf` filter without its
/// two drives, a safety layer only (Dalal et al.): no return drive (`return_gain = 0`) and no recovery
/// barrier (`recover = false`), so that a command that keeps the hard barriers and the tube passes
/// through whole and every change the filter makes is a safety intervention. With the recovery
/// barrier the filter changed the agent's command in 98% of the training periods (the first 50 epochs
/// of seed 0 at f979571): it cleared the static obstacles itself. Without it, still in 90% (a89953b):
/// the filter's polygon for the rate's bound lies inside the bound's disc, so every rate at the bound
/// was cut by 2%; the filter now takes a nominal rate into that polygon before its check
/// ([`spacebot_planner::cbf::within_rate_bound`]), here and in deployment alike.
pub fn env_filter() -> CbfConfig {
    CbfConfig { return_gain: 0.0, recover: false, ..CbfConfig::default() }
}

/// The agent's command as the filter's nominal policy.
pub struct Commanded<K: RobotKind = Planar> {
    phi: JointVector,
    v_dev: K::Point,
}

impl<K: RobotKind> NullSpacePolicy<K> for Commanded<K> {
    fn name(&self) -> &str {
        "agent"
    }

    fn act(&mut self, _observation: &Observation<'_, K>, phi_dot: &mut JointVector) -> spacebot_planner::Result<()> {
        phi_dot.copy_from(&self.phi);
        Ok(())
    }

    fn act_relaxed(
        &mut self,
        _observation: &Observation<'_, K>,
        phi_dot: &mut JointVector,
        v_dev: &mut K::Point,
    ) -> spacebot_planner::Result<()> {
        phi_dot.copy_from(&self.phi);
        *v_dev = self.v_dev;
        Ok(())
    }
}

impl Default for EnvConfig<Planar> {
    /// The paper's robot and settings.
    fn default() -> Self {
        Self::with_robot(spacebot_dyn::ParameterSet::Paper.description())
    }
}

impl<K: RobotKind> EnvConfig<K> {
    /// The paper's settings (600 steps, Eq. (14)-(17)'s reward, Eq. (13)'s state, joint-space actions,
    /// no repeat, no tube, no filter) for `robot`.
    pub fn with_robot(robot: K::Description) -> Self {
        Self {
            robot,
            max_steps: 600,
            reward: RewardConfig::default(),
            state: StateKind::Paper,
            action: ActionKind::Joint,
            action_repeat: 1,
            delta: 0.0,
            filter: false,
        }
    }
}

/// What a step reports beside the reward.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepInfo {
    /// Every clearance exceeds `d_s`: the episode ended in success.
    pub success: bool,
    /// A component collided during this step.
    pub collision: bool,
    /// The smallest clearance at the end of the step, m.
    pub min_clearance: Real,
    /// Control periods taken in this episode.
    pub steps: usize,
    /// `r_o` of this step (summed over its control periods).
    pub obstacle_reward: Real,
    /// `r_a` of this step (summed over its control periods).
    pub motion_reward: Real,
    /// Control periods of this step in which the safety filter changed the agent's command (0
    /// without [`EnvConfig::filter`]).
    pub interventions: usize,
    /// The end-effector's deviation from its path at the end of the step, m.
    pub deviation: Real,
}

/// The result of one environment step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition {
    /// The reward of Eq. (14).
    pub reward: Real,
    /// The episode ended by success or collision: do not bootstrap.
    pub terminated: bool,
    /// The episode ran out of steps: bootstrap from the next state.
    pub truncated: bool,
    /// Details.
    pub info: StepInfo,
}

/// A reinforcement-learning environment, backend-neutral: observations and actions are plain slices.
pub trait Environment {
    /// The length of an observation.
    fn observation_len(&self) -> usize;
    /// The length of an action.
    fn action_len(&self) -> usize;
    /// Starts an episode drawn from `seed`; writes the first observation.
    ///
    /// # Errors
    /// Whatever drawing or starting the episode can fail with.
    fn reset(&mut self, seed: u64, observation: &mut [Real]) -> Result<()>;
    /// Applies `action` for one step; writes the next observation.
    ///
    /// # Errors
    /// Bad action lengths or values, or numerical errors below.
    fn step(&mut self, action: &[Real], observation: &mut [Real]) -> Result<Transition>;
}

/// How an episode of a [`NullSpaceEnv`] starts.
#[derive(Debug, Clone, PartialEq)]
pub enum Start<K: RobotKind = Planar> {
    /// The end-effector held where `state` puts it, obstacles at rest at `obstacles` (m) of the robot's
    /// obstacle radius: a reset of the held scenario, no new simulator.
    Hold {
        /// The start state.
        state: K::State,
        /// The obstacle centres, m.
        obstacles: Vec<K::Point>,
    },
    /// A scenario of its own (a moving episode's line and obstacle motions), run in the environment's
    /// tube.
    Scenario(Box<Scenario<K>>),
}

impl<K: RobotKind> Start<K> {
    /// The start of an episode for `robot` with `steps` control steps ([`Episode::scenario`] for a
    /// moving one).
    pub fn of_episode(episode: &Episode<K>, robot: &K::Description, steps: usize) -> Self {
        if episode.is_moving() {
            Start::Scenario(Box::new(episode.scenario(robot, steps)))
        } else {
            Start::Hold { state: episode.state(), obstacles: episode.obstacles.iter().map(Coords::point).collect() }
        }
    }
}

/// Where the episodes of a [`NullSpaceEnv`] come from: a start state and static obstacle centres, or a
/// scenario of their own.
pub trait EpisodeSource<K: RobotKind = Planar> {
    /// Draws one episode for `description` (validated as `robot`, with `geometry`) of `steps` control
    /// steps: a static one (the end-effector held, obstacles at rest) or a moving one (its line and
    /// obstacle motions).
    ///
    /// # Errors
    /// If no episode can be drawn.
    fn draw(
        &mut self,
        description: &K::Description,
        robot: &K::Robot,
        geometry: &K::Geometry,
        steps: usize,
        rng: &mut StdRng,
    ) -> Result<Start<K>>;
}

/// A start is a source that always draws itself (tests, demonstrations, a spatial robot's fixed
/// episode).
impl<K: RobotKind> EpisodeSource<K> for Start<K> {
    fn draw(
        &mut self,
        _: &K::Description,
        _: &K::Robot,
        _: &K::Geometry,
        _: usize,
        _: &mut StdRng,
    ) -> Result<Start<K>> {
        Ok(self.clone())
    }
}

/// Always the same episode (tests, demonstrations; the trainer sets it before each reset).
#[derive(Debug, Clone)]
pub struct FixedEpisode {
    /// The start state.
    pub state: RobotState,
    /// The obstacle centres (at the start, for moving ones), m.
    pub obstacles: Vec<Vec2>,
    /// The end-effector's line, for a moving episode (`None`: held).
    pub task: Option<TaskSpec>,
    /// Each obstacle's motion, for a moving episode (empty: at rest).
    pub motions: Vec<ObstacleMotion>,
}

impl FixedEpisode {
    /// A static episode: the end-effector held at `state`, obstacles at rest at `obstacles`.
    pub fn hold(state: RobotState, obstacles: Vec<Vec2>) -> Self {
        Self { state, obstacles, task: None, motions: Vec::new() }
    }

    /// The episode `episode` (static or moving).
    pub fn of(episode: &Episode) -> Self {
        Self {
            state: episode.state(),
            obstacles: episode.obstacles.iter().map(|o| Vec2::new(o[0], o[1])).collect(),
            task: episode.task,
            motions: episode.motions.clone(),
        }
    }
}

impl EpisodeSource for FixedEpisode {
    fn draw(
        &mut self,
        description: &RobotDescription,
        _: &FreeFloatingRobot,
        _: &RobotGeometry,
        steps: usize,
        _: &mut StdRng,
    ) -> Result<Start> {
        let episode = Episode {
            base: [self.state.base.x, self.state.base.y, self.state.base.z],
            q: self.state.q.iter().copied().collect(),
            obstacles: self.obstacles.iter().map(|o| [o.x, o.y]).collect(),
            task: self.task,
            motions: self.motions.clone(),
        };
        Ok(Start::of_episode(&episode, description, steps))
    }
}

/// Episodes drawn from one of the planner's named distributions (SPEC section 8 and the moving ones):
/// each reset draws a seed from its RNG and generates the one episode of that seed, as
/// [`spacebot_planner::episodes::generate`] generates a set of one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DistributionSource {
    /// The distribution.
    pub distribution: Distribution,
    /// Obstacles per episode (moving: 1 to 3; the E5 family has one).
    pub obstacles: usize,
}

impl EpisodeSource for DistributionSource {
    fn draw(
        &mut self,
        description: &RobotDescription,
        robot: &FreeFloatingRobot,
        geometry: &RobotGeometry,
        steps: usize,
        rng: &mut StdRng,
    ) -> Result<Start> {
        let seed = rng.random::<u64>();
        let set = spacebot_planner::episodes::generate(robot, geometry, self.distribution, 1, self.obstacles, seed)?;
        let episode = set.episodes.into_iter().next().ok_or_else(|| Error::InvalidConfig {
            message: format!("the `{}` distribution gave no episode", self.distribution.name()),
        })?;
        Ok(Start::of_episode(&episode, description, steps))
    }
}

/// A spatial robot's episodes: `free` and `near-start` ([`spacebot_planner::episodes::generate_for`]),
/// each reset the one episode of a seed drawn from its RNG, as in the plane.
impl EpisodeSource<Spatial> for DistributionSource {
    fn draw(
        &mut self,
        description: &spacebot_dyn::spatial::SpatialDescription,
        robot: &spacebot_dyn::spatial::SpatialRobot,
        geometry: &spacebot_geom::spatial::SpatialGeometry,
        steps: usize,
        rng: &mut StdRng,
    ) -> Result<Start<Spatial>> {
        let seed = rng.random::<u64>();
        let set = spacebot_planner::episodes::generate_for::<Spatial>(
            robot,
            geometry,
            self.distribution,
            1,
            self.obstacles,
            seed,
        )?;
        let episode = set.episodes.into_iter().next().ok_or_else(|| Error::InvalidConfig {
            message: format!("the `{}` distribution gave no episode", self.distribution.name()),
        })?;
        Ok(Start::of_episode(&episode, description, steps))
    }
}

/// The environment's safety layer ([`EnvConfig::filter`]): the CBF filter around the agent's command.
type Layer<K> = Filter<Commanded<K>, K>;

/// The safety layer for a robot with `joints` joints.
fn layer<K: RobotKind>(joints: usize) -> Result<Layer<K>> {
    let nominal = Commanded { phi: JointVector::zeros(joints), v_dev: K::Point::origin() };
    Ok(Filter::for_kind(Some(nominal), Method::Cbf, env_filter())?)
}

/// Runs the agent's command (`phi`, `v_dev`) at `observed` through `layer` (`scratch` a joint vector's
/// buffer); whether it changed it.
fn filter_command<K: RobotKind>(
    layer: &mut Layer<K>,
    observed: &Observation<'_, K>,
    phi: &mut JointVector,
    scratch: &mut JointVector,
    v_dev: &mut K::Point,
) -> Result<bool> {
    let before = layer.filter_counts().interventions;
    let nominal = layer.nominal_mut().expect("the environment's filter has a nominal");
    nominal.phi.copy_from(phi);
    nominal.v_dev = *v_dev;
    layer.act_relaxed(observed, scratch, v_dev)?;
    phi.copy_from(scratch);
    Ok(layer.filter_counts().interventions > before)
}

/// What the environment needs of a kind of robot beyond the planner's seam: a start state for the
/// simulator it holds before the first reset.
pub trait EnvKind: RobotKind {
    /// A valid state of `description` (the simulator's before the first reset).
    fn placeholder(description: &Self::Description) -> Self::State;
}

impl EnvKind for Planar {
    fn placeholder(description: &RobotDescription) -> RobotState {
        RobotState::new(nalgebra::Vector3::new(-0.2, 0.0, 0.0), JointVector::zeros(description.joints.len()))
    }
}

impl EnvKind for Spatial {
    fn placeholder(description: &spacebot_dyn::spatial::SpatialDescription) -> spacebot_dyn::spatial::SpatialState {
        // Every joint at zero, or at its nearer limit where zero is outside.
        let q = description.joints.iter().map(|j| j.limits.map_or(0.0, |(lo, hi)| 0.0f64.clamp(lo, hi))).collect();
        spacebot_dyn::spatial::SpatialState::new(spacebot_dyn::math::Iso3::identity(), JointVector::from_vec(q))
    }
}

/// The null-space obstacle-avoidance environment (SPEC section 5), for any kind of robot (the plane by
/// default).
pub struct NullSpaceEnv<S: EpisodeSource<K>, K: EnvKind = Planar> {
    config: EnvConfig<K>,
    source: S,
    simulator: Simulator<K>,
    geometry: K::Geometry,
    interface: Interface,
    writer: StateWriter<K>,
    phi: JointVector,
    null_motion: JointVector,
    done: bool,
    /// Whether the simulator holds a scenario of its own (a moving episode's or one given to
    /// [`NullSpaceEnv::reset_scenario`]) rather than the held static one that resets reuse.
    own_scenario: bool,
    /// The run so far, one row per control period, while recording ([`NullSpaceEnv::set_recording`]).
    trace: Option<Trace>,
    recording: bool,
    /// A component collided earlier in this episode (a scenario that does not stop on collision runs on).
    collided: bool,
    /// The safety filter around the agent's command ([`EnvConfig::filter`]).
    filter: Option<Layer<K>>,
    filtered_phi: JointVector,
}

impl<S: EpisodeSource<K>, K: EnvKind> NullSpaceEnv<S, K> {
    /// An environment drawing its episodes from `source`.
    ///
    /// # Errors
    /// The robot's validation errors.
    pub fn new(config: EnvConfig<K>, source: S) -> Result<Self> {
        if config.action_repeat == 0 || config.max_steps == 0 {
            return Err(Error::InvalidConfig {
                message: format!(
                    "action_repeat ({}) and max_steps ({}) must be >= 1",
                    config.action_repeat, config.max_steps
                ),
            });
        }
        config.reward.validate()?;
        spacebot_planner::relaxed::check_delta(config.delta)?;
        let robot = K::robot(&config.robot)?;
        let n = K::joints(&robot);
        let start = K::placeholder(&config.robot);
        let scenario =
            Scenario::<K>::episode(config.robot.clone(), start, &[], config.max_steps).with_delta(config.delta)?;
        let geometry = K::geometry(&robot, &scenario.geometry)?;
        let interface =
            Interface { joints: n, state: config.state, action: config.action, action_repeat: config.action_repeat };
        let filter = if config.filter { Some(layer(n)?) } else { None };
        Ok(Self {
            filter,
            filtered_phi: JointVector::zeros(n),
            simulator: Simulator::new(scenario)?,
            geometry,
            writer: interface.writer(),
            interface,
            source,
            phi: JointVector::zeros(n),
            null_motion: JointVector::zeros(n),
            done: true,
            own_scenario: false,
            trace: None,
            recording: false,
            collided: false,
            config,
        })
    }

    /// What a policy of this environment reads and writes.
    pub fn interface(&self) -> Interface {
        self.interface
    }

    /// The fixed input normalisation of this environment's states ([`Interface::observation_scale`]).
    pub fn observation_scale(&self) -> Vec<f32> {
        let scenario = self.simulator.scenario();
        let i = &self.interface;
        spacebot_planner::interface::observation_scale_in(
            i.joints,
            K::Point::DIM,
            scenario.phi_max,
            scenario.geometry.sensing_range,
            i.state,
        )
    }

    /// The simulator (state, clearances, Jacobian of the current step).
    pub fn simulator(&self) -> &Simulator<K> {
        &self.simulator
    }

    /// The robot's geometry (base box, links, `d_s`).
    pub fn geometry(&self) -> &K::Geometry {
        &self.geometry
    }

    /// The episode source.
    pub fn source_mut(&mut self) -> &mut S {
        &mut self.source
    }

    /// The configuration.
    pub fn config(&self) -> &EnvConfig<K> {
        &self.config
    }

    /// Records the run from the next reset on, one row per control period with the columns of
    /// [`Simulator::run`]'s trace (`false`: stop recording and drop the trace).
    pub fn set_recording(&mut self, on: bool) {
        self.recording = on;
        if !on {
            self.trace = None;
        }
    }

    /// The episode so far (its start and every control period since), while recording.
    pub fn trace(&self) -> Option<&Trace> {
        self.trace.as_ref()
    }

    /// Starts an episode of `scenario` itself (its robot, initial state, task, obstacles, steps and stop
    /// rules; a run to come through when it does not stop when clear, [`Scenario::succeeds_at_end`]).
    /// Stepped with the actions a policy would choose, it is the run `Simulator::run` makes.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] when the scenario's robot has another joint count than this
    /// environment's interface, and the simulator's errors.
    pub fn reset_scenario(&mut self, scenario: Scenario<K>, observation: &mut [Real]) -> Result<()> {
        let joints = K::joints(&K::robot(&scenario.robot)?);
        if joints != self.interface.joints {
            return Err(Error::InvalidConfig {
                message: format!(
                    "scenario `{}` has a robot of {} joints; this environment's is of {}",
                    scenario.name, joints, self.interface.joints
                ),
            });
        }
        self.simulator = Simulator::new(scenario)?;
        self.own_scenario = true;
        self.start(observation)
    }

    fn start(&mut self, observation: &mut [Real]) -> Result<()> {
        self.done = false;
        self.collided = false;
        if let Some(filter) = &mut self.filter {
            filter.reset();
        }
        self.trace = self.recording.then(|| self.simulator.new_trace());
        if let Some(trace) = &mut self.trace {
            self.simulator.record(trace);
        }
        self.write_observation(observation)
    }

    fn write_observation(&mut self, observation: &mut [Real]) -> Result<()> {
        self.writer.write(&self.simulator.observation(), observation).map_err(Error::from)
    }
}

impl<S: EpisodeSource<K>, K: EnvKind> Environment for NullSpaceEnv<S, K> {
    fn observation_len(&self) -> usize {
        self.writer.len()
    }

    fn action_len(&self) -> usize {
        self.interface.act_dim()
    }

    fn reset(&mut self, seed: u64, observation: &mut [Real]) -> Result<()> {
        let mut rng = StdRng::seed_from_u64(seed);
        let start = self.source.draw(
            &self.config.robot,
            self.simulator.robot(),
            &self.geometry,
            self.config.max_steps,
            &mut rng,
        )?;
        match start {
            Start::Scenario(scenario) => {
                // Its own line and obstacle motions: a simulator of its own (a reset, not a step).
                self.simulator = Simulator::new(scenario.with_delta(self.config.delta)?)?;
                self.own_scenario = true;
            }
            Start::Hold { state, obstacles } => {
                if self.own_scenario {
                    let hold =
                        Scenario::<K>::episode(self.config.robot.clone(), state.clone(), &[], self.config.max_steps)
                            .with_delta(self.config.delta)?;
                    self.simulator = Simulator::new(hold)?;
                    self.own_scenario = false;
                }
                self.simulator.reset_episode(state, &obstacles)?;
            }
        }
        self.start(observation)
    }

    fn step(&mut self, action: &[Real], observation: &mut [Real]) -> Result<Transition> {
        if self.done {
            return Err(Error::EpisodeOver);
        }
        let n = self.action_len();
        if action.len() != n {
            return Err(Error::DimensionMismatch { what: "action", expected: n, got: action.len() });
        }
        if let Some(index) = action.iter().position(|a| !a.is_finite()) {
            return Err(Error::NonFinite { what: "action", index });
        }
        let safe = self.simulator.scenario().geometry.safe_distance;
        let reward_config = self.config.reward;
        let at_end = self.simulator.scenario().succeeds_at_end();
        let (mut reward, mut obstacle_reward, mut motion_reward) = (0.0, 0.0, 0.0);
        let mut end = None;
        let mut hit = false;
        let mut interventions = 0;
        let delta = self.config.delta;
        for _ in 0..self.interface.action_repeat {
            let observed = self.simulator.observation();
            let mut v_dev = self.interface.command(&observed, action, &mut self.phi)?;
            let mut intervened = false;
            if let Some(filter) = &mut self.filter {
                intervened = filter_command(filter, &observed, &mut self.phi, &mut self.filtered_phi, &mut v_dev)?;
            }
            interventions += usize::from(intervened);
            // Eq. (16) with N_f at the state the action is taken in.
            self.null_motion.gemv(1.0, K::null_projector(self.simulator.jacobian()), &self.phi, 0.0);
            let motion = -self.null_motion.norm();
            let period = self.simulator.advance_relaxed(&self.phi, v_dev)?;
            if let Some(trace) = &mut self.trace {
                self.simulator.record(trace);
            }
            end = self.simulator.termination(Some(&period));
            hit |= period.collision.is_some() || K::colliding_component(self.simulator.clearances()).is_some();
            self.collided |= hit;
            let obstacle = reward_config.obstacle_reward::<K>(self.simulator.clearances(), safe);
            let penalty = match end {
                Some(Termination::Collision) => reward_config.collision_penalty,
                Some(end) if self.simulator.scenario().success(end, self.collided) => reward_config.success_reward,
                _ => 0.0,
            };
            reward += reward_config.lambda_1 * obstacle + reward_config.lambda_2 * motion + penalty;
            if intervened {
                reward += reward_config.intervention_penalty;
            }
            if delta > 0.0 && reward_config.deviation_penalty != 0.0 {
                reward += reward_config.deviation_penalty * self.simulator.deviation() / delta;
            }
            obstacle_reward += obstacle;
            motion_reward += motion;
            if end.is_some() {
                break;
            }
        }
        // A static episode succeeds when clear and is truncated when out of steps; a moving one succeeds
        // when its line ends without a collision (a termination: nothing follows the task).
        let timeout = end == Some(Termination::Timeout);
        let success = end.is_some_and(|end| self.simulator.scenario().success(end, self.collided));
        // The end of a run to come through ends it, whatever happened on the way.
        let terminated = matches!(end, Some(Termination::Collision | Termination::Clear | Termination::TubeExit))
            || (timeout && at_end);
        let truncated = timeout && !at_end;
        self.done = terminated || truncated;
        let info = StepInfo {
            success,
            collision: hit,
            min_clearance: K::min_clearance(self.simulator.clearances()),
            steps: self.simulator.steps(),
            obstacle_reward,
            motion_reward,
            interventions,
            deviation: self.simulator.deviation(),
        };
        self.write_observation(observation)?;
        Ok(Transition { reward, terminated, truncated, info })
    }
}
