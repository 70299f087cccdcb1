//! The error type shared by every plugin.

/// What went wrong, where, and (for configuration) what is allowed.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A setting is wrong: `path` is the key path (e.g. `env.success_rule`).
    #[error("{path}: {message}")]
    Config { path: String, message: String },
    /// Two parts disagree on a dimension.
    #[error("dimension mismatch in {what}: got {got}, expected {expected}")]
    Dimension { what: String, got: usize, expected: usize },
    /// Training produced a NaN or an infinity.
    #[error("non-finite value in {what} at training step {step}")]
    NonFinite { what: String, step: u64 },
    #[error("checkpoint: {0}")]
    Checkpoint(String),
    #[error(transparent)]
    Io(#[from] std::io::Error),
}

pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    pub fn config(path: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Config { path: path.into(), message: message.into() }
    }
}
