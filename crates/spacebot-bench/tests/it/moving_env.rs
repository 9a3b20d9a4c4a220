//! The RL environment on moving episodes: without avoidance it ends in a collision, with the
//! clairvoyant's plan in success (a termination, the success reward paid), and a static episode after
//! a moving one runs as in a fresh environment.

use spacebot_bench::clairvoyant::{ClairvoyantConfig, plan};
use spacebot_bench::{Distribution, generate};
use spacebot_dyn::{FreeFloatingRobot, ParameterSet};
use spacebot_geom::{GeometryConfig, RobotGeometry};
use spacebot_rl::{ActionKind, EnvConfig, Environment, FixedEpisode, NullSpaceEnv, RewardConfig, StateKind};

fn env() -> NullSpaceEnv<FixedEpisode> {
    let config = EnvConfig {
        state: StateKind::NullSpaceMotion,
        action: ActionKind::NullSpeedDiscrete,
        reward: RewardConfig { success_reward: 100.0, ..RewardConfig::default() },
        ..EnvConfig::default()
    };
    let start = spacebot_dyn::RobotState::from_degrees(nalgebra::Vector3::new(-0.2, 0.0, 0.0), &[0.0, 0.0, 0.0]);
    NullSpaceEnv::new(config, FixedEpisode::hold(start, Vec::new())).unwrap()
}

/// Runs `decisions` (one per control step; 0 past their end) from a reset; the last transition.
fn run(env: &mut NullSpaceEnv<FixedEpisode>, decisions: &[i8]) -> spacebot_rl::Transition {
    let mut obs = vec![0.0; env.observation_len()];
    env.reset(0, &mut obs).unwrap();
    let mut k = 0;
    loop {
        let s = f64::from(decisions.get(k).copied().unwrap_or(0));
        let t = env.step(&[s], &mut obs).unwrap();
        k += 1;
        if t.terminated || t.truncated {
            return t;
        }
    }
}

#[test]
fn moving_episodes_end_in_a_collision_or_a_success_at_the_end_of_the_line() {
    let description = ParameterSet::Paper.description();
    let robot = FreeFloatingRobot::new(description.clone()).unwrap();
    let geometry = RobotGeometry::new(GeometryConfig::default()).unwrap();
    let set = generate(&robot, &geometry, Distribution::Moving, 8, 1, 71).unwrap();
    let config = ClairvoyantConfig { beam: 16, interval: 1, ..ClairvoyantConfig::default() };
    let mut env = env();
    let mut solved = 0;
    for e in &set.episodes {
        *env.source_mut() = FixedEpisode::of(e);
        let still = run(&mut env, &[]);
        assert!(still.terminated && still.info.collision && !still.info.success);
        let p = plan(&e.scenario(&description, 600), &config).unwrap();
        let t = run(&mut env, &p.decisions);
        assert_eq!(t.info.success, p.success, "the environment ends as the plan's own run");
        if p.success {
            assert!(t.terminated && !t.truncated, "the end of the line ends the episode in success");
            assert_eq!(t.info.steps, p.steps);
            assert!(t.reward >= 100.0 - 20.0, "the success reward is paid: {}", t.reward);
            solved += 1;
        }
    }
    assert!(solved > 0);
    // A static episode after the moving ones runs as in a fresh environment.
    let free = generate(&robot, &geometry, Distribution::Free, 1, 1, 72).unwrap();
    let e = &free.episodes[0];
    *env.source_mut() = FixedEpisode::of(e);
    let mut fresh = self::env();
    *fresh.source_mut() = FixedEpisode::of(e);
    let decisions = [1i8; 600];
    let (a, b) = (run(&mut env, &decisions), run(&mut fresh, &decisions));
    assert_eq!(
        (a.terminated, a.truncated, a.info.steps, a.reward),
        (b.terminated, b.truncated, b.info.steps, b.reward)
    );
}
