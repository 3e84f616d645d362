//! The TOML files that ship inside corral (scenarios, experiments, stress profiles): each kind a
//! list of entries, looked up by name; and [`read`], which takes a built-in's name or a file's
//! path alike.

use std::path::{Path, PathBuf};

use crate::input_error::InputError;

/// A built-in: its name, a one-line description, its TOML.
pub type BuiltIn = (&'static str, &'static str, &'static str);

/// The TOML of the entry of `list` named `name`, if there is one.
pub fn find(list: &[BuiltIn], name: &str) -> Option<&'static str> {
    list.iter()
        .find(|(n, _, _)| *n == name)
        .map(|(_, _, text)| *text)
}

/// The names in `list`, comma-separated (for messages).
pub fn names(list: &[BuiltIn]) -> String {
    list.iter()
        .map(|(name, _, _)| *name)
        .collect::<Vec<_>>()
        .join(", ")
}

/// A scenario, experiment or stress profile as read: a built-in's text or a file's.
#[derive(Debug)]
pub struct Source {
    /// The TOML.
    pub text: String,
    /// The built-in's name, or the file's stem.
    pub name: String,
    /// How errors name it: `built-in KIND 'NAME'`, or the path given.
    pub label: String,
    /// Where paths written in it start: the file's directory (`.` for a built-in).
    pub dir: PathBuf,
}

/// How errors name `spec` of `kind` ("scenario", "experiment", …): a built-in of `list` by its
/// name, anything else as the path it is.
pub fn label(list: &[BuiltIn], spec: &str, kind: &str) -> String {
    match find(list, spec) {
        Some(_) => format!("built-in {kind} '{spec}'"),
        None => spec.to_string(),
    }
}

/// Reads `spec`, the name of a built-in of `list` or else a file's path. A file that does not
/// exist is [`InputError::UnknownScenario`] naming the built-ins, any other failure to read it
/// [`InputError::Read`].
pub fn read(list: &[BuiltIn], spec: &str, kind: &str) -> Result<Source, InputError> {
    let label = label(list, spec, kind);
    if let Some(text) = find(list, spec) {
        return Ok(Source {
            text: text.to_string(),
            name: spec.to_string(),
            label,
            dir: PathBuf::from("."),
        });
    }
    let path = Path::new(spec);
    let text = std::fs::read_to_string(path).map_err(|reason| {
        if reason.kind() == std::io::ErrorKind::NotFound {
            InputError::UnknownScenario {
                spec: spec.to_string(),
                built_in: names(list),
            }
        } else {
            InputError::Read {
                file: spec.to_string(),
                reason,
            }
        }
    })?;
    Ok(Source {
        text,
        name: path
            .file_stem()
            .map_or(kind.replace(' ', "-"), |s| s.to_string_lossy().into_owned()),
        label,
        dir: path.parent().unwrap_or(Path::new(".")).to_path_buf(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_built_in_is_found_by_its_whole_name_only() {
        let list: &[BuiltIn] = &[("delay", "a sweep", "x = 1"), ("loss", "another", "y = 2")];
        assert_eq!(find(list, "loss"), Some("y = 2"));
        assert_eq!(find(list, "los"), None);
        assert_eq!(names(list), "delay, loss");
    }

    #[test]
    fn a_spec_is_read_as_a_built_in_by_name_else_as_a_file() {
        let list: &[BuiltIn] = &[("delay", "a sweep", "x = 1")];
        let built_in = read(list, "delay", "experiment").unwrap();
        assert_eq!(
            (built_in.text.as_str(), built_in.name.as_str()),
            ("x = 1", "delay")
        );
        assert_eq!(built_in.label, "built-in experiment 'delay'");
        let dir = std::env::temp_dir().join(format!("corral-catalog-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("mine.toml");
        std::fs::write(&path, "y = 2").unwrap();
        let spec = path.to_string_lossy().into_owned();
        let file = read(list, &spec, "experiment").unwrap();
        assert_eq!((file.text.as_str(), file.name.as_str()), ("y = 2", "mine"));
        assert_eq!((file.label, file.dir.as_path()), (spec, dir.as_path()));
        let missing = read(list, "dealy", "experiment").unwrap_err();
        assert!(
            matches!(&missing, InputError::UnknownScenario { built_in, .. } if built_in == "delay"),
            "{missing:?}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
