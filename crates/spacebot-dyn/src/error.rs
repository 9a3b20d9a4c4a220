//! The error type of `spacebot-dyn`.

/// Everything that can go wrong in `spacebot-dyn`: bad robot descriptions, bad inputs and numerical failures.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A robot description file is not valid TOML or does not have the expected fields and types.
    #[error("malformed robot description: {message}")]
    Parse {
        /// The parser's message, which names the offending key and line.
        message: String,
    },
    /// A value of a robot description is out of its domain (not finite, not positive, ...).
    #[error("invalid robot parameter `{field}` = {value}: {reason}")]
    InvalidParameter {
        /// The dotted path of the field, for example `joints[1].link.mass`.
        field: String,
        /// The offending value.
        value: f64,
        /// What the value must satisfy.
        reason: &'static str,
    },
    /// A robot description without joints.
    #[error("a robot needs at least one joint")]
    NoJoints,
    /// A robot with more joints than the crate supports.
    #[error("a robot may have at most {max} joints, got {got}")]
    TooManyJoints {
        /// The largest supported joint count.
        max: usize,
        /// The joint count of the description.
        got: usize,
    },
    /// A joint whose lower limit is not below its upper limit.
    #[error("joint {joint} has inverted limits: min {min_deg} deg >= max {max_deg} deg")]
    InvertedLimits {
        /// The joint number, 1-based as in the paper.
        joint: usize,
        /// The lower limit, degrees.
        min_deg: f64,
        /// The upper limit, degrees.
        max_deg: f64,
    },
    /// A vector or matrix argument has the wrong length.
    #[error("{what} has length {got}, expected {expected}")]
    DimensionMismatch {
        /// What was passed.
        what: &'static str,
        /// The expected length.
        expected: usize,
        /// The length received.
        got: usize,
    },
    /// An input contains NaN or an infinity.
    #[error("{what}[{index}] is not finite ({value})")]
    NonFinite {
        /// What was passed.
        what: &'static str,
        /// The first offending index.
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// The null vector is only defined for exactly one redundant degree of freedom.
    #[error(
        "the null vector needs exactly one redundant degree of freedom, this robot has {joints} joints and a {task}-D task"
    )]
    NotOneRedundantDof {
        /// The joint count.
        joints: usize,
        /// The task's dimension: 2 for a planar robot, 6 for a spatial one.
        task: usize,
    },
    /// The generalized Jacobian is rank-deficient, so the requested quantity is undefined.
    #[error("the generalized Jacobian is singular (smallest singular value {sigma_min:e} m/rad)")]
    Singular {
        /// The smallest singular value of `J_f`.
        sigma_min: f64,
    },
    /// The SVD failed: a non-finite matrix, or faer's iteration did not converge.
    #[error("the SVD failed (a non-finite matrix, or no convergence)")]
    SvdFailed,
    /// An unknown built-in parameter set name.
    #[error("unknown parameter set `{name}` (expected `paper` or `uniform-rod`)")]
    UnknownParameterSet {
        /// The name given.
        name: String,
    },
    /// A URDF robot file, or its TOML sidecar, that cannot be read or describes no supported robot.
    #[error("{element}: `{field}`: {reason}")]
    Urdf {
        /// The element, for example ``joint `joint3` `` or ``link `link2` ``, or the file for a parse error.
        element: String,
        /// The attribute or child element, for example `limit` or `inertial.inertia`.
        field: String,
        /// What is wrong, with the values.
        reason: String,
    },
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The underlying error.
        source: std::io::Error,
    },
}

/// The result type of `spacebot-dyn`.
pub type Result<T> = std::result::Result<T, Error>;

/// Checks that every entry of `values` is finite.
///
/// # Errors
/// [`Error::NonFinite`] naming `what` and the first bad index.
pub fn check_finite(what: &'static str, values: &[f64]) -> Result<()> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(Error::NonFinite { what, index, value: values[index] }),
        None => Ok(()),
    }
}

/// Checks that a vector argument has `expected` entries.
///
/// # Errors
/// [`Error::DimensionMismatch`] naming `what`.
pub fn check_len(what: &'static str, expected: usize, got: usize) -> Result<()> {
    if expected == got { Ok(()) } else { Err(Error::DimensionMismatch { what, expected, got }) }
}
