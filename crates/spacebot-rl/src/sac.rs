//! Soft actor-critic with automatic entropy tuning (SPEC section 6; Haarnoja et al. 2018), hand-written.
//!
//! A tanh-squashed Gaussian actor, twin Q networks with Polyak-averaged targets, a learned temperature
//! `alpha` (Adam on `log alpha`, Eq. (18)-(19) of the paper), trained from the preallocated buffers of
//! [`crate::replay`]. The forward and backward passes of the three small perceptrons are written out by
//! hand over flat `f32` parameter vectors ([`crate::mlp`]: faer's products on one thread, element-wise
//! passes fused, every buffer allocated once). The candle learner (`crate::reference`, feature `candle`)
//! computes the same update with autograd; tests/candle.rs checks that both agree update for update from
//! the same seed. Every random number (initial weights, minibatches, exploration noise) comes from one
//! [`TrainRng`], whose state a checkpoint saves.

use crate::error::{Error, Result};
use crate::learner::{GuideTerm, Learner, SacState, UpdateStats, non_negative};
pub use crate::learner::{MAX_BATCH, MAX_BUFFER, SacConfig};
use crate::mlp::{Mlp, MlpWork};
use crate::replay::{Batch, GuideBuffer, ReplayBuffer};
use crate::rng::TrainRng;

/// Writes `[obs, action]` rows into both critics' inputs.
#[inline(always)]
fn critic_inputs(works: &mut [MlpWork; 2], obs: &[f32], act: &[f32], od: usize, ad: usize) {
    for work in works {
        for (row, x) in work.x.chunks_exact_mut(od + ad).enumerate() {
            x[..od].copy_from_slice(&obs[row * od..(row + 1) * od]);
            x[od..].copy_from_slice(&act[row * ad..(row + 1) * ad]);
        }
    }
}

/// The end of every SAC update (continuous or discrete): one Adam step of `ln alpha` on its gradient,
/// the Polyak update of both target critics towards the critics, the update count.
pub(crate) fn finish_update(state: &mut SacState, tau: f64, lr: f64, grad_log_alpha: f32) {
    let mut log_alpha = [state.log_alpha];
    state.adam[3].step(lr, &mut log_alpha, &[grad_log_alpha]);
    state.log_alpha = log_alpha[0];
    for k in 0..2 {
        polyak(state.targets[k].params_mut(), state.critics[k].params(), tau);
    }
    state.updates += 1;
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
    /// The guidance term ([`Learner::set_guide_term`]) and its scratch: the actor over `batch` rows, their
    /// states, labels and output gradient.
    guide_term: Option<GuideTerm>,
    guide_work: MlpWork,
    guide_x: Vec<f32>,
    guide_y: Vec<f32>,
    guide_dy: Vec<f32>,
    /// The imitation step's scratch ([`Learner::imitate`]), sized at its first call.
    imitate_work: MlpWork,
    imitate_dy: Vec<f32>,
}

impl Sac {
    /// A learner for `obs_dim` observations and `act_dim` actions, all randomness from `seed`.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] for a configuration out of its domain.
    pub fn new(obs_dim: usize, act_dim: usize, config: SacConfig, seed: u64) -> Result<Self> {
        config.validate()?;
        let state = SacState::initial(obs_dim, act_dim, &config, seed);
        Self::from_state(obs_dim, act_dim, config, state)
    }

    /// Floating-point operations of one [`Sac::update`] in its matrix products (a multiply-add counts
    /// two), which the element-wise passes add a few percent to: the benchmark's measure of how much
    /// of the machine an update uses. With `F(i, o) = 2 B i o` for one dense layer over the batch `B`,
    /// an actor `A` (`obs -> h -> h -> 2 act`) and a critic `Q` (`obs + act -> h -> h -> 1`):
    /// the target (forward `A` and both target `Q`), the critic step (forward, weight gradients and the
    /// hidden layers' input gradients of both `Q`), the actor step (forward `A`, forward both `Q`, their
    /// input gradients through all three layers, then `A`'s weight gradients and hidden input gradients).
    pub fn update_flops(&self) -> u64 {
        let (b, h) = (self.config.batch_size as u64, self.config.hidden as u64);
        let (o, a) = (self.obs_dim as u64, self.act_dim as u64);
        let dense = |i: u64, out: u64| 2 * b * i * out;
        let actor = dense(o, h) + dense(h, h) + dense(h, 2 * a);
        let critic = dense(o + a, h) + dense(h, h) + dense(h, 1);
        let critic_hidden_back = dense(h, h) + dense(h, 1);
        let actor_hidden_back = dense(h, h) + dense(h, 2 * a);
        let target = actor + 2 * critic;
        let critic_step = 2 * (critic + critic + critic_hidden_back);
        let actor_step = actor + 2 * critic + 2 * critic + actor + actor_hidden_back;
        target + critic_step + actor_step
    }

