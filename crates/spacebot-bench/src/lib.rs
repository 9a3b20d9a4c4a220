//! # spacebot-bench
//!
//! Reference points for every learned policy and the experiment runners. This crate will own the gradient
//! projection method (GPM) baseline with analytic and finite-difference gradients, the exact feasibility
//! oracle for one redundant degree of freedom, the seeded test-episode distributions (`episodes.json`),
//! the runners for experiments E1-E5 and the benchmarks.
//!
//! It may depend on every other workspace crate. It is filled in by the planner and reproduction issues;
//! until then it deliberately exports nothing.
