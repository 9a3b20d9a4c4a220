//! Measures SAC gradient steps per second with the paper's networks (14 -> 256 -> 256 -> 6 actor,
//! 17 -> 256 -> 256 -> 1 critics, batch 100). Run on one thread:
//! `RAYON_NUM_THREADS=1 cargo run --release -p spacebot-rl --example sac_update_rate`.

use std::time::Instant;

use spacebot_rl::{ReplayBuffer, Sac, SacConfig};

fn main() -> Result<(), spacebot_rl::Error> {
    let mut sac = Sac::new(14, 3, SacConfig::default(), 0)?;
    let mut buffer = ReplayBuffer::new(14, 3, 10_000);
    for i in 0..5_000 {
        let x = (i as f32 * 0.001).sin();
        buffer.push(&[x; 14], &[x; 3], -x, &[x * 0.9; 14], i % 50 == 49)?;
    }
    for _ in 0..20 {
        sac.update(&buffer)?;
    }
    let n = 300;
    let start = Instant::now();
    for _ in 0..n {
        sac.update(&buffer)?;
    }
    let rate = n as f64 / start.elapsed().as_secs_f64();
    let mut action = [0.0f32; 3];
    let start = Instant::now();
    for _ in 0..2000 {
        sac.act(&[0.1; 14], true, &mut action)?;
    }
    let inference_us = start.elapsed().as_secs_f64() / 2000.0 * 1e6;
    println!("SAC updates/s: {rate:.1}; deterministic single-state inference: {inference_us:.1} us");
    Ok(())
}
