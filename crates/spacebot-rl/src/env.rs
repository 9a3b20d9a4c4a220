//! The null-space obstacle-avoidance environment of SPEC section 5 on top of the planner's simulator.
//!
//! * State (Eq. (13)): `[q_m (n), q_m_dot (n), p_0, ..., p_n (2 each)]`, 14 numbers for 3 joints, in rad,
//!   rad/s and m, unnormalised (normalisation belongs to the learner and is saved with its model);
//!   [`EnvConfig::state`] can append the null-space clearance gradients or rates ([`StateKind`]).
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
//! * Reward shaping (beyond the paper, off by default): with a [`Potential`] attached and
//!   [`RewardConfig::progress_shaping`] `= k`, every step adds `k (Phi(s') - Phi(s))`
//!   (potential-based shaping, Ng, Harada and Russell 1999), reported apart in [`StepInfo::shaping`].

use rand::SeedableRng;
use rand::rngs::StdRng;
use spacebot_dyn::math::{JointVector, Real, Vec2};
use spacebot_dyn::{FreeFloatingRobot, RobotDescription, RobotState};
use spacebot_geom::{Clearances, RobotGeometry};
use spacebot_planner::{ActionKind, Observation, Scenario, Simulator, StateKind, StateWriter};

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
    /// `k` of the potential-based shaping term `k (Phi(s') - Phi(s))` added to every step (0: none, the
    /// paper). Needs a [`Potential`] attached to the environment.
    pub progress_shaping: Real,
    /// The look-ahead of the oracle's potential, control steps: `Phi = -min(steps to clear, horizon)`
    /// (read by the potential's builder, `spacebot_bench::OraclePotential`).
    pub shaping_horizon: usize,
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
            progress_shaping: 0.0,
            shaping_horizon: 100,
        }
    }
}

impl RewardConfig {
    /// One component's term of Eq. (15) for clearance `d` (m) and safe distance `d_s`:
    /// `min(ln(((e^b - e^a) / d_s) d + e^a) - b, 0)`: `a - b` at contact, 0 from `d_s` on.
    pub fn obstacle_term(&self, d: Real, safe_distance: Real) -> Real {
        let (ea, eb) = (self.a.exp(), self.b.exp());
        (((eb - ea) / safe_distance * d.max(0.0) + ea).ln() - self.b).min(0.0)
    }

    /// `r_o` of Eq. (15) over the components of `clearances`.
    pub fn obstacle_reward(&self, clearances: &Clearances, safe_distance: Real) -> Real {
        let skip = usize::from(self.links_only);
        clearances.components().iter().skip(skip).map(|c| self.obstacle_term(c.clearance, safe_distance)).sum()
    }
}

/// Settings of the environment.
#[derive(Debug, Clone, PartialEq)]
pub struct EnvConfig {
    /// The robot (either parameter set, any payload or base mass).
    pub robot: RobotDescription,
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
}

