//! Soft actor-critic with automatic entropy tuning (SPEC section 6; Haarnoja et al. 2018), hand-written.
//!
//! A tanh-squashed Gaussian actor, twin Q networks with Polyak-averaged targets, a learned temperature
//! `alpha` (Adam on `log alpha`, Eq. (18)-(19) of the paper), and a preallocated replay buffer. The
//! forward and backward passes of the three small perceptrons are written out by hand over flat `f32`
//! parameter vectors: matrix products through faer on one thread, everything element-wise fused into
//! single loops, Adam over whole parameter vectors, every buffer allocated once. The candle learner of
//! [`crate::reference`] computes the same update with autograd; tests/sac.rs checks that both agree
//! update for update from the same seed. Every random number (initial weights, minibatches,
//! exploration noise) comes from one [`TrainRng`], whose state a checkpoint saves.

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};
use rand::RngExt;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::mlp::{Mlp, MlpShape};
use crate::rng::TrainRng;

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
    /// Environment steps before the first gradient step (actions uniform meanwhile).
    pub warmup_steps: usize,
    /// Gradient steps per environment step.
    pub gradient_steps: usize,
    /// Beyond the paper (0, the paper's, by default): after the warm-up, the probability with which a
    /// training step takes a uniform action in `[-1, 1]^m` instead of the actor's sample. SAC learns off
    /// policy, so these steps only widen what the critic sees (for example moving where the actor, with
    /// a small standard deviation, stands still). No random number is drawn when it is 0.
    pub exploration_epsilon: f64,
    /// Beyond the paper (1, the paper's single decision, by default): the longest run of decisions one
    /// exploration step holds its uniform action for, temporally extended epsilon-greedy (Dabney,
    /// Ostrovski and Barreto 2021). Each exploration step draws its duration `k` in
    /// `1..=exploration_hold` with probability proportional to `k^-2` (their zeta distribution with
    /// `mu = 2`, cut here; see [`exploration_duration`]) and takes the same action for `k` decisions (not
    /// past the episode's end), drawing no epsilon meanwhile. One decision from a stall moves the arm a
    /// little along the self-motion curve; a held run can carry it across a dip of the clearance reward
    /// to where the episode clears, which the n-step targets then see. With 1 no duration is drawn.
    pub exploration_hold: usize,
    /// Beyond the paper (1, the paper's one-step target, by default): each stored transition spans this
    /// many environment steps, `r_t + gamma r_{t+1} + ... + gamma^(n-1) r_{t+n-1}` with bootstrapping
    /// from `s_{t+n}` by `gamma^n` (see [`SacConfig::bootstrap_discount`]); a transition whose episode
    /// terminates within its n steps keeps its shorter sum and does not bootstrap, and the last n - 1
    /// steps before a truncation are not stored (they would need a shorter discount).
    pub n_step: usize,
    /// Beyond the paper (0, off, by default): candidate actions per minibatch state for the actor's
    /// action search. The reparameterised actor gradient only sees the critic's slope at the actor's own
    /// sample; where `Q(s, .)` is flat there and higher further off (one held full-speed decision clears
    /// the obstacle, a small one does not), it never moves. With `K > 0` every actor step also evaluates
    /// `min(Q1, Q2)` at `K` actions drawn uniformly in `[-1, 1]^m` (from the learner's RNG) for every
    /// state of the minibatch and, where the best of them beats the actor's sample by more than
    /// [`SacConfig::action_search_margin`], adds `action_search_weight |tanh(mean) - a_best|^2` (mean
    /// over the batch) to the actor's loss: the greedy improvement step of MPO or QT-Opt, taken only
    /// where the critic sees a clear gain.
    pub action_search: usize,
    /// Weight of the action search's regression term (see [`SacConfig::action_search`]).
    pub action_search_weight: f64,
    /// How much higher (in return) the best candidate's `min(Q1, Q2)` must be than the actor sample's
    /// for the action search to pull the actor towards it.
    pub action_search_margin: f64,
    /// Weight of the oracle's guidance in the actor's loss (beyond the paper; used only by a run with
    /// `guide_fraction > 0`, [`crate::TrainConfig::guide_fraction`]): every actor step adds
    /// `guide_weight` times the mean of `|tanh(mean) - label|^2` over [`SacConfig::guide_batch`] states
    /// drawn from the [`GuideBuffer`], whose labels say which way the oracle clears from where the
    /// actor stood still or headed a failing way ([`Sac::update_guided`]).
    pub guide_weight: f64,
    /// States drawn from the [`GuideBuffer`] for each actor step's guidance term.
    pub guide_batch: usize,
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
        if self.hidden == 0 {
            return bad("hidden must be >= 1");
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
        if !(0.0..=1.0).contains(&self.exploration_epsilon) {
            return bad("exploration_epsilon must be in [0, 1]");
        }
        if self.exploration_hold == 0 {
            return bad("exploration_hold must be >= 1");
        }
        if !(non_negative(self.action_search_weight) && non_negative(self.action_search_margin)) {
            return bad("action_search_weight and action_search_margin must be finite and >= 0");
        }
        if !non_negative(self.guide_weight) || self.guide_batch == 0 {
            return bad("guide_weight must be finite and >= 0 and guide_batch >= 1");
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
            warmup_steps: 1000,
            gradient_steps: 1,
            exploration_epsilon: 0.0,
            exploration_hold: 1,
            n_step: 1,
            action_search: 0,
            action_search_weight: 10.0,
            action_search_margin: 5.0,
            guide_weight: 10.0,
            guide_batch: 32,
        }
    }
}

