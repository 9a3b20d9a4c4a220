//! A vector of null-space environments stepped together on a fixed set of worker threads, with the
//! next-step autoreset of Gymnasium 1.x: the step after an episode ends ignores that environment's
//! action and returns the first observation of its next episode, reward 0 and both flags false.
//!
//! The environments are split into contiguous chunks, one per thread; the calling thread steps the
//! first chunk and each worker one other, between two barriers. The workers live as long as the
//! vector, so a step spawns nothing, and a step in which no episode starts allocates nothing (a reset
//! draws and builds an episode, which does).

use std::sync::{Arc, Barrier, Mutex, MutexGuard, RwLock};
use std::thread::JoinHandle;

use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use spacebot_dyn::math::Real;

use crate::env::{DistributionSource, EnvConfig, Environment, NullSpaceEnv};
use crate::error::{Error, Result};

/// What one call of [`VectorEnv::reset`] or [`VectorEnv::step`] gives, environment by environment
/// (observations row by row).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct VectorOutputs {
    /// `len x observation_len` observations.
    pub observations: Vec<Real>,
    /// Rewards (0 in a reset and an autoreset step).
    pub rewards: Vec<Real>,
    /// Ended by success or collision.
    pub terminated: Vec<bool>,
    /// Ended by the step budget.
    pub truncated: Vec<bool>,
    /// Ended in success.
    pub success: Vec<bool>,
    /// A collision in this step.
    pub collision: Vec<bool>,
    /// The smallest clearance at the end of the step, m.
    pub min_clearance: Vec<Real>,
    /// This step started a new episode (a reset, or the autoreset after an ended one).
    pub reset: Vec<bool>,
}

impl VectorOutputs {
    fn new(envs: usize, observation_len: usize) -> Self {
        Self {
            observations: vec![0.0; envs * observation_len],
            rewards: vec![0.0; envs],
            terminated: vec![false; envs],
            truncated: vec![false; envs],
            success: vec![false; envs],
            collision: vec![false; envs],
            min_clearance: vec![0.0; envs],
            reset: vec![false; envs],
        }
    }
}

/// One environment with its own episode RNG.
struct Slot {
    env: NullSpaceEnv<DistributionSource>,
    rng: StdRng,
    needs_reset: bool,
}

/// The environments of one thread and their outputs.
struct Chunk {
    first: usize,
    slots: Vec<Slot>,
    out: VectorOutputs,
    error: Option<(usize, Error)>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Job {
    Step,
    Reset(Option<u64>),
    Stop,
}

struct Shared {
    chunks: Vec<Mutex<Chunk>>,
    actions: RwLock<Vec<Real>>,
    job: Mutex<Job>,
    start: Barrier,
    done: Barrier,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // A worker that panicked poisons its chunk; its data is still whole (every write is a plain store).
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

impl Chunk {
    fn run(&mut self, job: Job, actions: &[Real], observation_len: usize, action_len: usize) {
        self.error = None;
        let out = &mut self.out;
        for (k, slot) in self.slots.iter_mut().enumerate() {
            let i = self.first + k;
            let obs = &mut out.observations[k * observation_len..(k + 1) * observation_len];
            let stepped = match job {
                Job::Reset(seed) => {
                    if let Some(seed) = seed {
                        slot.rng = StdRng::seed_from_u64(seed.wrapping_add(i as u64));
                    }
                    Self::start(slot, obs).map(|()| None)
                }
                Job::Step if slot.needs_reset => Self::start(slot, obs).map(|()| None),
                Job::Step => slot.env.step(&actions[i * action_len..(i + 1) * action_len], obs).map(Some),
                Job::Stop => continue,
            };
            match stepped {
                Ok(Some(t)) => {
                    slot.needs_reset = t.terminated || t.truncated;
                    out.rewards[k] = t.reward;
                    out.terminated[k] = t.terminated;
                    out.truncated[k] = t.truncated;
                    out.success[k] = t.info.success;
                    out.collision[k] = t.info.collision;
                    out.min_clearance[k] = t.info.min_clearance;
                    out.reset[k] = false;
                }
                Ok(None) => {
                    out.rewards[k] = 0.0;
                    out.terminated[k] = false;
                    out.truncated[k] = false;
                    out.success[k] = false;
                    out.collision[k] = false;
                    out.min_clearance[k] = slot.env.simulator().clearances().min_clearance();
                    out.reset[k] = true;
                }
                Err(e) => {
                    if self.error.is_none() {
                        self.error = Some((i, e));
                    }
                }
            }
        }
    }

