//! # spacebot-rl
//!
//! Null-space obstacle avoidance by reinforcement learning (paper section 3). This crate will own the RL
//! environment (state Eq. (13), reward Eq. (14)-(17), termination versus truncation), soft actor-critic
//! with automatic entropy tuning in candle, the replay buffer, the curriculum (Algorithm 1) and
//! random-initial-configuration training strategies, checkpoints, and an allocation-free deployment path
//! for a trained actor behind the planner's `NullSpacePolicy` seam.
//!
//! Tensors appear only inside this crate. It is filled in by the learning issue; until then it
//! deliberately exports nothing.
