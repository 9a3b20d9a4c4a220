//! The [`Learner`] seam: what the trainer needs of an actor-critic learner. The hand-written SAC
//! ([`crate::Sac`]) is the default; the candle learner (`crate::reference::CandleSac`, feature `candle`)
//! trains through the same trainer for other network shapes or candle's backends.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::mlp::{Adam, Mlp, MlpShape};
use crate::replay::{GuideBuffer, ReplayBuffer};
use crate::rng::TrainRng;

/// Which [`crate::Learner`] trains.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LearnerKind {
    /// The hand-written SAC ([`crate::Sac`]), the default.
    #[default]
    HandWritten,
    /// The candle SAC (`crate::reference::CandleSac`; spacebot-rl's `candle` feature).
    Candle,
    /// Soft actor-critic for discrete actions ([`crate::DiscreteSac`]; Christodoulou 2019), with the
    /// action `null-speed-discrete`.
    DiscreteSac,
}

/// Most transitions a replay buffer may hold (its columns are allocated whole).
pub const MAX_BUFFER: usize = 10_000_000;

/// Largest minibatch.
pub const MAX_BATCH: usize = 65_536;

/// Every SAC hyperparameter; the defaults are the paper's (Table 4) and SPEC section 6.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SacConfig {
    /// Adam learning rate of every network and of `log alpha` (in the first epoch, where
    /// [`SacConfig::final_learning_rate`] sets a schedule).
    pub learning_rate: f64,
    /// Beyond the paper (unset, a constant rate, by default): the trainer lowers the learning rate
    /// linearly with the epoch, from `learning_rate` in the first epoch to this in the last (see
    /// [`SacConfig::learning_rate_at`]), so that the last epochs refine the agent instead of moving it
    /// about. The schedule spans the run's epochs: extending a resumed run stretches what is left.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub final_learning_rate: Option<f64>,
    /// Discount factor `gamma`.
    pub gamma: f64,
    /// Polyak factor `tau`: `target <- tau source + (1 - tau) target`.
    pub tau: f64,
    /// Replay buffer capacity, transitions.
    pub buffer_size: usize,
    /// Minibatch size.
    pub batch_size: usize,
    /// Width of each of the two hidden ReLU layers.
    pub hidden: usize,
    /// Target entropy `H_bar`.
    pub target_entropy: f64,
    /// Initial temperature `alpha`.
    pub initial_alpha: f64,
    /// Lower clamp of the actor's log standard deviation.
    pub log_std_min: f64,
    /// Upper clamp of the actor's log standard deviation.
    pub log_std_max: f64,
    /// Gradient steps per environment step.
    pub gradient_steps: usize,
    /// Beyond the paper (1, the paper's one-step target, by default): each stored transition spans this
    /// many environment steps, `r_t + gamma r_{t+1} + ... + gamma^(n-1) r_{t+n-1}` with bootstrapping
    /// from `s_{t+n}` by `gamma^n` (see [`SacConfig::bootstrap_discount`]); a transition whose episode
    /// terminates within its n steps keeps its shorter sum and does not bootstrap, and the last n - 1
    /// steps before a truncation are not stored (they would need a shorter discount).
    pub n_step: usize,
}

impl SacConfig {
    /// Checks every setting's domain.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] naming the first setting out of its domain.
    pub fn validate(&self) -> Result<()> {
        let bad = |what: &str| Err(Error::InvalidConfig { message: format!("SAC setting {what}") });
        if !(self.learning_rate.is_finite() && self.learning_rate > 0.0) {
            return bad("learning_rate must be positive");
        }
        if self.final_learning_rate.is_some_and(|lr| !non_negative(lr)) {
            return bad("final_learning_rate must be finite and >= 0");
        }
        if !(0.0..=1.0).contains(&self.gamma) {
            return bad("gamma must be in [0, 1]");
        }
        if !(self.tau > 0.0 && self.tau <= 1.0) {
            return bad("tau must be in (0, 1]");
        }
        if self.batch_size == 0 || self.buffer_size < self.batch_size {
            return bad("batch_size must be >= 1 and buffer_size >= batch_size");
        }
        if self.hidden == 0 || self.hidden > crate::mlp::MAX_HIDDEN {
            return bad(&format!("hidden must lie in 1..={}", crate::mlp::MAX_HIDDEN));
        }
        if self.buffer_size > MAX_BUFFER || self.batch_size > MAX_BATCH {
            return bad(&format!("buffer_size must be at most {MAX_BUFFER} and batch_size at most {MAX_BATCH}"));
        }
        if self.gradient_steps > 1000 || self.n_step > 1000 {
            return bad("gradient_steps and n_step must be at most 1000");
        }
        if !(self.initial_alpha.is_finite() && self.initial_alpha > 0.0) {
            return bad("initial_alpha must be positive");
        }
        if self.log_std_min.partial_cmp(&self.log_std_max) != Some(std::cmp::Ordering::Less)
            || !self.target_entropy.is_finite()
        {
            return bad("log_std_min must be below log_std_max and target_entropy finite");
        }
        if self.gradient_steps == 0 {
            return bad("gradient_steps must be >= 1");
        }
        if self.n_step == 0 {
            return bad("n_step must be >= 1");
        }
        Ok(())
    }

