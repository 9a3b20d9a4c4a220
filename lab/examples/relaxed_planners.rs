//! The relaxed planners' own settings on the development family (issue 37): how
//! `relaxed-clairvoyant`'s success grows with its grid of shift directions and its beam (so that the
//! yardstick's own error is known), and how `mpc`'s success and planning time per period depend on its
//! beam, horizon and directions. Prints, per setting, successes, collisions and tube exits, the
//! wall time per episode, and for `mpc` the mean and 99th percentile of its decision time per period
//! (one thread), and which episodes it solved (1) in order, for unions across settings.
//!
//! Run: `cargo run -p spacebot-lab --example relaxed_planners -- [EPISODES] [TUBE_MM] [DISTRIBUTION]
//! [OBSTACLES] [SETTINGS]` (defaults 40, 10, moving, 1, `c:0:64,c:4:64,chain,m:0:8:8+4:8:4`; development
//! set 0). SETTINGS is comma-separated: `c:DIRECTIONS:BEAM` a clairvoyant search, `chain`
//! `relaxed-clairvoyant`'s settings in turn, `m:DIRECTIONS:BEAM:LEVELS` an `mpc` (stages tried in turn joined by `+`).
use std::time::Instant;

use spacebot_bench::clairvoyant::{Clairvoyant, ClairvoyantConfig};
use spacebot_bench::mpc::{Mpc, MpcConfig, MpcStage};
use spacebot_bench::*;
use spacebot_dyn::{FreeFloatingRobot, ParameterSet};
use spacebot_geom::{GeometryConfig, RobotGeometry};
use spacebot_planner::{NullSpacePolicy, Simulator, percentile_sorted};

fn run(label: &str, set: &EpisodeSet, make: &dyn Fn() -> Result<Box<dyn NullSpacePolicy>>, delta: f64) -> Result<()> {
    let d = ParameterSet::Paper.description();
    let (mut solved, mut collided, mut exits) = (0, 0, 0);
    let mut times = Vec::new();
    let mut solved_which = String::new();
    let started = Instant::now();
    for e in &set.episodes {
        let scenario = e.scenario(&d, 600).with_delta(delta)?;
        let mut sim = Simulator::new(scenario.clone())?;
        let mut policy = make()?;
        let (outcome, _) = sim.run(&mut policy)?;
        let success = scenario.success(outcome.termination, outcome.collision.is_some());
        solved += usize::from(success);
        solved_which.push(if success { '1' } else { '0' });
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
    println!("    per episode: {solved_which}");
    Ok(())
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let count: usize = args.get(1).and_then(|a| a.parse().ok()).unwrap_or(40);
    let tube_mm: f64 = args.get(2).and_then(|a| a.parse().ok()).unwrap_or(10.0);
    let distribution = Distribution::from_name(args.get(3).map_or("moving", String::as_str))?;
    let obstacles: usize = args.get(4).and_then(|a| a.parse().ok()).unwrap_or(1);
    let settings = args.get(5).cloned().unwrap_or_else(|| "c:0:64,c:4:64,chain,m:0:8:8+4:8:4".into());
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
    for spec in settings.split(',') {
        let parts: Vec<&str> = spec.split(':').collect();
        let number = |i: usize| -> Result<usize> {
            parts
                .get(i)
                .and_then(|p| p.parse().ok())
                .ok_or_else(|| Error::InvalidConfig { message: format!("bad setting `{spec}`") })
        };
        match parts[0] {
            "chain" => run("relaxed-clairvoyant (the chain)", &set, &|| Ok(Box::new(Clairvoyant::relaxed())), delta)?,
            "c" => {
                let config = ClairvoyantConfig { directions: number(1)?, beam: number(2)?, ..base };
                let label = format!("clairvoyant directions {} beam {}", config.directions, config.beam);
                run(&label, &set, &|| Ok(Box::new(Clairvoyant::new(config))), delta)?;
            }
            "m" => {
                // `m:D:B:L` or, stages tried in turn, `m:D:B:L+D:B:L`.
                let mut stages = Vec::new();
                for stage in spec[2..].split('+') {
                    let n: Vec<usize> = stage.split(':').filter_map(|p| p.parse().ok()).collect();
                    let [directions, beam, levels] = n[..] else {
                        return Err(Error::InvalidConfig { message: format!("bad setting `{spec}`") });
                    };
                    stages.push(MpcStage { search: ClairvoyantConfig { directions, beam, ..base }, levels });
                }
                let config = MpcConfig { stages };
                let label = format!("mpc {}", &spec[2..]);
                run(&label, &set, &|| Ok(Box::new(Mpc::new(config.clone())?)), delta)?;
            }
            _ => return Err(Error::InvalidConfig { message: format!("bad setting `{spec}`") }),
        }
    }
    Ok(())
}
