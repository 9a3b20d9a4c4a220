//! Helpers shared by the learner's tests.

use std::sync::atomic::AtomicBool;

use spacebot_rl::{EpochOutcome, ExploreConfig, ReplayBuffer, SacConfig, Strategy, TrainConfig, TrainKind, Trainer};

/// A buffer of smooth pseudo-transitions, some terminated.
#[allow(dead_code)] // Not every test binary that shares this module fills a buffer.
pub fn filled_buffer(obs_dim: usize, act_dim: usize, n: usize) -> ReplayBuffer {
    let mut buffer = ReplayBuffer::new(obs_dim, act_dim, n);
    for i in 0..n {
        let x = i as f32 * 0.013;
        let obs: Vec<f32> = (0..obs_dim).map(|k| (x + k as f32 * 0.7).sin()).collect();
        let act: Vec<f32> = (0..act_dim).map(|k| (x * 1.3 + k as f32).cos() * 0.9).collect();
        let next: Vec<f32> = obs.iter().map(|o| o * 0.95 + 0.01).collect();
        buffer.push(&obs, &act, -(x.sin().abs()) * 3.0, &next, i % 7 == 3).unwrap();
    }
    buffer
}

/// A training run small enough for a test: 4 epochs of 3 episodes of at most 25 steps, a 16-unit SAC.
#[allow(dead_code)] // Not every test binary that shares this module trains.
pub fn tiny(strategy: Strategy) -> TrainConfig {
    TrainConfig {
        strategy,
        seed: 11,
        epochs: 4,
        episodes_per_epoch: 3,
        test_episodes: 2,
        max_steps: 25,
        free_eval_every: 2,
        free_eval_episodes: 3,
        sac: SacConfig { hidden: 16, batch_size: 16, buffer_size: 400, ..SacConfig::default() },
        explore: ExploreConfig { warmup_steps: 40, ..ExploreConfig::default() },
        ..TrainConfig::default()
    }
}

/// Runs `epochs` epochs, each to its end.
#[allow(dead_code)] // Not every test binary that shares this module trains.
pub fn run<K: TrainKind>(trainer: &mut Trainer<K>, epochs: usize) {
    let stop = AtomicBool::new(false);
    for _ in 0..epochs {
        assert!(matches!(trainer.run_epoch(None, &stop).unwrap(), EpochOutcome::Finished(_)));
    }
}
