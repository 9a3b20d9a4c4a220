//! # spacebot-rl
//!
//! Null-space obstacle avoidance by reinforcement learning (paper section 3). Today this crate holds the
//! backend-neutral [`Environment`] trait, the null-space environment [`NullSpaceEnv`] of SPEC section 5
//! (state Eq. (13), reward Eq. (14)-(17), termination versus truncation) on top of the planner's
//! simulator, and, behind the default `training` feature, the soft actor-critic core in candle
//! (`sac`: tanh-Gaussian actor, twin critics, Polyak targets, automatic temperature, replay buffer).
//! The learning issue adds the curriculum (Algorithm 1) and random-initial-configuration strategies,
//! checkpoints and the allocation-free deployment path; tensors appear only inside this crate.
//!
//! ```
//! use spacebot_rl::RewardConfig;
//! let r = RewardConfig::default();
//! // Eq. (15) with a = -1, b = 0: ln(((1 - e^-1) / d_s) d + e^-1) is -1 at contact and 0 at d_s.
//! assert!((r.obstacle_term(0.0, 0.02) - -1.0).abs() < 1e-15);
//! assert!(r.obstacle_term(0.02, 0.02).abs() < 1e-15);
//! ```

#[cfg(feature = "training")]
pub mod distil;
pub mod env;
pub mod error;
pub mod io;
pub mod mlp;
pub mod model;
#[cfg(feature = "training")]
pub mod reference;
pub mod rng;
#[cfg(feature = "training")]
pub mod sac;
#[cfg(feature = "training")]
pub mod train;

#[cfg(feature = "training")]
pub use distil::{DistilConfig, Distilled, Relabel, RoundRow, StudentInit, distil};
pub use env::{
    EnvConfig, Environment, EpisodeSource, FixedEpisode, NullSpaceEnv, Potential, RewardConfig, StepInfo, Transition,
};
pub use error::{Error, Result};
pub use model::{
    ActorModel, ENSEMBLE_FILE, ENSEMBLE_FORMAT, EnsembleInfo, Interface, ModelInfo, ModelPolicy, observation_scale,
};
#[cfg(feature = "training")]
pub use sac::{Batch, GuideBuffer, ReplayBuffer, Sac, SacConfig, SacState, UpdateStats, exploration_duration};
pub use spacebot_planner::{ActionKind, StateKind};
#[cfg(feature = "training")]
pub use train::{
    BestFree, CeilingOracle, Checkpoint, EpochOutcome, EpochRow, Progress, Strategy, TrainConfig, Trainer, reflect_into,
};
