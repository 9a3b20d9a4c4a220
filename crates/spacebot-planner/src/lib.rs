//! # spacebot-planner
//!
//! The paper's motion-planning framework (section 2.2, Figure 2) without the learning. This crate will own:
//!
//! * trapezoidal velocity profiles with parabolic blends (LSPB) and straight-line end-effector trajectories;
//! * obstacle motions (static, constant speed, LSPB);
//! * the `NullSpacePolicy` seam: an observation in, a null-space velocity `phi_dot` out, no tensor types;
//! * the Eq. (4) composition with the `K_e` drift correction and the closed-loop simulation of a scenario.
//!
//! It depends on `spacebot-dyn` and `spacebot-geom` only. It is filled in by the planner issue; until then
//! it deliberately exports nothing.
