//! The integration tests of spacebot-rl (all but the candle feature's, `tests/candle.rs`) in one binary,
//! one module per former test file: one link and one copy of the dependencies' generic code instead
//! of one per file, which CI's build time pays for (docs/decisions.md, "Dependencies").

#[path = "../common/mod.rs"]
mod common;
mod config;
mod discrete;
mod distil;
mod durability;
mod ensemble;
mod env;
mod relaxed_agent;
mod sac;
mod spatial;
mod train;
mod vector;
