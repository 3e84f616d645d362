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

/// A file a user named on the command line: its text, the name it goes by (the file's stem,
/// or `fallback`) and the directory paths in it are relative to.
pub struct NamedFile {
    /// The file's text.
    pub text: String,
    /// Its stem.
    pub name: String,
    /// Its directory.
    pub dir: std::path::PathBuf,
}

/// Reads the file `spec`, which is not the name of a built-in: a missing file is
/// [`InputError::UnknownScenario`] listing `built_in` (comma-separated names), any other
/// failure [`InputError::Read`].
pub fn read_named_file(
    spec: &str,
    built_in: &str,
    fallback: &str,
) -> Result<NamedFile, InputError> {
    let path = std::path::Path::new(spec);
    let text = std::fs::read_to_string(path).map_err(|reason| {
        if reason.kind() == std::io::ErrorKind::NotFound {
            InputError::UnknownScenario {
                spec: spec.to_string(),
                built_in: built_in.to_string(),
            }
        } else {
            InputError::Read {
                file: spec.to_string(),
                reason,
            }
        }
    })?;
    Ok(NamedFile {
        text,
        name: path
            .file_stem()
            .map_or(fallback.into(), |s| s.to_string_lossy().into_owned()),
        dir: path
            .parent()
            .unwrap_or(std::path::Path::new("."))
            .to_path_buf(),
    })
}
