//! The reference soft actor-critic in candle, written with candle's autograd and `AdamW` (weight decay
//! 0): the second formulation against which the hand-written learner of [`crate::sac`] is checked
//! update for update (same seed, same minibatches, same noise; tests/sac.rs). It is slower (about 60
//! updates/s on one core) and not used for training.

use candle_core::{D, Device, Tensor, Var};
use candle_nn::{AdamW, Linear, Module, Optimizer, ParamsAdamW};
use rand::RngExt;

use crate::error::{Error, Result};
use crate::rng::TrainRng;
use crate::sac::{Batch, ReplayBuffer, SacConfig, UpdateStats};

/// A fully connected layer and its parameters.
struct Layer {
    linear: Linear,
    weight: Var,
    bias: Var,
}

impl Layer {
    /// PyTorch's default initialisation: uniform in `+-1/sqrt(fan_in)` for weights and biases.
    fn new(input: usize, output: usize, rng: &mut TrainRng, device: &Device) -> Result<Self> {
        let bound = 1.0 / (input as f32).sqrt();
        let w: Vec<f32> = (0..input * output).map(|_| rng.random_range(-bound..bound)).collect();
        let b: Vec<f32> = (0..output).map(|_| rng.random_range(-bound..bound)).collect();
        let weight = Var::from_tensor(&Tensor::from_vec(w, (output, input), device)?)?;
        let bias = Var::from_tensor(&Tensor::from_vec(b, output, device)?)?;
        let linear = Linear::new(weight.as_tensor().clone(), Some(bias.as_tensor().clone()));
        Ok(Self { linear, weight, bias })
    }

    fn vars(&self) -> [&Var; 2] {
        [&self.weight, &self.bias]
    }
}

/// A multilayer perceptron with two hidden ReLU layers.
struct Mlp {
    layers: [Layer; 3],
}

impl Mlp {
    fn new(input: usize, hidden: usize, output: usize, rng: &mut TrainRng, device: &Device) -> Result<Self> {
        Ok(Self {
            layers: [
                Layer::new(input, hidden, rng, device)?,
                Layer::new(hidden, hidden, rng, device)?,
                Layer::new(hidden, output, rng, device)?,
            ],
        })
    }

    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let h = self.layers[0].linear.forward(x)?.relu()?;
        let h = self.layers[1].linear.forward(&h)?.relu()?;
        Ok(self.layers[2].linear.forward(&h)?)
    }

    fn vars(&self) -> Vec<Var> {
        self.layers.iter().flat_map(|l| l.vars().into_iter().cloned()).collect()
    }
}

/// `log pi(a|s)` of a tanh-squashed Gaussian, summed over the action dimensions, for pre-squash samples
/// `u = mean + std eps`: `sum(log N(u; mean, std) - log(1 - tanh(u)^2))`, the correction written in the
/// stable form `log(1 - tanh(u)^2) = 2 (ln 2 - u - softplus(-2 u))`.
///
/// # Errors
/// Shape errors of the tensors.
pub fn tanh_gaussian_log_prob(u: &Tensor, mean: &Tensor, log_std: &Tensor) -> Result<Tensor> {
    let std = log_std.exp()?;
    let z = ((u - mean)? / std)?;
    let gaussian = ((z.sqr()? * -0.5)? - log_std)?.affine(1.0, -0.5 * (2.0 * std::f64::consts::PI).ln())?;
    let m2u = u.affine(-2.0, 0.0)?;
    let softplus = (m2u.relu()? + ((m2u.abs()?.neg()?.exp()? + 1.0)?.log()?))?;
    let correction = ((u.neg()? - softplus)?.affine(2.0, 2.0 * std::f64::consts::LN_2))?;
    Ok((gaussian - correction)?.sum_keepdim(D::Minus1)?)
}

/// The reference SAC learner in candle.
pub struct CandleSac {
    config: SacConfig,
    obs_dim: usize,
    act_dim: usize,
    device: Device,
    actor: Mlp,
    q1: Mlp,
    q2: Mlp,
    q1_target: Mlp,
    q2_target: Mlp,
    log_alpha: Var,
    actor_opt: AdamW,
    critic_opt: AdamW,
    alpha_opt: AdamW,
    rng: TrainRng,
    batch: Batch,
}

