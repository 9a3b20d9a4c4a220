//! # spacebot-planner
//!
//! The paper's motion-planning framework (section 2.2, Figure 2) without the learning: an end-effector
//! trajectory generator (LSPB straight lines) and a null-space module (a [`NullSpacePolicy`]) combined by
//! Eq. (4) with the `K_e` drift correction, run in closed loop against static and moving obstacles by the
//! [`Simulator`], which records the CSV columns of SPEC section 10.
//!
//! ```
//! use spacebot_planner::{LspbProfile};
//! // A 10 s profile with 2 s blends cruises at 1 / (10 - 2) = 0.125 per second.
//! let p = LspbProfile::new(10.0, 2.0)?;
//! assert!((p.velocity(5.0) - 0.125).abs() < 1e-15);
//! // Half way, by symmetry, it is half way.
//! assert!((p.position(5.0) - 0.5).abs() < 1e-15);
//! # Ok::<(), spacebot_planner::Error>(())
//! ```

pub mod cbf;
pub mod episode;
pub mod episodes;
pub mod error;
pub mod interface;
pub mod kind;
pub mod lspb;
pub mod moving;
pub mod planar_rules;
pub mod policy;
pub mod relaxed;
pub mod scenario;
pub mod simulator;

pub use error::{Error, Result};

/// Most episodes in one generated set ([`episodes::generate`], `evaluate --episodes`).
pub const MAX_EPISODES: usize = 10_000_000;
/// Most obstacles in one episode or scenario: the obstacle rule keeps each within `d_s` of a link and
/// draws at most 1,000 candidates per configuration, so counts far above this are never placed.
pub const MAX_OBSTACLES: usize = 32;
/// Most control steps of one run (a scenario's `steps`, an episode's length): 10^7 periods of 0.1 s
/// is 11.6 days of simulated time.
pub const MAX_STEPS: usize = 10_000_000;
/// Longest scenario name (names go into output file names).
pub const MAX_NAME_LEN: usize = 64;

/// Checks that `name` can be part of a file name: 1 to [`MAX_NAME_LEN`] ASCII letters, digits, `-`,
/// `_` or `.`, not starting with `.` (no path separators, no `..`).
///
/// # Errors
/// [`Error::InvalidScenario`] naming the problem.
pub fn check_name(name: &str) -> Result<()> {
    let allowed = |c: char| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.');
    if name.is_empty() || name.len() > MAX_NAME_LEN || name.starts_with('.') || !name.chars().all(allowed) {
        return Err(Error::InvalidScenario {
            message: format!(
                "name {name:?} must be 1 to {MAX_NAME_LEN} ASCII letters, digits, '-', '_' or '.', not starting with \
                 '.' (it becomes part of output file names)"
            ),
        });
    }
    Ok(())
}

/// Checks a count against its maximum.
///
/// # Errors
/// [`Error::InvalidScenario`] naming `what` and the maximum.
pub fn check_count(what: &str, value: usize, max: usize) -> Result<()> {
    if value > max {
        return Err(Error::InvalidScenario { message: format!("{what} = {value} is above the maximum {max}") });
    }
    Ok(())
}
pub use interface::{
    ActionKind, CLOSEST_APPROACH_HORIZON, DISCRETE_SPEEDS, Interface, RELAXED_DECISIONS, RELAXED_DIRECTIONS, StateKind,
    StateWriter, closest_approach, observation_scale, scale_into,
};
pub use kind::{Planar, RobotKind, Spatial};
pub use lspb::{EndEffectorTask, LineTrajectory, LspbProfile, ObstacleMotion};
pub use policy::{NullSpacePolicy, Observation, StepModel, ZeroPolicy};
pub use relaxed::FilterCounts;
pub use scenario::{
    InitialSpec, ObstacleSpec, PAPER_DYNAMIC_BLEND_FRACTION, PAPER_DYNAMIC_DURATION, Scenario, ScenarioFile, TaskSpec,
};
pub use simulator::{
    CollisionEvent, Outcome, Period, RelaxedTrack, Simulator, Snapshot, Termination, Trace, median, percentile_sorted,
};
