//! The error type of `spacebot-planner`.

/// Everything that can go wrong in `spacebot-planner`.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A timing profile with an invalid duration or blend.
    #[error("invalid profile `{field}` = {value}: {reason}")]
    InvalidProfile {
        /// The parameter.
        field: &'static str,
        /// The offending value.
        value: f64,
        /// What it must satisfy.
        reason: &'static str,
    },
    /// A scenario that cannot be run.
    #[error("invalid scenario: {message}")]
    InvalidScenario {
        /// What is wrong.
        message: String,
    },
    /// A scenario file that is not valid TOML or has unexpected fields.
    #[error("malformed scenario file: {message}")]
    Parse {
        /// The parser's message, naming the key.
        message: String,
    },
    /// A setting out of its range (a safety filter's, a search's).
    #[error("invalid configuration: {message}")]
    InvalidConfig {
        /// What is wrong, naming the setting.
        message: String,
    },
    /// A policy failed to produce an action.
    #[error("policy `{policy}` failed: {message}")]
    Policy {
        /// The policy's name.
        policy: String,
        /// Why.
        message: String,
    },
    /// An error of the kinematics layer.
    #[error(transparent)]
    Dyn(#[from] spacebot_dyn::Error),
    /// An error of the geometry layer.
    #[error(transparent)]
    Geom(#[from] spacebot_geom::Error),
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The underlying error.
        source: std::io::Error,
    },
}

/// The result type of `spacebot-planner`.
pub type Result<T> = std::result::Result<T, Error>;
