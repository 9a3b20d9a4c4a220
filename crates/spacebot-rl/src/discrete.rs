//! Soft actor-critic for discrete actions (Christodoulou 2019, "Soft Actor-Critic for Discrete Action
//! Settings"), for the decisions of a discrete action kind: the three of `null-speed-discrete` (`s` in
//! `{-1, 0, +1}`: full speed along the null vector, standing still, full speed against it) or the 15 of
//! `relaxed-discrete` (those three times five shift rates).
//!
//! The actor maps a state to one score (logit) per decision, `pi = softmax(scores)`; each critic maps a
//! state to one value per decision. With every expectation over the policy taken exactly (one term per decision),
//! nothing is reparameterised:
//!
//! * target: `y = r + gamma^n (1 - d) sum_k pi'_k (min(Q1'_k, Q2'_k) - alpha ln pi'_k)` at the next state,
//!   from the target critics;
//! * critics: `mean (Q_j(s)_{a} - y)^2` each, on the decision `a` taken;
//! * actor: `J = mean sum_k pi_k (alpha ln pi_k - min(Q1_k, Q2_k))` against the updated critics, whose
//!   gradient with respect to the scores is `pi_j (f_j - sum_k pi_k f_k)`, `f_k = alpha ln pi_k - minQ_k`
//!   ([`policy_score_gradient`]);
//! * temperature: `d J(alpha) / d ln alpha = mean (H(pi) - H_bar)`, `H` the policy's exact entropy and
//!   `H_bar` the target entropy (`sac.target_entropy`, in nats, below `ln K` for `K` decisions);
//! * Polyak averaging of the target critics, Adam on every network and on `ln alpha`.
//!
//! The replay buffer stores the decision as the number the environment was given (the speed `s`, or
//! the relaxed index); its index is [`ActionKind::decision_index`]. The decision count is the actor's
//! output width, so a learner state says which action kind it chooses for. The state is a [`SacState`] (the shapes of [`SacState::shapes`]), so checkpoints,
//! resumption and the model files work as for the continuous learner.

use crate::ActionKind;
use crate::error::{Error, Result};
use crate::learner::{GuideTerm, Learner, LearnerKind, SacConfig, SacState, UpdateStats};
use crate::mlp::{Mlp, MlpWork};
use crate::replay::{Batch, GuideBuffer, ReplayBuffer};
use crate::rng::TrainRng;
use crate::sac::finish_update;
use rand::RngExt;
use spacebot_dyn::math::Real;

/// Writes `softmax(scores)` into `pi` and its logarithm into `log_pi` (stable: the largest score is
/// subtracted first).
pub fn softmax(scores: &[f32], pi: &mut [f32], log_pi: &mut [f32]) {
    let max = scores.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let sum: f32 = scores.iter().map(|s| (s - max).exp()).sum();
    let log_sum = sum.ln();
    for ((p, lp), s) in pi.iter_mut().zip(log_pi.iter_mut()).zip(scores) {
        *lp = s - max - log_sum;
        *p = lp.exp();
    }
}

/// The gradient of `sum_k pi_k f_k(pi)` with `f_k = alpha ln pi_k - m_k` (the actor's loss for one
/// state, `m` the smaller critic's values) with respect to the scores: `pi_j (f_j - sum_k pi_k f_k)`
/// (the `alpha pi_k d ln pi_k` terms sum to zero). Written into `out`.
pub fn policy_score_gradient(pi: &[f32], log_pi: &[f32], m: &[f32], alpha: f32, out: &mut [f32]) {
    let mean: f32 = (0..pi.len()).map(|k| pi[k] * (alpha * log_pi[k] - m[k])).sum();
    for j in 0..pi.len() {
        out[j] = pi[j] * (alpha * log_pi[j] - m[j] - mean);
    }
}

