//! # spacebot-rl
//!
//! Null-space obstacle avoidance by reinforcement learning (paper section 3): the backend-neutral
//! [`Environment`] trait and the null-space environment [`NullSpaceEnv`] of SPEC section 5 (reward
//! Eq. (14)-(17), termination versus truncation; the state and action through the planner's
//! [`Interface`]); the deployed models ([`ActorModel`], [`ModelPolicy`]: one actor or a median ensemble,
//! allocation-free, no tensor library) with their [`Manifest`]s of content hashes. Behind the default
//! `training` feature: the training configuration (`config`, `config.toml` version 2), the [`Learner`]
//! seam with the hand-written soft actor-critic (`sac`), the replay buffer and n-step writer (`replay`),
//! the curriculum (Algorithm 1) and random-init trainer with exact checkpoints (`train`), and the DAgger
//! distillation (`distil`). The non-default `candle` feature adds the candle learner (`reference`), which
//! trains through the same trainer and is the second formulation the hand-written one is checked against.
//!
//! ```
//! use spacebot_rl::RewardConfig;
//! let r = RewardConfig::default();
//! // Eq. (15) with a = -1, b = 0: ln(((1 - e^-1) / d_s) d + e^-1) is -1 at contact and 0 at d_s.
//! assert!((r.obstacle_term(0.0, 0.02) - -1.0).abs() < 1e-15);
//! assert!(r.obstacle_term(0.02, 0.02).abs() < 1e-15);
//! ```

#[cfg(feature = "training")]
pub mod backend;
#[cfg(feature = "training")]
pub mod config;
#[cfg(feature = "training")]
pub mod discrete;
#[cfg(feature = "training")]
pub mod distil;
pub mod env;
pub mod error;
pub mod io;
#[cfg(feature = "training")]
pub mod learner;
pub mod manifest;
pub mod mlp;
pub mod model;
pub mod outdir;
#[cfg(feature = "candle")]
pub mod reference;
#[cfg(feature = "training")]
pub mod replay;
pub mod rng;
#[cfg(feature = "training")]
pub mod sac;
#[cfg(feature = "training")]
pub mod train;
pub mod vector;

#[cfg(feature = "training")]
pub use config::{CONFIG_VERSION, ExploreConfig, GuideConfig, Strategy, TrainConfig};
#[cfg(feature = "training")]
pub use discrete::DiscreteSac;
#[cfg(feature = "training")]
pub use distil::{DistilConfig, Distilled, RoundRow, StudentInit, distil};
pub use env::{
    Commanded, DistributionSource, EnvConfig, EnvKind, Environment, EpisodeSource, FixedEpisode, NullSpaceEnv,
    RewardConfig, Start, StepInfo, Transition, env_filter,
};
pub use error::{Error, Result};
#[cfg(feature = "training")]
pub use learner::{GuideTerm, Learner, LearnerKind, SacConfig, SacState, UpdateStats};
pub use manifest::{MANIFEST_FILE, Manifest, ManifestKind, ManifestMember, content_hash};
pub use model::{
    ActorModel, ENSEMBLE_FILE, ENSEMBLE_FORMAT, EnsembleInfo, FILTER_CBF, FILTER_KEY, ModelInfo, ModelPolicy,
    ROBOT_KEY, trained_robot,
};
#[cfg(feature = "training")]
pub use replay::{Batch, GuideBuffer, NStepWriter, ReplayBuffer};
#[cfg(feature = "training")]
pub use sac::Sac;
pub use spacebot_planner::{ActionKind, Interface, StateKind, observation_scale};
#[cfg(feature = "training")]
pub use train::{
    BehaviourPolicy, BestFree, CeilingOracle, Checkpoint, EpochOutcome, EpochRow, EpochSums, Progress, Relabel,
    TrainKind, Trainer, exploration_duration,
};
pub use vector::{MAX_ENVS, VectorEnv, VectorOutputs};
