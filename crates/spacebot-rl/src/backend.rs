//! Which learner trains: [`build`] makes the [`Learner`] of a [`LearnerKind`]. The one module that
//! knows every implementation; the trainer, its checkpoints and the distillation go through it.

#[cfg(not(feature = "candle"))]
use crate::error::Error;
use crate::error::Result;
use crate::learner::{Learner, LearnerKind, SacConfig, SacState};
use crate::sac::Sac;

/// A learner of `kind` continuing from `state` (a fresh one from [`SacState::initial`]).
///
/// # Errors
/// The learner's configuration and state errors; [`Error::InvalidConfig`] naming the `candle` feature
/// for a candle learner in a build without it.
pub fn build(
    kind: LearnerKind,
    obs_dim: usize,
    act_dim: usize,
    config: SacConfig,
    state: SacState,
) -> Result<Box<dyn Learner>> {
    match kind {
        LearnerKind::HandWritten => Ok(Box::new(Sac::from_state(obs_dim, act_dim, config, state)?)),
        LearnerKind::DiscreteSac => {
            Ok(Box::new(crate::discrete::DiscreteSac::from_state(obs_dim, act_dim, config, state)?))
        }
        #[cfg(feature = "candle")]
        LearnerKind::Candle => Ok(Box::new(crate::reference::CandleSac::from_state(obs_dim, act_dim, config, state)?)),
        #[cfg(not(feature = "candle"))]
        LearnerKind::Candle => Err(Error::InvalidConfig {
            message: "learner = \"candle\" needs spacebot-rl's `candle` feature (cargo xtask: --features candle)"
                .into(),
        }),
    }
}
