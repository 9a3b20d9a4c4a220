//! The experiment runners of SPEC section 10 (E2-E5; E1 reads the training CSVs): numbers only. Figures
//! and the report are drawn by `cargo xtask reproduce`.

use serde::Serialize;
use spacebot_dyn::math::{Real, Vec2};
use spacebot_dyn::{FreeFloatingRobot, ParameterSet, RobotDescription};
use spacebot_geom::{GeometryConfig, RobotGeometry};
use spacebot_planner::episodes::{Distribution, EpisodeSet, generate};
use spacebot_planner::{NullSpacePolicy, Outcome, Scenario, Simulator, Trace};
use spacebot_rl::{EnvConfig, Environment, FixedEpisode, ModelPolicy, NullSpaceEnv};

use crate::error::Result;
use crate::evaluate::{Evaluation, evaluate_known, evaluate_parallel, feasibility};
use crate::gpm::{Gpm, GpmConfig, GradientMethod};
use crate::parallel::default_threads;

/// Control steps per test episode (SPEC section 5).
pub const EPISODE_STEPS: usize = 600;

/// Episodes of the single-threaded pass that times each E4 method when the evaluation itself ran on
/// several threads (whose step times a neighbour's load would colour).
pub const TIMING_EPISODES: usize = 50;

/// Evaluates copies of `policy`, one per core, on `set` (outcomes as on one thread).
///
/// # Errors
/// Errors of the simulator or the policy.
pub fn evaluate_copies<P: NullSpacePolicy + Clone + Send>(
    description: &RobotDescription,
    set: &EpisodeSet,
    feasible: &[bool],
    policy: &P,
) -> Result<Evaluation> {
    let copies = vec![policy.clone(); default_threads()];
    evaluate_parallel(description, set, feasible, copies, EPISODE_STEPS, |_, _| {})
}

/// As [`evaluate_copies`]; when it ran on several threads, `step_us_median` is then replaced by the
/// median step time of a pass over the first [`TIMING_EPISODES`] episodes on the calling thread alone.
///
/// # Errors
/// Errors of the simulator or the policy.
pub fn evaluate_timed<P: NullSpacePolicy + Clone + Send>(
    description: &RobotDescription,
    set: &EpisodeSet,
    feasible: &[bool],
    policy: &mut P,
) -> Result<Evaluation> {
    let mut eval = evaluate_copies(description, set, feasible, policy)?;
    if default_threads() > 1 {
        let count = TIMING_EPISODES.min(set.episodes.len());
        let head = EpisodeSet { episodes: set.episodes[..count].to_vec(), units: set.units.clone(), ..*set };
        let timing = evaluate_known(description, &head, &feasible[..count], policy, EPISODE_STEPS, |_, _| {})?;
        eval.step_us_median = timing.step_us_median;
    }
    Ok(eval)
}

/// The paper robot.
pub fn paper_robot() -> RobotDescription {
    ParameterSet::Paper.description()
}

/// Draws `count` `distribution` episodes with `obstacles` obstacles each for `description`.
///
/// # Errors
/// The generator's errors.
pub fn episodes(
    description: &RobotDescription,
    distribution: Distribution,
    count: usize,
    obstacles: usize,
    seed: u64,
) -> Result<EpisodeSet> {
    let robot = FreeFloatingRobot::new(description.clone())?;
    let geometry = RobotGeometry::new(GeometryConfig::default())?;
    Ok(generate(&robot, &geometry, distribution, count, obstacles, seed)?)
}

/// One episode of the trained agent through the RL environment: its return and whether it succeeded.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Rollout {
    /// Sum of the rewards of Eq. (14).
    pub ret: Real,
    /// Every clearance exceeded `d_s` within the step budget.
    pub success: bool,
}

