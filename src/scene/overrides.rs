//! `--set KEY=VALUE` overrides, applied to the parsed document before it is checked.
//!
//! `KEY` is a dotted path: table keys, array indices and `*` for every element of an array
//! (`spring.0.ks`, `spring.*.ks`, `gravity`, `integrator.dt`, `particle.2.x.1`); `spring[0].ks` is
//! accepted too. `VALUE` is read as a TOML value (`1e6`, `[0, 0, -1]`, `true`, `"rk4"`), and taken as
//! a string when it is not one (`rk4`). Every table and array element on the way must exist; the
//! last key may be new in an existing table (to set an optional key such as `kd`), and is then
//! checked like any key of the file (a misspelt key is an unknown key).

use toml::Value;

/// Reads an override's `VALUE` as a TOML value, falling back to a string.
pub fn parse_value(text: &str) -> Value {
    let doc = format!("value = {text}");
    match toml::from_str::<toml::Table>(&doc) {
        Ok(mut t) => t
            .remove("value")
            .unwrap_or_else(|| Value::String(text.to_string())),
        Err(_) => Value::String(text.to_string()),
    }
}

/// Applies one `KEY=VALUE` assignment to `doc`. The error names the key.
pub fn apply_override(doc: &mut Value, assignment: &str) -> Result<(), String> {
    apply(doc, assignment).map_err(|(key, message)| format!("{key}: {message}"))
}

/// Sets the value at the dotted path `key` (see the module documentation) to `value`. The error
/// names the key.
pub fn set_path(doc: &mut Value, key: &str, value: Value) -> Result<(), String> {
    set(doc, key, value).map_err(|message| format!("{key}: {message}"))
}

/// [`apply_override`], with the key and the message apart.
pub(crate) fn apply(doc: &mut Value, assignment: &str) -> Result<(), (String, String)> {
    let (key, value) = assignment
        .split_once('=')
        .ok_or_else(|| (assignment.to_string(), "expected KEY=VALUE".to_string()))?;
    let key = key.trim();
    set(doc, key, parse_value(value.trim())).map_err(|m| (key.to_string(), m))
}

fn set(doc: &mut Value, key: &str, value: Value) -> Result<(), String> {
    let segments = parse_path(key)?;
    let segments: Vec<&str> = segments.iter().map(String::as_str).collect();
    set_in(doc, &segments, 0, &value)
}

/// The segments of a `--set` path: `a.b.0.c`, `a.*.c`, `a[0].c`, `a[*].c`, `a.x[2]`. Anything
/// else (an empty segment, an unclosed or stray bracket, a bracket after a dot, a character other
/// than letters, digits, `_`, `-`) is an error that says what is wrong.
pub fn parse_path(key: &str) -> Result<Vec<String>, String> {
    const FORMS: &str = "expected a dotted path such as spring.0.ks, spring.*.ks or spring[0].ks";
    let bare = |c: char| c.is_ascii_alphanumeric() || c == '_' || c == '-';
    let mut out = Vec::new();
    for part in key.split('.') {
        let (name, mut rest) = part.split_at(part.find('[').unwrap_or(part.len()));
        if name.is_empty() {
            return Err(format!("malformed key: an empty name ({FORMS})"));
        }
        if name != "*" && !name.chars().all(bare) {
            return Err(format!("malformed key: `{name}` is not a name ({FORMS})"));
        }
        out.push(name.to_string());
        while !rest.is_empty() {
            let close = rest
                .find(']')
                .ok_or_else(|| format!("malformed key: `[` without `]` ({FORMS})"))?;
            let inner = &rest[1..close];
            if !(inner == "*" || (!inner.is_empty() && inner.chars().all(|c| c.is_ascii_digit()))) {
                return Err(format!(
                    "malformed key: `[{inner}]` is not an index or `[*]` ({FORMS})"
                ));
            }
            out.push(inner.to_string());
            rest = &rest[close + 1..];
            if !rest.is_empty() && !rest.starts_with('[') {
                return Err(format!(
                    "malformed key: `{rest}` after `]` (a `.` or another `[index]` must follow; {FORMS})"
                ));
            }
        }
    }
    Ok(out)
}

fn set_in(cur: &mut Value, segments: &[&str], depth: usize, value: &Value) -> Result<(), String> {
    let seg = segments[depth];
    let last = depth + 1 == segments.len();
    let here = if depth == 0 {
        "the scene".to_string()
    } else {
        format!("`{}`", segments[..depth].join("."))
    };
    match cur {
        Value::Table(t) => {
            if seg == "*" {
                return Err(format!(
                    "`*` selects every element of an array, but {here} is a table"
                ));
            }
            if last {
                t.insert(seg.to_string(), value.clone());
                return Ok(());
            }
            match t.get_mut(seg) {
                Some(next) => set_in(next, segments, depth + 1, value),
                None => Err(format!("`{}` does not exist", segments[..=depth].join("."))),
            }
        }
        Value::Array(a) => {
            let targets: Vec<usize> = if seg == "*" {
                (0..a.len()).collect()
            } else {
                let i: usize = seg
                    .parse()
                    .map_err(|_| format!("{here} is an array: expected an index or `*`, found `{seg}`"))?;
                if i >= a.len() {
                    return Err(format!(
                        "{here} has {} elements (numbered from 0), so `{}` does not exist",
                        a.len(),
                        segments[..=depth].join(".")
                    ));
                }
                vec![i]
            };
            for i in targets {
                if last {
                    a[i] = value.clone();
                } else {
                    set_in(&mut a[i], segments, depth + 1, value)?;
                }
            }
            Ok(())
        }
        other => Err(format!(
            "{here} is {}, so `{}` does not exist",
            super::raw::type_name(other),
            segments[..=depth].join(".")
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::parse_path;

    #[test]
    fn accepts_the_documented_forms() {
        for (key, want) in [
            ("spring.0.ks", vec!["spring", "0", "ks"]),
            ("spring.*.ks", vec!["spring", "*", "ks"]),
            ("spring[0].ks", vec!["spring", "0", "ks"]),
            ("spring[*].ks", vec!["spring", "*", "ks"]),
            ("particle[1].x[2]", vec!["particle", "1", "x", "2"]),
            ("gravity", vec!["gravity"]),
            (
                "cloth.0.stretch_energy.ks_u",
                vec!["cloth", "0", "stretch_energy", "ks_u"],
            ),
        ] {
            assert_eq!(parse_path(key).unwrap(), want, "{key}");
        }
    }

    #[test]
    fn set_malformed_keys_are_refused() {
        for key in [
            "spring[0.ks",
            "spring[0]]].ks",
            "spring]0[.ks",
            "spring[].ks",
            "spring[a].ks",
            "spring.[0].ks",
            "[0].ks",
            "spring..ks",
            "spring.0.ks.",
            "spring[0]x.ks",
            "spr ing.0.ks",
            "",
        ] {
            assert!(
                parse_path(key).is_err(),
                "{key} was accepted as {:?}",
                parse_path(key)
            );
        }
    }
}
