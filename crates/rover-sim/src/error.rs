//! The crate's one error type.

/// Everything that can go wrong in rover-sim.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Error {
    /// A course file is not valid TOML or does not have the expected fields.
    #[error("course `{course}`: cannot parse TOML: {reason}")]
    CourseToml {
        /// The course's name, or where it came from.
        course: String,
        /// The parser's message.
        reason: String,
    },
    /// A course parsed but describes something impossible (negative length, NaN, ...).
    #[error("course `{course}`: {reason}")]
    Course {
        /// The course's name.
        course: String,
        /// What is wrong, in words.
        reason: String,
    },
    /// No built-in course has this name.
    #[error("no built-in course named `{0}` (known: tile-obstacle, sand, solid-then-dune)")]
    UnknownCourse(String),
    /// A parameter is out of its range.
    #[error("invalid parameter `{name}` = {value}: {reason}")]
    Param {
        /// The parameter's name.
        name: &'static str,
        /// Its value, printed.
        value: String,
        /// What range it must be in.
        reason: &'static str,
    },
    /// An output buffer does not fit the requested frame.
    #[error("frame buffer: {0}")]
    Frame(String),
    /// A device (emulator or driver) failed during the closed loop.
    #[error("device: {0}")]
    Device(String),
    /// The vision pipeline refused a frame.
    #[error("vision: {0}")]
    Vision(String),
    /// The timeline sink could not take a record (e.g. the disk is full).
    #[error("timeline sink: {0}")]
    Sink(String),
}

impl Error {
    /// A parameter error, for `name = value` violating `reason`.
    pub fn param(name: &'static str, value: impl std::fmt::Display, reason: &'static str) -> Self {
        Error::Param {
            name,
            value: value.to_string(),
            reason,
        }
    }
}

impl Error {
    /// A [`Error::Device`] from a device or driver error (e.g. a [`rover_hal::Error`]).
    pub fn device(e: impl std::fmt::Display) -> Self {
        Error::Device(e.to_string())
    }

    /// A [`Error::Vision`] from a vision pipeline error (a [`terrain_core::Error`]).
    pub fn vision(e: impl std::fmt::Display) -> Self {
        Error::Vision(e.to_string())
    }
}

/// `Result` with this crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// `Ok(v)` if `v` is finite and `v > 0`, else a [`Error::Param`].
pub(crate) fn positive(name: &'static str, v: f64) -> Result<f64> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(Error::param(name, v, "must be finite and > 0"))
    }
}

/// `Ok(v)` if `v` is finite and `v >= 0`, else a [`Error::Param`].
pub(crate) fn non_negative(name: &'static str, v: f64) -> Result<f64> {
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(Error::param(name, v, "must be finite and >= 0"))
    }
}

/// `Ok(v)` if `v` is finite and in `[0, 1]`, else a [`Error::Param`].
pub(crate) fn unit(name: &'static str, v: f64) -> Result<f64> {
    if v.is_finite() && (0.0..=1.0).contains(&v) {
        Ok(v)
    } else {
        Err(Error::param(name, v, "must be finite and in [0, 1]"))
    }
}
