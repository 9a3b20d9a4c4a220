//! Helpers shared by the learner's tests.

use spacebot_rl::ReplayBuffer;

/// A buffer of smooth pseudo-transitions, some terminated.
pub fn filled_buffer(obs_dim: usize, act_dim: usize, n: usize) -> ReplayBuffer {
    let mut buffer = ReplayBuffer::new(obs_dim, act_dim, n);
    for i in 0..n {
        let x = i as f32 * 0.013;
        let obs: Vec<f32> = (0..obs_dim).map(|k| (x + k as f32 * 0.7).sin()).collect();
        let act: Vec<f32> = (0..act_dim).map(|k| (x * 1.3 + k as f32).cos() * 0.9).collect();
        let next: Vec<f32> = obs.iter().map(|o| o * 0.95 + 0.01).collect();
        buffer.push(&obs, &act, -(x.sin().abs()) * 3.0, &next, i % 7 == 3).unwrap();
    }
    buffer
}