/// The duration of an exploration step (see [`SacConfig::exploration_hold`]) for a uniform draw `u` in
/// `[0, 1)`: the `k` in `1..=max` with `sum_{j<k} j^-2 <= u Z < sum_{j<=k} j^-2`, `Z = sum_{j<=max} j^-2`,
/// so `k` has probability `k^-2 / Z` (the zeta distribution with `mu = 2` cut at `max`). `max = 0` and a
/// `u` outside `[0, 1)` (clamped) give a valid duration too; nothing is allocated.
pub fn exploration_duration(u: f64, max: usize) -> usize {
    let max = max.max(1);
    let weight = |k: usize| 1.0 / (k as f64 * k as f64);
    let total: f64 = (1..=max).map(weight).sum();
    let target = u.clamp(0.0, 1.0) * total;
    let mut below = 0.0;
    for k in 1..max {
        below += weight(k);
        if target < below {
            return k;
        }
    }
    max
}

/// Finite and `>= 0` (a rate, weight or margin that may be zero).
fn non_negative(x: f64) -> bool {
    x.is_finite() && x >= 0.0
}

/// The bookkeeping of a preallocated ring: capacity, filled length and the next slot to write.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Ring {
    capacity: usize,
    len: usize,
    next: usize,
}

impl Ring {
    fn new(capacity: usize) -> Self {
        Self { capacity, len: 0, next: 0 }
    }

    /// A ring at `len` and `cursor` (checkpoints), if they fit `capacity`.
    fn restore(capacity: usize, len: usize, cursor: usize) -> Option<Self> {
        (len <= capacity && cursor < capacity.max(1)).then_some(Self { capacity, len, next: cursor })
    }

    /// The slot to write now (the oldest once full); moves on. Needs a capacity of at least 1.
    fn advance(&mut self) -> usize {
        let i = self.next;
        self.next = (self.next + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
        i
    }
}

/// A preallocated ring buffer of transitions (f32).
#[derive(Debug, Clone)]
pub struct ReplayBuffer {
    obs_dim: usize,
    act_dim: usize,
    ring: Ring,
    obs: Vec<f32>,
    act: Vec<f32>,
    reward: Vec<f32>,
    next_obs: Vec<f32>,
    terminated: Vec<f32>,
}

impl ReplayBuffer {
    /// A buffer for `capacity` transitions.
    pub fn new(obs_dim: usize, act_dim: usize, capacity: usize) -> Self {
        Self {
            obs_dim,
            act_dim,
            ring: Ring::new(capacity),
            obs: vec![0.0; capacity * obs_dim],
            act: vec![0.0; capacity * act_dim],
            reward: vec![0.0; capacity],
            next_obs: vec![0.0; capacity * obs_dim],
            terminated: vec![0.0; capacity],
        }
    }

    /// Stored transitions.
    pub fn len(&self) -> usize {
        self.ring.len
    }

    /// Whether the buffer is empty.
    pub fn is_empty(&self) -> bool {
        self.ring.len == 0
    }

    /// Stores one transition, overwriting the oldest when full. `terminated` cuts bootstrapping;
    /// a truncated transition is stored with `terminated = false`.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] for slices of the wrong length.
    pub fn push(&mut self, obs: &[f32], act: &[f32], reward: f32, next_obs: &[f32], terminated: bool) -> Result<()> {
        let check = |what, expected: usize, got: usize| {
            if expected == got { Ok(()) } else { Err(Error::DimensionMismatch { what, expected, got }) }
        };
        check("observation", self.obs_dim, obs.len())?;
        check("next observation", self.obs_dim, next_obs.len())?;
        check("action", self.act_dim, act.len())?;
        let i = self.ring.advance();
        self.obs[i * self.obs_dim..(i + 1) * self.obs_dim].copy_from_slice(obs);
        self.next_obs[i * self.obs_dim..(i + 1) * self.obs_dim].copy_from_slice(next_obs);
        self.act[i * self.act_dim..(i + 1) * self.act_dim].copy_from_slice(act);
        self.reward[i] = reward;
        self.terminated[i] = f32::from(u8::from(terminated));
        Ok(())
    }

    /// Draws a minibatch (indices uniform with replacement, `batch.len()` of them, from `rng`).
    pub fn sample(&self, rng: &mut TrainRng, batch: &mut Batch) {
        let (od, ad) = (self.obs_dim, self.act_dim);
        for row in 0..batch.size {
            let k = rng.random_range(0..self.ring.len);
            batch.obs[row * od..(row + 1) * od].copy_from_slice(&self.obs[k * od..(k + 1) * od]);
            batch.act[row * ad..(row + 1) * ad].copy_from_slice(&self.act[k * ad..(k + 1) * ad]);
            batch.reward[row] = self.reward[k];
            batch.next_obs[row * od..(row + 1) * od].copy_from_slice(&self.next_obs[k * od..(k + 1) * od]);
            batch.terminated[row] = self.terminated[k];
        }
    }

    /// Observation and action widths.
    pub fn dims(&self) -> (usize, usize) {
        (self.obs_dim, self.act_dim)
    }

    /// Capacity, transitions.
    pub fn capacity(&self) -> usize {
        self.ring.capacity
    }

    /// The ring position of the next write.
    pub fn cursor(&self) -> usize {
        self.ring.next
    }

    /// The stored columns, full capacity: observations, actions, rewards, next observations, termination
    /// flags (checkpoints).
    pub fn columns(&self) -> [&[f32]; 5] {
        [&self.obs, &self.act, &self.reward, &self.next_obs, &self.terminated]
    }