/// Runs `policy` deterministically on every episode of `set` in the RL environment of `description`.
///
/// # Errors
/// Errors of the environment or the policy.
pub fn rollouts(description: &RobotDescription, set: &EpisodeSet, policy: &mut ModelPolicy) -> Result<Vec<Rollout>> {
    let first = set.episodes.first().map(|e| e.state());
    let Some(state) = first else { return Ok(Vec::new()) };
    let config = EnvConfig {
        robot: description.clone(),
        max_steps: EPISODE_STEPS,
        state: policy.info().state,
        action: policy.info().action,
        action_repeat: policy.info().action_repeat,
        ..EnvConfig::default()
    };
    let mut env = NullSpaceEnv::new(config, FixedEpisode::hold(state, Vec::new()))?;
    let n = env.action_len();
    let mut obs = vec![0.0; env.observation_len()];
    let mut action = vec![0.0f32; n];
    let mut action_f64 = vec![0.0; n];
    let mut out = Vec::with_capacity(set.episodes.len());
    for e in &set.episodes {
        let source = env.source_mut();
        source.state = e.state();
        source.obstacles = e.obstacles.iter().map(|o| Vec2::new(o[0], o[1])).collect();
        env.reset(0, &mut obs)?;
        let mut ret = 0.0;
        loop {
            policy.action(&obs, &mut action)?;
            for (d, a) in action_f64.iter_mut().zip(&action) {
                *d = Real::from(*a);
            }
            let t = env.step(&action_f64, &mut obs)?;
            ret += t.reward;
            if t.terminated || t.truncated {
                out.push(Rollout { ret, success: t.info.success });
                break;
            }
        }
    }
    Ok(out)
}

/// E2: the agent on `free` episodes with a given number of obstacles.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ObstacleCountResult {
    /// Obstacles per episode.
    pub obstacles: usize,
    /// Episodes.
    pub episodes: usize,
    /// The agent's success rate.
    pub success_rate: Real,
    /// The oracle ceiling.
    pub ceiling: Real,
    /// Success as a fraction of the ceiling.
    pub fraction_of_ceiling: Real,
}

/// Runs E2 for each obstacle count (episodes of seed `seed + count`). Returns the rows and the episode
/// sets.
///
/// # Errors
/// Errors of the generator, the oracle, the simulator or the policy.
pub fn e2(
    policy: &mut ModelPolicy,
    counts: &[usize],
    episodes_per_count: usize,
    seed: u64,
) -> Result<Vec<(ObstacleCountResult, EpisodeSet)>> {
    let description = paper_robot();
    let mut out = Vec::with_capacity(counts.len());
    for &k in counts {
        let set = episodes(&description, Distribution::Free, episodes_per_count, k, seed + k as u64)?;
        let feasible = feasibility(&description, &set, EPISODE_STEPS)?;
        let eval = evaluate_copies(&description, &set, &feasible, policy)?;
        out.push((
            ObstacleCountResult {
                obstacles: k,
                episodes: eval.episodes,
                success_rate: eval.success_rate(),
                ceiling: eval.ceiling(),
                fraction_of_ceiling: eval.fraction_of_ceiling(),
            },
            set,
        ));
    }
    Ok(out)
}

/// E3: one mass group.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MassGroupResult {
    /// The base or payload mass, kg.
    pub mass_kg: Real,
    /// Episodes.
    pub episodes: usize,
    /// The agent's success rate.
    pub success_rate: Real,
    /// Mean return.
    pub return_mean: Real,
    /// The oracle ceiling for this robot.
    pub ceiling: Real,
}

/// Which mass E3 varies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MassKind {
    /// The base mass (inertia scaled with it).
    Base,
    /// The payload mass (inertia scaled with it).
    Payload,
}

