//! CSV rows as the training and selection logs write them (RFC 4180): a field holding a
//! comma, a quote or a line break is quoted, its quotes doubled. Only names (a map file's
//! `name` may hold a comma) ever need it; numbers and the logs' own words never do.

use std::borrow::Cow;

/// `s` as one CSV field.
pub fn field(s: &str) -> Cow<'_, str> {
    if s.contains([',', '"', '\n', '\r']) {
        Cow::Owned(format!("\"{}\"", s.replace('"', "\"\"")))
    } else {
        Cow::Borrowed(s)
    }
}

/// The fields of one row (a line without its line break), quotes undone. `None` when a
/// quoted field is not closed, or its closing quote is followed by more than a comma.
pub fn fields(row: &str) -> Option<Vec<Cow<'_, str>>> {
    let mut out = Vec::new();
    let mut rest = row;
    loop {
        if let Some(quoted) = rest.strip_prefix('"') {
            let mut value = String::new();
            let mut chars = quoted.char_indices();
            let end = loop {
                match chars.next()? {
                    (i, '"') if quoted[i + 1..].starts_with('"') => {
                        value.push('"');
                        chars.next();
                    }
                    (i, '"') => break i + 1,
                    (_, c) => value.push(c),
                }
            };
            out.push(Cow::Owned(value));
            match quoted[end..].strip_prefix(',') {
                Some(r) => rest = r,
                None if quoted[end..].is_empty() => return Some(out),
                None => return None,
            }
        } else {
            match rest.split_once(',') {
                Some((f, r)) => {
                    out.push(Cow::Borrowed(f));
                    rest = r;
                }
                None => {
                    out.push(Cow::Borrowed(rest));
                    return Some(out);
                }
            }
        }
    }
}

/// A row as an error quotes it: its first 80 characters (a broken log line can be long).
pub fn excerpt(row: &str) -> String {
    match row.char_indices().nth(80) {
        Some((i, _)) => format!("{:?}…", &row[..i]),
        None => format!("{row:?}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plain_fields_are_written_as_they_are() {
        assert!(matches!(field("Env-2"), Cow::Borrowed("Env-2")));
        assert_eq!(fields("1,Env-2,,x").unwrap(), ["1", "Env-2", "", "x"]);
    }

    #[test]
    fn a_name_with_commas_or_quotes_round_trips() {
        for name in ["Room, big", "say \"hi\"", "a,\"b\",c", ",", "\"", "end\""] {
            let row = format!("3,{},reach", field(name));
            assert_eq!(fields(&row).unwrap(), ["3", name, "reach"], "{row}");
        }
    }

    #[test]
    fn broken_quotes_are_refused() {
        assert_eq!(fields("1,\"open"), None);
        assert_eq!(fields("1,\"a\"b,2"), None);
    }

    #[test]
    fn an_excerpt_is_at_most_80_characters_and_cut_on_a_character() {
        assert_eq!(excerpt("1,a"), "\"1,a\"");
        let long = "é".repeat(200);
        assert_eq!(excerpt(&long), format!("\"{}\"…", "é".repeat(80)));
    }
}
