//! The [`Learner`] seam: what the trainer needs of an actor-critic learner. The hand-written SAC
//! ([`crate::Sac`]) is the default; the candle learner (`crate::reference::CandleSac`, feature `candle`)
//! trains through the same trainer for other network shapes or candle's backends.

use crate::error::Result;
use crate::mlp::Mlp;
use crate::replay::{GuideBuffer, ReplayBuffer};
use crate::rng::TrainRng;
use crate::sac::SacState;

/// Losses and temperature after one gradient step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UpdateStats {
    /// Sum of the two critics' mean squared TD errors.
    pub critic_loss: f32,
    /// The actor's loss, `E[alpha log pi - min Q]` (plus the guidance term on a guided step).
    pub actor_loss: f32,
    /// The temperature after the step.
    pub alpha: f32,
}

/// The guidance term of a guided update: the weight of the regression towards the guided actions and
/// the guided states drawn for each actor step ([`crate::GuideConfig`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GuideTerm {
    /// The weight in the actor's loss.
    pub weight: f64,
    /// Guided states per actor step.
    pub batch: usize,
}

/// An actor-critic learner: acts, learns from a replay buffer (and, guided, from labelled states), and
/// gives its whole state to a checkpoint and back.
pub trait Learner {
    /// A short name for reports and checkpoints (`hand-written`, `candle`).
    fn name(&self) -> &'static str;

    /// The action for one scaled observation, in `[-1, 1]`: `tanh(mean)` when `deterministic`, else a
    /// sample with noise from the learner's RNG. Allocation-free for the hand-written learner.
    ///
    /// # Errors
    /// Wrong lengths.
    fn act(&mut self, obs: &[f32], deterministic: bool, out: &mut [f32]) -> Result<()>;

    /// One gradient step on a minibatch of `replay`; with `guide` (not empty) the actor's loss also
    /// regresses towards a minibatch of its labels ([`Learner::set_guide_term`]).
    ///
    /// # Errors
    /// Too few transitions, widths that differ, a guided step without a guide term.
    fn update(&mut self, replay: &ReplayBuffer, guide: Option<&GuideBuffer>) -> Result<UpdateStats>;

    /// Turns on guided updates with `term` (allocates their buffers once).
    fn set_guide_term(&mut self, term: GuideTerm);

    /// The Adam step size of the next updates.
    fn learning_rate(&self) -> f64;

    /// Sets the Adam step size of the next updates.
    ///
    /// # Errors
    /// A rate that is negative or not finite.
    fn set_learning_rate(&mut self, learning_rate: f64) -> Result<()>;

    /// The temperature `alpha`.
    fn alpha(&self) -> f32;

    /// The actor, in the flat layout of [`Mlp`] (deployable as an [`crate::ActorModel`]).
    ///
    /// # Errors
    /// A backend's errors when reading its parameters.
    fn actor(&self) -> Result<Mlp>;

    /// The learner's RNG, shared with the behaviour policy so one state covers both.
    fn rng_mut(&mut self) -> &mut TrainRng;

    /// Everything a checkpoint needs to continue exactly.
    ///
    /// # Errors
    /// A backend's errors when reading its parameters.
    fn state(&self) -> Result<SacState>;
}