impl CandleSac {
    /// A learner for `obs_dim` observations and `act_dim` actions, all randomness from `seed`.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] for a non-positive batch, buffer or width, a `tau` outside `(0, 1]`, or
    /// the action search (the reference computes the paper's update only).
    pub fn new(obs_dim: usize, act_dim: usize, config: SacConfig, seed: u64) -> Result<Self> {
        if config.action_search > 0 {
            return Err(Error::InvalidConfig {
                message: "the candle reference has no action search (SAC setting action_search must be 0)".into(),
            });
        }
        if config.batch_size == 0
            || config.buffer_size == 0
            || config.hidden == 0
            || !(config.tau > 0.0 && config.tau <= 1.0)
        {
            return Err(Error::InvalidConfig { message: format!("bad SAC configuration {config:?}") });
        }
        let device = Device::Cpu;
        let mut rng = TrainRng::seed_from_u64(seed);
        let h = config.hidden;
        let actor = Mlp::new(obs_dim, h, 2 * act_dim, &mut rng, &device)?;
        let q1 = Mlp::new(obs_dim + act_dim, h, 1, &mut rng, &device)?;
        let q2 = Mlp::new(obs_dim + act_dim, h, 1, &mut rng, &device)?;
        let q1_target = Mlp::new(obs_dim + act_dim, h, 1, &mut rng, &device)?;
        let q2_target = Mlp::new(obs_dim + act_dim, h, 1, &mut rng, &device)?;
        copy_into(&q1_target, &q1)?;
        copy_into(&q2_target, &q2)?;
        let log_alpha = Var::from_tensor(&Tensor::new(&[config.initial_alpha.ln() as f32], &device)?)?;
        let adam = |lr| ParamsAdamW { lr, beta1: 0.9, beta2: 0.999, eps: 1e-8, weight_decay: 0.0 };
        let actor_opt = AdamW::new(actor.vars(), adam(config.learning_rate))?;
        let mut critic_vars = q1.vars();
        critic_vars.extend(q2.vars());
        let critic_opt = AdamW::new(critic_vars, adam(config.learning_rate))?;
        let alpha_opt = AdamW::new(vec![log_alpha.clone()], adam(config.learning_rate))?;
        let b = config.batch_size;
        Ok(Self {
            obs_dim,
            act_dim,
            device,
            actor,
            q1,
            q2,
            q1_target,
            q2_target,
            log_alpha,
            actor_opt,
            critic_opt,
            alpha_opt,
            rng,
            batch: Batch::new(b, obs_dim, act_dim),
            config,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &SacConfig {
        &self.config
    }

    /// The temperature `alpha`.
    ///
    /// # Errors
    /// Tensor errors.
    pub fn alpha(&self) -> Result<f32> {
        Ok(self.log_alpha.as_tensor().exp()?.to_vec1::<f32>()?[0])
    }

    /// The actor's mean and clamped log standard deviation for a batch of observations.
    fn actor_head(&self, obs: &Tensor) -> Result<(Tensor, Tensor)> {
        let out = self.actor.forward(obs)?;
        let mean = out.narrow(1, 0, self.act_dim)?;
        let log_std =
            out.narrow(1, self.act_dim, self.act_dim)?.clamp(self.config.log_std_min, self.config.log_std_max)?;
        Ok((mean, log_std))
    }

    /// Samples squashed actions and their log-probabilities with noise from the learner's RNG.
    fn sample(&mut self, obs: &Tensor) -> Result<(Tensor, Tensor)> {
        let (mean, log_std) = self.actor_head(obs)?;
        let rows = obs.dim(0)?;
        let noise: Vec<f32> = (0..rows * self.act_dim).map(|_| self.rng.standard_normal()).collect();
        let eps = Tensor::from_vec(noise, (rows, self.act_dim), &self.device)?;
        let u = (&mean + (log_std.exp()? * eps)?)?;
        let log_prob = tanh_gaussian_log_prob(&u, &mean, &log_std)?;
        Ok((u.tanh()?, log_prob))
    }

    /// The action for one observation: `tanh(mean)` when `deterministic`, else a sample; in `[-1, 1]`.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] for a wrong observation length; tensor errors.
    pub fn act(&mut self, obs: &[f32], deterministic: bool, out: &mut [f32]) -> Result<()> {
        if obs.len() != self.obs_dim || out.len() != self.act_dim {
            return Err(Error::DimensionMismatch {
                what: "observation or action",
                expected: self.obs_dim,
                got: obs.len(),
            });
        }
        let x = Tensor::from_slice(obs, (1, self.obs_dim), &self.device)?;
        let action = if deterministic { self.actor_head(&x)?.0.tanh()? } else { self.sample(&x)?.0 };
        out.copy_from_slice(&action.flatten_all()?.to_vec1::<f32>()?);
        Ok(())
    }

    fn q_min(&self, q1: &Mlp, q2: &Mlp, obs: &Tensor, act: &Tensor) -> Result<Tensor> {
        let x = Tensor::cat(&[obs, act], 1)?;
        Ok(q1.forward(&x)?.minimum(&q2.forward(&x)?)?)
    }

    /// One gradient step on a minibatch drawn from `buffer`: critics, actor, temperature, then the
    /// Polyak update of the targets. Bootstrapping is cut on termination only.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] if the buffer holds fewer transitions than a batch; tensor errors.
    pub fn update(&mut self, buffer: &ReplayBuffer) -> Result<UpdateStats> {
        let b = self.config.batch_size;
        if buffer.len() < b {
            return Err(Error::InvalidConfig { message: format!("replay buffer holds {} < batch {b}", buffer.len()) });
        }
        buffer.sample(&mut self.rng, &mut self.batch);
        let (od, ad) = (self.obs_dim, self.act_dim);
        let dev = &self.device;
        let obs = Tensor::from_slice(&self.batch.obs, (b, od), dev)?;
        let act = Tensor::from_slice(&self.batch.act, (b, ad), dev)?;
        let reward = Tensor::from_slice(&self.batch.reward, (b, 1), dev)?;
        let next_obs = Tensor::from_slice(&self.batch.next_obs, (b, od), dev)?;
        let not_done = Tensor::from_slice(&self.batch.terminated, (b, 1), dev)?.affine(-1.0, 1.0)?;
        let alpha = self.log_alpha.as_tensor().exp()?.detach();

        // Critic target: r + gamma^n (1 - d) (min Q'(s', a') - alpha log pi(a'|s')), n = n_step.
        let (next_act, next_log_prob) = self.sample(&next_obs)?;
        let next_q = self.q_min(&self.q1_target, &self.q2_target, &next_obs, &next_act)?;
        let soft = (next_q - next_log_prob.broadcast_mul(&alpha)?)?;
        let target = (reward + (not_done * soft)?.affine(self.config.bootstrap_discount(), 0.0)?)?.detach();
        let x = Tensor::cat(&[&obs, &act], 1)?;
        let critic_loss = ((self.q1.forward(&x)? - &target)?.sqr()?.mean_all()?
            + (self.q2.forward(&x)? - &target)?.sqr()?.mean_all()?)?;
        self.critic_opt.backward_step(&critic_loss)?;

        // Actor: E[alpha log pi(a|s) - min Q(s, a)], a reparameterised.
        let (new_act, log_prob) = self.sample(&obs)?;
        let q = self.q_min(&self.q1, &self.q2, &obs, &new_act)?;
        let actor_loss = (log_prob.broadcast_mul(&alpha)? - q)?.mean_all()?;
        // Only the actor's variables step; the critics' gradients from this loss are discarded.
        self.actor_opt.backward_step(&actor_loss)?;

        // Temperature, Eq. (18): J(alpha) = E[-alpha (log pi + H_bar)], on log alpha.
        let entropy_gap = log_prob.detach().affine(1.0, self.config.target_entropy)?;
        let alpha_loss = (entropy_gap.broadcast_mul(self.log_alpha.as_tensor())?.neg()?).mean_all()?;
        self.alpha_opt.backward_step(&alpha_loss)?;

        polyak(&self.q1_target, &self.q1, self.config.tau)?;
        polyak(&self.q2_target, &self.q2, self.config.tau)?;
        Ok(UpdateStats {
            critic_loss: critic_loss.to_scalar::<f32>()?,
            actor_loss: actor_loss.to_scalar::<f32>()?,
            alpha: self.alpha()?,
        })
    }

    /// The flattened parameters of the actor, for tests and checksums.
    ///
    /// # Errors
    /// Tensor errors.
    pub fn actor_parameters(&self) -> Result<Vec<f32>> {
        let mut out = Vec::new();
        for v in self.actor.vars() {
            out.extend(v.as_tensor().flatten_all()?.to_vec1::<f32>()?);
        }
        Ok(out)
    }
}

/// `target <- source`, parameter by parameter.
fn copy_into(target: &Mlp, source: &Mlp) -> Result<()> {
    for (t, s) in target.vars().iter().zip(source.vars()) {
        t.set(s.as_tensor())?;
    }
    Ok(())
}

/// `target <- tau source + (1 - tau) target`, parameter by parameter.
fn polyak(target: &Mlp, source: &Mlp, tau: f64) -> Result<()> {
    for (t, s) in target.vars().iter().zip(source.vars()) {
        let mixed = (s.as_tensor().affine(tau, 0.0)? + t.as_tensor().affine(1.0 - tau, 0.0)?)?;
        t.set(&mixed)?;
    }
    Ok(())
}

/// Polyak averaging of plain parameter vectors, the arithmetic [`CandleSac::update`] applies to the targets;
/// exposed for tests and tools.
///
/// # Errors
/// Tensor errors.
pub fn polyak_tensors(target: &Var, source: &Var, tau: f64) -> Result<()> {
    let mixed = (source.as_tensor().affine(tau, 0.0)? + target.as_tensor().affine(1.0 - tau, 0.0)?)?;
    target.set(&mixed)?;
    Ok(())
}

/// Converts candle errors.
impl From<candle_core::Error> for Error {
    fn from(e: candle_core::Error) -> Self {
        Error::Tensor { message: e.to_string() }
    }
}
