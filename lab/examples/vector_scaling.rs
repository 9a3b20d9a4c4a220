//! Steps/s of the vector environment on 1 and 2 threads, Rust alone (no Python): how much of the
//! Python vector step's scaling the Rust side allows.
//!
//! `cargo run -p spacebot-lab --example vector_scaling -- [envs] [steps]`

use spacebot_planner::episodes::Distribution;
use spacebot_rl::{DistributionSource, EnvConfig, VectorEnv};

fn main() {
    let args: Vec<usize> = std::env::args().skip(1).filter_map(|a| a.parse().ok()).collect();
    let envs = args.first().copied().unwrap_or(16);
    let steps = args.get(1).copied().unwrap_or(5_000);
    let source = DistributionSource { distribution: Distribution::Free, obstacles: 1 };
    // What one reset (drawing and starting an episode) costs, against one step.
    {
        use spacebot_rl::{Environment, NullSpaceEnv};
        let mut env = NullSpaceEnv::new(EnvConfig::default(), source).expect("env");
        let mut obs = vec![0.0; env.observation_len()];
        let started = std::time::Instant::now();
        for seed in 0..500 {
            env.reset(seed, &mut obs).expect("reset");
        }
        println!("one reset: {:.1} us", started.elapsed().as_secs_f64() / 500.0 * 1e6);
    }
    for threads in [1, 2, 1, 2] {
        let mut v = VectorEnv::new(&EnvConfig::default(), source, envs, threads).expect("vector");
        v.reset(Some(0)).expect("reset");
        let actions = vec![0.1; envs * v.action_len()];
        let started = std::time::Instant::now();
        for _ in 0..steps {
            v.step(&actions).expect("step");
        }
        let s = started.elapsed().as_secs_f64();
        println!(
            "{envs} envs, {threads} thread(s): {:.0} steps/s ({:.1} us a vector step)",
            (envs * steps) as f64 / s,
            s / steps as f64 * 1e6
        );
    }
}
