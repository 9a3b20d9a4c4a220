//! How a policy fails on feasible `free` episodes: by the way it starts along the self-motion curve
//! (against the oracle's direction or with it), by its outcome, and by how much of the available
//! null-space speed it uses (`|n . phi_dot| / (phi_max ||n||_1)`, 1 for a bang-bang command along `n`).
//!
//! Run: `cargo run --release -p spacebot-lab --example policy_failures -- [gpm|model:DIR] [episodes]`.
#[path = "common/closed_loop.rs"]
mod common;
use spacebot_bench::*;
use spacebot_dyn::math::JointVector;
use spacebot_planner::{NullSpacePolicy, Scenario, Simulator};

fn main() -> std::result::Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let name = args.get(1).map_or("gpm", String::as_str);
    let count: usize = args.get(2).map_or(Ok(300), |s| s.parse())?;
    let (d, robot, set, mut oracle) = common::free_episodes(count)?;
    let mut policy: Box<dyn NullSpacePolicy> = match name.strip_prefix("model:") {
        Some(dir) => Box::new(spacebot_rl::ModelPolicy::load(std::path::Path::new(dir))?),
        None => Box::new(Gpm::new(GpmConfig::default(), 3)),
    };
    // [started with / against the oracle][clear, collision, timeout]
    let mut table = [[0usize; 3]; 2];
    let mut speed = [[0.0f64; 3]; 2];
    let mut oracle_steps = [[0usize; 3]; 2];
    for t in oracle.episodes_to_clear(&robot, &set.episodes)? {
        let (e, direction, steps) = (t.episode, t.direction, t.steps);
        let centres: Vec<_> = e.discs().iter().map(|o| o.center).collect();
        let mut sim = Simulator::new(Scenario::hold(d.clone(), e.state(), &centres, 600))?;
        sim.reset()?;
        policy.reset();
        let mut phi = JointVector::zeros(3);
        let (mut first, mut used, mut n_steps) = (0i8, 0.0, 0usize);
        let outcome = loop {
            policy.act(&sim.observation(), &mut phi)?;
            let n = sim.jacobian().null_vector()?;
            let along = n.dot(&phi);
            if n_steps == 0 {
                first = along.signum() as i8;
            }
            used += along.abs() / (sim.scenario().phi_max * n.lp_norm(1));
            n_steps += 1;
            let period = sim.advance(&phi)?;
            if let Some(end) = common::end(&sim, &period) {
                break end;
            }
        };
        let way = usize::from(first != direction);
        table[way][outcome] += 1;
        speed[way][outcome] += used / n_steps as f64;
        oracle_steps[way][outcome] += steps;
    }
    println!("{name} on the feasible episodes of {count} `free` episodes (seed 0):");
    println!("start          outcome     episodes  mean speed used  mean oracle steps");
    for (way, label) in ["with oracle", "against"].iter().enumerate() {
        for (o, outcome) in ["clear", "collision", "timeout"].iter().enumerate() {
            let k = table[way][o];
            if k > 0 {
                println!(
                    "{label:<14} {outcome:<11} {k:>8}  {:>15.2}  {:>17.1}",
                    speed[way][o] / k as f64,
                    oracle_steps[way][o] as f64 / k as f64
                );
            }
        }
    }
    Ok(())
}
