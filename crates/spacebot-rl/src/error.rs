//! The error type of `spacebot-rl`.

/// Everything that can go wrong in `spacebot-rl`.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A vector argument of the wrong length.
    #[error("{what} has length {got}, expected {expected}")]
    DimensionMismatch {
        /// What was passed.
        what: &'static str,
        /// The expected length.
        expected: usize,
        /// The length received.
        got: usize,
    },
    /// Training produced a value that is not finite; the run stops before saving it.
    #[error("training diverged in epoch {epoch}: {what} (the last good checkpoint is kept)")]
    Diverged {
        /// What diverged, and where.
        what: String,
        /// The epoch under way.
        epoch: usize,
    },
    /// A NaN or an infinity in an input.
    #[error("{what}[{index}] is not finite")]
    NonFinite {
        /// What was passed.
        what: &'static str,
        /// The first offending index.
        index: usize,
    },
    /// `step` after the episode ended; call `reset`.
    #[error("the episode is over: call reset before step")]
    EpisodeOver,
    /// A learner setting out of its domain.
    #[error("invalid configuration: {message}")]
    InvalidConfig {
        /// What is wrong.
        message: String,
    },
    /// A checkpoint or model file that cannot be used: truncated, foreign, or for another network.
    #[error("checkpoint: {message}")]
    Checkpoint {
        /// What is wrong, with the file's path where known.
        message: String,
    },
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: std::path::PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A tensor operation failed (candle).
    #[error("tensor error: {message}")]
    Tensor {
        /// candle's message.
        message: String,
    },
    /// One environment of a vector environment failed (the vector must be reset).
    #[error("environment {index} of the vector: {source}")]
    Vector {
        /// The environment's index.
        index: usize,
        /// Its error.
        source: Box<Error>,
    },
    /// Kinematics errors.
    #[error(transparent)]
    Dyn(#[from] spacebot_dyn::Error),
    /// Geometry errors.
    #[error(transparent)]
    Geom(#[from] spacebot_geom::Error),
    /// Planner errors.
    #[error(transparent)]
    Planner(#[from] spacebot_planner::Error),
}

/// The result type of `spacebot-rl`.
pub type Result<T> = std::result::Result<T, Error>;
