//! Reading a TOML file a person wrote (`pipeline.toml`, `setup.toml`,
//! `run.toml`, `synth.toml`), so that a mistake is refused where it is made
//! and said in the file's own words: the line and column, the key (with
//! its table), an unknown key's nearest known one ("did you mean
//! `exposure_s`?"), and a type in words ("a number, without quotes"),
//! where serde says `invalid type: string "30", expected f64`.

use serde::de::DeserializeOwned;

/// What is wrong with a TOML file, where.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("line {line}, column {column}{}: {message}", key.as_ref().map_or(String::new(), |k| format!(", key `{k}`")))]
pub struct TomlError {
    /// Line (from 1).
    pub line: usize,
    /// Column (from 1, in characters).
    pub column: usize,
    /// The key, with its table (`camera.fps`), when the error is on one.
    pub key: Option<String>,
    /// What is wrong, and how to put it right.
    pub message: String,
}

/// Parse `text` into `T` (whose structs refuse unknown fields); an error
/// says where and what, in words.
pub fn parse<T: DeserializeOwned>(text: &str) -> Result<T, TomlError> {
    toml::from_str(text).map_err(|e| explain(text, &e))
}

/// The parser's error made a person's.
fn explain(text: &str, e: &toml::de::Error) -> TomlError {
    let start = e.span().map_or(0, |s| s.start).min(text.len());
    let (line, column) = line_column(text, start);
    let (table, key) = key_at(text, start);
    let raw = e.message().trim().to_string();
    let full_key = match (&table, &key) {
        (Some(t), Some(k)) => Some(format!("{t}.{k}")),
        (None, Some(k)) => Some(k.clone()),
        (Some(t), None) => Some(t.clone()),
        (None, None) => None,
    };
    let message = if let Some(rest) = raw.strip_prefix("unknown field ") {
        unknown_key(rest, table.as_deref())
    } else if let Some(rest) = raw.strip_prefix("missing field ") {
        let field = rest.trim_matches('`');
        match &table {
            Some(t) => format!("missing key `{field}` in [{t}]: it is required"),
            None => format!("missing key `{field}`: it is required"),
        }
    } else if raw.starts_with("invalid type: ") || raw.starts_with("invalid value: ") {
        wrong_type(&raw, key.as_deref())
    } else {
        raw
    };
    let key = if message.starts_with("missing key") {
        table
    } else {
        full_key
    };
    TomlError {
        line,
        column,
        key,
        message,
    }
}

/// Line and column (from 1) of byte `offset` of `text`.
fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

/// The table in effect at byte `offset` of `text` (its last `[header]` or
/// `[[header]]` before it), and the key of `offset`'s line, if it holds a
/// `key = value`.
fn key_at(text: &str, offset: usize) -> (Option<String>, Option<String>) {
    let mut table = None;
    let mut key = None;
    let mut at = 0;
    for line in text.split_inclusive('\n') {
        let end = at + line.len();
        let content = line.split('#').next().unwrap_or("").trim();
        if content.starts_with('[') {
            let name = content.trim_start_matches('[').trim_end_matches(']').trim();
            if !name.is_empty() {
                table = Some(name.to_string());
            }
        }
        if offset < end || end == text.len() {
            if let Some((k, _)) = content.split_once('=') {
                key = Some(k.trim().trim_matches('"').to_string());
            }
            break;
        }
        at = end;
    }
    (table, key)
}

/// serde's "`x`, expected one of `a`, `b`" as the nearest known key.
fn unknown_key(rest: &str, table: Option<&str>) -> String {
    let mut quoted = rest.split('`').skip(1).step_by(2);
    let field = quoted.next().unwrap_or("").to_string();
    let known: Vec<&str> = quoted.collect();
    let here = table.map_or("here".to_string(), |t| format!("in [{t}]"));
    let nearest = known
        .iter()
        .map(|k| (strsim::damerau_levenshtein(&field, k), *k))
        .min()
        .filter(|(d, k)| *d <= 2.max(k.len() / 3));
    match nearest {
        Some((_, k)) => format!(
            "unknown key `{field}` {here}: did you mean `{k}`? (the keys {here}: {})",
            known.join(", ")
        ),
        None if known.is_empty() => format!("unknown key `{field}` {here}"),
        None => format!(
            "unknown key `{field}` {here}: the keys {here} are {}",
            known.join(", ")
        ),
    }
}