    /// A learner continuing from `state` (checkpoints).
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] for a bad configuration; [`Error::Checkpoint`] when the networks or
    /// optimiser moments do not fit the dimensions and width.
    pub fn from_state(obs_dim: usize, act_dim: usize, config: SacConfig, state: SacState) -> Result<Self> {
        config.validate()?;
        let h = config.hidden;
        let (actor_shape, q_shape) = state.check(obs_dim, act_dim, h)?;
        let b = config.batch_size;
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
            guide_term: None,
            guide_work: MlpWork::new(actor_shape, 0),
            guide_x: Vec::new(),
            guide_y: Vec::new(),
            guide_dy: Vec::new(),
            imitate_work: MlpWork::new(actor_shape, 0),
            imitate_dy: Vec::new(),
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

    /// [`Sac::update`] with the oracle's guidance: the actor's loss also holds the guide term's weight
    /// times the mean squared error between `tanh(mean)` and the labels of the term's batch of states
    /// drawn (after everything else the step draws) from `guide`, the imitation loss of
    /// [`crate::mlp::fit_gradient`]. With an empty `guide` this is exactly [`Sac::update`] (no random
    /// number is drawn for it).
    ///
    /// # Errors
    /// As [`Sac::update`]; [`Error::InvalidConfig`] when `guide`'s widths differ from the learner's or no
    /// guide term was set ([`Learner::set_guide_term`]).
    pub fn update_guided(&mut self, buffer: &ReplayBuffer, guide: &GuideBuffer) -> Result<UpdateStats> {
        if guide.dims() != (self.obs_dim, self.act_dim) {
            return Err(Error::InvalidConfig { message: "guide buffer widths differ from the learner's".into() });
        }
        if guide.is_empty() {
            return self.dispatch(buffer, None);
        }
        if self.guide_term.is_none() {
            return Err(Error::InvalidConfig {
                message: "a guided update needs a guide term (guide.weight, guide.batch)".into(),
            });
        }
        self.dispatch(buffer, Some(guide))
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
        critic_inputs(&mut self.critic_work, &self.batch.next_obs, &self.a, od, ad);
        for k in 0..2 {
            self.critic_work[k].forward(&self.state.targets[k]);
        }
        for i in 0..b {
            let next_q = self.critic_work[0].y[i].min(self.critic_work[1].y[i]);
            let soft = next_q - self.log_prob[i] * alpha;
            self.target[i] = self.batch.reward[i] + (1.0 - self.batch.terminated[i]) * soft * gamma;
        }

        // Critics: mean (Q_k - y)^2 each, summed.
        critic_inputs(&mut self.critic_work, &self.batch.obs, &self.batch.act, od, ad);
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
        critic_inputs(&mut self.critic_work, &self.batch.obs, &self.a, od, ad);
        for k in 0..2 {
            self.critic_work[k].forward(&self.state.critics[k]);
        }
        let mut actor_loss = 0.0;
        for i in 0..b {
            let (q1, q2) = (self.critic_work[0].y[i], self.critic_work[1].y[i]);
            let q = q1.min(q2);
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
        self.actor_work.backward(&self.state.actor, &self.d_out, true, false);
        if let Some(guide) = guide {
            guide.sample(&mut self.state.rng, &mut self.guide_x, &mut self.guide_y);
            let (x, y, dy) = (&self.guide_x, &self.guide_y, &mut self.guide_dy);
            let loss = crate::mlp::fit_gradient(&self.state.actor, &mut self.guide_work, x, y, dy);
            let weight = self.guide_term.map_or(0.0, |t| t.weight) as f32;
            actor_loss += weight * loss;
            for (g, d) in self.actor_work.grad.iter_mut().zip(&self.guide_work.grad) {
                *g += weight * d;
            }
        }
        self.state.adam[0].step(lr, self.state.actor.params_mut(), &self.actor_work.grad);

        // Temperature, Eq. (18): J(alpha) = E[-ln alpha (log pi + H_bar)], on ln alpha.
        let h_bar = self.config.target_entropy as f32;
        let grad_log_alpha = -self.log_prob.iter().map(|lp| lp + h_bar).sum::<f32>() * inv_b;
        finish_update(&mut self.state, self.config.tau, lr, grad_log_alpha);
        Ok(UpdateStats { critic_loss, actor_loss, alpha: self.alpha() })
    }
}

impl Learner for Sac {
    fn name(&self) -> &'static str {
        "hand-written"
    }

    fn act(&mut self, obs: &[f32], deterministic: bool, out: &mut [f32]) -> Result<()> {
        Sac::act(self, obs, deterministic, out)
    }

    fn update(&mut self, replay: &ReplayBuffer, guide: Option<&GuideBuffer>) -> Result<UpdateStats> {
        match guide {
            Some(g) => self.update_guided(replay, g),
            None => Sac::update(self, replay),
        }
    }

    fn set_guide_term(&mut self, term: GuideTerm) {
        let (od, ad, b) = (self.obs_dim, self.act_dim, term.batch);
        self.guide_work = MlpWork::new(self.state.actor.shape(), b);
        (self.guide_x, self.guide_y, self.guide_dy) = (vec![0.0; b * od], vec![0.0; b * ad], vec![0.0; b * 2 * ad]);
        self.guide_term = Some(term);
    }

    fn learning_rate(&self) -> f64 {
        self.learning_rate
    }

    fn set_learning_rate(&mut self, learning_rate: f64) -> Result<()> {
        Sac::set_learning_rate(self, learning_rate)
    }

    fn alpha(&self) -> f32 {
        Sac::alpha(self)
    }

    fn actor(&self) -> Result<Mlp> {
        Ok(self.state.actor.clone())
    }

    fn rng_mut(&mut self) -> &mut TrainRng {
        Sac::rng_mut(self)
    }

    fn state(&self) -> Result<SacState> {
        Ok(self.state.clone())
    }

    fn imitate(&mut self, x: &[f32], labels: &[f32], learning_rate: f64) -> Result<f32> {
        let (od, ad) = (self.obs_dim, self.act_dim);
        let rows = crate::learner::imitation_rows(x, labels, (od, ad))?;
        if self.imitate_dy.len() != rows * 2 * ad {
            self.imitate_work = MlpWork::new(self.state.actor.shape(), rows);
            self.imitate_dy = vec![0.0; rows * 2 * ad];
        }
        let loss = crate::mlp::fit_gradient(&self.state.actor, &mut self.imitate_work, x, labels, &mut self.imitate_dy);
        self.state.adam[0].step(learning_rate, self.state.actor.params_mut(), &self.imitate_work.grad);
        Ok(loss)
    }
}
