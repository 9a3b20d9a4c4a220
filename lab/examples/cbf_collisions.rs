//! Every collision of a safety filter on the development family (issue 35), with its cause: a
//! slackened period (the hard barriers could not all be met) or the linearization (the period was
//! solved, yet the clearance fell through the floor within it).
//! Run: `cargo run -p spacebot-lab --example cbf_collisions -- [POLICY] [TUBE_MM] [DISTRIBUTION] [OBSTACLES] [SETS]
//! [BASE_SEED]` (base seed 0: the development family; 1000000: the test family, for listing final
//! figures only).
use spacebot_bench::*;
use spacebot_dyn::math::{JointVector, Vec2};
use spacebot_dyn::{FreeFloatingRobot, ParameterSet};
use spacebot_geom::{GeometryConfig, RobotGeometry};
use spacebot_planner::Simulator;

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let name = args.get(1).cloned().unwrap_or_else(|| "cbf".into());
    let tube_mm: f64 = args.get(2).and_then(|a| a.parse().ok()).unwrap_or(10.0);
    let distribution = Distribution::from_name(args.get(3).map_or("free", |s| s.as_str()))?;
    let obstacles: usize = args.get(4).and_then(|a| a.parse().ok()).unwrap_or(1);
    let sets: u64 = args.get(5).and_then(|a| a.parse().ok()).unwrap_or(4);
    let base: u64 = args.get(6).and_then(|a| a.parse().ok()).unwrap_or(0);
    let d = ParameterSet::Paper.description();
    let robot = FreeFloatingRobot::new(d.clone())?;
    let geometry = RobotGeometry::new(GeometryConfig::default())?;
    let (mut episodes, mut collisions, mut slackened_cause) = (0, 0, 0);
    for seed in base..base + sets {
        let set = generate(&robot, &geometry, distribution, 500, obstacles, seed)?;
        for (i, e) in set.episodes.iter().enumerate() {
            episodes += 1;
            let scenario = e.scenario(&d, 600).with_delta(tube_mm * 1e-3)?;
            let mut sim = Simulator::new(scenario)?;
            let mut policy = policies::by_name(&name, 3)?;
            let (mut phi, mut v) = (JointVector::zeros(3), Vec2::zeros());
            let mut period = None;
            loop {
                if let Some(end) = sim.termination(period.as_ref()) {
                    let _ = end;
                    break;
                }
                let before = policy.filter_counts().slackened;
                let corrected_before = policy.filter_counts().corrected;
                let start_min = sim.clearances().min_clearance();
                policy.act_relaxed(&sim.observation(), &mut phi, &mut v)?;
                let slackened = policy.filter_counts().slackened > before;
                let corrected = policy.filter_counts().corrected - corrected_before;
                let p = sim.advance_relaxed(&phi, v)?;
                if let Some(c) = p.collision {
                    collisions += 1;
                    slackened_cause += usize::from(slackened);
                    println!(
                        "seed {seed} episode {i}: component {} at {:.2} s; clearance at the period's start {:.2} mm; {} look-ahead corrections; {}",
                        c.component,
                        c.time,
                        start_min * 1e3,
                        corrected,
                        if slackened { "a slackened period" } else { "solved: the linearization" }
                    );
                }
                period = Some(p);
            }
        }
    }
    println!(
        "{name} at {tube_mm} mm on {episodes} `{}` episodes (seeds {base}-{}): {collisions} collisions, {slackened_cause} in slackened periods",
        distribution.name(),
        base + sets - 1
    );
    Ok(())
}