impl Default for EnvConfig {
    fn default() -> Self {
        Self {
            robot: spacebot_dyn::ParameterSet::Paper.description(),
            max_steps: 600,
            reward: RewardConfig::default(),
            state: StateKind::Paper,
            action: ActionKind::Joint,
            action_repeat: 1,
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
    /// The shaping term included in the reward, `k (Phi(s') - Phi(s))` (0 without shaping); the
    /// reward of Eq. (14) is `reward - shaping`.
    pub shaping: Real,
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

/// A potential `Phi(s)` for reward shaping, evaluated at the start of an episode and after every step
/// (terminal states included). The feasibility oracle's distance to success is the one this project
/// ships (`spacebot_bench::OraclePotential`: it lives a layer above this crate).
pub trait Potential: Send {
    /// `Phi` at `observation`.
    ///
    /// # Errors
    /// Whatever the potential fails with.
    fn value(&mut self, observation: &Observation<'_>) -> Result<Real>;
}

/// Where the episodes of a [`NullSpaceEnv`] come from: a start state and static obstacle centres.
pub trait EpisodeSource {
    /// Draws one episode.
    ///
    /// # Errors
    /// If no episode can be drawn.
    fn draw(
        &mut self,
        robot: &FreeFloatingRobot,
        geometry: &RobotGeometry,
        rng: &mut StdRng,
    ) -> Result<(RobotState, Vec<Vec2>)>;
}

/// Always the same episode (tests, demonstrations).
#[derive(Debug, Clone)]
pub struct FixedEpisode {
    /// The start state.
    pub state: RobotState,
    /// The obstacle centres, m.
    pub obstacles: Vec<Vec2>,
}

impl EpisodeSource for FixedEpisode {
    fn draw(&mut self, _: &FreeFloatingRobot, _: &RobotGeometry, _: &mut StdRng) -> Result<(RobotState, Vec<Vec2>)> {
        Ok((self.state.clone(), self.obstacles.clone()))
    }
}

/// The null-space obstacle-avoidance environment (SPEC section 5).
pub struct NullSpaceEnv<S: EpisodeSource> {
    config: EnvConfig,
    source: S,
    simulator: Simulator,
    geometry: RobotGeometry,
    writer: StateWriter,
    phi: JointVector,
    null_motion: JointVector,
    steps: usize,
    done: bool,
    potential: Option<Box<dyn Potential>>,
    /// Whether shaping is applied (with `progress_shaping != 0`); off for evaluation episodes.
    shaping_on: bool,
    /// `Phi` of the current state (0 without a potential).
    phi_now: Real,
}

impl<S: EpisodeSource> NullSpaceEnv<S> {
    /// An environment drawing its episodes from `source`.
    ///
    /// # Errors
    /// The robot's validation errors.
    pub fn new(config: EnvConfig, source: S) -> Result<Self> {
        if config.action_repeat == 0 || config.max_steps == 0 {
            return Err(Error::InvalidConfig {
                message: format!(
                    "action_repeat ({}) and max_steps ({}) must be >= 1",
                    config.action_repeat, config.max_steps
                ),
            });
        }
        let robot = FreeFloatingRobot::new(config.robot.clone())?;
        let n = robot.joints();
        let start = RobotState::new(nalgebra::Vector3::new(-0.2, 0.0, 0.0), JointVector::zeros(n));
        let scenario = Scenario::hold(config.robot.clone(), start, &[], config.max_steps);
        let geometry = RobotGeometry::new(scenario.geometry)?;
        Ok(Self {
            simulator: Simulator::new(scenario)?,
            geometry,
            writer: StateWriter::new(config.state, n),
            source,
            phi: JointVector::zeros(n),
            null_motion: JointVector::zeros(n),
            steps: 0,
            done: true,
            potential: None,
            shaping_on: true,
            phi_now: 0.0,
            config,
        })
    }

    /// Attaches (or with `None` removes) the potential of [`RewardConfig::progress_shaping`].
    pub fn set_potential(&mut self, potential: Option<Box<dyn Potential>>) {
        self.potential = potential;
    }

    /// Turns shaping off (or back on) from the next reset: evaluation episodes need no potential, and
    /// their rewards are then exactly Eq. (14)'s.
    pub fn set_shaping(&mut self, on: bool) {
        self.shaping_on = on;
    }

    /// Whether a potential is attached.
    pub fn has_potential(&self) -> bool {
        self.potential.is_some()
    }

    /// `Phi` of the current state, 0 without shaping.
    fn potential_now(&mut self) -> Result<Real> {
        if self.config.reward.progress_shaping == 0.0 || !self.shaping_on {
            return Ok(0.0);
        }
        let Some(p) = self.potential.as_mut() else {
            return Err(Error::InvalidConfig {
                message: "progress_shaping is set but no potential is attached (cargo xtask train attaches the \
                          oracle's)"
                    .into(),
            });
        };
        let phi = p.value(&self.simulator.observation())?;
        if !phi.is_finite() {
            return Err(Error::NonFinite { what: "potential", index: 0 });
        }
        Ok(phi)
    }

    /// The simulator (state, clearances, Jacobian of the current step).
    pub fn simulator(&self) -> &Simulator {
        &self.simulator
    }

    /// The robot's geometry (base box, links, `d_s`).
    pub fn geometry(&self) -> &RobotGeometry {
        &self.geometry
    }

    /// The episode source.
    pub fn source_mut(&mut self) -> &mut S {
        &mut self.source
    }

    /// The configuration.
    pub fn config(&self) -> &EnvConfig {
        &self.config
    }

    fn write_observation(&mut self, observation: &mut [Real]) -> Result<()> {
        self.writer.write(&self.simulator.observation(), observation).map_err(Error::from)
    }
}

impl<S: EpisodeSource> Environment for NullSpaceEnv<S> {
    fn observation_len(&self) -> usize {
        self.writer.len()
    }

    fn action_len(&self) -> usize {
        self.config.action.len(self.simulator.robot().joints())
    }

    fn reset(&mut self, seed: u64, observation: &mut [Real]) -> Result<()> {
        let mut rng = StdRng::seed_from_u64(seed);
        let (state, obstacles) = self.source.draw(self.simulator.robot(), &self.geometry, &mut rng)?;
        self.simulator.reset_episode(state, &obstacles)?;
        self.steps = 0;
        self.phi_now = self.potential_now()?;
        self.done = false;
        self.write_observation(observation)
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
        let phi_max = self.simulator.scenario().phi_max;
        let safe = self.simulator.scenario().geometry.safe_distance;
        let reward_config = self.config.reward;
        let (mut reward, mut obstacle_reward, mut motion_reward) = (0.0, 0.0, 0.0);
        let (mut success, mut collision) = (false, false);
        for _ in 0..self.config.action_repeat {
            self.config.action.phi_dot(self.simulator.jacobian(), action, phi_max, &mut self.phi)?;
            // Eq. (16) with N_f at the state the action is taken in.
            self.null_motion.gemv(1.0, self.simulator.jacobian().null_projector(), &self.phi, 0.0);
            let motion = -self.null_motion.norm();
            let period = self.simulator.advance(&self.phi)?;
            self.steps += 1;
            let clearances = self.simulator.clearances();
            collision = period.collision.is_some() || clearances.collision();
            success = !collision && clearances.all_clear(safe);
            let obstacle = reward_config.obstacle_reward(clearances, safe);
            let penalty = if collision {
                reward_config.collision_penalty
            } else if success {
                reward_config.success_reward
            } else {
                0.0
            };
            reward += reward_config.lambda_1 * obstacle + reward_config.lambda_2 * motion + penalty;
            obstacle_reward += obstacle;
            motion_reward += motion;
            if success || collision || self.steps >= self.config.max_steps {
                break;
            }
        }
        let terminated = success || collision;
        let truncated = !terminated && self.steps >= self.config.max_steps;
        self.done = terminated || truncated;
        let phi_next = self.potential_now()?;
        let shaping = reward_config.progress_shaping * (phi_next - self.phi_now);
        self.phi_now = phi_next;
        reward += shaping;
        let clearances = self.simulator.clearances();
        let info = StepInfo {
            success,
            collision,
            min_clearance: clearances.min_clearance(),
            steps: self.steps,
            obstacle_reward,
            motion_reward,
            shaping,
        };
        self.write_observation(observation)?;
        Ok(Transition { reward, terminated, truncated, info })
    }
}
