//! The candle soft actor-critic (feature `candle`), written with candle's autograd and Adam on candle
//! tensors: a [`Learner`] that trains for real through the same trainer (`learner = "candle"` in a
//! training configuration), for other network shapes or candle's backends, and the second formulation
//! against which the hand-written learner of [`crate::sac`] is checked update for update (same seed,
//! same minibatches, same noise; tests/candle.rs). It is slower (about 60 updates/s on one core). Its
//! whole state ([`SacState`]) goes to a checkpoint and back, so a resumed run continues exactly.

use candle_core::backprop::GradStore;
use candle_core::{D, Device, Tensor, Var};
use candle_nn::{Linear, Module};

use crate::error::{Error, Result};
use crate::learner::{GuideTerm, Learner, SacConfig, SacState, UpdateStats};
use crate::mlp::{Adam, MlpShape};
use crate::replay::{Batch, GuideBuffer, ReplayBuffer};
use crate::rng::TrainRng;

/// A fully connected layer and its parameters.
struct Layer {
    linear: Linear,
    weight: Var,
    bias: Var,
}

impl Layer {
    /// A layer with the given weights (`output x input`, row-major) and biases.
    fn from_params(input: usize, output: usize, w: &[f32], b: &[f32], device: &Device) -> Result<Self> {
        let weight = Var::from_tensor(&Tensor::from_slice(w, (output, input), device)?)?;
        let bias = Var::from_tensor(&Tensor::from_slice(b, output, device)?)?;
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
    /// The network of the flat parameters of `net` (the layout of [`crate::mlp::Mlp`]).
    fn from_mlp(net: &crate::mlp::Mlp, device: &Device) -> Result<Self> {
        let shape = net.shape();
        let layer = |l: usize| {
            let (i, o) = shape.layers()[l];
            let (w, b) = net.layer(l);
            Layer::from_params(i, o, w, b, device)
        };
        Ok(Self { layers: [layer(0)?, layer(1)?, layer(2)?] })
    }

    /// The flat parameters in the layout of [`crate::mlp::Mlp`].
    fn to_mlp(&self, shape: MlpShape) -> Result<crate::mlp::Mlp> {
        let mut params = Vec::with_capacity(shape.len());
        for v in self.vars() {
            params.extend(v.as_tensor().flatten_all()?.to_vec1::<f32>()?);
        }
        crate::mlp::Mlp::from_params(shape, params)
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

/// Adam (weight decay 0) over candle variables with moments as tensors, the arithmetic of candle's
/// `AdamW` and of [`Adam`], so that its state can be checkpointed.
struct TensorAdam {
    vars: Vec<Var>,
    m: Vec<Tensor>,
    v: Vec<Tensor>,
    t: u64,
    lr: f64,
}

impl TensorAdam {
    /// An optimiser continuing from the flat moments of `state` (the layout of the variables, in order).
    fn from_state(vars: Vec<Var>, state: &Adam, lr: f64) -> Result<Self> {
        let mut at = 0;
        let (mut m, mut v) = (Vec::with_capacity(vars.len()), Vec::with_capacity(vars.len()));
        for var in &vars {
            let n = var.as_tensor().elem_count();
            let shape = var.as_tensor().shape().clone();
            if at + n > state.m.len() || state.m.len() != state.v.len() {
                return Err(Error::Checkpoint { message: "optimiser moments do not fit the networks".into() });
            }
            m.push(Tensor::from_slice(&state.m[at..at + n], shape.clone(), var.as_tensor().device())?);
            v.push(Tensor::from_slice(&state.v[at..at + n], shape, var.as_tensor().device())?);
            at += n;
        }
        if at != state.m.len() {
            return Err(Error::Checkpoint { message: "optimiser moments do not fit the networks".into() });
        }
        Ok(Self { vars, m, v, t: state.t, lr })
    }

    /// The moments of the variables `range` (in order), flat, with the step count.
    fn state(&self, range: std::ops::Range<usize>) -> Result<Adam> {
        let (mut m, mut v) = (Vec::new(), Vec::new());
        for k in range {
            m.extend(self.m[k].flatten_all()?.to_vec1::<f32>()?);
            v.extend(self.v[k].flatten_all()?.to_vec1::<f32>()?);
        }
        Ok(Adam { t: self.t, m, v })
    }

    fn backward_step(&mut self, loss: &Tensor) -> Result<()> {
        let grads = loss.backward()?;
        self.step(&grads)
    }

    fn step(&mut self, grads: &GradStore) -> Result<()> {
        let (b1, b2, eps) = (0.9f64, 0.999f64, 1e-8f64);
        self.t += 1;
        let t = i32::try_from(self.t).unwrap_or(i32::MAX);
        let (scale_m, scale_v) = (1.0 / (1.0 - b1.powi(t)), 1.0 / (1.0 - b2.powi(t)));
        for ((var, m), v) in self.vars.iter().zip(&mut self.m).zip(&mut self.v) {
            let Some(g) = grads.get(var) else { continue };
            *m = ((&*m * b1)? + (g * (1.0 - b1))?)?;
            *v = ((&*v * b2)? + (g.sqr()? * (1.0 - b2))?)?;
            let step = ((&*m * scale_m)? / ((&*v * scale_v)?.sqrt()? + eps)?)?;
            var.set(&(var.as_tensor() - (step * self.lr)?)?)?;
        }
        Ok(())
    }
}

/// The candle SAC learner.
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
    actor_opt: TensorAdam,
    critic_opt: TensorAdam,
    alpha_opt: TensorAdam,
    rng: TrainRng,
    batch: Batch,
    updates: u64,
    guide_term: Option<GuideTerm>,
    guide_x: Vec<f32>,
    guide_y: Vec<f32>,
}

impl CandleSac {
    /// The candle twin of [`crate::Sac::new`]: the same initial weights from the same `seed`.
    ///
    /// # Errors
    /// As [`crate::Sac::new`].
    pub fn new(obs_dim: usize, act_dim: usize, config: SacConfig, seed: u64) -> Result<Self> {
        let state = SacState::initial(obs_dim, act_dim, &config, seed);
        Self::from_state(obs_dim, act_dim, config, state)
    }

    /// The candle twin of [`crate::Sac::from_state`] (checkpoints; the same layout).
    ///
    /// # Errors
    /// As [`crate::Sac::from_state`].
    pub fn from_state(obs_dim: usize, act_dim: usize, config: SacConfig, state: SacState) -> Result<Self> {
        config.validate()?;
        state.check(obs_dim, act_dim, config.hidden)?;
        let device = Device::Cpu;
        let actor = Mlp::from_mlp(&state.actor, &device)?;
        let q1 = Mlp::from_mlp(&state.critics[0], &device)?;
        let q2 = Mlp::from_mlp(&state.critics[1], &device)?;
        let q1_target = Mlp::from_mlp(&state.targets[0], &device)?;
        let q2_target = Mlp::from_mlp(&state.targets[1], &device)?;
        let log_alpha = Var::from_tensor(&Tensor::new(&[state.log_alpha], &device)?)?;
        let lr = config.learning_rate;
        let actor_opt = TensorAdam::from_state(actor.vars(), &state.adam[0], lr)?;
        let critics = Adam {
            t: state.adam[1].t,
            m: [state.adam[1].m.as_slice(), state.adam[2].m.as_slice()].concat(),
            v: [state.adam[1].v.as_slice(), state.adam[2].v.as_slice()].concat(),
        };
        let mut critic_vars = q1.vars();
        critic_vars.extend(q2.vars());
        let critic_opt = TensorAdam::from_state(critic_vars, &critics, lr)?;
        let alpha_opt = TensorAdam::from_state(vec![log_alpha.clone()], &state.adam[3], lr)?;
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
            rng: state.rng,
            batch: Batch::new(config.batch_size, obs_dim, act_dim),
            updates: state.updates,
            guide_term: None,
            guide_x: Vec::new(),
            guide_y: Vec::new(),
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
        self.update_with(buffer, None)
    }

    fn update_with(&mut self, buffer: &ReplayBuffer, guide: Option<&GuideBuffer>) -> Result<UpdateStats> {
        let b = self.config.batch_size;
        if buffer.len() < b {
            return Err(Error::InvalidConfig { message: format!("replay buffer holds {} < batch {b}", buffer.len()) });
        }
        buffer.sample(&mut self.rng, &mut self.batch);
        let (od, ad) = (self.obs_dim, self.act_dim);
        let device = self.device.clone();
        let dev = &device;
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
        let mut actor_loss = (log_prob.broadcast_mul(&alpha)? - q)?.mean_all()?;
        if let (Some(guide), Some(term)) = (guide.filter(|g| !g.is_empty()), self.guide_term) {
            // The guidance term: weight x mean |tanh(mean) - label|^2 over a minibatch of guided states.
            guide.sample(&mut self.rng, &mut self.guide_x, &mut self.guide_y);
            let x = Tensor::from_slice(&self.guide_x, (term.batch, od), dev)?;
            let y = Tensor::from_slice(&self.guide_y, (term.batch, ad), dev)?;
            let imitation = (self.actor_head(&x)?.0.tanh()? - y)?.sqr()?.mean_all()?;
            actor_loss = (actor_loss + imitation.affine(term.weight, 0.0)?)?;
        }
        // Only the actor's variables step; the critics' gradients from this loss are discarded.
        self.actor_opt.backward_step(&actor_loss)?;

        // Temperature, Eq. (18): J(alpha) = E[-alpha (log pi + H_bar)], on log alpha.
        let entropy_gap = log_prob.detach().affine(1.0, self.config.target_entropy)?;
        let alpha_loss = (entropy_gap.broadcast_mul(self.log_alpha.as_tensor())?.neg()?).mean_all()?;
        self.alpha_opt.backward_step(&alpha_loss)?;

        polyak(&self.q1_target, &self.q1, self.config.tau)?;
        polyak(&self.q2_target, &self.q2, self.config.tau)?;
        self.updates += 1;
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

impl Learner for CandleSac {
    fn name(&self) -> &'static str {
        "candle"
    }

    fn act(&mut self, obs: &[f32], deterministic: bool, out: &mut [f32]) -> Result<()> {
        CandleSac::act(self, obs, deterministic, out)
    }

    fn update(&mut self, replay: &ReplayBuffer, guide: Option<&GuideBuffer>) -> Result<UpdateStats> {
        if guide.is_some_and(|g| !g.is_empty()) && self.guide_term.is_none() {
            return Err(Error::InvalidConfig {
                message: "a guided update needs a guide term (guide.weight, guide.batch)".into(),
            });
        }
        self.update_with(replay, guide)
    }

    fn set_guide_term(&mut self, term: GuideTerm) {
        self.guide_x = vec![0.0; term.batch * self.obs_dim];
        self.guide_y = vec![0.0; term.batch * self.act_dim];
        self.guide_term = Some(term);
    }

    fn learning_rate(&self) -> f64 {
        self.actor_opt.lr
    }

    fn set_learning_rate(&mut self, learning_rate: f64) -> Result<()> {
        if !(learning_rate.is_finite() && learning_rate >= 0.0) {
            return Err(Error::InvalidConfig {
                message: format!("learning rate {learning_rate} must be finite and >= 0"),
            });
        }
        for opt in [&mut self.actor_opt, &mut self.critic_opt, &mut self.alpha_opt] {
            opt.lr = learning_rate;
        }
        Ok(())
    }

    fn alpha(&self) -> f32 {
        CandleSac::alpha(self).unwrap_or(f32::NAN)
    }

    fn actor(&self) -> Result<crate::mlp::Mlp> {
        self.actor.to_mlp(MlpShape { input: self.obs_dim, hidden: self.config.hidden, output: 2 * self.act_dim })
    }

    fn rng_mut(&mut self) -> &mut TrainRng {
        &mut self.rng
    }

    fn state(&self) -> Result<SacState> {
        let h = self.config.hidden;
        let q_shape = MlpShape { input: self.obs_dim + self.act_dim, hidden: h, output: 1 };
        let critic_vars = self.q1.vars().len();
        let both = self.critic_opt.vars.len();
        Ok(SacState {
            actor: Learner::actor(self)?,
            critics: [self.q1.to_mlp(q_shape)?, self.q2.to_mlp(q_shape)?],
            targets: [self.q1_target.to_mlp(q_shape)?, self.q2_target.to_mlp(q_shape)?],
            log_alpha: self.log_alpha.as_tensor().to_vec1::<f32>()?[0],
            adam: [
                self.actor_opt.state(0..self.actor_opt.vars.len())?,
                self.critic_opt.state(0..critic_vars)?,
                self.critic_opt.state(critic_vars..both)?,
                self.alpha_opt.state(0..1)?,
            ],
            rng: self.rng.clone(),
            updates: self.updates,
        })
    }
    fn imitate(&mut self, x: &[f32], labels: &[f32], learning_rate: f64) -> Result<f32> {
        let (od, ad) = (self.obs_dim, self.act_dim);
        let rows = crate::learner::imitation_rows(x, labels, (od, ad))?;
        let xs = Tensor::from_slice(x, (rows, od), &self.device)?;
        let ys = Tensor::from_slice(labels, (rows, ad), &self.device)?;
        let loss = (self.actor_head(&xs)?.0.tanh()? - ys)?.sqr()?.mean_all()?;
        let value = loss.to_scalar::<f32>()?;
        let lr = self.actor_opt.lr;
        self.actor_opt.lr = learning_rate;
        let stepped = self.actor_opt.backward_step(&loss);
        self.actor_opt.lr = lr;
        stepped?;
        Ok(value)
    }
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
