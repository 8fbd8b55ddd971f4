//! The crate's error type. Every variant names what was wrong (a file, a key, a value) and,
//! where it can, what would have been valid. `anyhow` is for the binary only.

use std::path::PathBuf;

/// Errors raised by the terraplan library.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// An I/O failure on a named file. The I/O error is in the message, not a separate source,
    /// so a printed chain (`{:#}`) names it once.
    #[error("{path}: {error}")]
    Io { path: PathBuf, error: std::io::Error },
    /// A configuration value that is missing, unknown or out of range.
    #[error("config {file}: {message}")]
    Config { file: String, message: String },
    /// Input data (a grid, a point cloud, an instance) that cannot be used.
    #[error("invalid input {what}: {message}")]
    Input { what: String, message: String },
    /// A file whose content cannot be parsed.
    #[error("{path}: {message}")]
    Parse { path: PathBuf, message: String },
    /// A numerical failure (singular system, no convergence) that is not the caller's fault.
    #[error("numerical failure in {stage}: {message}")]
    Numerical { stage: String, message: String },
    /// The MILP solver could not be run or returned something unusable.
    #[error("solver: {0}")]
    Solver(String),
}

/// Shorthand result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// The same error with the paths under `from` (a run's staging folder) named under `to` (the
    /// folder it becomes), so a message names the folder the user gave.
    pub fn relocated(self, from: &std::path::Path, to: &std::path::Path) -> Self {
        let (f, t) = (from.display().to_string(), to.display().to_string());
        let path = |p: PathBuf| p.strip_prefix(from).map(|rest| to.join(rest)).unwrap_or(p);
        match self {
            Error::Io { path: p, error } => Error::Io { path: path(p), error },
            Error::Parse { path: p, message } => Error::Parse { path: path(p), message: message.replace(&f, &t) },
            Error::Input { what, message } => Error::Input { what, message: message.replace(&f, &t) },
            Error::Config { file, message } => Error::Config { file, message: message.replace(&f, &t) },
            Error::Numerical { stage, message } => Error::Numerical { stage, message: message.replace(&f, &t) },
            Error::Solver(m) => Error::Solver(m.replace(&f, &t)),
        }
    }

    /// An [`Error::Input`] naming `what` was wrong.
    pub fn input(what: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Input { what: what.into(), message: message.into() }
    }
    /// An [`Error::Io`] on `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io { path: path.into(), error: source }
    }
    /// An [`Error::Parse`] on `path`.
    pub fn parse(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        Error::Parse { path: path.into(), message: message.into() }
    }
    /// An [`Error::Numerical`] in `stage`.
    pub fn numerical(stage: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Numerical { stage: stage.into(), message: message.into() }
    }
}