    /// The learning rate of epoch `epoch` (1-based) of a run of `epochs`: `learning_rate` throughout
    /// without a [`SacConfig::final_learning_rate`], else the straight line from `learning_rate` at
    /// epoch 1 to the final rate at epoch `epochs` (and the final rate past it; a one-epoch run keeps
    /// `learning_rate`).
    pub fn learning_rate_at(&self, epoch: usize, epochs: usize) -> f64 {
        match self.final_learning_rate {
            Some(end) if epochs > 1 => {
                let t = (epoch.saturating_sub(1) as f64 / (epochs - 1) as f64).min(1.0);
                self.learning_rate + (end - self.learning_rate) * t
            }
            _ => self.learning_rate,
        }
    }

    /// The discount of the bootstrapped value in the critic's target, `gamma^n_step` (exactly `gamma`
    /// for the paper's one-step target).
    pub fn bootstrap_discount(&self) -> f64 {
        self.gamma.powi(i32::try_from(self.n_step).unwrap_or(i32::MAX))
    }
}

impl Default for SacConfig {
    fn default() -> Self {
        Self {
            learning_rate: 1e-3,
            final_learning_rate: None,
            gamma: 0.99,
            tau: 0.005,
            buffer_size: 100_000,
            batch_size: 100,
            hidden: 256,
            target_entropy: -4.0,
            initial_alpha: 0.2,
            log_std_min: -20.0,
            log_std_max: 2.0,
            gradient_steps: 1,
            n_step: 1,
        }
    }
}

/// Finite and `>= 0` (a rate, weight or margin that may be zero).
pub(crate) fn non_negative(x: f64) -> bool {
    x.is_finite() && x >= 0.0
}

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

    /// One Adam step of the actor alone on the imitation loss (the mean squared error between
    /// `tanh(mean)` and `labels` over the rows of `x`, [`crate::mlp::fit_gradient`]) at `learning_rate`;
    /// returns the loss before the step. The distillation fits its student with it.
    ///
    /// # Errors
    /// Widths that do not fit.
    fn imitate(&mut self, x: &[f32], labels: &[f32], learning_rate: f64) -> Result<f32>;
}

/// The rows of an imitation batch (`x` of `obs_dim`, `labels` of `act_dim` per row).
///
/// # Errors
/// [`Error::DimensionMismatch`] when the two do not hold the same whole number of rows.
pub fn imitation_rows(x: &[f32], labels: &[f32], (obs_dim, act_dim): (usize, usize)) -> Result<usize> {
    let rows = labels.len() / act_dim.max(1);
    if x.len() != rows * obs_dim || labels.len() != rows * act_dim {
        return Err(Error::DimensionMismatch { what: "imitation batch", expected: rows * obs_dim, got: x.len() });
    }
    Ok(rows)
}

/// Everything a checkpoint needs to continue a learner exactly.
#[derive(Debug, Clone, PartialEq)]
pub struct SacState {
    /// The actor.
    pub actor: Mlp,
    /// The twin critics.
    pub critics: [Mlp; 2],
    /// Their Polyak targets.
    pub targets: [Mlp; 2],
    /// `ln alpha`.
    pub log_alpha: f32,
    /// Adam of the actor, of the two critics, of `ln alpha`.
    pub adam: [Adam; 4],
    /// The learner's RNG.
    pub rng: TrainRng,
    /// Gradient steps taken.
    pub updates: u64,
}

impl SacState {
    /// The state of a fresh learner: PyTorch's initialisation of the actor and the two critics drawn from
    /// `seed` (then two target networks, drawn and overwritten by the critics, as the candle learner
    /// draws them), zero optimiser moments, `alpha` at its initial value.
    pub fn initial(obs_dim: usize, act_dim: usize, config: &SacConfig, seed: u64) -> Self {
        Self::initial_for(LearnerKind::HandWritten, obs_dim, (act_dim, 0), config, seed)
    }

