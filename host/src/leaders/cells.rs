//! Cell parsing shared by the CSV readers of this module: every error names
//! the file, the line (as an editor numbers it) and the column.

use anyhow::{bail, Result};

/// Parse a trimmed cell as a finite number.
///
/// ```
/// use host::leaders::cells::finite;
/// assert_eq!(finite("2.5", "f.csv", 3, "gap_m").unwrap(), 2.5);
/// let e = finite("abc", "f.csv", 3, "gap_m").unwrap_err().to_string();
/// assert_eq!(e, "f.csv:3: column `gap_m`: `abc` is not a number");
/// assert!(finite("", "f.csv", 3, "gap_m").is_err());
/// assert!(finite("inf", "f.csv", 3, "gap_m").is_err());
/// ```
pub fn finite(cell: &str, file: &str, line: u64, column: &str) -> Result<f64> {
    let s = cell.trim();
    if s.is_empty() {
        bail!("{file}:{line}: column `{column}` is empty");
    }
    let v: f64 = s
        .parse()
        .map_err(|_| anyhow::anyhow!("{file}:{line}: column `{column}`: `{s}` is not a number"))?;
    if !v.is_finite() {
        bail!("{file}:{line}: column `{column}`: `{s}` is not finite");
    }
    Ok(v)
}

/// Cell `i` of a byte record as trimmed UTF-8.
///
/// ```
/// let rec = csv::ByteRecord::from(vec!["a", " 1.5 "]);
/// assert_eq!(host::leaders::cells::utf8(&rec, 1, "f.csv", 2, "x").unwrap(), "1.5");
/// ```
pub fn utf8<'a>(
    rec: &'a csv::ByteRecord,
    i: usize,
    file: &str,
    line: u64,
    column: &str,
) -> Result<&'a str> {
    let raw = rec.get(i).unwrap_or_default();
    match std::str::from_utf8(raw) {
        Ok(s) => Ok(s.trim()),
        Err(_) => bail!("{file}:{line}: column `{column}` is not UTF-8"),
    }
}

/// Cell `i` of a byte record as a finite number.
///
/// ```
/// let rec = csv::ByteRecord::from(vec!["a", "7"]);
/// assert_eq!(host::leaders::cells::number(&rec, 1, "f.csv", 2, "x").unwrap(), 7.0);
/// ```
pub fn number(rec: &csv::ByteRecord, i: usize, file: &str, line: u64, column: &str) -> Result<f64> {
    finite(utf8(rec, i, file, line, column)?, file, line, column)
}
