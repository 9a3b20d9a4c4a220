//! The data a learner trains on: the replay buffer of transitions, the n-step writer that fills it,
//! the ring of guided states, and the minibatch. Everything is preallocated; nothing here allocates
//! after construction.

use rand::RngExt;

use crate::error::{Error, Result};
use crate::rng::TrainRng;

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
    /// The stored transitions, one row per slot of the ring.
    data: Batch,
}

impl ReplayBuffer {
    /// A buffer for `capacity` transitions.
    pub fn new(obs_dim: usize, act_dim: usize, capacity: usize) -> Self {
        Self { obs_dim, act_dim, ring: Ring::new(capacity), data: Batch::new(capacity, obs_dim, act_dim) }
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
        let (i, d) = (self.ring.advance(), &mut self.data);
        d.obs[i * self.obs_dim..(i + 1) * self.obs_dim].copy_from_slice(obs);
        d.next_obs[i * self.obs_dim..(i + 1) * self.obs_dim].copy_from_slice(next_obs);
        d.act[i * self.act_dim..(i + 1) * self.act_dim].copy_from_slice(act);
        d.reward[i] = reward;
        d.terminated[i] = f32::from(u8::from(terminated));
        Ok(())
    }

    /// Draws a minibatch (indices uniform with replacement, `batch.len()` of them, from `rng`).
    pub fn sample(&self, rng: &mut TrainRng, batch: &mut Batch) {
        let (od, ad, d) = (self.obs_dim, self.act_dim, &self.data);
        for row in 0..batch.size {
            let k = rng.random_range(0..self.ring.len);
            batch.obs[row * od..(row + 1) * od].copy_from_slice(&d.obs[k * od..(k + 1) * od]);
            batch.act[row * ad..(row + 1) * ad].copy_from_slice(&d.act[k * ad..(k + 1) * ad]);
            batch.reward[row] = d.reward[k];
            batch.next_obs[row * od..(row + 1) * od].copy_from_slice(&d.next_obs[k * od..(k + 1) * od]);
            batch.terminated[row] = d.terminated[k];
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
        let d = &self.data;
        [&d.obs, &d.act, &d.reward, &d.next_obs, &d.terminated]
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
        Ok(Self { obs_dim, act_dim, ring, data: Batch { size: capacity, obs, act, reward, next_obs, terminated } })
    }
}

/// A preallocated ring of guided states: scaled observations with the action the oracle asks for there
/// (beyond the paper; [`crate::GuideConfig`]). A guided update ([`crate::Learner::update`]) regresses the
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
    /// Observation and action widths.
    pub fn dims(&self) -> (usize, usize) {
        (self.obs_dim, self.act_dim)
    }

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
    pub(crate) fn sample(&self, rng: &mut TrainRng, x: &mut [f32], y: &mut [f32]) {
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

/// The n-step writer beside the replay buffer: holds the steps of the current episode not yet stored
/// and stores the n-step transitions of [`crate::SacConfig::n_step`] they complete, without allocating
/// (a ring of `n_step` steps).
#[derive(Debug, Clone)]
pub struct NStepWriter {
    n: usize,
    gamma: f64,
    obs_dim: usize,
    act_dim: usize,
    obs: Vec<f32>,
    act: Vec<f32>,
    rewards: Vec<f64>,
    /// Held steps, the oldest at `head`.
    count: usize,
    head: usize,
}

impl NStepWriter {
    /// A writer of `n`-step transitions discounted by `gamma`, for the given widths.
    pub fn new(n: usize, gamma: f64, obs_dim: usize, act_dim: usize) -> Self {
        Self {
            n,
            gamma,
            obs_dim,
            act_dim,
            obs: vec![0.0; n * obs_dim],
            act: vec![0.0; n * act_dim],
            rewards: vec![0.0; n],
            count: 0,
            head: 0,
        }
    }

    /// Takes one step `(obs, act, reward) -> next_obs` and stores what it completes: on termination
    /// every held step with its sum to the end (no bootstrapping); otherwise the oldest once `n` are
    /// held; on truncation the rest is dropped. With `n = 1` every step is stored as it is.
    ///
    /// # Errors
    /// The buffer's errors.
    pub fn store(
        &mut self,
        (obs, act, reward): (&[f32], &[f32], f64),
        next_obs: &[f32],
        (terminated, truncated): (bool, bool),
        buffer: &mut ReplayBuffer,
    ) -> Result<()> {
        let (od, ad) = (self.obs_dim, self.act_dim);
        let slot = (self.head + self.count) % self.n;
        self.obs[slot * od..(slot + 1) * od].copy_from_slice(obs);
        self.act[slot * ad..(slot + 1) * ad].copy_from_slice(act);
        self.rewards[slot] = reward;
        self.count += 1;
        if terminated {
            while self.count > 0 {
                self.emit(next_obs, true, buffer)?;
            }
            return Ok(());
        }
        if self.count == self.n {
            self.emit(next_obs, false, buffer)?;
        }
        if truncated {
            self.clear();
        }
        Ok(())
    }

    /// Forgets every held step (the start of an episode).
    pub fn clear(&mut self) {
        (self.count, self.head) = (0, 0);
    }

    /// Stores the oldest held step with the discounted sum of the held rewards.
    fn emit(&mut self, next_obs: &[f32], terminated: bool, buffer: &mut ReplayBuffer) -> Result<()> {
        let (od, ad, h) = (self.obs_dim, self.act_dim, self.head);
        let (mut sum, mut discount) = (self.rewards[h], self.gamma);
        for k in 1..self.count {
            sum += discount * self.rewards[(h + k) % self.n];
            discount *= self.gamma;
        }
        buffer.push(
            &self.obs[h * od..(h + 1) * od],
            &self.act[h * ad..(h + 1) * ad],
            sum as f32,
            next_obs,
            terminated,
        )?;
        self.head = (h + 1) % self.n;
        self.count -= 1;
        Ok(())
    }
}
