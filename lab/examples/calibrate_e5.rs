//! The E5 calibration of SPEC section 10: search the duration `T` (both motions) and the LSPB blend
//! fraction `beta` so that the run without avoidance breaches `d_s` at 11.9 s and link 2 collides at 27.5 s.
//! Run: `cargo run --release -p spacebot-lab --example calibrate_e5`.

use spacebot_planner::{Scenario, Simulator, ZeroPolicy};

/// First breach of `d_s` by any component and first contact of link 2, from the per-step trace.
fn events(t: f64, beta: f64) -> Result<(Option<f64>, Option<f64>), spacebot_planner::Error> {
    let steps = (t / 0.1).round() as usize;
    let mut sim = Simulator::new(Scenario::paper_dynamic_with(t, beta, steps)?)?;
    let (summary, trace) = sim.run(&mut ZeroPolicy)?;
    let times = trace.column("t").unwrap_or_default();
    let link2 = trace.column("clearance_link2").unwrap_or_default();
    let collision = times.iter().zip(&link2).find(|(_, c)| **c <= 0.0).map(|(t, _)| *t);
    Ok((summary.first_breach, collision))
}

fn main() -> Result<(), spacebot_planner::Error> {
    let mut best = (f64::INFINITY, 0.0, 0.0, None, None);
    let mut t = 20.0;
    while t <= 80.0 {
        for k in 1..=10 {
            let beta = 0.05 * k as f64;
            let (breach, collision) = events(t, beta)?;
            if let (Some(b), Some(c)) = (breach, collision) {
                let score = (b - 11.9).abs() + (c - 27.5).abs();
                if score < best.0 {
                    best = (score, t, beta, breach, collision);
                }
            }
        }
        t += 0.5;
    }
    println!(
        "coarse: T = {} s, beta = {}, breach {:?} s, link-2 collision {:?} s (error {:.3} s)",
        best.1, best.2, best.3, best.4, best.0
    );
    // Refine around the coarse optimum.
    let (t0, b0) = (best.1, best.2);
    for i in -10..=10 {
        for j in -10..=10 {
            let t = t0 + 0.05 * i as f64;
            let beta = b0 + 0.005 * j as f64;
            if !(beta > 0.0 && beta <= 0.5) {
                continue;
            }
            let (breach, collision) = events(t, beta)?;
            if let (Some(b), Some(c)) = (breach, collision) {
                let score = (b - 11.9).abs() + (c - 27.5).abs();
                if score < best.0 {
                    best = (score, t, beta, breach, collision);
                }
            }
        }
    }
    println!(
        "refined: T = {:.2} s, beta = {:.3}, breach {:?} s, link-2 collision {:?} s (error {:.3} s)",
        best.1, best.2, best.3, best.4, best.0
    );
    Ok(())
}