/// The discrete SAC learner.
pub struct DiscreteSac {
    config: SacConfig,
    /// The action kind chosen for and its decision count `K`.
    action: ActionKind,
    decisions: usize,
    learning_rate: f64,
    obs_dim: usize,
    state: SacState,
    batch: Batch,
    actor_work: MlpWork,
    critic_work: [MlpWork; 2],
    actor_one: Vec<f32>,
    /// Per row and decision: the policy and its logarithm, the actor's output gradient, the critics'.
    /// `one_pi`, `one_log_pi` and `m` serve one row.
    pi: Vec<f32>,
    one_pi: Vec<f32>,
    one_log_pi: Vec<f32>,
    m: Vec<f32>,
    log_pi: Vec<f32>,
    d_scores: Vec<f32>,
    target: Vec<f32>,
    dq: [Vec<f32>; 2],
    entropy: Vec<f32>,
}

impl DiscreteSac {
    /// A learner for `obs_dim` observations choosing among the decisions of `action`, all randomness
    /// from `seed`.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] for a configuration out of its domain or a continuous `action`.
    pub fn new(obs_dim: usize, action: ActionKind, config: SacConfig, seed: u64) -> Result<Self> {
        config.validate()?;
        if !action.is_discrete() {
            return Err(Error::InvalidConfig {
                message: format!("discrete-sac chooses among decisions; action `{}` is continuous", action.name()),
            });
        }
        let state = SacState::initial_for(LearnerKind::DiscreteSac, obs_dim, (1, action.decisions()), &config, seed);
        Self::from_state(obs_dim, 1, config, state)
    }