/// serde's "invalid type: string \"30\", expected f64" in words; `key` is
/// the value's (`camera.fps`).
fn wrong_type(raw: &str, key: Option<&str>) -> String {
    let (found, expected) = raw
        .split_once(", expected ")
        .map_or((raw, ""), |(f, e)| (f, e));
    let found = found
        .trim_start_matches("invalid type: ")
        .trim_start_matches("invalid value: ");
    let words = match expected.trim() {
        "f64" | "f32" => "a number".to_string(),
        "u8" | "u16" | "u32" | "u64" | "usize" => "a whole number, 0 or more".to_string(),
        "i8" | "i16" | "i32" | "i64" | "isize" => "a whole number".to_string(),
        "a boolean" => "true or false".to_string(),
        "a string" => "text in quotes".to_string(),
        "a sequence" => "a list in brackets, [a, b]".to_string(),
        e if e.starts_with("an array of length ") => {
            format!(
                "a list of {} numbers in brackets",
                e.trim_start_matches("an array of length ")
            )
        }
        e if e.starts_with("struct ") || e == "a map" => "a table of keys".to_string(),
        e => e.to_string(),
    };
    // A number in quotes is the commonest of these.
    let quoted_number = found
        .strip_prefix("string \"")
        .and_then(|s| s.strip_suffix('"'))
        .is_some_and(|s| s.trim().parse::<f64>().is_ok());
    match (quoted_number, key) {
        (true, Some(key)) if words.contains("number") => {
            let text = found.trim_start_matches("string ");
            let name = key.rsplit('.').next().unwrap_or(key);
            format!(
                "{text} is in quotes, which makes it text: {words} is needed, written without quotes ({name} = {})",
                text.trim_matches('"')
            )
        }
        _ => format!("{found} found where {words} is needed"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct File {
        wire: Wire,
        camera: Camera,
    }

    #[derive(Debug, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Wire {
        diameter_mm: f64,
        bits: u32,
    }

    #[derive(Debug, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Camera {
        fps: f64,
        exposure_s: Option<f64>,
    }

    fn error(text: &str) -> TomlError {
        parse::<File>(text).unwrap_err()
    }

    #[test]
    fn an_unknown_key_is_named_with_its_line_and_the_nearest_known_one() {
        let e = error(
            "[wire]\ndiameter_mm = 0.2\nbits = 10\n\n[camera]\nfps = 30.0\nexposur_s = 0.02\n",
        );
        assert_eq!((e.line, e.key.as_deref()), (7, Some("camera.exposur_s")));
        assert!(e.message.contains("did you mean `exposure_s`?"), "{e}");
        assert_eq!(
            e.to_string(),
            format!("line 7, column 1, key `camera.exposur_s`: {}", e.message)
        );
        // A misspelt required key: the misspelling, not its table's missing key.
        let e = error("[wire]\ndiamter_mm = 0.2\nbits = 10\n[camera]\nfps = 30.0\n");
        assert_eq!(e.line, 2);
        assert!(
            e.message.contains("`diamter_mm`") && e.message.contains("did you mean `diameter_mm`?"),
            "{e}"
        );
        // Nothing near: the keys there are listed.
        let e = error("[wire]\ndiameter_mm = 0.2\nbits = 10\ncolour = 3\n[camera]\nfps = 30.0\n");
        assert!(e.message.contains("are diameter_mm, bits"), "{e}");
    }

    #[test]
    fn a_type_is_said_in_words_and_a_quoted_number_as_such() {
        let e = error("[wire]\ndiameter_mm = 0.2\nbits = 10\n[camera]\nfps = \"30\"\n");
        assert_eq!((e.line, e.key.as_deref()), (5, Some("camera.fps")));
        assert_eq!(
            e.message,
            "\"30\" is in quotes, which makes it text: a number is needed, written without quotes (fps = 30)"
        );
        let e = error("[wire]\ndiameter_mm = 0.2\nbits = -1\n[camera]\nfps = 30.0\n");
        assert!(e.message.contains("a whole number, 0 or more"), "{e}");
        assert_eq!(e.key.as_deref(), Some("wire.bits"));
    }

    #[test]
    fn a_missing_key_names_its_table_and_a_broken_line_its_place() {
        let e = error("[wire]\nbits = 10\n[camera]\nfps = 30.0\n");
        assert_eq!(
            e.message,
            "missing key `diameter_mm` in [wire]: it is required"
        );
        assert_eq!(e.key.as_deref(), Some("wire"));
        let e = error("[wire]\ndiameter_mm = \n");
        assert_eq!(e.line, 2);
    }
}
