//! # spacebot-bench
//!
//! The reference points every learned null-space policy is judged by, and the experiment runners:
//!
//! * [`Gpm`]: the gradient projection method with analytic (point-Jacobian) and finite-difference
//!   gradients;
//! * [`Oracle`]: the exact feasibility ceiling for one redundant degree of freedom (SPEC section 9);
//! * [`episodes`] (re-exported from spacebot-planner): the seeded `free` and `near-start` test-episode
//!   distributions and `episodes.json` (SPEC section 8);
//! * [`evaluate()`]: a policy over a set of episodes, next to the oracle; [`evaluate_parallel`] and
//!   [`feasibility`] run independent episodes on one thread per core ([`parallel`]).

pub mod ceiling;
pub mod error;
pub mod evaluate;
pub mod experiments;
pub mod gpm;
pub mod oracle;
pub mod parallel;

pub use ceiling::{OracleCeiling, OracleRelabel};
pub use error::{Error, Result};
pub use evaluate::{
    EpisodeOutcome, Evaluation, evaluate, evaluate_known, evaluate_parallel, feasibility, feasibility_threads,
};
pub use gpm::{Gpm, GpmConfig, GradientMethod};
pub use oracle::{Feasibility, Oracle, OracleConfig, ToClear, WayEnd};
pub use parallel::default_threads;
/// The test-episode distributions live in spacebot-planner, so that the learning strategies can use the
/// obstacle rule too; they are re-exported here, where the experiments use them.
pub use spacebot_planner::episodes::{self, Distribution, Episode, EpisodeSet, Rejections, generate, place_obstacles};
