//! The relaxed planners' own settings on the development family (issue 37): how
//! `relaxed-clairvoyant`'s success grows with its grid of shift directions and its beam (so that the
//! yardstick's own error is known), and how `mpc`'s success and planning time per period depend on its
//! beam, horizon and directions. Prints, per setting, successes, collisions and tube exits, the
//! wall time per episode, and for `mpc` the mean and 99th percentile of its decision time per period
//! (one thread).
//!
//! Run: `cargo run -p spacebot-lab --example relaxed_planners -- [EPISODES] [TUBE_MM] [DISTRIBUTION]
//! [OBSTACLES] [WHICH]` (defaults 40, 10, moving, 1, both; WHICH is `clairvoyant`, `mpc` or `both`;
//! development set 0).
use std::time::Instant;

use spacebot_bench::clairvoyant::{Clairvoyant, ClairvoyantConfig, relaxed_yardstick_settings};
use spacebot_bench::mpc::{Mpc, MpcConfig};
use spacebot_bench::*;
use spacebot_dyn::{FreeFloatingRobot, ParameterSet};
use spacebot_geom::{GeometryConfig, RobotGeometry};
use spacebot_planner::{NullSpacePolicy, Simulator, percentile_sorted};

fn run(label: &str, set: &EpisodeSet, make: &dyn Fn() -> Result<Box<dyn NullSpacePolicy>>, delta: f64) -> Result<()> {
    let d = ParameterSet::Paper.description();
    let (mut solved, mut collided, mut exits) = (0, 0, 0);
    let mut times = Vec::new();
    let started = Instant::now();
    for e in &set.episodes {
        let scenario = e.scenario(&d, 600).with_delta(delta)?;
        let mut sim = Simulator::new(scenario.clone())?;
        let mut policy = make()?;
        let (outcome, _) = sim.run(&mut policy)?;
        solved += usize::from(scenario.success(outcome.termination, outcome.collision.is_some()));
        collided += usize::from(outcome.collision.is_some());
        exits += usize::from(outcome.tube_exit.is_some());
        times.extend_from_slice(sim.policy_times());
    }
    times.sort_by(f64::total_cmp);
    let mean = times.iter().sum::<f64>() / times.len().max(1) as f64;
    println!(
        "  {label:<44} solved {solved:>3} collisions {collided:>3} tube exits {exits:>3}  {:.2} s/episode, decision mean {:.2} ms p99 {:.2} ms",
        started.elapsed().as_secs_f64() / set.episodes.len() as f64,
        mean * 1e3,
        percentile_sorted(&times, 0.99) * 1e3
    );
    Ok(())
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let count: usize = args.get(1).and_then(|a| a.parse().ok()).unwrap_or(40);
    let tube_mm: f64 = args.get(2).and_then(|a| a.parse().ok()).unwrap_or(10.0);
    let distribution = Distribution::from_name(args.get(3).map_or("moving", String::as_str))?;
    let obstacles: usize = args.get(4).and_then(|a| a.parse().ok()).unwrap_or(1);
    let which = args.get(5).cloned().unwrap_or_else(|| "both".into());
    let d = ParameterSet::Paper.description();
    let robot = FreeFloatingRobot::new(d.clone())?;
    let geometry = RobotGeometry::new(GeometryConfig::default())?;
    let set = generate(&robot, &geometry, distribution, count, obstacles, 0)?;
    let delta = tube_mm * 1e-3;
    println!(
        "{count} `{}` episodes, {obstacles} obstacle(s), development set 0, tube {tube_mm} mm",
        distribution.name()
    );
    let base = ClairvoyantConfig::default();
    if which != "mpc" {
        for (directions, beam) in [(0, 64), (4, 16), (4, 64), (8, 64), (4, 256)] {
            let config = ClairvoyantConfig { directions, beam, ..base };
            let label = format!("clairvoyant directions {directions} beam {beam}");
            run(&label, &set, &|| Ok(Box::new(Clairvoyant::new(config))), delta)?;
        }
        let settings = relaxed_yardstick_settings();
        run(
            "relaxed-clairvoyant (the chain)",
            &set,
            &|| Ok(Box::new(Clairvoyant::with_settings(settings.clone()))),
            delta,
        )?;
    }
    if which != "clairvoyant" {
        for (beam, levels, directions) in [(4, 4, 4), (8, 4, 4), (16, 4, 4), (8, 2, 4), (8, 6, 4), (8, 4, 0), (8, 4, 8)]
        {
            let config = MpcConfig { search: ClairvoyantConfig { beam, directions, ..base }, levels };
            let label = format!("mpc beam {beam} levels {levels} directions {directions}");
            run(&label, &set, &|| Ok(Box::new(Mpc::new(config)?)), delta)?;
        }
    }
    Ok(())
}
