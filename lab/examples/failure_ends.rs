//! Where a policy's failures end: for every feasible seeded `free` episode that a model (or an
//! ensemble) does not clear, how it ended, the oracle's full-speed steps at the start, how the oracle's
//! way and the other way end from the state where the run stopped ([`spacebot_bench::Oracle::walk_way`]),
//! and the policy's speed along the curve in the oracle's direction (1: full speed that way, -1: full
//! speed the other way) over the run and at periods 0, 100, ..., 500 and 599. A timeout whose oracle's
//! way still clears in a few steps, at a speed near 0, is a stall.
//!
//! Run: `cargo run --release -p spacebot-lab --example failure_ends -- MODEL_DIR [episodes]`.
#[path = "common/closed_loop.rs"]
mod common;
use spacebot_dyn::math::JointVector;
use spacebot_planner::{NullSpacePolicy, Scenario, Simulator};

fn main() -> std::result::Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let dir = args.get(1).ok_or("usage: failure_ends MODEL_DIR [episodes]")?;
    let count: usize = args.get(2).map_or(Ok(300), |s| s.parse())?;
    let (d, robot, set, mut oracle) = common::free_episodes(count)?;
    let mut policy = spacebot_rl::ModelPolicy::load(std::path::Path::new(dir))?;
    println!("{dir}: the feasible failures among {count} `free` episodes (seed 0)");
    println!("episode end     oracle_steps | from the end: oracle's way, other way | speed: mean | at 0 100 .. 599");
    let phi_max = 10f64.to_radians();
    for t in oracle.episodes_to_clear(&robot, &set.episodes)? {
        let centres: Vec<_> = t.episode.discs().iter().map(|o| o.center).collect();
        let mut sim = Simulator::new(Scenario::hold(d.clone(), t.episode.state(), &centres, 600))?;
        let mut phi = JointVector::zeros(3);
        sim.reset()?;
        policy.reset();
        let mut speed = Vec::with_capacity(600);
        let outcome = loop {
            policy.act(&sim.observation(), &mut phi)?;
            let n = sim.jacobian().null_vector()?;
            // Full speed along the unit null vector `n` is `phi_max / max |n_j|` (the null-speed action's 1).
            speed.push(n.dot(&phi) * n.amax() / phi_max * f64::from(t.direction));
            let p = sim.advance(&phi)?;
            if let Some(end) = common::end(&sim, &p) {
                break end;
            }
        };
        if outcome == 0 {
            continue;
        }
        let with = oracle.walk_way(&robot, sim.state(), &t.episode.discs(), t.direction)?;
        let against = oracle.walk_way(&robot, sim.state(), &t.episode.discs(), -t.direction)?;
        let mean = speed.iter().sum::<f64>() / speed.len() as f64;
        let at: Vec<_> = [0, 100, 200, 300, 400, 500, 599]
            .iter()
            .filter_map(|&i| speed.get(i))
            .map(|s| format!("{s:5.2}"))
            .collect();
        println!(
            "{:7} {:<9} {:12} | {:?}, {:?} | {mean:5.2} | {}",
            t.index,
            format!("{outcome:?}"),
            t.steps,
            with,
            against,
            at.join(" ")
        );
    }
    Ok(())
}
