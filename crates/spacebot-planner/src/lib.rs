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

pub mod episodes;
pub mod error;
pub mod interface;
pub mod lspb;
pub mod policy;
pub mod scenario;
pub mod simulator;

pub use error::{Error, Result};
pub use interface::{ActionKind, Interface, StateKind, StateWriter, observation_scale, scale_into};
pub use lspb::{EndEffectorTask, LineTrajectory, LspbProfile, ObstacleMotion};
pub use policy::{NullSpacePolicy, Observation, ZeroPolicy};
pub use scenario::{
    InitialSpec, ObstacleSpec, PAPER_DYNAMIC_BLEND_FRACTION, PAPER_DYNAMIC_DURATION, Scenario, ScenarioFile, TaskSpec,
};
pub use simulator::{CollisionEvent, Outcome, Period, Simulator, Termination, Trace, median};
