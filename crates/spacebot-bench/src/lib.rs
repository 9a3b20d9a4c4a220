//! # spacebot-bench
//!
//! The reference points every learned null-space policy is judged by, and the experiment runners:
//!
//! * [`Gpm`]: the gradient projection method with analytic (point-Jacobian) and finite-difference
//!   gradients;
//! * [`baselines`]: the strong classical baselines (`gpm-steepest`, `sweep`, `oracle-planner`), and
//!   [`Shield`], the one-step look-ahead that wraps any policy; every policy by name in [`policies`];
//! * [`Oracle`]: the exact feasibility ceiling for one redundant degree of freedom (SPEC section 9);
//! * [`episodes`] (re-exported from spacebot-planner): the seeded `free` and `near-start` test-episode
//!   distributions and `episodes.json` (SPEC section 8);
//! * [`evaluate()`]: a policy over a set of episodes, next to the oracle; [`evaluate_parallel`] and
//!   [`feasibility`] run independent episodes on one thread per core ([`parallel`]);
//! * [`benchmark()`]: every policy on the same episodes of the development or test family, with
//!   Wilson intervals, paired McNemar tests and intervals over training runs ([`stats`]).

pub mod baselines;
/// The relaxed regime's safety filters, which live in the planner so that the RL environment can run
/// a learned command inside them (issue 37).
pub use spacebot_planner::cbf;
pub mod benchmark;
pub mod ceiling;
pub mod clairvoyant;
pub mod error;
pub mod evaluate;
pub mod experiments;
pub mod gpm;
pub mod mpc;
pub mod oracle;
pub mod parallel;
pub mod perturb;
pub mod policies;
pub mod shield;
pub mod stats;
pub mod training;

pub use baselines::{GpmSteepest, OraclePlanner, Potential, Reversal, Sweep, SweepConfig};
pub use benchmark::{BenchmarkConfig, BenchmarkReport, Family, benchmark};
pub use ceiling::{OracleCeiling, OracleRelabel};
pub use clairvoyant::{Clairvoyant, ClairvoyantConfig, Plan};
pub use error::{Error, Result};
pub use evaluate::{
    EpisodeOutcome, Evaluation, evaluate, evaluate_known, evaluate_parallel, evaluate_parallel_in, feasibility,
    feasibility_threads,
};
pub use gpm::{Gpm, GpmConfig, GradientMethod};
pub use mpc::{Mpc, MpcConfig, MpcStage};
pub use oracle::{Feasibility, Oracle, OracleConfig, ToClear, WayEnd};
pub use parallel::default_threads;
pub use shield::Shield;
/// The test-episode distributions live in spacebot-planner, so that the learning strategies can use the
/// obstacle rule too; they are re-exported here, where the experiments use them.
pub use spacebot_planner::episodes::{
    self, Distribution, Episode, EpisodeSet, Rejections, generate, generate_for, place_obstacles,
};
pub use training::{Driven, drive};
