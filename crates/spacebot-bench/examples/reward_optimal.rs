//! Which plan does a reward prefer? On every feasible `free` episode, three plans through the RL
//! environment: full speed along the self-motion curve in the oracle's direction (it clears), full speed
//! the other way, and standing still; their discounted returns (gamma 0.99) under a reward. Counts the
//! episodes in which the best plan by return is not the clearing one: there, a return-maximising agent
//! does not succeed.
//!
//! Run: `cargo run --release -p spacebot-bench --example reward_optimal -- [episodes] [lambda_1 lambda_2 r_c
//! [success_reward [speed]]]` (default: 300 episodes, the paper's reward 10 0.3 -100 0, speed 1: the
//! fraction of the largest command along `n` that the moving plans use).
use spacebot_bench::*;
use spacebot_dyn::{FreeFloatingRobot, ParameterSet};
use spacebot_geom::{GeometryConfig, RobotGeometry};
use spacebot_rl::{EnvConfig, Environment, FixedEpisode, NullSpaceEnv, RewardConfig};

/// Discounted return and outcome (0 clear, 1 collision, 2 timeout) of moving at speed `sign` along the
/// null vector (`phi_dot = phi_max sign n / ||n||_inf`, the largest command along `n`).
fn plan(env: &mut NullSpaceEnv<FixedEpisode>, sign: f64) -> Result<(f64, usize)> {
    let mut obs = vec![0.0; env.observation_len()];
    env.reset(0, &mut obs)?;
    let (mut ret, mut discount) = (0.0, 1.0);
    loop {
        let n = env.simulator().jacobian().null_vector()?;
        let a: Vec<f64> = n.iter().map(|x| sign * x / n.amax()).collect();
        let t = env.step(&a, &mut obs)?;
        ret += discount * t.reward;
        discount *= 0.99;
        if t.terminated || t.truncated {
            let outcome = if t.info.success {
                0
            } else if t.info.collision {
                1
            } else {
                2
            };
            return Ok((ret, outcome));
        }
    }
}

fn main() -> std::result::Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let count: usize = args.get(1).map_or(Ok(300), |s| s.parse())?;
    let mut reward = RewardConfig::default();
    if args.len() >= 5 {
        reward.lambda_1 = args[2].parse()?;
        reward.lambda_2 = args[3].parse()?;
        reward.collision_penalty = args[4].parse()?;
    }
    if let Some(bonus) = args.get(5) {
        reward.success_reward = bonus.parse()?;
    }
    let speed: f64 = args.get(6).map_or(Ok(1.0), |s| s.parse())?;
    let d = ParameterSet::Paper.description();
    let robot = FreeFloatingRobot::new(d.clone())?;
    let geometry = RobotGeometry::new(GeometryConfig::default())?;
    let set = generate(&robot, &geometry, Distribution::Free, count, 1, 0)?;
    let mut oracle = Oracle::new(&robot, geometry, OracleConfig::default())?;
    let first = set.episodes[0].state();
    let config = EnvConfig { robot: d.clone(), reward, ..EnvConfig::default() };
    let mut env = NullSpaceEnv::new(config, FixedEpisode { state: first, obstacles: Vec::new() })?;
    let (mut feasible, mut best_clears, mut best_collides, mut best_waits) = (0, 0, 0, 0);
    for t in oracle.episodes_to_clear(&robot, &set.episodes)? {
        let (e, direction) = (t.episode, t.direction);
        feasible += 1;
        let source = env.source_mut();
        source.state = e.state();
        source.obstacles = e.discs().iter().map(|o| o.center).collect();
        let toward = plan(&mut env, speed * f64::from(direction))?;
        let away = plan(&mut env, -speed * f64::from(direction))?;
        let still = plan(&mut env, 0.0)?;
        let best = [toward, away, still].into_iter().max_by(|a, b| a.0.total_cmp(&b.0)).unwrap_or(toward);
        match best.1 {
            0 => best_clears += 1,
            1 => best_collides += 1,
            _ => best_waits += 1,
        }
    }
    println!(
        "reward lambda_1 {} lambda_2 {} r_c {} success {}, plans at speed {speed}: of {feasible} feasible `free` episodes \
         (of {count}), the plan with the best discounted return clears in {best_clears}, collides in {best_collides}, \
         waits out the 600 steps in {best_waits}",
        reward.lambda_1, reward.lambda_2, reward.collision_penalty, reward.success_reward
    );
    Ok(())
}
