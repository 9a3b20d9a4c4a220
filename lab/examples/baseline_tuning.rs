//! Chooses the constants of the classical baselines on the development family only: `sweep`'s
//! `fall_fraction` and `patience` on a grid, and the shield's floor around a learned actor and
//! `gpm-steepest`. Prints one line per setting: successes, share of the ceiling, collisions.
//!
//! Run: `cargo run -p spacebot-lab --example baseline_tuning -- [DISTRIBUTION] [SETS]` (defaults `free`
//! and `1,2`: development sets 1 and 2, seeds 1 and 2; E4 is set 0 and is left out, it was used most).
use spacebot_bench::{
    Distribution, EpisodeSet, GpmSteepest, Potential, Shield, Sweep, SweepConfig, evaluate_parallel, feasibility,
    generate,
};
use spacebot_dyn::{FreeFloatingRobot, ParameterSet};
use spacebot_geom::{GeometryConfig, RobotGeometry};
use spacebot_planner::NullSpacePolicy;

fn line(label: &str, set: &EpisodeSet, feasible: &[bool], policies: Vec<Box<dyn NullSpacePolicy + Send>>) {
    let description = ParameterSet::Paper.description();
    let e = evaluate_parallel(&description, set, feasible, policies, 600, |_, _| {}).expect("evaluation");
    println!(
        "{label:<44} successes {:>4} share {:>6.2}% collisions {:>4} timeouts {:>4}",
        e.successes,
        100.0 * e.fraction_of_ceiling(),
        e.collisions,
        e.timeouts
    );
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let distribution = Distribution::from_name(args.get(1).map_or("free", String::as_str))?;
    let seeds: Vec<u64> =
        args.get(2).map_or("1,2", String::as_str).split(',').map(str::parse).collect::<Result<_, _>>()?;
    let robot = FreeFloatingRobot::new(ParameterSet::Paper.description())?;
    let geometry = RobotGeometry::new(GeometryConfig::default())?;
    let mut set: Option<EpisodeSet> = None;
    for &seed in &seeds {
        let s = generate(&robot, &geometry, distribution, 500, 1, seed)?;
        match &mut set {
            None => set = Some(s),
            Some(all) => all.episodes.extend(s.episodes),
        }
    }
    let set = set.ok_or("no sets")?;
    let feasible = feasibility(&ParameterSet::Paper.description(), &set, 600)?;
    println!(
        "{} `{}` episodes of development seeds {seeds:?}; {} feasible",
        set.episodes.len(),
        distribution.name(),
        feasible.iter().filter(|f| **f).count()
    );
    let threads = spacebot_bench::default_threads();
    for fall_fraction in [0.1, 0.5, 0.9] {
        for patience in [5, 10, 20, 40, 80, 160, 320, 600] {
            let config = SweepConfig { fall_fraction, patience, ..SweepConfig::default() };
            let copies = (0..threads).map(|_| Box::new(Sweep::new(config, 3)) as Box<dyn NullSpacePolicy + Send>);
            line(&format!("sweep fall {fall_fraction} patience {patience}"), &set, &feasible, copies.collect());
        }
    }
    let actor = "models/beyond/success-random-init";
    for floor in [0.0005, 0.001, 0.002, 0.003] {
        let copies = (0..threads)
            .map(|_| {
                let model = spacebot_rl::ModelPolicy::load(std::path::Path::new(actor)).expect("model");
                Box::new(Shield::new(model, floor).expect("floor")) as Box<dyn NullSpacePolicy + Send>
            })
            .collect();
        line(&format!("shield floor {} mm around {actor}", floor * 1e3), &set, &feasible, copies);
        let copies = (0..threads)
            .map(|_| {
                Box::new(Shield::new(GpmSteepest::new(Potential::Barrier, 3), floor).expect("floor"))
                    as Box<dyn NullSpacePolicy + Send>
            })
            .collect();
        line(&format!("shield floor {} mm around gpm-steepest", floor * 1e3), &set, &feasible, copies);
    }
    let copies = (0..threads)
        .map(|_| {
            Box::new(spacebot_rl::ModelPolicy::load(std::path::Path::new(actor)).expect("model"))
                as Box<dyn NullSpacePolicy + Send>
        })
        .collect();
    line(&format!("unshielded {actor}"), &set, &feasible, copies);
    Ok(())
}
