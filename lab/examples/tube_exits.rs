//! Why a method leaves the tube on the development family (issue 35): for every tube exit, whether a
//! joint was stopped at its limit or a period began at a singular `J_f` before it.
//! Run: `cargo run -p spacebot-lab --example tube_exits -- [POLICY] [TUBE_MM] [DISTRIBUTION] [EPISODES]`.
use spacebot_bench::*;
use spacebot_dyn::{FreeFloatingRobot, ParameterSet};
use spacebot_geom::{GeometryConfig, RobotGeometry};
use spacebot_planner::Simulator;

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let name = args.get(1).cloned().unwrap_or_else(|| "cbf".into());
    let tube_mm: f64 = args.get(2).and_then(|a| a.parse().ok()).unwrap_or(10.0);
    let distribution = Distribution::from_name(args.get(3).map_or("free", |s| s.as_str()))?;
    let episodes: usize = args.get(4).and_then(|a| a.parse().ok()).unwrap_or(500);
    let d = ParameterSet::Paper.description();
    let robot = FreeFloatingRobot::new(d.clone())?;
    let geometry = RobotGeometry::new(GeometryConfig::default())?;
    let set = generate(&robot, &geometry, distribution, episodes, 1, 0)?;
    let (mut exits, mut limited, mut singular) = (0, 0, 0);
    for e in &set.episodes {
        let scenario = e.scenario(&d, 600).with_delta(tube_mm * 1e-3)?;
        let mut sim = Simulator::new(scenario)?;
        let mut policy = policies::by_name(&name, 3)?;
        let (outcome, _) = sim.run(policy.as_mut())?;
        if outcome.tube_exit.is_some() {
            exits += 1;
            limited += usize::from(outcome.limit_steps > 0);
            singular += usize::from(outcome.singular_steps > 0);
        }
    }
    println!(
        "{name} at {tube_mm} mm, {episodes} `{}` episodes (seed 0): {exits} tube exits, {limited} with a joint stopped at its limit, {singular} with a singular period",
        distribution.name()
    );
    Ok(())
}
