//! The vector environment: each of its environments is the single environment of the same seeds, the
//! thread count changes nothing, next-step autoreset as Gymnasium 1.x defines it, and bad input refused.

use spacebot_planner::episodes::Distribution;
use spacebot_rl::{ActionKind, DistributionSource, EnvConfig, Environment, Error, NullSpaceEnv, StateKind, VectorEnv};

use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

fn config(max_steps: usize) -> EnvConfig {
    EnvConfig { max_steps, state: StateKind::NullSpaceMargins, action: ActionKind::NullSpeed, ..EnvConfig::default() }
}

const FREE: DistributionSource = DistributionSource { distribution: Distribution::Free, obstacles: 1 };

/// Random actions in [-1, 1], the same for every run of a test.
fn actions(steps: usize, width: usize) -> Vec<Vec<f64>> {
    let mut rng = StdRng::seed_from_u64(99);
    (0..steps).map(|_| (0..width).map(|_| rng.random_range(-1.0..1.0)).collect()).collect()
}

#[test]
fn each_environment_is_the_single_environment_of_its_seeds_on_any_thread_count() {
    let (envs, steps, seed) = (5, 40, 7);
    let config = config(15);
    let plan = actions(steps, envs);
    let mut runs = Vec::new();
    for threads in [1, 2, 3] {
        let mut vector = VectorEnv::new(&config, FREE, envs, threads).unwrap();
        assert_eq!(vector.threads(), threads);
        let mut outputs = vec![vector.reset(Some(seed)).unwrap().clone()];
        for a in &plan {
            outputs.push(vector.step(a).unwrap().clone());
        }
        runs.push(outputs);
    }
    assert_eq!(runs[0], runs[1], "two threads differ from one");
    assert_eq!(runs[0], runs[2], "three threads differ from one");

    // Environment i by hand: episodes drawn from the RNG of seed + i, next-step autoreset.
    let width = runs[0][0].observations.len() / envs;
    let mut ended_episodes = 0;
    for i in 0..envs {
        let mut env = NullSpaceEnv::new(config.clone(), FREE).unwrap();
        let mut rng = StdRng::seed_from_u64(seed + i as u64);
        let mut obs = vec![0.0; width];
        env.reset(rng.random::<u64>(), &mut obs).unwrap();
        assert_eq!(obs, runs[0][0].observations[i * width..(i + 1) * width]);
        let mut ended = false;
        for (s, a) in plan.iter().enumerate() {
            let out = &runs[0][s + 1];
            if ended {
                env.reset(rng.random::<u64>(), &mut obs).unwrap();
                assert!(out.reset[i], "step {s}: the step after an end resets");
                assert_eq!((out.rewards[i], out.terminated[i], out.truncated[i]), (0.0, false, false));
                ended = false;
            } else {
                let t = env.step(&a[i..i + 1], &mut obs).unwrap();
                assert!(!out.reset[i]);
                assert_eq!(
                    (out.rewards[i], out.terminated[i], out.truncated[i]),
                    (t.reward, t.terminated, t.truncated)
                );
                assert_eq!(out.success[i], t.info.success);
                ended = t.terminated || t.truncated;
                ended_episodes += usize::from(ended);
            }
            assert_eq!(obs, out.observations[i * width..(i + 1) * width], "environment {i}, step {s}");
        }
    }
    // 40 steps of a 15-step budget: every environment ended and restarted at least twice.
    assert!(ended_episodes >= 2 * envs, "{ended_episodes} episodes ended");
}

