//! One pattern for every bench table: a row type lists its columns once
//! ([`Table::COLUMNS`]), and both the printed line and the CSV come from
//! that list. The CSV keeps every number at full precision (the shortest
//! text that reads back to the same `f64`); the terminal rounds as each
//! column says.

use std::path::Path;

use crate::outputs::{write_csv_fields, OutputError};

/// A cell's value.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// A number.
    Num(f64),
    /// A count.
    Int(u64),
    /// Text (a setting's name).
    Text(String),
    /// Yes or no.
    Flag(bool),
    /// Not measured: empty in the CSV, `-` on the terminal.
    Missing,
}

impl From<f64> for Value {
    fn from(x: f64) -> Self {
        Value::Num(x)
    }
}
impl From<usize> for Value {
    fn from(x: usize) -> Self {
        Value::Int(x as u64)
    }
}
impl From<u64> for Value {
    fn from(x: u64) -> Self {
        Value::Int(x)
    }
}
impl From<u32> for Value {
    fn from(x: u32) -> Self {
        Value::Int(u64::from(x))
    }
}
impl From<bool> for Value {
    fn from(x: bool) -> Self {
        Value::Flag(x)
    }
}
impl From<&str> for Value {
    fn from(x: &str) -> Self {
        Value::Text(x.to_string())
    }
}
impl From<String> for Value {
    fn from(x: String) -> Self {
        Value::Text(x)
    }
}
impl<T: Into<Value>> From<Option<T>> for Value {
    fn from(x: Option<T>) -> Self {
        x.map_or(Value::Missing, Into::into)
    }
}

/// How the terminal shows a number.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shown {
    /// With this many decimals.
    Fixed(usize),
    /// With this many decimals and its sign.
    Signed(usize),
    /// Times 100, with this many decimals and a `%`.
    Percent(usize),
    /// Times 100, signed, with this many decimals and a `%`.
    SignedPercent(usize),
    /// In scientific notation with this many decimals.
    Sci(usize),
    /// As it is (counts, text).
    Plain,
}

/// One column: its CSV name (with its unit), its printed heading and
/// width, how the terminal shows it, and where a row holds it.
pub struct Column<R> {
    /// The CSV header's name.
    pub csv: &'static str,
    /// The printed table's heading.
    pub head: &'static str,
    /// The printed width (characters); negative: left-aligned.
    pub width: i32,
    /// How the terminal shows it.
    pub shown: Shown,
    /// The row's value.
    pub value: fn(&R) -> Value,
}

/// A bench table's row type.
pub trait Table: Sized + 'static {
    /// Its columns, in order.
    const COLUMNS: &'static [Column<Self>];
}

fn pad(text: String, width: i32) -> String {
    let w = width.unsigned_abs() as usize;
    if width < 0 {
        format!("{text:<w$}")
    } else {
        format!("{text:>w$}")
    }
}

/// The printed table's heading line.
pub fn header<R: Table>() -> String {
    R::COLUMNS
        .iter()
        .map(|c| pad(c.head.to_string(), c.width))
        .collect::<Vec<_>>()
        .join(" ")
}

/// A value as the terminal shows it.
pub fn shown(value: &Value, how: Shown) -> String {
    match (value, how) {
        (Value::Num(x), Shown::Fixed(d)) => format!("{x:.d$}"),
        (Value::Num(x), Shown::Signed(d)) => format!("{x:+.d$}"),
        (Value::Num(x), Shown::Percent(d)) => format!("{:.d$}%", 100.0 * x),
        (Value::Num(x), Shown::SignedPercent(d)) => format!("{:+.d$}%", 100.0 * x),
        (Value::Num(x), Shown::Sci(d)) => format!("{x:.d$e}"),
        (Value::Num(x), Shown::Plain) => x.to_string(),
        (Value::Int(n), _) => n.to_string(),
        (Value::Text(t), _) => t.clone(),
        (Value::Flag(b), _) => b.to_string(),
        (Value::Missing, _) => "-".into(),
    }
}

/// A row as a line of the printed table.
pub fn line<R: Table>(row: &R) -> String {
    R::COLUMNS
        .iter()
        .map(|c| pad(shown(&(c.value)(row), c.shown), c.width))
        .collect::<Vec<_>>()
        .join(" ")
}

/// A value as the CSV writes it: numbers at full precision.
pub fn csv_field(value: &Value) -> String {
    match value {
        Value::Num(x) if x.is_finite() => x.to_string(),
        Value::Num(_) | Value::Missing => String::new(),
        Value::Int(n) => n.to_string(),
        Value::Text(t) => t.clone(),
        Value::Flag(b) => b.to_string(),
    }
}

/// Write `rows` as a CSV with a header of the columns' names, atomically.
pub fn write_csv<R: Table>(path: &Path, rows: &[R]) -> Result<(), OutputError> {
    let header: Vec<&str> = R::COLUMNS.iter().map(|c| c.csv).collect();
    write_csv_fields(
        path,
        &header,
        rows.iter().map(|r| {
            R::COLUMNS
                .iter()
                .map(|c| csv_field(&(c.value)(r)))
                .collect::<Vec<_>>()
        }),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Row {
        name: &'static str,
        x: f64,
        n: usize,
        missing: Option<f64>,
    }

    impl Table for Row {
        const COLUMNS: &'static [Column<Self>] = &[
            Column {
                csv: "name",
                head: "name",
                width: -6,
                shown: Shown::Plain,
                value: |r| r.name.into(),
            },
            Column {
                csv: "x_rel",
                head: "x",
                width: 8,
                shown: Shown::SignedPercent(2),
                value: |r| r.x.into(),
            },
            Column {
                csv: "n",
                head: "n",
                width: 3,
                shown: Shown::Plain,
                value: |r| r.n.into(),
            },
            Column {
                csv: "missing_s",
                head: "m",
                width: 2,
                shown: Shown::Fixed(1),
                value: |r| r.missing.into(),
            },
        ];
    }

    #[test]
    fn the_terminal_rounds_and_the_csv_keeps_every_digit() {
        let row = Row {
            name: "a",
            x: 0.012345678901234567,
            n: 7,
            missing: None,
        };
        assert_eq!(header::<Row>(), "name          x   n  m");
        assert_eq!(line(&row), "a        +1.23%   7  -");
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.csv");
        write_csv(&path, &[row]).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(text, "name,x_rel,n,missing_s\na,0.012345678901234567,7,\n");
        let back: f64 = "0.012345678901234567".parse().unwrap();
        assert_eq!(back, 0.012345678901234567);
    }
}
