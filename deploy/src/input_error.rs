//! Errors of the files a user hands corral.

/// An input file (a scenario, a GRAPE instance) that cannot be used; the message names the
/// file and the field.
#[derive(Debug, thiserror::Error)]
pub enum InputError {
    /// The file cannot be read.
    #[error("{file}: cannot read: {reason}")]
    Read {
        /// The file.
        file: String,
        /// Why (in the message, not a separate cause, so it is printed once).
        reason: std::io::Error,
    },
    /// A scenario argument that is neither a file nor a built-in scenario's name.
    #[error("{spec}: no such file, nor a built-in scenario (one of: {built_in})")]
    UnknownScenario {
        /// The argument.
        spec: String,
        /// The built-in scenarios' names, comma-separated.
        built_in: String,
    },
    /// A name that is not a built-in scenario's.
    #[error("{name}: not a built-in scenario (one of: {built_in})")]
    UnknownBuiltIn {
        /// The name asked for.
        name: String,
        /// The built-in scenarios' names, comma-separated.
        built_in: String,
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