    /// A learner continuing from `state`; `act_dim` must be 1 (the decision). The decision count is
    /// the width of the state's actor (3: `null-speed-discrete`, 15: `relaxed-discrete`).
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] for a bad configuration, an action width other than 1, an actor whose
    /// width is no discrete kind's or a target entropy outside `[0, ln K)`; [`Error::Checkpoint`] when
    /// the networks do not fit.
    pub fn from_state(obs_dim: usize, act_dim: usize, config: SacConfig, state: SacState) -> Result<Self> {
        config.validate()?;
        if act_dim != 1 {
            return Err(Error::InvalidConfig {
                message: format!("discrete-sac chooses one decision, not {act_dim} action components"),
            });
        }
        let k = state.actor.shape().output;
        let action = ActionKind::with_decisions(k).ok_or_else(|| Error::InvalidConfig {
            message: format!("discrete-sac's actor has {k} outputs; no discrete action kind has {k} decisions"),
        })?;
        let max_entropy = (k as f64).ln();
        if !(0.0..max_entropy).contains(&config.target_entropy) {
            return Err(Error::InvalidConfig {
                message: format!(
                    "sac.target_entropy = {} must lie in [0, ln {k} = {max_entropy:.4}) nats for discrete-sac",
                    config.target_entropy
                ),
            });
        }
        let h = config.hidden;
        let (actor_shape, q_shape) = state.check_for(LearnerKind::DiscreteSac, obs_dim, (act_dim, k), h)?;
        let b = config.batch_size;
        Ok(Self {
            obs_dim,
            action,
            decisions: k,
            batch: Batch::new(b, obs_dim, act_dim),
            actor_work: MlpWork::new(actor_shape, b),
            critic_work: [MlpWork::new(q_shape, b), MlpWork::new(q_shape, b)],
            actor_one: vec![0.0; 2 * h + k],
            one_pi: vec![0.0; k],
            one_log_pi: vec![0.0; k],
            m: vec![0.0; k],
            pi: vec![0.0; b * k],
            log_pi: vec![0.0; b * k],
            d_scores: vec![0.0; b * k],
            target: vec![0.0; b],
            dq: [vec![0.0; b * k], vec![0.0; b * k]],
            entropy: vec![0.0; b],
            state,
            learning_rate: config.learning_rate,
            config,
        })
    }

    /// The learner's state.
    pub fn state(&self) -> &SacState {
        &self.state
    }

    /// The temperature `alpha`.
    pub fn alpha(&self) -> f32 {
        self.state.log_alpha.exp()
    }

    /// The action kind this learner chooses for.
    pub fn action(&self) -> ActionKind {
        self.action
    }

    /// The decision for one observation, as the number the environment takes: the highest score's
    /// when `deterministic`, else a draw from the policy. Allocation-free.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] for a wrong observation or action length.
    pub fn act(&mut self, obs: &[f32], deterministic: bool, out: &mut [f32]) -> Result<()> {
        if obs.len() != self.obs_dim {
            return Err(Error::DimensionMismatch { what: "observation", expected: self.obs_dim, got: obs.len() });
        }
        if out.len() != 1 {
            return Err(Error::DimensionMismatch { what: "action", expected: 1, got: out.len() });
        }
        let h = self.config.hidden;
        let (scratch, head) = self.actor_one.split_at_mut(2 * h);
        self.state.actor.forward_one(obs, scratch, head);
        if deterministic {
            self.action.deterministic(head, out);
            return Ok(());
        }
        softmax(head, &mut self.one_pi, &mut self.one_log_pi);
        let u: f32 = self.state.rng.random_range(0.0..1.0);
        let mut cumulative = 0.0;
        let mut chosen = self.decisions - 1;
        for (k, p) in self.one_pi.iter().enumerate() {
            cumulative += p;
            if u < cumulative {
                chosen = k;
                break;
            }
        }
        out[0] = self.action.decision_value(chosen) as f32;
        Ok(())
    }

    /// The policy of every row of the actor's last forward pass, with its entropy.
    fn policy_of_batch(&mut self) {
        let k = self.decisions;
        for (row, scores) in self.actor_work.y.chunks_exact(k).enumerate() {
            let (pi, log_pi) = (&mut self.pi[row * k..(row + 1) * k], &mut self.log_pi[row * k..(row + 1) * k]);
            softmax(scores, pi, log_pi);
            self.entropy[row] = -pi.iter().zip(log_pi.iter()).map(|(p, lp)| p * lp).sum::<f32>();
        }
    }

    /// One gradient step on a minibatch drawn from `buffer`: critics, actor against the updated
    /// critics, temperature, then the targets.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] if the buffer holds fewer transitions than a batch or its widths differ.
    pub fn update(&mut self, buffer: &ReplayBuffer) -> Result<UpdateStats> {
        let b = self.config.batch_size;
        if buffer.len() < b {
            return Err(Error::InvalidConfig { message: format!("replay buffer holds {} < batch {b}", buffer.len()) });
        }
        if buffer.dims() != (self.obs_dim, 1) {
            return Err(Error::InvalidConfig { message: "replay buffer widths differ from the learner's".into() });
        }
        buffer.sample(&mut self.state.rng, &mut self.batch);
        let alpha = self.alpha();
        let gamma = self.config.bootstrap_discount() as f32;
        let lr = self.learning_rate;
        let inv_b = 1.0 / b as f32;
        #[allow(non_snake_case)]
        let K = self.decisions;

        // Target: the soft value of the next state under the policy, from the target critics.
        self.actor_work.x.copy_from_slice(&self.batch.next_obs);
        self.actor_work.forward(&self.state.actor);
        self.policy_of_batch();
        for k in 0..2 {
            self.critic_work[k].x.copy_from_slice(&self.batch.next_obs);
            self.critic_work[k].forward(&self.state.targets[k]);
        }
        for i in 0..b {
            let soft: f32 = (0..K)
                .map(|k| {
                    let q = self.critic_work[0].y[i * K + k].min(self.critic_work[1].y[i * K + k]);
                    self.pi[i * K + k] * (q - alpha * self.log_pi[i * K + k])
                })
                .sum();
            self.target[i] = self.batch.reward[i] + (1.0 - self.batch.terminated[i]) * gamma * soft;
        }

        // Critics: the value of the decision taken.
        let mut critic_loss = 0.0;
        for k in 0..2 {
            let work = &mut self.critic_work[k];
            work.x.copy_from_slice(&self.batch.obs);
            work.forward(&self.state.critics[k]);
            self.dq[k].fill(0.0);
            let mut loss = 0.0;
            for i in 0..b {
                let a = self.action.decision_index(Real::from(self.batch.act[i])).min(K - 1);
                let e = work.y[i * K + a] - self.target[i];
                loss += e * e;
                self.dq[k][i * K + a] = 2.0 * e * inv_b;
            }
            critic_loss += loss * inv_b;
            work.backward(&self.state.critics[k], &self.dq[k], true, false);
            self.state.adam[1 + k].step(lr, self.state.critics[k].params_mut(), &work.grad);
        }

        // Actor: the exact expectation over the decisions against the updated critics.
        self.actor_work.x.copy_from_slice(&self.batch.obs);
        self.actor_work.forward(&self.state.actor);
        self.policy_of_batch();
        for k in 0..2 {
            self.critic_work[k].forward(&self.state.critics[k]);
        }
        let mut actor_loss = 0.0;
        let m = &mut self.m;
        for i in 0..b {
            for (k, mk) in m.iter_mut().enumerate() {
                *mk = self.critic_work[0].y[i * K + k].min(self.critic_work[1].y[i * K + k]);
            }
            let (pi, log_pi) = (&self.pi[i * K..(i + 1) * K], &self.log_pi[i * K..(i + 1) * K]);
            actor_loss += (0..K).map(|k| pi[k] * (alpha * log_pi[k] - m[k])).sum::<f32>() * inv_b;
            let out = &mut self.d_scores[i * K..(i + 1) * K];
            policy_score_gradient(pi, log_pi, m, alpha, out);
            for g in out.iter_mut() {
                *g *= inv_b;
            }
        }
        self.actor_work.backward(&self.state.actor, &self.d_scores, true, false);
        self.state.adam[0].step(lr, self.state.actor.params_mut(), &self.actor_work.grad);

        // Temperature: d J / d ln alpha = mean (H - H_bar).
        let h_bar = self.config.target_entropy as f32;
        let grad_log_alpha = self.entropy.iter().map(|h| h - h_bar).sum::<f32>() * inv_b;
        finish_update(&mut self.state, self.config.tau, lr, grad_log_alpha);
        Ok(UpdateStats { critic_loss, actor_loss, alpha: self.alpha() })
    }
}