    /// A buffer restored from its columns, length and cursor (checkpoints).
    ///
    /// # Errors
    /// [`Error::Checkpoint`] when the columns do not fit the dimensions, or the length or cursor exceed the
    /// capacity.
    pub fn from_columns(
        obs_dim: usize,
        act_dim: usize,
        capacity: usize,
        len: usize,
        cursor: usize,
        columns: [Vec<f32>; 5],
    ) -> Result<Self> {
        let [obs, act, reward, next_obs, terminated] = columns;
        let fits = obs.len() == capacity * obs_dim
            && next_obs.len() == capacity * obs_dim
            && act.len() == capacity * act_dim
            && reward.len() == capacity
            && terminated.len() == capacity;
        let Some(ring) = Ring::restore(capacity, len, cursor).filter(|_| fits) else {
            return Err(Error::Checkpoint { message: "replay buffer columns do not fit its dimensions".into() });
        };
        Ok(Self { obs_dim, act_dim, ring, obs, act, reward, next_obs, terminated })
    }
}

/// A preallocated ring of guided states: scaled observations with the action the oracle asks for there
/// (beyond the paper; [`crate::TrainConfig::guide_fraction`]). [`Sac::update_guided`] regresses the
/// actor's deterministic action towards the labels of a minibatch drawn from it.
#[derive(Debug, Clone, PartialEq)]
pub struct GuideBuffer {
    obs_dim: usize,
    act_dim: usize,
    ring: Ring,
    obs: Vec<f32>,
    label: Vec<f32>,
}

impl GuideBuffer {
    /// A ring for `capacity` labelled states (0: a buffer that stays empty).
    pub fn new(obs_dim: usize, act_dim: usize, capacity: usize) -> Self {
        Self {
            obs_dim,
            act_dim,
            ring: Ring::new(capacity),
            obs: vec![0.0; capacity * obs_dim],
            label: vec![0.0; capacity * act_dim],
        }
    }

    /// Stored states.
    pub fn len(&self) -> usize {
        self.ring.len
    }

    /// Whether nothing is stored.
    pub fn is_empty(&self) -> bool {
        self.ring.len == 0
    }

    /// Capacity, states.
    pub fn capacity(&self) -> usize {
        self.ring.capacity
    }

    /// The ring position of the next write.
    pub fn cursor(&self) -> usize {
        self.ring.next
    }

    /// Stores one labelled state, overwriting the oldest when full (nothing at capacity 0).
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] for slices of the wrong length; [`Error::NonFinite`] for a label
    /// that is not finite.
    pub fn push(&mut self, obs: &[f32], label: &[f32]) -> Result<()> {
        if obs.len() != self.obs_dim {
            return Err(Error::DimensionMismatch {
                what: "guided observation",
                expected: self.obs_dim,
                got: obs.len(),
            });
        }
        if label.len() != self.act_dim {
            return Err(Error::DimensionMismatch { what: "guide label", expected: self.act_dim, got: label.len() });
        }
        if let Some(index) = label.iter().position(|l| !l.is_finite()) {
            return Err(Error::NonFinite { what: "guide label", index });
        }
        if self.ring.capacity == 0 {
            return Ok(());
        }
        let (od, ad, i) = (self.obs_dim, self.act_dim, self.ring.advance());
        self.obs[i * od..(i + 1) * od].copy_from_slice(obs);
        self.label[i * ad..(i + 1) * ad].copy_from_slice(label);
        Ok(())
    }

    /// Draws `x.len() / obs_dim` rows uniformly with replacement into `x` and their labels into `y`.
    fn sample(&self, rng: &mut TrainRng, x: &mut [f32], y: &mut [f32]) {
        let (od, ad) = (self.obs_dim, self.act_dim);
        for (xr, yr) in x.chunks_exact_mut(od).zip(y.chunks_exact_mut(ad)) {
            let k = rng.random_range(0..self.ring.len);
            xr.copy_from_slice(&self.obs[k * od..(k + 1) * od]);
            yr.copy_from_slice(&self.label[k * ad..(k + 1) * ad]);
        }
    }

    /// The stored columns, full capacity: observations, labels (checkpoints).
    pub fn columns(&self) -> [&[f32]; 2] {
        [&self.obs, &self.label]
    }

    /// A ring restored from its columns, length and cursor (checkpoints).
    ///
    /// # Errors
    /// [`Error::Checkpoint`] when the columns do not fit the dimensions, or the length or cursor exceed
    /// the capacity.
    pub fn from_columns(
        (obs_dim, act_dim, capacity): (usize, usize, usize),
        len: usize,
        cursor: usize,
        [obs, label]: [Vec<f32>; 2],
    ) -> Result<Self> {
        let fits = obs.len() == capacity * obs_dim && label.len() == capacity * act_dim;
        let Some(ring) = Ring::restore(capacity, len, cursor).filter(|_| fits) else {
            return Err(Error::Checkpoint { message: "guide buffer columns do not fit its dimensions".into() });
        };
        Ok(Self { obs_dim, act_dim, ring, obs, label })
    }
}

/// One minibatch, row-major.
#[derive(Debug, Clone)]
pub struct Batch {
    size: usize,
    /// Observations, `size x obs_dim`.
    pub obs: Vec<f32>,
    /// Actions in `[-1, 1]`, `size x act_dim`.
    pub act: Vec<f32>,
    /// Rewards.
    pub reward: Vec<f32>,
    /// Next observations.
    pub next_obs: Vec<f32>,
    /// 1 where the transition terminated (no bootstrapping), else 0.
    pub terminated: Vec<f32>,
}

impl Batch {
    /// A zeroed batch.
    pub fn new(size: usize, obs_dim: usize, act_dim: usize) -> Self {
        Self {
            size,
            obs: vec![0.0; size * obs_dim],
            act: vec![0.0; size * act_dim],
            reward: vec![0.0; size],
            next_obs: vec![0.0; size * obs_dim],
            terminated: vec![0.0; size],
        }
    }

    /// Rows.
    pub fn len(&self) -> usize {
        self.size
    }

    /// Whether the batch has no rows.
    pub fn is_empty(&self) -> bool {
        self.size == 0
    }
}

/// Losses and temperature after one gradient step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UpdateStats {
    /// Mean squared TD error of both critics, summed.
    pub critic_loss: f32,
    /// `E[alpha log pi - min Q]`.
    pub actor_loss: f32,
    /// The temperature after the step.
    pub alpha: f32,
}

