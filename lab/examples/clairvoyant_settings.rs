//! How the clairvoyant yardstick's success depends on its own settings: the decision interval and the
//! bin size of its merging, on development `moving` episodes (issue 24: "so that the yardstick's own
//! error is known"). Prints successes, planning time and nodes expanded per setting.
//!
//! Run: `cargo run -p spacebot-lab --example clairvoyant_settings -- [EPISODES] [OBSTACLES] [SEED]`
//! (defaults 40, 1, 0: development set 0).
use std::time::Instant;

use spacebot_bench::clairvoyant::{ClairvoyantConfig, plan};
use spacebot_bench::{Distribution, generate};
use spacebot_dyn::{FreeFloatingRobot, ParameterSet};
use spacebot_geom::{GeometryConfig, RobotGeometry};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let count: usize = args.get(1).map_or(Ok(40), |s| s.parse())?;
    let obstacles: usize = args.get(2).map_or(Ok(1), |s| s.parse())?;
    let seed: u64 = args.get(3).map_or(Ok(0), |s| s.parse())?;
    let description = ParameterSet::Paper.description();
    let robot = FreeFloatingRobot::new(description.clone())?;
    let geometry = RobotGeometry::new(GeometryConfig::default())?;
    let set = generate(&robot, &geometry, Distribution::Moving, count, obstacles, seed)?;
    println!("{count} `moving` episodes, {obstacles} obstacle(s), seed {seed}");
    for interval in [2, 5, 10] {
        for (q_deg, beam) in [(0.5, 64), (1.0, 64), (2.0, 64), (1.0, 16), (1.0, 256)] {
            let config = ClairvoyantConfig {
                interval,
                beam,
                q_bin: f64::to_radians(q_deg),
                attitude_bin: f64::to_radians(q_deg / 2.0),
                ..ClairvoyantConfig::default()
            };
            let started = Instant::now();
            let (mut solved, mut expanded) = (0, 0);
            for e in &set.episodes {
                let p = plan(&e.scenario(&description, 600), &config)?;
                solved += usize::from(p.success);
                expanded += p.expanded;
            }
            println!(
                "interval {interval:>2} steps, bins {q_deg} deg, beam {beam:>3}: {solved:>3} of {count} solved, {:.2} s and {} nodes per episode",
                started.elapsed().as_secs_f64() / count as f64,
                expanded / count
            );
        }
    }
    Ok(())
}