impl Learner for DiscreteSac {
    fn name(&self) -> &'static str {
        "discrete-sac"
    }

    fn act(&mut self, obs: &[f32], deterministic: bool, out: &mut [f32]) -> Result<()> {
        DiscreteSac::act(self, obs, deterministic, out)
    }

    fn update(&mut self, replay: &ReplayBuffer, guide: Option<&GuideBuffer>) -> Result<UpdateStats> {
        if guide.is_some_and(|g| !g.is_empty()) {
            return Err(Error::InvalidConfig { message: "discrete-sac takes no guidance".into() });
        }
        DiscreteSac::update(self, replay)
    }

    fn set_guide_term(&mut self, _term: GuideTerm) {}

    fn learning_rate(&self) -> f64 {
        self.learning_rate
    }

    fn set_learning_rate(&mut self, learning_rate: f64) -> Result<()> {
        if !(learning_rate.is_finite() && learning_rate >= 0.0) {
            return Err(Error::InvalidConfig {
                message: format!("learning rate {learning_rate} must be finite and >= 0"),
            });
        }
        self.learning_rate = learning_rate;
        Ok(())
    }

    fn alpha(&self) -> f32 {
        DiscreteSac::alpha(self)
    }

    fn actor(&self) -> Result<Mlp> {
        Ok(self.state.actor.clone())
    }

    fn rng_mut(&mut self) -> &mut TrainRng {
        &mut self.state.rng
    }

    fn state(&self) -> Result<SacState> {
        Ok(self.state.clone())
    }

    fn imitate(&mut self, _x: &[f32], _labels: &[f32], _learning_rate: f64) -> Result<f32> {
        Err(Error::InvalidConfig {
            message: "discrete-sac's actor is categorical; the imitation step regresses a continuous action".into(),
        })
    }
}
