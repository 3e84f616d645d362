//! Robot id lists on the command line: `3,5,7..9` is robots 3, 5, 7, 8 and 9.

use std::collections::BTreeSet;

/// The robots `text` lists (`3,5,7..9`: single ids and inclusive ranges, comma-separated).
pub fn parse_ids(text: &str) -> Result<BTreeSet<u32>, String> {
    let mut ids = BTreeSet::new();
    for part in text.split(',').map(str::trim) {
        let id = |s: &str| {
            s.trim().parse::<u32>().map_err(|_| {
                format!("{s:?} is not a robot id (in {text:?}; expected e.g. 3,5,7..9)")
            })
        };
        match part.split_once("..") {
            Some((from, to)) => {
                let (from, to) = (id(from)?, id(to)?);
                if from > to {
                    return Err(format!("the range {part} is empty (in {text:?})"));
                }
                ids.extend(from..=to);
            }
            None => {
                ids.insert(id(part)?);
            }
        }
    }
    Ok(ids)
}

/// `ids` as [`parse_ids`] reads them, runs of consecutive ids as ranges.
pub fn format_ids(ids: &BTreeSet<u32>) -> String {
    let mut parts = Vec::new();
    let mut ids = ids.iter().copied().peekable();
    while let Some(first) = ids.next() {
        let mut last = first;
        while let Some(next) = ids.next_if(|&n| n == last + 1) {
            last = next;
        }
        parts.push(match last - first {
            0 => first.to_string(),
            1 => format!("{first},{last}"),
            _ => format!("{first}..{last}"),
        });
    }
    parts.join(",")
}

/// Checks that every id of `ids` is a robot of a `robots`-robot run.
pub fn check_in_run(ids: &BTreeSet<u32>, robots: usize) -> Result<(), String> {
    match ids.iter().find(|&&id| id as usize >= robots) {
        Some(id) => Err(format!(
            "robot {id} is not in the run (robots 0..{})",
            robots.saturating_sub(1)
        )),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn id_lists_parse_print_back_and_refuse_what_is_not_a_list() {
        let ids = parse_ids("3,5,7..9").unwrap();
        assert_eq!(ids.iter().copied().collect::<Vec<_>>(), [3, 5, 7, 8, 9]);
        assert_eq!(format_ids(&ids), "3,5,7..9");
        assert_eq!(format_ids(&parse_ids("1,2").unwrap()), "1,2");
        assert_eq!(parse_ids(" 4 ").unwrap().len(), 1);
        for bad in ["", "a", "3,,4", "9..7", "-1", "1..", "..2", "1.5"] {
            assert!(parse_ids(bad).is_err(), "{bad:?}");
        }
        assert!(check_in_run(&ids, 10).is_ok());
        assert!(check_in_run(&ids, 9).unwrap_err().contains("robot 9"));
    }
}