#[test]
fn the_step_after_an_early_end_ignores_the_action_and_returns_the_reset_observation() {
    // A 2-step budget: the episode is truncated by the second step, whatever the action.
    let mut vector = VectorEnv::new(&config(2), FREE, 2, 2).unwrap();
    let first = vector.reset(Some(3)).unwrap().clone();
    assert!(first.reset.iter().all(|r| *r));
    vector.step(&[0.5, -0.5]).unwrap();
    let end = vector.step(&[0.5, -0.5]).unwrap().clone();
    assert_eq!(end.truncated, vec![true, true]);
    assert_eq!(end.terminated, vec![false, false]);
    // Any action, even one far out of range, is ignored in the autoreset step.
    let a = vector.step(&[1e6, -1e6]).unwrap().clone();
    let mut again = VectorEnv::new(&config(2), FREE, 2, 1).unwrap();
    again.reset(Some(3)).unwrap();
    again.step(&[0.5, -0.5]).unwrap();
    again.step(&[0.5, -0.5]).unwrap();
    let b = again.step(&[0.0, 0.0]).unwrap().clone();
    assert_eq!(a, b);
    assert_eq!(a.reset, vec![true, true]);
    assert_eq!(a.rewards, vec![0.0, 0.0]);
    assert_eq!((a.terminated.clone(), a.truncated.clone()), (vec![false, false], vec![false, false]));
    // The next episode is a new draw: its first observation differs from the first episode's.
    assert_ne!(a.observations, first.observations);
}

#[test]
fn bad_input_is_refused_before_anything_moves() {
    assert!(matches!(VectorEnv::new(&config(5), FREE, 0, 1), Err(Error::InvalidConfig { .. })));
    assert!(matches!(VectorEnv::new(&config(5), FREE, 2, 0), Err(Error::InvalidConfig { .. })));
    // A count far beyond any use is refused at once, naming the maximum, before anything is allocated.
    match VectorEnv::new(&config(5), FREE, 10_000_000, 1) {
        Err(Error::InvalidConfig { message }) => {
            assert!(message.contains(&spacebot_rl::MAX_ENVS.to_string()), "{message}")
        }
        other => panic!("{:?}", other.map(|_| ())),
    }
    let mut vector = VectorEnv::new(&config(5), FREE, 3, 2).unwrap();
    assert!(matches!(vector.step(&[0.0; 3]), Err(Error::EpisodeOver)));
    let start = vector.reset(Some(1)).unwrap().clone();
    assert!(matches!(vector.step(&[0.0; 2]), Err(Error::DimensionMismatch { expected: 3, got: 2, .. })));
    assert!(matches!(vector.step(&[0.0, f64::NAN, 0.0]), Err(Error::NonFinite { index: 1, .. })));
    // Nothing moved: the next good step is the first step from the reset state.
    let moved = vector.step(&[0.0; 3]).unwrap().clone();
    let mut fresh = VectorEnv::new(&config(5), FREE, 3, 2).unwrap();
    assert_eq!(fresh.reset(Some(1)).unwrap(), &start);
    assert_eq!(fresh.step(&[0.0; 3]).unwrap(), &moved);
}

#[test]
fn a_scenario_stepped_in_the_environment_records_the_closed_loop_run_bit_for_bit() {
    use spacebot_planner::{Scenario, Simulator, ZeroPolicy};
    let scenario = Scenario::paper_dynamic();
    let (outcome, trace) = Simulator::new(scenario.clone()).unwrap().run(&mut ZeroPolicy).unwrap();
    let mut env = NullSpaceEnv::new(EnvConfig::default(), FREE).unwrap();
    env.set_recording(true);
    let mut obs = vec![0.0; env.observation_len()];
    env.reset_scenario(scenario, &mut obs).unwrap();
    let mut last = None;
    while last.is_none() {
        let t = env.step(&[0.0; 3], &mut obs).unwrap();
        if t.terminated || t.truncated {
            last = Some(t);
        }
    }
    assert_eq!(env.trace().unwrap(), &trace);
    // E5 without avoidance collides and runs on through it (it does not stop on collision) to the end
    // of its line: terminated there (nothing follows the task), without success.
    let t = last.unwrap();
    assert!(outcome.collision.is_some() && !outcome.collided());
    assert!(t.terminated && !t.truncated && !t.info.success);
    // A scenario of another joint count is refused by name.
    let five = Scenario::hold(
        spacebot_dyn::ParameterSet::Paper.chain(5),
        spacebot_dyn::RobotState::from_degrees(nalgebra::Vector3::new(-0.2, 0.0, 0.0), &[10.0; 5]),
        &[],
        10,
    );
    let err = env.reset_scenario(five, &mut obs).unwrap_err();
    assert!(err.to_string().contains("5 joints"), "{err}");
}
