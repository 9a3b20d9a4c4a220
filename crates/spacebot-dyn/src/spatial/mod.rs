//! Spatial free-floating robots (SPEC section 12): a rigid base free in space (s = 6) carrying a serial
//! chain of revolute joints read from URDF, with a 6-D end-effector pose task.
//!
//! * [`urdf`]: URDF files and their TOML settings into a [`SpatialDescription`].
//! * [`SpatialRobot`]: the validated model (Pinocchio's `Model`), its [`SpatialState`] and the forward
//!   kinematics of every frame in [`SpatialFrames`] (its `Data`, refilled in place).
//! * [`SpatialJacobian`]: the momentum map `H_b`, `H_bm` by composite rigid bodies, `J_bm` by a solve,
//!   `J*` of the end-effector and of any point, the pseudoinverse, `N_f` and the null vector.
//! * [`SpatialPropagator`]: momentum-conserving propagation in modes (a) and (b), the attitude on SO(3).
//! * [`SpatialDynamics`]: the generalized inertia matrix and forward dynamics.
//!
//! Velocities are in world axes throughout: a base twist is `[v_b; omega_b]`, the velocity of the base
//! link frame's origin and the base's angular velocity.
//!
//! ```
//! use spacebot_dyn::spatial::{SpatialJacobian, SpatialRobot, SpatialState, urdf};
//!
//! let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../robots/spacebot7.urdf")).unwrap();
//! let robot = SpatialRobot::new(urdf::from_urdf_str(&text, None, Default::default())?)?;
//! let state = SpatialState::from_degrees([0.0; 3], [0.0; 3], &[10.0, 40.0, -20.0, 60.0, 15.0, 30.0, 5.0]);
//! let mut jac = SpatialJacobian::new(&robot);
//! jac.update(&robot, &state)?;
//! // Seven joints and a 6-D task: one redundant degree of freedom, and null motion leaves the pose be.
//! let n = jac.null_vector()?;
//! assert!((jac.j_f() * n).norm() < 1e-12);
//! # Ok::<(), spacebot_dyn::Error>(())
//! ```

pub mod description;
pub mod dynamics;
pub mod jacobian;
pub mod model;
pub mod propagate;
pub mod urdf;

pub use description::{Shape, SpatialBody, SpatialDescription, SpatialInertial, SpatialJoint, SpatialSettings};
pub use dynamics::SpatialDynamics;
pub use jacobian::{Factorisation, SpatialJacobian};
pub use model::{SpatialFrames, SpatialRobot, SpatialState};
pub use propagate::{SpatialCommand, SpatialPropagator, SpatialStepReport, SpatialSubStep, pose_error, task_rate};
