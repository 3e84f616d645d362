//! Setting a scenario field by its dotted path (`net.link.delay_s`, `spawn[0].count`) in the
//! scenario's TOML, so that an experiment can vary any field without knowing its type: the
//! edited document is then read as a scenario, whose parser names a path that is no field and
//! a value of the wrong type.

/// One segment of a path: a key, and an index if it names an array's element.
fn segments(path: &str) -> Result<Vec<(&str, Option<usize>)>, String> {
    if path.is_empty() {
        return Err("an empty path".into());
    }
    path.split('.')
        .map(|segment| {
            let (key, index) = match segment.split_once('[') {
                None => (segment, None),
                Some((key, rest)) => {
                    let index = rest
                        .strip_suffix(']')
                        .and_then(|i| i.parse::<usize>().ok())
                        .ok_or_else(|| format!("{segment:?} is not name[index]"))?;
                    (key, Some(index))
                }
            };
            let word = |c: char| c.is_ascii_alphanumeric() || c == '_';
            if key.is_empty() || !key.chars().all(word) {
                return Err(format!("{segment:?} is not a field name"));
            }
            Ok((key, index))
        })
        .collect()
}

/// Sets `path` in `doc` to `value`, creating the tables on the way that the document leaves
/// out (a scenario's sections are optional); an index must name an existing element.
pub fn set(doc: &mut toml::Table, path: &str, value: toml::Value) -> Result<(), String> {
    let segments = segments(path)?;
    let (last, parents) = segments.split_last().expect("segments are never empty");
    let mut table = doc;
    let mut walked = String::new();
    for &(key, index) in parents {
        walked = if walked.is_empty() {
            key.to_string()
        } else {
            format!("{walked}.{key}")
        };
        let entry = table
            .entry(key)
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        let entry = match index {
            None => entry,
            Some(i) => element(entry, i, &walked)?,
        };
        table = entry
            .as_table_mut()
            .ok_or_else(|| format!("{walked} is not a table"))?;
        if let Some(i) = index {
            walked = format!("{walked}[{i}]");
        }
    }
    let (key, index) = *last;
    match index {
        None => {
            table.insert(key.to_string(), value);
        }
        Some(i) => {
            let array = table
                .get_mut(key)
                .ok_or_else(|| format!("{path}: the scenario has no {key}"))?;
            *element(array, i, key)? = value;
        }
    }
    Ok(())
}

/// Element `i` of the array `value`, named `name` in errors.
fn element<'a>(
    value: &'a mut toml::Value,
    i: usize,
    name: &str,
) -> Result<&'a mut toml::Value, String> {
    let array = value
        .as_array_mut()
        .ok_or_else(|| format!("{name} is not an array"))?;
    let len = array.len();
    array
        .get_mut(i)
        .ok_or_else(|| format!("{name}[{i}]: the scenario has {len} {name} entries"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn doc(text: &str) -> toml::Table {
        text.parse().unwrap()
    }

    #[test]
    fn sets_nested_fields_creating_missing_tables() {
        let mut d = doc("[run]\nduration_s = 5.0\n");
        set(&mut d, "run.duration_s", toml::Value::Float(50.0)).unwrap();
        set(&mut d, "net.link.delay_s", toml::Value::Float(2.0)).unwrap();
        assert_eq!(d["run"]["duration_s"].as_float(), Some(50.0));
        assert_eq!(d["net"]["link"]["delay_s"].as_float(), Some(2.0));
    }

    #[test]
    fn indexes_arrays_of_tables_and_names_what_is_missing() {
        let mut d = doc("[[spawn]]\nrole = \"leader\"\ncount = 10\n");
        set(&mut d, "spawn[0].count", toml::Value::Integer(20)).unwrap();
        assert_eq!(d["spawn"][0]["count"].as_integer(), Some(20));
        let err = set(&mut d, "spawn[3].count", toml::Value::Integer(1)).unwrap_err();
        assert!(err.contains("spawn[3]") && err.contains("1 spawn"), "{err}");
        let err = set(&mut d, "spawn.count", toml::Value::Integer(1)).unwrap_err();
        assert!(err.contains("spawn is not a table"), "{err}");
        for bad in ["", "run..x", "run.dur ation", "spawn[x].count", "spawn[0"] {
            assert!(set(&mut d, bad, toml::Value::Integer(1)).is_err(), "{bad}");
        }
    }
}
