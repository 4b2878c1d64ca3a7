//! Why a configuration was refused.

/// Why a configuration was refused. Every variant is a user error (exit code 2 at the binary).
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read configuration {path:?}: {source}")]
    Io {
        /// The path given by the user.
        path: String,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The file is not valid TOML for this schema (unknown field, wrong type, ...).
    #[error("invalid configuration {path:?}: {message}")]
    Parse {
        /// The path given by the user.
        path: String,
        /// The parser's message, which names the field.
        message: String,
    },
    /// A `--set KEY=VALUE` override that cannot be applied.
    #[error("invalid --set {arg:?}: {why}")]
    Override {
        /// The override as given.
        arg: String,
        /// What is wrong with it.
        why: String,
    },
    /// A value is out of its range.
    #[error("invalid {field} {value}: {expected}")]
    Invalid {
        /// Dotted path of the field, e.g. `walker.height_m`.
        field: String,
        /// The offending value as the user wrote it.
        value: String,
        /// What was expected.
        expected: String,
    },
}

/// A value out of range: the field, the value as written and what was expected.
pub(crate) fn invalid(field: &str, value: impl std::fmt::Display, expected: impl Into<String>) -> ConfigError {
    ConfigError::Invalid { field: field.to_string(), value: value.to_string(), expected: expected.into() }
}
