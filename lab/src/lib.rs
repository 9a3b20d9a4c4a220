//! # spacebot-lab
//!
//! Research probes that are not part of the library: they read its public API only, and nothing in
//! `crates/` depends on this crate. Each probe is an example, run with
//! `cargo run -p spacebot-lab --example NAME -- ARGS` (the dev profile is optimised):
//!
//! * `policy_failures -- model:DIR`: a policy's feasible failures on seeded `free` episodes, by its
//!   starting direction against the oracle's and by outcome;
//! * `wrong_way -- MODEL_DIR`: the same failures against how the oracle's full-speed walk the other way
//!   ends there;
//! * `failure_ends -- MODEL_DIR`: where each failure ends, how both ways end from there, and the policy's
//!   speed along the curve (a stall reads as a speed near 0 a few steps from success);
//! * `gpm_failures`: GPM's failures, at a joint limit or at an interior stationary point;
//! * `calibrate_e5`: the search for the E5 durations of SPEC section 10;
//! * `substep_accuracy`: end-effector and centre-of-mass drift against the RK4 sub-step count.