    /// The widths of the actor and of each critic for a learner of `kind` and an action of `(act_dim,
    /// decisions)` (the action's width, and its number of decisions, [`crate::ActionKind::decisions`],
    /// 0 for a continuous one): a Gaussian actor (`obs -> 2 act`: mean, log std) and critics of a state
    /// and an action (`obs + act -> 1`), or for [`LearnerKind::DiscreteSac`] a categorical actor (`obs
    /// -> decisions` scores) and critics of a state giving one value per decision (`obs -> decisions`).
    pub fn shapes(kind: LearnerKind, obs_dim: usize, action: (usize, usize), hidden: usize) -> (MlpShape, MlpShape) {
        let (act_dim, decisions) = action;
        match kind {
            LearnerKind::DiscreteSac => (
                MlpShape { input: obs_dim, hidden, output: decisions },
                MlpShape { input: obs_dim, hidden, output: decisions },
            ),
            _ => (
                MlpShape { input: obs_dim, hidden, output: 2 * act_dim },
                MlpShape { input: obs_dim + act_dim, hidden, output: 1 },
            ),
        }
    }

    /// [`SacState::initial`] for a learner of `kind` ([`SacState::shapes`]).
    pub fn initial_for(
        kind: LearnerKind,
        obs_dim: usize,
        action: (usize, usize),
        config: &SacConfig,
        seed: u64,
    ) -> Self {
        let mut rng = TrainRng::seed_from_u64(seed);
        let (actor_shape, q_shape) = Self::shapes(kind, obs_dim, action, config.hidden);
        let actor = Mlp::init(actor_shape, &mut rng);
        let q1 = Mlp::init(q_shape, &mut rng);
        let q2 = Mlp::init(q_shape, &mut rng);
        let _ = Mlp::init(q_shape, &mut rng);
        let _ = Mlp::init(q_shape, &mut rng);
        let adam = [Adam::new(actor.params().len()), Adam::new(q_shape.len()), Adam::new(q_shape.len()), Adam::new(1)];
        Self {
            targets: [q1.clone(), q2.clone()],
            critics: [q1, q2],
            actor,
            log_alpha: config.initial_alpha.ln() as f32,
            adam,
            rng,
            updates: 0,
        }
    }

    /// The five networks by their checkpoint names: `actor`, `critic1`, `critic2`, `target1`, `target2`.
    pub fn networks(&self) -> [(&'static str, &Mlp); 5] {
        [
            ("actor", &self.actor),
            ("critic1", &self.critics[0]),
            ("critic2", &self.critics[1]),
            ("target1", &self.targets[0]),
            ("target2", &self.targets[1]),
        ]
    }

    /// The first value that is not finite, named (`critic1 parameter 12`, `adam2.v[5]`, `ln alpha`):
    /// the optimiser moments first (where a divergence starts), then the networks.
    pub fn first_non_finite(&self) -> Option<String> {
        let first = |values: &[f32]| values.iter().position(|v| !v.is_finite());
        for (k, adam) in self.adam.iter().enumerate() {
            for (moment, values) in [("m", &adam.m), ("v", &adam.v)] {
                if let Some(i) = first(values) {
                    return Some(format!("optimiser moment adam{k}.{moment}[{i}] = {}", values[i]));
                }
            }
        }
        for (name, net) in self.networks() {
            if let Some(i) = first(net.params()) {
                return Some(format!("{name} parameter {i} = {}", net.params()[i]));
            }
        }
        (!self.log_alpha.is_finite()).then(|| format!("ln alpha = {}", self.log_alpha))
    }

    /// The actor's and a critic's shapes for these widths, when every network and optimiser fits them.
    ///
    /// # Errors
    /// [`Error::Checkpoint`] naming the widths otherwise.
    pub fn check(&self, obs_dim: usize, act_dim: usize, hidden: usize) -> Result<(MlpShape, MlpShape)> {
        self.check_for(LearnerKind::HandWritten, obs_dim, (act_dim, 0), hidden)
    }

    /// [`SacState::check`] for a learner of `kind` ([`SacState::shapes`]).
    ///
    /// # Errors
    /// As [`SacState::check`].
    pub fn check_for(
        &self,
        kind: LearnerKind,
        obs_dim: usize,
        action: (usize, usize),
        hidden: usize,
    ) -> Result<(MlpShape, MlpShape)> {
        let (actor_shape, q_shape) = Self::shapes(kind, obs_dim, action, hidden);
        let act_dim = action.0;
        let nets_fit =
            self.actor.shape() == actor_shape && self.critics.iter().chain(&self.targets).all(|q| q.shape() == q_shape);
        let lens = [actor_shape.len(), q_shape.len(), q_shape.len(), 1];
        let adam_fits = self.adam.iter().zip(lens).all(|(a, n)| a.m.len() == n && a.v.len() == n);
        if !nets_fit || !adam_fits {
            return Err(Error::Checkpoint {
                message: format!(
                    "learner state does not fit {obs_dim} observations, {act_dim} actions and width {hidden}"
                ),
            });
        }
        Ok((actor_shape, q_shape))
    }
}
