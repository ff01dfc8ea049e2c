//! 2-D deviations of drilled holes (mm), the input of `otodrill stats`:
//! - CSV with the header `x,y` and one deviation per line, e.g. `x,y\n0.12,-0.05\n`;
//! - a JSON array of `[x, y]`, e.g. `[[0.12, -0.05], [0.3, 0.1]]`.
//!
//! The layout is told by the first character: `[` is JSON, anything else CSV.

use std::path::Path;

use crate::error::{FormatError, invalid, json_error, read_text};

/// Reads deviations from `path` (either layout).
pub fn read_deviations(path: &Path) -> Result<Vec<[f64; 2]>, FormatError> {
    parse_deviations(&read_text(path)?, path)
}

/// Parses deviations; `origin` names the text in errors.
pub fn parse_deviations(text: &str, origin: &Path) -> Result<Vec<[f64; 2]>, FormatError> {
    let rows: Vec<(String, Vec<f64>)> = if text.trim_start().starts_with('[') {
        let rows: Vec<Vec<f64>> = serde_json::from_str(text).map_err(|e| json_error(origin, &e))?;
        rows.into_iter()
            .enumerate()
            .map(|(i, r)| (format!("entry {i}"), r))
            .collect()
    } else {
        csv_rows(text, origin)?
    };
    rows.into_iter()
        .map(|(at, r)| match r[..] {
            [x, y] => crate::in_reach(&[x, y], "deviation")
                .map(|()| [x, y])
                .map_err(|m| invalid(origin, at, m)),
            _ => Err(invalid(
                origin,
                at,
                format!("expected 2 numbers [x, y], got {}", r.len()),
            )),
        })
        .collect()
}

/// `x,y` in any case and spacing, after an optional UTF-8 byte-order mark (spreadsheet exports).
fn is_xy_header(line: &str) -> bool {
    let h: String = line
        .trim_start_matches('\u{feff}')
        .chars()
        .filter(|c| !c.is_whitespace())
        .collect();
    h.eq_ignore_ascii_case("x,y")
}

/// The numeric rows of a CSV whose first non-empty line is the header `x,y`.
fn csv_rows(text: &str, origin: &Path) -> Result<Vec<(String, Vec<f64>)>, FormatError> {
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(n, l)| (n + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
    match lines.next() {
        Some((_, header)) if is_xy_header(header) => {}
        Some((n, header)) => {
            return Err(invalid(
                origin,
                format!("line {n}"),
                format!("expected the header `x,y`, got {header:?}"),
            ));
        }
        None => {
            return Err(invalid(
                origin,
                "start",
                "empty file: expected the header `x,y`",
            ));
        }
    }
    lines
        .map(|(n, l)| {
            let values: Result<Vec<f64>, _> =
                l.split(',').map(|f| f.trim().parse::<f64>()).collect();
            values
                .map(|v| (format!("line {n}"), v))
                .map_err(|e| invalid(origin, format!("line {n}"), format!("{l:?}: {e}")))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Vec<[f64; 2]>, FormatError> {
        parse_deviations(text, Path::new("dev.csv"))
    }

    #[test]
    fn csv_and_json_give_the_same_deviations() {
        let csv = parse("x,y\n0.125,-0.05\n\n-1e-3, 2\n").unwrap();
        let json = parse("[[0.125, -0.05], [-0.001, 2]]").unwrap();
        assert_eq!(parse("\u{feff}X, Y\n0.125,-0.05\n-1e-3,2\n").unwrap(), json);
        assert_eq!(csv, vec![[0.125, -0.05], [-0.001, 2.0]]);
        assert_eq!(csv, json);
    }

    #[test]
    fn bad_files_name_the_line() {
        let e = parse("x,y\n0.1,0.2\n0.3\n").unwrap_err().to_string();
        assert!(
            e.contains("line 3") && e.contains("expected 2 numbers"),
            "{e}"
        );
        let e = parse("a,b\n0.1,0.2\n").unwrap_err().to_string();
        assert!(e.contains("header `x,y`"), "{e}");
        let e = parse("x,y\n0.1,abc\n").unwrap_err().to_string();
        assert!(e.contains("line 2"), "{e}");
        assert!(parse("[[0.1, NaN]]").is_err());
        assert!(parse("").is_err());
    }
}
