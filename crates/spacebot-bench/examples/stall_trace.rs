//! The episodes in which a checkpoint's policy times out (a stall): where it stops, and what its
//! critic thinks there. For each feasible `free` episode that ends in a timeout it prints the
//! clearances and the oracle's verdict at the start and at the stall, and the critic's
//! `min(Q1, Q2)` at the stall for null speeds -1, -0.5, 0, 0.5, 1 (the action's own units, along the
//! signed null vector). A critic that prefers the oracle's way where the actor stands still points
//! at the actor; one that prefers standing still points at value learning.
//!
//! Run: `cargo run --release -p spacebot-bench --example stall_trace -- CHECKPOINT_DIR [episodes]`
//! (a `null-speed` checkpoint).
use spacebot_bench::*;
use spacebot_dyn::math::JointVector;
use spacebot_dyn::{FreeFloatingRobot, ParameterSet};
use spacebot_geom::{Clearances, GeometryConfig, RobotGeometry};
use spacebot_planner::{ActionKind, NullSpacePolicy, Scenario, Simulator, StateWriter};
use spacebot_rl::Trainer;

fn clearances_mm(c: &Clearances) -> String {
    let v: Vec<String> = c
        .components()
        .iter()
        .map(|c| if c.clearance.is_finite() { format!("{:5.1}", c.clearance * 1e3) } else { "  inf".into() })
        .collect();
    v.join(" ")
}

fn main() -> std::result::Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let Some(dir) = args.get(1) else {
        return Err("usage: stall_trace CHECKPOINT_DIR [episodes]".into());
    };
    let count: usize = args.get(2).map_or(Ok(300), |s| s.parse())?;
    let trainer = Trainer::resume(std::path::Path::new(dir))?;
    let config = trainer.config().clone();
    if config.action != ActionKind::NullSpeed {
        return Err("stall_trace needs a `null-speed` checkpoint".into());
    }
    let model = trainer.model("probe")?;
    let scale = model.info().observation_scale.clone();
    let state = trainer.sac().state();
    let mut policy = spacebot_rl::ModelPolicy::new(&model, "probe");
    let h = config.sac.hidden;
    let d = ParameterSet::Paper.description();
    let robot = FreeFloatingRobot::new(d.clone())?;
    let geometry = RobotGeometry::new(GeometryConfig::default())?;
    let set = generate(&robot, &geometry, Distribution::Free, count, 1, 0)?;
    let mut oracle = Oracle::new(&robot, geometry, OracleConfig::default())?;
    let mut writer = StateWriter::new(config.state, 3);
    let mut raw = vec![0.0; writer.len()];
    let mut x = vec![0.0f32; writer.len()];
    let (mut input, mut scratch) = (Vec::new(), vec![0.0f32; 2 * h + 2]);
    let speeds = [-1.0f32, -0.5, 0.0, 0.5, 1.0];
    let (mut stalls, mut critic_moves) = (0, 0);
    for (k, e) in set.episodes.iter().enumerate() {
        let Feasibility::Feasible { direction, steps } = oracle.decide(&robot, &e.state(), &e.discs())? else {
            continue;
        };
        if direction == 0 {
            continue;
        }
        let centres: Vec<_> = e.discs().iter().map(|o| o.center).collect();
        let mut sim = Simulator::new(Scenario::hold(d.clone(), e.state(), &centres, 600))?;
        sim.reset()?;
        policy.reset();
        let start = clearances_mm(sim.clearances());
        let mut phi = JointVector::zeros(3);
        let safe = sim.scenario().geometry.safe_distance;
        let mut timeout = true;
        for _ in 0..600 {
            policy.act(&sim.observation(), &mut phi)?;
            sim.advance(&phi)?;
            if sim.clearances().collision() || sim.clearances().all_clear(safe) {
                timeout = false;
                break;
            }
        }
        if !timeout {
            continue;
        }
        stalls += 1;
        let now = oracle.decide(&robot, sim.state(), &e.discs())?;
        writer.write(&sim.observation(), &mut raw)?;
        for ((x, r), s) in x.iter_mut().zip(&raw).zip(&scale) {
            *x = (*r as f32) * s;
        }
        let mut qs = Vec::new();
        for a in speeds {
            input.clear();
            input.extend_from_slice(&x);
            input.push(a);
            let mut best = f32::INFINITY;
            for c in &state.critics {
                let mut out = [0.0f32];
                c.forward_one(&input, &mut scratch, &mut out);
                best = best.min(out[0]);
            }
            qs.push(best);
        }
        let (argmax, _) =
            qs.iter().enumerate().fold((0, f32::NEG_INFINITY), |b, (i, &q)| if q > b.1 { (i, q) } else { b });
        if let Feasibility::Feasible { direction: way, .. } = now
            && speeds[argmax] * f32::from(way) > 0.0
        {
            critic_moves += 1;
        }
        let q: Vec<String> = qs.iter().map(|q| format!("{q:8.1}")).collect();
        println!("episode {k:3}: oracle {direction:+} in {steps:3} steps; start [{start}] mm");
        println!("             stall [{}] mm, oracle there {now:?}", clearances_mm(sim.clearances()));
        println!("             Q at null speed -1 -0.5 0 0.5 1: {}", q.join(" "));
    }
    println!("{stalls} stalls; the critic prefers moving the oracle's way at {critic_moves} of them");
    Ok(())
}