    fn start(slot: &mut Slot, obs: &mut [Real]) -> Result<()> {
        let seed = slot.rng.random::<u64>();
        slot.env.reset(seed, obs)?;
        slot.needs_reset = false;
        Ok(())
    }
}

/// `len` null-space environments of one configuration and episode distribution, stepped on `threads`
/// threads with Gymnasium's next-step autoreset. Environment `i` of a reset with seed `s` draws its
/// episodes from the RNG of seed `s + i`, so the outcomes do not depend on the thread count.
pub struct VectorEnv {
    shared: Arc<Shared>,
    workers: Vec<JoinHandle<()>>,
    outputs: VectorOutputs,
    len: usize,
    observation_len: usize,
    action_len: usize,
    reset_once: bool,
}

impl VectorEnv {
    /// `len` environments of `config` drawing from `source`, stepped on `threads` threads (at most
    /// `len`; 1 steps them all on the calling thread).
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] for `len` or `threads` of 0, and the environment's errors.
    pub fn new(config: &EnvConfig, source: DistributionSource, len: usize, threads: usize) -> Result<Self> {
        if len == 0 || threads == 0 {
            return Err(Error::InvalidConfig {
                message: format!(
                    "a vector environment needs at least one environment and one thread (got {len} and {threads})"
                ),
            });
        }
        let threads = threads.min(len);
        let mut slots = (0..len)
            .map(|i| {
                Ok(Slot {
                    env: NullSpaceEnv::new(config.clone(), source)?,
                    rng: StdRng::seed_from_u64(i as u64),
                    needs_reset: true,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let observation_len = slots[0].env.observation_len();
        let action_len = slots[0].env.action_len();
        let mut chunks = Vec::with_capacity(threads);
        for t in (0..threads).rev() {
            let first = t * len / threads;
            let taken: Vec<Slot> = slots.drain(first..).collect();
            let n = taken.len();
            chunks.push(Chunk { first, slots: taken, out: VectorOutputs::new(n, observation_len), error: None });
        }
        chunks.reverse();
        let shared = Arc::new(Shared {
            chunks: chunks.into_iter().map(Mutex::new).collect(),
            actions: RwLock::new(vec![0.0; len * action_len]),
            job: Mutex::new(Job::Step),
            start: Barrier::new(threads),
            done: Barrier::new(threads),
        });
        let workers = (1..threads)
            .map(|t| {
                let shared = Arc::clone(&shared);
                std::thread::Builder::new()
                    .name(format!("spacebot-vector-{t}"))
                    .spawn(move || worker(&shared, t, observation_len, action_len))
                    .map_err(|e| Error::InvalidConfig { message: format!("cannot start a worker thread: {e}") })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Self {
            shared,
            workers,
            outputs: VectorOutputs::new(len, observation_len),
            len,
            observation_len,
            action_len,
            reset_once: false,
        })
    }

    /// The number of environments.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the vector is empty (never: [`VectorEnv::new`] refuses it).
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The threads that step it.
    pub fn threads(&self) -> usize {
        self.workers.len() + 1
    }

    /// The length of one environment's observation.
    pub fn observation_len(&self) -> usize {
        self.observation_len
    }

    /// The length of one environment's action.
    pub fn action_len(&self) -> usize {
        self.action_len
    }

    /// Starts a new episode in every environment; with `seed`, environment `i` first reseeds its RNG
    /// with `seed + i`.
    ///
    /// # Errors
    /// The first environment's error (by index), with the index.
    pub fn reset(&mut self, seed: Option<u64>) -> Result<&VectorOutputs> {
        self.run(Job::Reset(seed))?;
        self.reset_once = true;
        Ok(&self.outputs)
    }

    /// Steps every environment with its row of `actions` (`len x action_len`); an environment whose
    /// episode ended in the last step starts its next one instead (next-step autoreset).
    ///
    /// # Errors
    /// [`Error::EpisodeOver`] before the first reset, [`Error::DimensionMismatch`] and
    /// [`Error::NonFinite`] for bad actions (checked before anything moves), and the first
    /// environment's numerical error (by index), after which the vector must be reset.
    pub fn step(&mut self, actions: &[Real]) -> Result<&VectorOutputs> {
        if !self.reset_once {
            return Err(Error::EpisodeOver);
        }
        let expected = self.len * self.action_len;
        if actions.len() != expected {
            return Err(Error::DimensionMismatch { what: "actions", expected, got: actions.len() });
        }
        if let Some(index) = actions.iter().position(|a| !a.is_finite()) {
            return Err(Error::NonFinite { what: "actions", index });
        }
        self.shared.actions.write().unwrap_or_else(std::sync::PoisonError::into_inner).copy_from_slice(actions);
        self.run(Job::Step)?;
        Ok(&self.outputs)
    }

    /// The outputs of the last reset or step.
    pub fn outputs(&self) -> &VectorOutputs {
        &self.outputs
    }

    fn run(&mut self, job: Job) -> Result<()> {
        *lock(&self.shared.job) = job;
        let threads = self.threads();
        if threads > 1 {
            self.shared.start.wait();
        }
        {
            let actions = self.shared.actions.read().unwrap_or_else(std::sync::PoisonError::into_inner);
            lock(&self.shared.chunks[0]).run(job, &actions, self.observation_len, self.action_len);
        }
        if threads > 1 {
            self.shared.done.wait();
        }
        let mut first_error = None;
        for chunk in &self.shared.chunks {
            let mut chunk = lock(chunk);
            let (first, n) = (chunk.first, chunk.slots.len());
            let o = &mut self.outputs;
            let w = self.observation_len;
            o.observations[first * w..(first + n) * w].copy_from_slice(&chunk.out.observations);
            o.rewards[first..first + n].copy_from_slice(&chunk.out.rewards);
            o.terminated[first..first + n].copy_from_slice(&chunk.out.terminated);
            o.truncated[first..first + n].copy_from_slice(&chunk.out.truncated);
            o.success[first..first + n].copy_from_slice(&chunk.out.success);
            o.collision[first..first + n].copy_from_slice(&chunk.out.collision);
            o.min_clearance[first..first + n].copy_from_slice(&chunk.out.min_clearance);
            o.reset[first..first + n].copy_from_slice(&chunk.out.reset);
            if first_error.is_none() {
                first_error = chunk.error.take();
            }
        }
        match first_error {
            Some((index, e)) => {
                self.reset_once = false;
                Err(Error::Vector { index, source: Box::new(e) })
            }
            None => Ok(()),
        }
    }
}

fn worker(shared: &Shared, t: usize, observation_len: usize, action_len: usize) {
    loop {
        shared.start.wait();
        let job = *lock(&shared.job);
        if job == Job::Stop {
            return;
        }
        {
            let actions = shared.actions.read().unwrap_or_else(std::sync::PoisonError::into_inner);
            lock(&shared.chunks[t]).run(job, &actions, observation_len, action_len);
        }
        shared.done.wait();
    }
}

impl Drop for VectorEnv {
    fn drop(&mut self) {
        if self.workers.is_empty() {
            return;
        }
        *lock(&self.shared.job) = Job::Stop;
        self.shared.start.wait();
        for w in self.workers.drain(..) {
            // A worker that panicked has nothing left to release.
            let _ = w.join();
        }
    }
}