/// Runs E3 over `masses` of `kind`: the same `free` episodes (seed `seed`, drawn for the paper robot's
/// geometry, which the masses do not change) for every group.
///
/// # Errors
/// Errors of the generator, the oracle, the environment or the policy.
pub fn e3(
    policy: &mut ModelPolicy,
    kind: MassKind,
    masses: &[Real],
    episodes_per_group: usize,
    seed: u64,
) -> Result<Vec<MassGroupResult>> {
    let set = episodes(&paper_robot(), Distribution::Free, episodes_per_group, 1, seed)?;
    let mut out = Vec::with_capacity(masses.len());
    for &m in masses {
        let description = match kind {
            MassKind::Base => paper_robot().with_base_mass(m),
            MassKind::Payload => paper_robot().with_payload_mass(m),
        };
        let feasible = feasibility(&description, &set, EPISODE_STEPS)?;
        let runs = rollouts(&description, &set, policy)?;
        let n = runs.len().max(1) as Real;
        out.push(MassGroupResult {
            mass_kg: m,
            episodes: runs.len(),
            success_rate: runs.iter().filter(|r| r.success).count() as Real / n,
            return_mean: runs.iter().map(|r| r.ret).sum::<Real>() / n,
            ceiling: feasible.iter().filter(|f| **f).count() as Real / feasible.len().max(1) as Real,
        });
    }
    Ok(out)
}

/// E4: one distribution.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MethodComparison {
    /// The episodes.
    #[serde(skip)]
    pub set: EpisodeSet,
    /// The oracle's verdicts.
    pub feasible: Vec<bool>,
    /// The agent.
    pub rl: Evaluation,
    /// GPM, analytic gradient.
    pub gpm: Evaluation,
    /// GPM, finite-difference gradient.
    pub gpm_fd: Evaluation,
    /// Episodes both the agent and GPM solve.
    pub both_succeeded: usize,
}

/// Runs E4 on `count` episodes of `distribution` (seed `seed`).
///
/// # Errors
/// Errors of the generator, the oracle, the simulator or the policies.
pub fn e4(policy: &mut ModelPolicy, distribution: Distribution, count: usize, seed: u64) -> Result<MethodComparison> {
    let description = paper_robot();
    let set = episodes(&description, distribution, count, 1, seed)?;
    let feasible = feasibility(&description, &set, EPISODE_STEPS)?;
    let n = description.joints.len();
    let rl = evaluate_timed(&description, &set, &feasible, policy)?;
    let mut gpm_policy = Gpm::with_method(GpmConfig::default(), n, GradientMethod::Analytic);
    let gpm = evaluate_timed(&description, &set, &feasible, &mut gpm_policy)?;
    let mut fd_policy = Gpm::with_method(GpmConfig::default(), n, GradientMethod::FiniteDifference);
    let gpm_fd = evaluate_timed(&description, &set, &feasible, &mut fd_policy)?;
    let both_succeeded = rl.outcomes.iter().zip(&gpm.outcomes).filter(|(a, b)| a.success && b.success).count();
    Ok(MethodComparison { set, feasible, rl, gpm, gpm_fd, both_succeeded })
}

/// E5: one run of the paper's dynamic scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct DynamicRun {
    /// The policy's name.
    pub policy: String,
    /// Events and extremes.
    pub summary: Outcome,
    /// The per-step record.
    pub trace: Trace,
    /// The time link 2 first touches an obstacle, s (at control steps).
    pub link2_collision_s: Option<Real>,
}

/// Runs E5 with `policy`.
///
/// # Errors
/// Errors of the simulator or the policy.
pub fn e5(policy: &mut dyn NullSpacePolicy) -> Result<DynamicRun> {
    e5_in(policy, 0.0)
}

/// E5 in the tube `delta` (m, the relaxed regime of SPEC section 11; 0 is [`e5`]): the run gets the
/// 5 s settling time after the line ends.
///
/// # Errors
/// A bad `delta`; errors of the simulator or the policy.
pub fn e5_in(policy: &mut dyn NullSpacePolicy, delta: Real) -> Result<DynamicRun> {
    let mut sim = Simulator::new(Scenario::paper_dynamic().with_delta(delta)?)?;
    let (summary, trace) = sim.run(policy)?;
    let times = trace.column("t").unwrap_or_default();
    let link2 = trace.column("clearance_link2").unwrap_or_default();
    let link2_collision_s = times.iter().zip(&link2).find(|(_, c)| **c <= 0.0).map(|(t, _)| *t);
    Ok(DynamicRun { policy: policy.name().to_owned(), summary, trace, link2_collision_s })
}