/// Adam (Kingma and Ba 2015) over one flat parameter vector, the arithmetic of candle's `AdamW` with
/// weight decay 0: bias-corrected moments, `theta -= lr m_hat / (sqrt(v_hat) + eps)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Adam {
    /// Step count `t`.
    pub t: u64,
    /// First moments.
    pub m: Vec<f32>,
    /// Second moments.
    pub v: Vec<f32>,
}

impl Adam {
    const BETA1: f64 = 0.9;
    const BETA2: f64 = 0.999;
    const EPS: f64 = 1e-8;

    /// Zero moments for `len` parameters.
    pub fn new(len: usize) -> Self {
        Self { t: 0, m: vec![0.0; len], v: vec![0.0; len] }
    }

    /// One step on `params` with gradient `grad`.
    #[inline(always)]
    pub fn step(&mut self, lr: f64, params: &mut [f32], grad: &[f32]) {
        self.t += 1;
        let t = i32::try_from(self.t).unwrap_or(i32::MAX);
        let scale_m = (1.0 / (1.0 - Self::BETA1.powi(t))) as f32;
        let scale_v = (1.0 / (1.0 - Self::BETA2.powi(t))) as f32;
        let (b1, b2) = (Self::BETA1 as f32, Self::BETA2 as f32);
        let (c1, c2) = ((1.0 - Self::BETA1) as f32, (1.0 - Self::BETA2) as f32);
        let (lr, eps) = (lr as f32, Self::EPS as f32);
        // Subnormal floats cost about a hundred cycles per operation on x86: a parameter whose gradient
        // stays zero (a dead ReLU unit) would see its moments decay into them and slow every step
        // tenfold. Flushing values below 1e-30 (gradients below 1e-15) to zero keeps every operand and
        // product normal; the change to the update is below 1e-30 relative.
        for (((p, g), m), v) in params.iter_mut().zip(grad).zip(&mut self.m).zip(&mut self.v) {
            let g = if g.abs() < 1e-15 { 0.0 } else { *g };
            let next_m = *m * b1 + g * c1;
            let next_v = *v * b2 + (g * g) * c2;
            *m = if next_m.abs() < 1e-30 { 0.0 } else { next_m };
            *v = if next_v < 1e-30 { 0.0 } else { next_v };
            *p -= (*m * scale_m) / ((*v * scale_v).sqrt() + eps) * lr;
        }
    }
}

/// `y (rows x o) = x (rows x i) W^T` with `W` row-major `o x i`.
#[inline(always)]
fn mm_forward(x: &[f32], w: &[f32], y: &mut [f32], rows: usize, i: usize, o: usize) {
    let lhs = MatRef::from_row_major_slice(x, rows, i);
    let rhs = MatRef::from_row_major_slice(w, o, i).transpose();
    matmul(MatMut::from_row_major_slice_mut(y, rows, o), Accum::Replace, lhs, rhs, 1.0f32, Par::Seq);
}

/// `dW (o x i) = dy^T (o x rows) x (rows x i)`.
#[inline(always)]
fn mm_weight_grad(dy: &[f32], x: &[f32], dw: &mut [f32], rows: usize, i: usize, o: usize) {
    let lhs = MatRef::from_row_major_slice(dy, rows, o).transpose();
    let rhs = MatRef::from_row_major_slice(x, rows, i);
    matmul(MatMut::from_row_major_slice_mut(dw, o, i), Accum::Replace, lhs, rhs, 1.0f32, Par::Seq);
}

/// `dx (rows x i) = dy (rows x o) W (o x i)`.
#[inline(always)]
fn mm_input_grad(dy: &[f32], w: &[f32], dx: &mut [f32], rows: usize, i: usize, o: usize) {
    let lhs = MatRef::from_row_major_slice(dy, rows, o);
    let rhs = MatRef::from_row_major_slice(w, o, i);
    matmul(MatMut::from_row_major_slice_mut(dx, rows, i), Accum::Replace, lhs, rhs, 1.0f32, Par::Seq);
}

/// The activations of one perceptron over a batch, kept for its backward pass, and the gradient buffers.
#[derive(Debug, Clone)]
pub(crate) struct MlpWork {
    shape: MlpShape,
    rows: usize,
    /// Input, `rows x input`.
    pub(crate) x: Vec<f32>,
    /// Hidden activations after ReLU.
    h1: Vec<f32>,
    h2: Vec<f32>,
    /// Output, `rows x output`.
    pub(crate) y: Vec<f32>,
    /// Gradient scratch: `d h2`, `d h1`, input gradient.
    dh2: Vec<f32>,
    dh1: Vec<f32>,
    dx: Vec<f32>,
    /// Parameter gradient, the layout of [`Mlp::params`].
    pub(crate) grad: Vec<f32>,
}

impl MlpWork {
    pub(crate) fn new(shape: MlpShape, rows: usize) -> Self {
        let h = shape.hidden;
        Self {
            shape,
            rows,
            x: vec![0.0; rows * shape.input],
            h1: vec![0.0; rows * h],
            h2: vec![0.0; rows * h],
            y: vec![0.0; rows * shape.output],
            dh2: vec![0.0; rows * h],
            dh1: vec![0.0; rows * h],
            dx: vec![0.0; rows * shape.input],
            grad: vec![0.0; shape.len()],
        }
    }

    /// Forward pass of `net` over `self.x`.
    #[inline(always)]
    pub(crate) fn forward(&mut self, net: &Mlp) {
        let (r, s) = (self.rows, self.shape);
        let (w, b) = net.layer(0);
        mm_forward(&self.x, w, &mut self.h1, r, s.input, s.hidden);
        add_bias(&mut self.h1, b, true);
        let (w, b) = net.layer(1);
        mm_forward(&self.h1, w, &mut self.h2, r, s.hidden, s.hidden);
        add_bias(&mut self.h2, b, true);
        let (w, b) = net.layer(2);
        mm_forward(&self.h2, w, &mut self.y, r, s.hidden, s.output);
        add_bias(&mut self.y, b, false);
    }

