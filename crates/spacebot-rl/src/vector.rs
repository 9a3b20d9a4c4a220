//! A vector of null-space environments stepped together on a fixed set of worker threads, with the
//! next-step autoreset of Gymnasium 1.x: the step after an episode ends ignores that environment's
//! action and returns the first observation of its next episode, reward 0 and both flags false.
//!
//! Each thread (the calling one and the workers) has a home range of environments; it steps those one
//! after another, then takes any left in the others' ranges, so that an environment stays in its
//! home core's cache and a thread that falls behind is helped. The workers live as long as the vector, so a step spawns
//! nothing, and a step in which no episode starts allocates nothing (a reset draws and builds an
//! episode, which does). A step is a few tens of microseconds, the time a sleeping thread takes to
//! wake on this kind of machine, so the workers spin for the next step a while (`SPIN`) before they
//! sleep on a condition variable, and the caller spins for the workers to finish.

use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard, RwLock};
use std::thread::JoinHandle;

use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use spacebot_dyn::math::Real;

use spacebot_planner::kind::Planar;

use crate::env::{DistributionSource, EnvConfig, EnvKind, Environment, EpisodeSource, NullSpaceEnv};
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

/// One environment with its own episode RNG and the outputs of its last step.
struct Slot<K: EnvKind>
where
    DistributionSource: EpisodeSource<K>,
{
    index: usize,
    env: NullSpaceEnv<DistributionSource, K>,
    rng: StdRng,
    needs_reset: bool,
    observation: Vec<Real>,
    transition: Option<crate::env::Transition>,
    min_clearance: Real,
    error: Option<Error>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Job {
    Step,
    Reset(Option<u64>),
    Stop,
}

struct Shared<K: EnvKind>
where
    DistributionSource: EpisodeSource<K>,
{
    slots: Vec<Mutex<Slot<K>>>,
    actions: RwLock<Vec<Real>>,
    job: Mutex<Job>,
    /// Per thread, its home range of environments `[first, end)` and the next one to take: a thread
    /// takes its own one after another, then those left in the others' ranges.
    ranges: Vec<(usize, usize)>,
    cursors: Vec<AtomicUsize>,
    /// Raised once per job: a worker that sees it change runs the job.
    generation: AtomicU64,
    /// Workers done with the current job.
    finished: AtomicUsize,
    sleep: Mutex<()>,
    wake: Condvar,
}

/// Spin-loop iterations a waiting thread tries before it sleeps (or yields): about a millisecond.
const SPIN: usize = 50_000;

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // A worker that panicked poisons its environment; its data is still whole (every write is a plain
    // store).
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

impl<K: EnvKind> Slot<K>
where
    DistributionSource: EpisodeSource<K>,
{
    fn run(&mut self, job: Job, actions: &[Real], action_len: usize) {
        let i = self.index;
        let result = match job {
            Job::Reset(seed) => {
                if let Some(seed) = seed {
                    self.rng = StdRng::seed_from_u64(seed.wrapping_add(i as u64));
                }
                self.start()
            }
            Job::Step if self.needs_reset => self.start(),
            Job::Step => match self.env.step(&actions[i * action_len..(i + 1) * action_len], &mut self.observation) {
                Ok(t) => {
                    self.needs_reset = t.terminated || t.truncated;
                    self.transition = Some(t);
                    self.min_clearance = t.info.min_clearance;
                    Ok(())
                }
                Err(e) => Err(e),
            },
            Job::Stop => Ok(()),
        };
        self.error = result.err();
    }

    fn start(&mut self) -> Result<()> {
        let seed = self.rng.random::<u64>();
        self.env.reset(seed, &mut self.observation)?;
        self.needs_reset = false;
        self.transition = None;
        self.min_clearance = K::min_clearance(self.env.simulator().clearances());
        Ok(())
    }
}

/// Runs the current job for thread `t`: the environments of its home range one after another, then
/// any left in the other threads' ranges (an environment stays on its home thread, and its data in
/// that core's cache, unless its thread falls behind).
fn take_and_run<K: EnvKind>(shared: &Shared<K>, job: Job, action_len: usize, t: usize)
where
    DistributionSource: EpisodeSource<K>,
{
    let actions = shared.actions.read().unwrap_or_else(std::sync::PoisonError::into_inner);
    let threads = shared.ranges.len();
    for c in (t..threads).chain(0..t) {
        let (first, end) = shared.ranges[c];
        loop {
            let i = first + shared.cursors[c].fetch_add(1, Ordering::AcqRel);
            if i >= end {
                break;
            }
            lock(&shared.slots[i]).run(job, &actions, action_len);
        }
    }
}

/// Most environments in one [`VectorEnv`]: each keeps its own simulator and buffers, so that a count far
/// beyond any machine's cores is refused at once instead of growing towards the memory limit.
pub const MAX_ENVS: usize = 65_536;

/// `len` null-space environments of one configuration and episode distribution, stepped on `threads`
/// threads with Gymnasium's next-step autoreset. Environment `i` of a reset with seed `s` draws its
/// episodes from the RNG of seed `s + i`, so the outcomes do not depend on the thread count.
pub struct VectorEnv<K: EnvKind = Planar>
where
    DistributionSource: EpisodeSource<K>,
{
    shared: Arc<Shared<K>>,
    workers: Vec<JoinHandle<()>>,
    outputs: VectorOutputs,
    len: usize,
    observation_len: usize,
    action_len: usize,
    reset_once: bool,
}

impl<K: EnvKind> VectorEnv<K>
where
    DistributionSource: EpisodeSource<K>,
{
    /// `len` environments of `config` drawing from `source`, stepped on `threads` threads (at most
    /// `len`; 1 steps them all on the calling thread). A spatial robot's (`K = Spatial`) draws the
    /// spatial distributions.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] for `len` or `threads` of 0, and the environment's errors.
    pub fn new(config: &EnvConfig<K>, source: DistributionSource, len: usize, threads: usize) -> Result<Self> {
        if len > MAX_ENVS {
            return Err(Error::InvalidConfig {
                message: format!(
                    "a vector environment holds at most {MAX_ENVS} environments (got {len}); each keeps its own \
                     simulator, about 2 kB"
                ),
            });
        }
        if len == 0 || threads == 0 {
            return Err(Error::InvalidConfig {
                message: format!(
                    "a vector environment needs at least one environment and one thread (got {len} and {threads})"
                ),
            });
        }
        let threads = threads.min(len);
        let slots = (0..len)
            .map(|i| {
                let env = NullSpaceEnv::new(config.clone(), source)?;
                Ok(Slot {
                    index: i,
                    observation: vec![0.0; env.observation_len()],
                    env,
                    rng: StdRng::seed_from_u64(i as u64),
                    needs_reset: true,
                    transition: None,
                    min_clearance: 0.0,
                    error: None,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let observation_len = slots[0].env.observation_len();
        let action_len = slots[0].env.action_len();
        let shared = Arc::new(Shared {
            slots: slots.into_iter().map(Mutex::new).collect(),
            actions: RwLock::new(vec![0.0; len * action_len]),
            job: Mutex::new(Job::Step),
            ranges: (0..threads).map(|t| (t * len / threads, (t + 1) * len / threads)).collect(),
            cursors: (0..threads).map(|_| AtomicUsize::new(0)).collect(),
            generation: AtomicU64::new(0),
            finished: AtomicUsize::new(0),
            sleep: Mutex::new(()),
            wake: Condvar::new(),
        });
        let workers = (1..threads)
            .map(|t| {
                let shared = Arc::clone(&shared);
                std::thread::Builder::new()
                    .name(format!("spacebot-vector-{t}"))
                    .spawn(move || worker(&shared, action_len, t))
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
        for cursor in &self.shared.cursors {
            cursor.store(0, Ordering::Release);
        }
        let workers = self.workers.len();
        if workers > 0 {
            self.shared.finished.store(0, Ordering::Release);
            release(&self.shared);
        }
        take_and_run(&self.shared, job, self.action_len, 0);
        let mut spins = 0;
        while self.shared.finished.load(Ordering::Acquire) < workers {
            if spins < SPIN {
                spins += 1;
                std::hint::spin_loop();
            } else {
                std::thread::yield_now();
            }
        }
        let mut first_error = None;
        let (o, w) = (&mut self.outputs, self.observation_len);
        for (i, slot) in self.shared.slots.iter().enumerate() {
            let mut slot = lock(slot);
            o.observations[i * w..(i + 1) * w].copy_from_slice(&slot.observation);
            let t = slot.transition;
            o.rewards[i] = t.map_or(0.0, |t| t.reward);
            o.terminated[i] = t.is_some_and(|t| t.terminated);
            o.truncated[i] = t.is_some_and(|t| t.truncated);
            o.success[i] = t.is_some_and(|t| t.info.success);
            o.collision[i] = t.is_some_and(|t| t.info.collision);
            o.min_clearance[i] = slot.min_clearance;
            o.reset[i] = t.is_none();
            if first_error.is_none()
                && let Some(e) = slot.error.take()
            {
                first_error = Some((i, e));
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

/// Starts the job set in `shared.job` on every worker.
fn release<K: EnvKind>(shared: &Shared<K>)
where
    DistributionSource: EpisodeSource<K>,
{
    shared.generation.fetch_add(1, Ordering::AcqRel);
    // Under the lock, so that a worker between its last look and its sleep cannot miss the change.
    let _guard = lock(&shared.sleep);
    shared.wake.notify_all();
}

fn worker<K: EnvKind>(shared: &Shared<K>, action_len: usize, t: usize)
where
    DistributionSource: EpisodeSource<K>,
{
    let mut seen = 0;
    loop {
        let mut spins = 0;
        loop {
            let now = shared.generation.load(Ordering::Acquire);
            if now != seen {
                seen = now;
                break;
            }
            if spins < SPIN {
                spins += 1;
                std::hint::spin_loop();
                continue;
            }
            let guard = lock(&shared.sleep);
            if shared.generation.load(Ordering::Acquire) == seen {
                // A spurious wake-up only loops back to the look above.
                drop(shared.wake.wait(guard).unwrap_or_else(std::sync::PoisonError::into_inner));
            }
        }
        let job = *lock(&shared.job);
        if job == Job::Stop {
            return;
        }
        take_and_run(shared, job, action_len, t);
        shared.finished.fetch_add(1, Ordering::AcqRel);
    }
}

impl<K: EnvKind> Drop for VectorEnv<K>
where
    DistributionSource: EpisodeSource<K>,
{
    fn drop(&mut self) {
        if self.workers.is_empty() {
            return;
        }
        *lock(&self.shared.job) = Job::Stop;
        release(&self.shared);
        for w in self.workers.drain(..) {
            // A worker that panicked has nothing left to release.
            let _ = w.join();
        }
    }
}
