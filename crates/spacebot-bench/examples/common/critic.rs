//! Shared by the examples that read a training checkpoint's critic (`critic_probe`, `stall_trace`).

use spacebot_rl::Trainer;
use spacebot_rl::mlp::Mlp;

/// The arguments `CHECKPOINT_DIR [episodes]` (300 episodes unless given) and the resumed checkpoint.
pub fn open(example: &str) -> Result<(String, usize, Trainer), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let Some(dir) = args.get(1) else {
        return Err(format!("usage: {example} CHECKPOINT_DIR [episodes]").into());
    };
    let count: usize = args.get(2).map_or(Ok(300), |s| s.parse())?;
    let trainer = Trainer::resume(std::path::Path::new(dir))?;
    Ok((dir.clone(), count, trainer))
}

/// `min(Q1, Q2)(x, a)` with scratch buffers.
pub fn min_q(critics: &[Mlp; 2], x: &[f32], a: &[f32], input: &mut Vec<f32>, scratch: &mut [f32]) -> f32 {
    input.clear();
    input.extend_from_slice(x);
    input.extend_from_slice(a);
    let mut out = [0.0f32];
    let mut best = f32::INFINITY;
    for c in critics {
        c.forward_one(input, scratch, &mut out);
        best = best.min(out[0]);
    }
    best
}