    /// Backward pass from `dy` (`rows x output`, the loss gradient of the output). Writes the parameter
    /// gradient when `param_grad`, the input gradient into `self.dx` when `input_grad`.
    #[inline(always)]
    pub(crate) fn backward(&mut self, net: &Mlp, dy: &[f32], param_grad: bool, input_grad: bool) {
        let (r, s) = (self.rows, self.shape);
        let h = s.hidden;
        let offsets = [s.offsets(0), s.offsets(1), s.offsets(2)];
        if param_grad {
            let (w, b) = offsets[2];
            mm_weight_grad(dy, &self.h2, &mut self.grad[w..b], r, h, s.output);
            column_sums(dy, &mut self.grad[b..b + s.output]);
        }
        mm_input_grad(dy, net.layer(2).0, &mut self.dh2, r, h, s.output);
        relu_mask(&mut self.dh2, &self.h2);
        if param_grad {
            let (w, b) = offsets[1];
            mm_weight_grad(&self.dh2, &self.h1, &mut self.grad[w..b], r, h, h);
            column_sums(&self.dh2, &mut self.grad[b..b + h]);
        }
        mm_input_grad(&self.dh2, net.layer(1).0, &mut self.dh1, r, h, h);
        relu_mask(&mut self.dh1, &self.h1);
        if param_grad {
            let (w, b) = offsets[0];
            mm_weight_grad(&self.dh1, &self.x, &mut self.grad[w..b], r, s.input, h);
            column_sums(&self.dh1, &mut self.grad[b..b + h]);
        }
        if input_grad {
            mm_input_grad(&self.dh1, net.layer(0).0, &mut self.dx, r, s.input, h);
        }
    }
}

/// Writes `[obs, action]` rows into both critics' inputs: `per_obs` consecutive rows (actions) for
/// every observation (1 for the minibatch itself, `K` for the action search's candidates).
#[inline(always)]
fn critic_inputs(works: &mut [MlpWork; 2], obs: &[f32], act: &[f32], od: usize, ad: usize, per_obs: usize) {
    for work in works {
        for (row, x) in work.x.chunks_exact_mut(od + ad).enumerate() {
            let i = row / per_obs;
            x[..od].copy_from_slice(&obs[i * od..(i + 1) * od]);
            x[od..].copy_from_slice(&act[row * ad..(row + 1) * ad]);
        }
    }
}

/// Adds the bias to every row, optionally followed by ReLU.
#[inline(always)]
fn add_bias(y: &mut [f32], b: &[f32], relu: bool) {
    for row in y.chunks_exact_mut(b.len()) {
        for (v, bias) in row.iter_mut().zip(b) {
            let z = *v + bias;
            *v = if relu { z.max(0.0) } else { z };
        }
    }
}

/// Zeroes the gradient where the ReLU was inactive.
#[inline(always)]
fn relu_mask(d: &mut [f32], activation: &[f32]) {
    for (g, a) in d.iter_mut().zip(activation) {
        // A select, not a conditional store, so that it vectorises.
        *g = if *a > 0.0 { *g } else { 0.0 };
    }
}

/// Sums the rows of `d` (`rows x out.len()`) into `out`.
#[inline(always)]
fn column_sums(d: &[f32], out: &mut [f32]) {
    out.fill(0.0);
    for row in d.chunks_exact(out.len()) {
        for (o, v) in out.iter_mut().zip(row) {
            *o += v;
        }
    }
}

/// `target <- tau source + (1 - tau) target`, element by element, in f32.
#[inline(always)]
pub fn polyak(target: &mut [f32], source: &[f32], tau: f64) {
    let (a, b) = (tau as f32, (1.0 - tau) as f32);
    for (t, s) in target.iter_mut().zip(source) {
        *t = s * a + *t * b;
    }
}

/// `ln(1 + e^x)`, stable.
#[inline(always)]
fn softplus(x: f32) -> f32 {
    x.max(0.0) + (-x.abs()).exp().ln_1p()
}

