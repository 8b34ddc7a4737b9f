//! Finding the line and dotted key of a configuration error in the TOML text.
//!
//! `toml` reports a byte span for parse errors but not the key path, and our own
//! validation knows the key path but not the line; both are recovered here from
//! the span-preserving document tree (`toml::de::DeTable`).

use std::ops::Range;

use toml::de::{DeTable, DeValue};

use super::ConfigError;

/// 1-based (line, column) of a byte offset.
fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = &text[..text.floor_char_boundary(offset)];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

/// Deepest dotted key whose key or value span contains `offset`.
fn key_at(table: &DeTable<'_>, offset: usize, prefix: &str) -> Option<String> {
    for (key, value) in table.iter() {
        let name = if prefix.is_empty() {
            key.get_ref().to_string()
        } else {
            format!("{prefix}.{}", key.get_ref())
        };
        let in_key = key.span().contains(&offset);
        let in_value = value.span().contains(&offset);
        if let DeValue::Table(inner) = value.get_ref()
            && let Some(deeper) = key_at(inner, offset, &name)
        {
            return Some(deeper);
        }
        if in_key || in_value {
            return Some(name);
        }
    }
    None
}

/// Span of the dotted key `path` in the document, if written there.
fn span_of_key(table: &DeTable<'_>, path: &str) -> Option<Range<usize>> {
    let (head, rest) = match path.split_once('.') {
        Some((h, r)) => (h, Some(r)),
        None => (path, None),
    };
    // `name[i]`: element i of an array (of tables), e.g. `cameras[1].fx`.
    let (head, index) = match head.strip_suffix(']').and_then(|h| h.split_once('[')) {
        Some((name, i)) => (name, i.parse::<usize>().ok()),
        None => (head, None),
    };
    let (key, value) = table.iter().find(|(k, _)| k.get_ref().as_ref() == head)?;
    if let (Some(i), DeValue::Array(items)) = (index, value.get_ref()) {
        let Some(item) = items.get(i) else {
            return Some(key.span());
        };
        return match (rest, item.get_ref()) {
            (Some(rest), DeValue::Table(inner)) => span_of_key(inner, rest).or(Some(item.span())),
            _ => Some(item.span()),
        };
    }
    match (rest, value.get_ref()) {
        (None, _) => Some(key.span()),
        (Some(rest), DeValue::Table(inner)) => span_of_key(inner, rest).or(Some(key.span())),
        (Some(_), _) => Some(key.span()),
    }
}

/// 1-based line of the dotted key `path`, or of its nearest written parent table.
pub(super) fn line_of_key(text: &str, path: &str) -> Option<usize> {
    let doc = DeTable::parse(text).ok()?;
    let mut candidate = path;
    loop {
        if let Some(span) = span_of_key(doc.get_ref(), candidate) {
            return Some(line_column(text, span.start).0);
        }
        candidate = candidate.rsplit_once('.')?.0;
    }
}

/// Turns a `toml` deserialization error into a [`ConfigError::Parse`] with line and key.
pub(super) fn parse_error(text: &str, file: &str, error: &toml::de::Error) -> ConfigError {
    let span = error.span().unwrap_or(0..0);
    let (line, column) = line_column(text, span.start);
    let key = DeTable::parse(text)
        .ok()
        .and_then(|doc| key_at(doc.get_ref(), span.start, ""));
    let key_text = key
        .as_ref()
        .map_or(String::new(), |k| format!("key `{k}`: "));
    ConfigError::Parse {
        file: file.to_string(),
        line,
        column,
        key,
        message: error.message().trim().to_string(),
        key_text,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_lines_of_nested_keys() {
        let text = "[a]\nx = 1\n\n[a.b]\ny = 2\n";
        assert_eq!(line_of_key(text, "a.x"), Some(2));
        assert_eq!(line_of_key(text, "a.b.y"), Some(5));
        // Not written: falls back to the parent table's line.
        assert_eq!(line_of_key(text, "a.b.z"), Some(4));
        assert_eq!(line_of_key(text, "q"), None);
    }

    #[test]
    fn finds_lines_of_array_elements() {
        let text = "[[cams]]\nname = \"a\"\n\n[[cams]]\nname = \"b\"\nfx = 3\n[r]\nq = [1,\n 2]\n";
        assert_eq!(line_of_key(text, "cams[1].fx"), Some(6));
        assert_eq!(line_of_key(text, "cams[0].name"), Some(2));
        assert_eq!(line_of_key(text, "r.q[1]"), Some(9));
    }

    #[test]
    fn line_column_counts_from_one() {
        assert_eq!(line_column("ab\ncd", 0), (1, 1));
        assert_eq!(line_column("ab\ncd", 4), (2, 2));
    }
}
