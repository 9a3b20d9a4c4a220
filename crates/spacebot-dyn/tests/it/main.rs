//! The integration tests of spacebot-dyn in one binary, one module per former test file: one link and
//! one copy of the dependencies' generic code instead of one per file, which CI's build time pays
//! for (docs/decisions.md, "Dependencies").

#[path = "../common/mod.rs"]
mod common;
#[path = "../spatial_common/mod.rs"]
mod spatial_common;

mod bad_input;
mod check_point;
mod dynamics;
mod jacobian;
mod momentum;
mod propagation;
mod spatial_kinematics;
mod spatial_propagation;
mod spatial_urdf;
mod svd;