/// The log-density of a tanh-squashed Gaussian at pre-squash `u = mean + std eps`, one action
/// dimension: `log N(u; mean, std) - log(1 - tanh(u)^2)`, the correction in the stable form
/// `log(1 - tanh(u)^2) = 2 (ln 2 - u - softplus(-2 u))`.
#[inline(always)]
pub fn tanh_gaussian_log_density(eps: f32, u: f32, log_std: f32) -> f32 {
    let gaussian = -0.5 * eps * eps - log_std - 0.5 * (2.0 * std::f32::consts::PI).ln();
    gaussian - 2.0 * (std::f32::consts::LN_2 - u - softplus(-2.0 * u))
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

/// The SAC learner.
pub struct Sac {
    config: SacConfig,
    /// The Adam step size of the next updates (`config.learning_rate` until [`Sac::set_learning_rate`]).
    learning_rate: f64,
    obs_dim: usize,
    act_dim: usize,
    state: SacState,
    batch: Batch,
    actor_work: MlpWork,
    critic_work: [MlpWork; 2],
    actor_one: Vec<f32>,
    /// Per-row scratch: sampled eps, pre-squash `u`, squashed action, log-probabilities, actor output
    /// gradient, TD targets, output gradients of both critics.
    eps: Vec<f32>,
    u: Vec<f32>,
    a: Vec<f32>,
    log_prob: Vec<f32>,
    d_out: Vec<f32>,
    target: Vec<f32>,
    dq: [Vec<f32>; 2],
    /// The action search's scratch (empty when it is off): both critics over `batch x K` candidate rows,
    /// the candidates, and the minimum of the critics at the actor's samples.
    search_work: [MlpWork; 2],
    candidates: Vec<f32>,
    sample_q: Vec<f32>,
    /// The guidance term's scratch ([`Sac::update_guided`]): the actor over `guide_batch` rows, their
    /// states, labels and output gradient.
    guide_work: MlpWork,
    guide_x: Vec<f32>,
    guide_y: Vec<f32>,
    guide_dy: Vec<f32>,
}

impl Sac {
    /// A learner for `obs_dim` observations and `act_dim` actions, all randomness from `seed`.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] for a configuration out of its domain.
    pub fn new(obs_dim: usize, act_dim: usize, config: SacConfig, seed: u64) -> Result<Self> {
        config.validate()?;
        let mut rng = TrainRng::seed_from_u64(seed);
        let h = config.hidden;
        let actor = Mlp::init(MlpShape { input: obs_dim, hidden: h, output: 2 * act_dim }, &mut rng);
        let q_shape = MlpShape { input: obs_dim + act_dim, hidden: h, output: 1 };
        let q1 = Mlp::init(q_shape, &mut rng);
        let q2 = Mlp::init(q_shape, &mut rng);
        // The targets are drawn (as the reference does) and then overwritten by the critics.
        let _ = Mlp::init(q_shape, &mut rng);
        let _ = Mlp::init(q_shape, &mut rng);
        let adam = [Adam::new(actor.params().len()), Adam::new(q_shape.len()), Adam::new(q_shape.len()), Adam::new(1)];
        let state = SacState {
            targets: [q1.clone(), q2.clone()],
            critics: [q1, q2],
            actor,
            log_alpha: config.initial_alpha.ln() as f32,
            adam,
            rng,
            updates: 0,
        };
        Self::from_state(obs_dim, act_dim, config, state)
    }

    /// A learner continuing from `state` (checkpoints).
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] for a bad configuration; [`Error::Checkpoint`] when the networks or
    /// optimiser moments do not fit the dimensions and width.
    pub fn from_state(obs_dim: usize, act_dim: usize, config: SacConfig, state: SacState) -> Result<Self> {
        config.validate()?;
        let h = config.hidden;
        let actor_shape = MlpShape { input: obs_dim, hidden: h, output: 2 * act_dim };
        let q_shape = MlpShape { input: obs_dim + act_dim, hidden: h, output: 1 };
        let nets_fit = state.actor.shape() == actor_shape
            && state.critics.iter().chain(&state.targets).all(|q| q.shape() == q_shape);
        let lens = [actor_shape.len(), q_shape.len(), q_shape.len(), 1];
        let adam_fits = state.adam.iter().zip(lens).all(|(a, n)| a.m.len() == n && a.v.len() == n);
        if !nets_fit || !adam_fits {
            return Err(Error::Checkpoint {
                message: format!("learner state does not fit {obs_dim} observations, {act_dim} actions and width {h}"),
            });
        }
        let b = config.batch_size;
        let k = config.action_search;
        Ok(Self {
            obs_dim,
            act_dim,
            batch: Batch::new(b, obs_dim, act_dim),
            actor_work: MlpWork::new(actor_shape, b),
            critic_work: [MlpWork::new(q_shape, b), MlpWork::new(q_shape, b)],
            actor_one: vec![0.0; 2 * h + 2 * act_dim],
            eps: vec![0.0; b * act_dim],
            u: vec![0.0; b * act_dim],
            a: vec![0.0; b * act_dim],
            log_prob: vec![0.0; b],
            d_out: vec![0.0; b * 2 * act_dim],
            target: vec![0.0; b],
            dq: [vec![0.0; b], vec![0.0; b]],
            search_work: [MlpWork::new(q_shape, b * k), MlpWork::new(q_shape, b * k)],
            candidates: vec![0.0; b * k * act_dim],
            sample_q: vec![0.0; b],
            guide_work: MlpWork::new(actor_shape, config.guide_batch),
            guide_x: vec![0.0; config.guide_batch * obs_dim],
            guide_y: vec![0.0; config.guide_batch * act_dim],
            guide_dy: vec![0.0; config.guide_batch * 2 * act_dim],
            state,
            learning_rate: config.learning_rate,
            config,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &SacConfig {
        &self.config
    }

    /// The Adam step size of the next updates.
    pub fn learning_rate(&self) -> f64 {
        self.learning_rate
    }

    /// Sets the Adam step size of the next updates (every network and `ln alpha`), for a schedule such
    /// as [`SacConfig::learning_rate_at`]; the optimisers' moments are kept.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] for a rate that is negative or not finite.
    pub fn set_learning_rate(&mut self, learning_rate: f64) -> Result<()> {
        if !non_negative(learning_rate) {
            return Err(Error::InvalidConfig {
                message: format!("learning rate {learning_rate} must be finite and >= 0"),
            });
        }
        self.learning_rate = learning_rate;
        Ok(())
    }

    /// The learner's state (networks, optimisers, RNG, counters).
    pub fn state(&self) -> &SacState {
        &self.state
    }

    /// The learner's RNG, shared with the trainer's exploration so one state covers both.
    pub fn rng_mut(&mut self) -> &mut TrainRng {
        &mut self.state.rng
    }

    /// The temperature `alpha`.
    pub fn alpha(&self) -> f32 {
        self.state.log_alpha.exp()
    }

    /// The actor.
    pub fn actor(&self) -> &Mlp {
        &self.state.actor
    }

    /// The action for one observation: `tanh(mean)` when `deterministic`, else a sample with noise from
    /// the learner's RNG; in `[-1, 1]`. Allocation-free.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] for a wrong observation or action length.
    pub fn act(&mut self, obs: &[f32], deterministic: bool, out: &mut [f32]) -> Result<()> {
        if obs.len() != self.obs_dim {
            return Err(Error::DimensionMismatch { what: "observation", expected: self.obs_dim, got: obs.len() });
        }
        if out.len() != self.act_dim {
            return Err(Error::DimensionMismatch { what: "action", expected: self.act_dim, got: out.len() });
        }
        let (ad, h) = (self.act_dim, self.config.hidden);
        let (scratch, head) = self.actor_one.split_at_mut(2 * h);
        self.state.actor.forward_one(obs, scratch, head);
        for j in 0..ad {
            let mean = head[j];
            out[j] = if deterministic {
                mean.tanh()
            } else {
                let log_std = head[ad + j].clamp(self.config.log_std_min as f32, self.config.log_std_max as f32);
                (mean + log_std.exp() * self.state.rng.standard_normal()).tanh()
            };
        }
        Ok(())
    }

    /// Samples `a = tanh(mean + std eps)` for every row of the actor's last forward pass, with
    /// log-probabilities; `eps` drawn row-major from the RNG.
    #[inline(always)]
    fn sample_batch(&mut self) {
        let (ad, lo, hi) = (self.act_dim, self.config.log_std_min as f32, self.config.log_std_max as f32);
        for e in &mut self.eps {
            *e = self.state.rng.standard_normal();
        }
        for (row, out) in self.actor_work.y.chunks_exact(2 * ad).enumerate() {
            let mut lp = 0.0;
            for j in 0..ad {
                let k = row * ad + j;
                let log_std = out[ad + j].clamp(lo, hi);
                let u = out[j] + log_std.exp() * self.eps[k];
                self.u[k] = u;
                self.a[k] = u.tanh();
                lp += tanh_gaussian_log_density(self.eps[k], u, log_std);
            }
            self.log_prob[row] = lp;
        }
    }

    /// One gradient step on a minibatch drawn from `buffer`: critics, actor (against the updated
    /// critics), temperature, then the Polyak update of the targets. Bootstrapping is cut on termination
    /// only.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] if the buffer holds fewer transitions than a batch, or its widths differ.
    pub fn update(&mut self, buffer: &ReplayBuffer) -> Result<UpdateStats> {
        self.dispatch(buffer, None)
    }

    /// [`Sac::update`] with the oracle's guidance: the actor's loss also holds
    /// [`SacConfig::guide_weight`] times the mean squared error between `tanh(mean)` and the labels of
    /// [`SacConfig::guide_batch`] states drawn (after everything else the step draws) from `guide`, the
    /// imitation loss of [`crate::distil`]. With an empty `guide` this is exactly [`Sac::update`] (no
    /// random number is drawn for it).
    ///
    /// # Errors
    /// As [`Sac::update`]; [`Error::InvalidConfig`] when `guide`'s widths differ from the learner's.
    pub fn update_guided(&mut self, buffer: &ReplayBuffer, guide: &GuideBuffer) -> Result<UpdateStats> {
        if (guide.obs_dim, guide.act_dim) != (self.obs_dim, self.act_dim) {
            return Err(Error::InvalidConfig { message: "guide buffer widths differ from the learner's".into() });
        }
        self.dispatch(buffer, (!guide.is_empty()).then_some(guide))
    }

    fn dispatch(&mut self, buffer: &ReplayBuffer, guide: Option<&GuideBuffer>) -> Result<UpdateStats> {
        // Compiled for AVX-512 or AVX2 where the processor has them (pulp checks at run time); the
        // arithmetic is the same in every variant, so results do not depend on the machine.
        struct Op<'a>(&'a mut Sac, &'a ReplayBuffer, Option<&'a GuideBuffer>);
        impl pulp::WithSimd for Op<'_> {
            type Output = Result<UpdateStats>;
            #[inline(always)]
            fn with_simd<S: pulp::Simd>(self, _: S) -> Self::Output {
                self.0.update_inner(self.1, self.2)
            }
        }
        pulp::Arch::new().dispatch(Op(self, buffer, guide))
    }

    #[inline(always)]
    fn update_inner(&mut self, buffer: &ReplayBuffer, guide: Option<&GuideBuffer>) -> Result<UpdateStats> {
        let b = self.config.batch_size;
        if buffer.len() < b {
            return Err(Error::InvalidConfig { message: format!("replay buffer holds {} < batch {b}", buffer.len()) });
        }
        if buffer.dims() != (self.obs_dim, self.act_dim) {
            return Err(Error::InvalidConfig { message: "replay buffer widths differ from the learner's".into() });
        }
        buffer.sample(&mut self.state.rng, &mut self.batch);
        let (od, ad) = (self.obs_dim, self.act_dim);
        let alpha = self.alpha();
        let gamma = self.config.bootstrap_discount() as f32;
        let lr = self.learning_rate;
        let inv_b = 1.0 / b as f32;

        // Critic target: r + gamma^n (1 - d) (min Q'(s', a') - alpha log pi(a'|s')), n = n_step.
        self.actor_work.x.copy_from_slice(&self.batch.next_obs);
        self.actor_work.forward(&self.state.actor);
        self.sample_batch();
        critic_inputs(&mut self.critic_work, &self.batch.next_obs, &self.a, od, ad, 1);
        for k in 0..2 {
            self.critic_work[k].forward(&self.state.targets[k]);
        }
        for i in 0..b {
            let next_q = self.critic_work[0].y[i].min(self.critic_work[1].y[i]);
            let soft = next_q - self.log_prob[i] * alpha;
            self.target[i] = self.batch.reward[i] + (1.0 - self.batch.terminated[i]) * soft * gamma;
        }

        // Critics: mean (Q_k - y)^2 each, summed.
        critic_inputs(&mut self.critic_work, &self.batch.obs, &self.batch.act, od, ad, 1);
        let mut critic_loss = 0.0;
        for k in 0..2 {
            let work = &mut self.critic_work[k];
            work.forward(&self.state.critics[k]);
            let mut loss = 0.0;
            for i in 0..b {
                let e = work.y[i] - self.target[i];
                loss += e * e;
                self.dq[k][i] = 2.0 * e * inv_b;
            }
            critic_loss += loss * inv_b;
            work.backward(&self.state.critics[k], &self.dq[k], true, false);
            self.state.adam[1 + k].step(lr, self.state.critics[k].params_mut(), &work.grad);
        }

        // Actor: E[alpha log pi(a|s) - min Q(s, a)], a = tanh(mean + std eps) reparameterised.
        self.actor_work.x.copy_from_slice(&self.batch.obs);
        self.actor_work.forward(&self.state.actor);
        self.sample_batch();
        critic_inputs(&mut self.critic_work, &self.batch.obs, &self.a, od, ad, 1);
        for k in 0..2 {
            self.critic_work[k].forward(&self.state.critics[k]);
        }
        let mut actor_loss = 0.0;
        for i in 0..b {
            let (q1, q2) = (self.critic_work[0].y[i], self.critic_work[1].y[i]);
            let q = q1.min(q2);
            self.sample_q[i] = q;
            actor_loss += (alpha * self.log_prob[i] - q) * inv_b;
            // The gradient of min flows to whichever critic attains it (both on a tie, as candle does).
            self.dq[0][i] = if q1 == q { -inv_b } else { 0.0 };
            self.dq[1][i] = if q2 == q { -inv_b } else { 0.0 };
        }
        for k in 0..2 {
            self.critic_work[k].backward(&self.state.critics[k], &self.dq[k], false, true);
        }
        let (lo, hi) = (self.config.log_std_min as f32, self.config.log_std_max as f32);
        for i in 0..b {
            let out = &self.actor_work.y[i * 2 * ad..(i + 1) * 2 * ad];
            for j in 0..ad {
                let k = i * ad + j;
                let dl_da =
                    self.critic_work[0].dx[i * (od + ad) + od + j] + self.critic_work[1].dx[i * (od + ad) + od + j];
                let a = self.a[k];
                // d log pi / d u = 2 tanh(u) (the correction's derivative; the Gaussian part is constant in
                // u under the reparameterisation), d a / d u = 1 - a^2.
                let dl_du = alpha * inv_b * 2.0 * a + dl_da * (1.0 - a * a);
                let raw = out[ad + j];
                let in_range = (lo..=hi).contains(&raw);
                let std = raw.clamp(lo, hi).exp();
                self.d_out[i * 2 * ad + j] = dl_du;
                self.d_out[i * 2 * ad + ad + j] =
                    if in_range { dl_du * std * self.eps[k] - alpha * inv_b } else { 0.0 };
            }
        }
        if self.config.action_search > 0 {
            actor_loss += self.action_search(inv_b);
        }
        self.actor_work.backward(&self.state.actor, &self.d_out, true, false);
        if let Some(guide) = guide {
            guide.sample(&mut self.state.rng, &mut self.guide_x, &mut self.guide_y);
            let (x, y, dy) = (&self.guide_x, &self.guide_y, &mut self.guide_dy);
            let loss = crate::distil::fit_gradient(&self.state.actor, &mut self.guide_work, x, y, dy);
            let weight = self.config.guide_weight as f32;
            actor_loss += weight * loss;
            for (g, d) in self.actor_work.grad.iter_mut().zip(&self.guide_work.grad) {
                *g += weight * d;
            }
        }
        self.state.adam[0].step(lr, self.state.actor.params_mut(), &self.actor_work.grad);

        // Temperature, Eq. (18): J(alpha) = E[-ln alpha (log pi + H_bar)], on ln alpha.
        let h_bar = self.config.target_entropy as f32;
        let grad_log_alpha = -self.log_prob.iter().map(|lp| lp + h_bar).sum::<f32>() * inv_b;
        let mut log_alpha = [self.state.log_alpha];
        self.state.adam[3].step(lr, &mut log_alpha, &[grad_log_alpha]);
        self.state.log_alpha = log_alpha[0];

        for k in 0..2 {
            polyak(self.state.targets[k].params_mut(), self.state.critics[k].params(), self.config.tau);
        }
        self.state.updates += 1;
        Ok(UpdateStats { critic_loss, actor_loss, alpha: self.alpha() })
    }

    /// The action search of [`SacConfig::action_search`] for the actor step in progress: draws the
    /// candidates, evaluates both critics at them, and adds the regression term's gradient to the mean
    /// part of `self.d_out`. Returns the term's contribution to the actor loss.
    #[inline(always)]
    fn action_search(&mut self, inv_b: f32) -> f32 {
        let (od, ad, k) = (self.obs_dim, self.act_dim, self.config.action_search);
        let (weight, margin) = (self.config.action_search_weight as f32, self.config.action_search_margin as f32);
        for c in &mut self.candidates {
            *c = self.state.rng.random_range(-1.0f32..1.0);
        }
        critic_inputs(&mut self.search_work, &self.batch.obs, &self.candidates, od, ad, k);
        for (work, net) in self.search_work.iter_mut().zip(&self.state.critics) {
            work.forward(net);
        }
        let mut loss = 0.0;
        for i in 0..self.batch.len() {
            let (mut best, mut best_q) = (0, f32::NEG_INFINITY);
            for c in 0..k {
                let row = i * k + c;
                let q = self.search_work[0].y[row].min(self.search_work[1].y[row]);
                if q > best_q {
                    (best, best_q) = (row, q);
                }
            }
            if best_q <= self.sample_q[i] + margin {
                continue;
            }
            let out = &self.actor_work.y[i * 2 * ad..(i + 1) * 2 * ad];
            for j in 0..ad {
                let mean = out[j].tanh();
                let gap = mean - self.candidates[best * ad + j];
                loss += weight * gap * gap * inv_b;
                self.d_out[i * 2 * ad + j] += weight * inv_b * 2.0 * gap * (1.0 - mean * mean);
            }
        }
        loss
    }
}
