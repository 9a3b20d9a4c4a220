//! The integration tests of spacebot-bench in one binary (one module per former test file): one link
//! and one copy of the dependencies' generic code instead of one per file, which CI's build time
//! pays for (docs/decisions.md, "Dependencies").

mod baselines;
mod benchmark;
mod cbf;
mod clairvoyant;
mod experiments;
mod gpm;
mod moving_env;
mod oracle;
mod perturb;
mod relaxed_planners;
mod spatial;
mod stats;
