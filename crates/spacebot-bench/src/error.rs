//! The error type of `spacebot-bench`.

/// Everything that can go wrong in `spacebot-bench`.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The oracle walks a one-dimensional self-motion curve; it cannot decide for more redundancy.
    #[error(
        "the feasibility oracle needs exactly one redundant degree of freedom; this robot has {joints} joints ({redundancy} redundant for the 2-D task)"
    )]
    TooManyRedundantDofs {
        /// Joint count.
        joints: usize,
        /// Redundant degrees of freedom.
        redundancy: usize,
    },
    /// A setting out of its domain.
    #[error("invalid configuration: {message}")]
    InvalidConfig {
        /// What is wrong.
        message: String,
    },
    /// Kinematics errors.
    #[error(transparent)]
    Dyn(#[from] spacebot_dyn::Error),
    /// Geometry errors.
    #[error(transparent)]
    Geom(#[from] spacebot_geom::Error),
    /// Learning-layer errors (environment, models).
    #[error(transparent)]
    Rl(#[from] spacebot_rl::Error),
    /// Planner errors.
    #[error(transparent)]
    Planner(#[from] spacebot_planner::Error),
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The underlying error.
        source: std::io::Error,
    },
}

/// The result type of `spacebot-bench`.
pub type Result<T> = std::result::Result<T, Error>;
