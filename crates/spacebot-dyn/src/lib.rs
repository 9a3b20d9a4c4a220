#![doc = include_str!("../README.md")]

pub mod description;
pub mod dynamics;
pub mod error;
pub mod files;
pub mod jacobian;
pub mod math;
pub mod propagate;
pub mod robot;
pub mod spatial;
pub mod svd;

pub use description::{EndEffector, Inertial, JointSpec, MAX_JOINTS, Mount, ParameterSet, RobotDescription};
pub use dynamics::Dynamics;
pub use error::{Error, Result};
pub use files::write_atomic;
pub use jacobian::{GeneralizedJacobian, PseudoinverseConfig};
pub use propagate::{Command, LimitEvent, PropagationConfig, Propagator, StepReport, SubStep};
pub use robot::{BodyId, Frames, FreeFloatingRobot, RobotState};
pub use svd::{PlanarSvd, ThinSvd};
