//! The integration tests of spacebot-planner in one binary (one module per former test file): one link
//! and one copy of the dependencies' generic code instead of one per file, which CI's build time
//! pays for (docs/decisions.md, "Dependencies").

mod curriculum;
mod lspb;
mod moving;
mod relaxed;
mod scenarios;
mod singular;
mod spatial;
mod spatial_episodes;
mod state;
