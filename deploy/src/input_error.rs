//! Errors of the files a user hands corral.

/// An input file (a scenario, a GRAPE instance) that cannot be used; the message names the
/// file and the field.
#[derive(Debug, thiserror::Error)]
pub enum InputError {
    /// The file cannot be read.
    #[error("{file}: cannot read: {source}")]
    Read {
        /// The file.
        file: String,
        /// Why.
        source: std::io::Error,
    },
    /// The file does not parse (syntax, unknown or missing field, wrong type).
    #[error("{file}: {message}")]
    Parse {
        /// The file.
        file: String,
        /// The parser's message, which names the field and the line.
        message: String,
    },
    /// A field has an impossible value.
    #[error("{file}: {field}: {message}")]
    Invalid {
        /// The file.
        file: String,
        /// The field's path.
        field: String,
        /// What was expected and what was found.
        message: String,
    },
}
