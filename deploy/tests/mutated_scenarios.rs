//! Every number of every built-in scenario, replaced in turn by NaN, ±infinity or -1e300, makes
//! the scenario invalid: `corral check` (parse, validate, lay out with the seed) refuses each of
//! these 1,380 variants with an error naming the file, and never panics. No field of a
//! scenario has a meaning for a non-finite value, and none for -1e300: times and sizes must not
//! be negative, and coordinates must lie within ±1e7 m.

use corral::input_error::InputError;
use corral::scenario::{BUILT_IN, parse};

const NOT_A_VALUE: [&str; 4] = ["nan", "inf", "-inf", "-1e300"];

/// The byte ranges of the numbers written in `text` (outside full-line comments): a digit, or a
/// minus followed by one, not inside a word or another number, and what follows it of digits,
/// points, exponent letters and signs.
fn numbers(text: &str) -> Vec<std::ops::Range<usize>> {
    let mut found = Vec::new();
    let mut line_start = 0;
    for line in text.split_inclusive('\n') {
        if !line.trim_start().starts_with('#') {
            let bytes = line.as_bytes();
            let mut i = 0;
            while i < bytes.len() {
                let before = i.checked_sub(1).map(|j| bytes[j]);
                let part_of_word =
                    before.is_some_and(|b| b.is_ascii_alphanumeric() || b"_.-".contains(&b));
                let starts = bytes[i].is_ascii_digit()
                    || (bytes[i] == b'-' && bytes.get(i + 1).is_some_and(u8::is_ascii_digit));
                if starts && !part_of_word {
                    let end = (i + 1..bytes.len())
                        .find(|&j| !(bytes[j].is_ascii_digit() || b".eE+-".contains(&bytes[j])))
                        .unwrap_or(bytes.len());
                    found.push(line_start + i..line_start + end);
                    i = end;
                } else {
                    i += 1;
                }
            }
        }
        line_start += line.len();
    }
    found
}

/// What `corral check` does with a scenario's text.
fn check(text: &str, file: &str) -> Result<(), InputError> {
    let scenario = parse(text, file)?;
    scenario.check_layout(file, scenario.run.seed)
}

#[test]
fn no_number_of_a_built_in_scenario_may_be_nan_infinite_or_minus_1e300() {
    let mut variants = 0;
    for (name, _, text) in BUILT_IN {
        check(text, name).unwrap_or_else(|e| panic!("the built-in {name} is valid: {e}"));
        let spots = numbers(text);
        assert!(
            spots.len() >= 10,
            "{name}: only {} numbers found",
            spots.len()
        );
        for spot in spots {
            for value in NOT_A_VALUE {
                let mutant = format!("{}{value}{}", &text[..spot.start], &text[spot.end..]);
                let file = format!("{name}, {:?} -> {value}", &text[spot.clone()]);
                match check(&mutant, &file) {
                    Ok(()) => panic!("accepted {file}:\n{mutant}"),
                    Err(e) => assert!(e.to_string().contains(&file), "{file}: {e}"),
                }
                variants += 1;
            }
        }
    }
    // About 50 numbers per scenario, 345 in all: the sweep really ran over the files.
    assert!(variants > 1_000, "only {variants} variants");
}

#[test]
fn numbers_are_found_where_toml_writes_them() {
    let text = "# 1 2 3\na = 1.5\nb = [-6.0, 4e-3]\nrescue5 = \"w_2\"\nc = { x = 10 }\n";
    let found: Vec<&str> = numbers(text).into_iter().map(|r| &text[r]).collect();
    assert_eq!(found, ["1.5", "-6.0", "4e-3", "10"]);
}
