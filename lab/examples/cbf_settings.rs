//! The CBF filter's settings on the development family (issue 35): relaxed success, "cleared", tube
//! exits and collisions on `free` and `near-start` (seed 0) for a small grid of the weight `w_t` of
//! leaving the path, the recovery slack's weight and the return gain, at one tube.
//! Run: `cargo run -p spacebot-lab --example cbf_settings -- [EPISODES] [TUBE_MM] [DISTRIBUTIONS]
//! [OBSTACLES] [NOMINAL]` (distributions comma-separated, default `free,near-start`).
use spacebot_bench::cbf::{CbfConfig, Filter, Method};
use spacebot_bench::*;
use spacebot_dyn::{FreeFloatingRobot, ParameterSet};
use spacebot_geom::{GeometryConfig, RobotGeometry};
use spacebot_planner::NullSpacePolicy;

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let episodes: usize = args.get(1).and_then(|a| a.parse().ok()).unwrap_or(200);
    let tube_mm: f64 = args.get(2).and_then(|a| a.parse().ok()).unwrap_or(10.0);
    let distributions = args.get(3).cloned().unwrap_or_else(|| "free,near-start".into());
    let obstacles: usize = args.get(4).and_then(|a| a.parse().ok()).unwrap_or(1);
    let nominal = args.get(5).cloned();
    let d = ParameterSet::Paper.description();
    let robot = FreeFloatingRobot::new(d.clone())?;
    let geometry = RobotGeometry::new(GeometryConfig::default())?;
    let grid: Vec<(&str, CbfConfig)> = vec![
        ("default", CbfConfig::default()),
        ("w_t=100", CbfConfig { w_t: 100.0, ..CbfConfig::default() }),
        ("w_t=10", CbfConfig { w_t: 10.0, ..CbfConfig::default() }),
        ("recovery=100", CbfConfig { recovery_weight: (100.0, 100.0), ..CbfConfig::default() }),
        ("w_t=100,recovery=100", CbfConfig { w_t: 100.0, recovery_weight: (100.0, 100.0), ..CbfConfig::default() }),
        ("return=0.3", CbfConfig { return_gain: 0.3, ..CbfConfig::default() }),
        ("recovery_gamma=0.2", CbfConfig { recovery_gamma: 0.2, ..CbfConfig::default() }),
        ("gamma=0.1", CbfConfig { gamma: 0.1, ..CbfConfig::default() }),
        ("gamma=0.6", CbfConfig { gamma: 0.6, ..CbfConfig::default() }),
        ("d_min=5mm", CbfConfig { d_min: 0.005, ..CbfConfig::default() }),
    ];
    for name in distributions.split(',') {
        let distribution = Distribution::from_name(name)?;
        let set = generate(&robot, &geometry, distribution, episodes, obstacles, 0)?;
        let feasible = feasibility(&d, &set, 600)?;
        println!("{} ({} episodes, seed 0, tube {tube_mm} mm)", distribution.name(), set.episodes.len());
        for (label, config) in &grid {
            let copies = (0..default_threads())
                .map(|_| {
                    let inner = match &nominal {
                        Some(name) => Some(policies::by_name(name, 3)?),
                        None => None,
                    };
                    Ok(Filter::<Box<dyn NullSpacePolicy + Send>>::new(inner, Method::Cbf, *config)?)
                })
                .collect::<Result<Vec<_>>>()?;
            let e = evaluate_parallel_in(&d, &set, &feasible, copies, 600, tube_mm * 1e-3, |_, _| {})?;
            println!(
                "  {label:<24} success {:>3} cleared {:>3} tube exits {:>3} collisions {} slackened {}",
                e.successes, e.cleared, e.tube_exits, e.collisions, e.slackened_periods
            );
        }
    }
    Ok(())
}
