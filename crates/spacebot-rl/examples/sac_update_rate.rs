//! Measures SAC gradient steps per second with the paper's networks (14 -> 256 -> 256 -> 6 actor,
//! 17 -> 256 -> 256 -> 1 critics, batch 100), the hand-written learner beside the candle reference, and
//! deterministic single-state inference. Run on one thread:
//! `RAYON_NUM_THREADS=1 cargo run --release -p spacebot-rl --example sac_update_rate`.
//! `-- --action-search K` also measures the hand-written learner with the action search over `K`
//! candidates ([`SacConfig::action_search`]).

use std::time::Instant;

use spacebot_rl::reference::CandleSac;
use spacebot_rl::{ReplayBuffer, Sac, SacConfig};

fn buffer() -> Result<ReplayBuffer, spacebot_rl::Error> {
    let mut buffer = ReplayBuffer::new(14, 3, 10_000);
    for i in 0..5_000 {
        let x = (i as f32 * 0.001).sin();
        buffer.push(&[x; 14], &[x; 3], -x, &[x * 0.9; 14], i % 50 == 49)?;
    }
    Ok(buffer)
}

fn rate(mut update: impl FnMut() -> Result<(), spacebot_rl::Error>, n: usize) -> Result<f64, spacebot_rl::Error> {
    for _ in 0..20 {
        update()?;
    }
    let start = Instant::now();
    for _ in 0..n {
        update()?;
    }
    Ok(n as f64 / start.elapsed().as_secs_f64())
}

fn main() -> Result<(), spacebot_rl::Error> {
    let buffer = buffer()?;
    let mut sac = Sac::new(14, 3, SacConfig::default(), 0)?;
    let fast = rate(|| sac.update(&buffer).map(|_| ()), 2000)?;
    let mut action = [0.0f32; 3];
    let start = Instant::now();
    for _ in 0..20_000 {
        sac.act(&[0.1; 14], true, &mut action)?;
    }
    let inference_us = start.elapsed().as_secs_f64() / 20_000.0 * 1e6;
    let args: Vec<String> = std::env::args().collect();
    if let Some(k) = args.iter().position(|a| a == "--action-search").and_then(|i| args.get(i + 1)) {
        let Ok(k) = k.parse::<usize>() else {
            return Err(spacebot_rl::Error::InvalidConfig {
                message: format!("--action-search takes a count, not `{k}`"),
            });
        };
        let mut searching = Sac::new(14, 3, SacConfig { action_search: k, ..SacConfig::default() }, 0)?;
        let rate_k = rate(|| searching.update(&buffer).map(|_| ()), 2000)?;
        println!("SAC updates/s with the action search over {k} candidates: {rate_k:.1} (without: {fast:.1})");
    }
    if args.iter().any(|a| a == "--hand-written-only") {
        println!("SAC updates/s: hand-written {fast:.1}; inference {inference_us:.2} us");
        return Ok(());
    }
    let mut reference = CandleSac::new(14, 3, SacConfig::default(), 0)?;
    let candle = rate(|| reference.update(&buffer).map(|_| ()), 200)?;
    println!("SAC updates/s: hand-written {fast:.1}, candle reference {candle:.1}");
    println!("deterministic single-state inference (hand-written): {inference_us:.2} us");
    Ok(())
}
