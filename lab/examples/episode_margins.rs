//! How close given episodes came to another outcome: for each, the outcome, the steps, the smallest
//! clearance of the run (its distance from a collision) and the best "success margin", the largest
//! value over control steps of `min_i clearance_i - d_s` (positive ends the episode in success).
//! Used to list the episodes whose outcome a change of floating-point rounding flipped.
//!
//! Run: `cargo run -p spacebot-lab --example episode_margins -- POLICY EPISODES_JSON INDEX...`
//! (`POLICY`: `gpm` or `model:DIR`).
use spacebot_bench::{Gpm, GpmConfig};
use spacebot_planner::episodes::EpisodeSet;
use spacebot_planner::{NullSpacePolicy, Scenario, Simulator};

fn main() -> std::result::Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let [_, name, file, indices @ ..] = args.as_slice() else {
        return Err("usage: episode_margins POLICY EPISODES_JSON INDEX...".into());
    };
    let set = EpisodeSet::load(std::path::Path::new(file))?;
    let mut policy: Box<dyn NullSpacePolicy> = match name.strip_prefix("model:") {
        Some(dir) => Box::new(spacebot_rl::ModelPolicy::load(std::path::Path::new(dir))?),
        None => Box::new(Gpm::new(GpmConfig::default(), 3)),
    };
    let description = spacebot_dyn::ParameterSet::Paper.description();
    for index in indices {
        let i: usize = index.parse()?;
        let e = set.episodes.get(i).ok_or_else(|| format!("no episode {i}"))?;
        let centres: Vec<_> = e.discs().iter().map(|o| o.center).collect();
        let mut sim = Simulator::new(Scenario::hold(description.clone(), e.state(), &centres, 600))?;
        let (outcome, trace) = sim.run(policy.as_mut())?;
        let safe = sim.scenario().geometry.safe_distance;
        let names = std::iter::once("clearance_base".to_string()).chain((1..=3).map(|j| format!("clearance_link{j}")));
        let columns: Vec<Vec<f64>> = names.map(|c| trace.column(&c).unwrap_or_default()).collect();
        let best = (0..columns[0].len())
            .map(|k| columns.iter().map(|col| col[k]).fold(f64::INFINITY, f64::min) - safe)
            .fold(f64::NEG_INFINITY, f64::max);
        println!(
            "episode {i}: {:?} after {} steps; min clearance {:.4} mm; best success margin {:+.4} mm; limit steps {}",
            outcome.termination,
            outcome.steps,
            outcome.min_clearance * 1e3,
            best * 1e3,
            outcome.limit_steps
        );
    }
    Ok(())
}
