//! The `--set key=value` overrides, applied to a parsed TOML tree before validation.

use std::collections::BTreeMap;

use super::ConfigError;

/// Apply one `key.path=value` override to a parsed TOML tree.
///
/// Paths use `.` for tables and `[i]` for array entries (`team[1].count`). The value is parsed
/// as TOML (`0.3`, `true`, `[1, 2]`, `"text"`); a bare word is taken as a string.
pub fn apply_override(root: &mut toml::Value, o: &str) -> Result<(), ConfigError> {
    let (key, raw) = o
        .split_once('=')
        .ok_or_else(|| ConfigError::new(o, "an override is key=value, e.g. comms.loss=0.3"))?;
    let key = key.trim();
    let raw = raw.trim();
    let value: toml::Value = match toml::from_str::<BTreeMap<String, toml::Value>>(&format!("v = {raw}")) {
        Ok(mut t) => t.remove("v").unwrap_or(toml::Value::String(raw.to_string())),
        Err(_) => toml::Value::String(raw.to_string()),
    };
    let mut segments: Vec<Segment> = Vec::new();
    for part in key.split('.') {
        let (name, rest) = match part.find('[') {
            Some(i) => (&part[..i], &part[i..]),
            None => (part, ""),
        };
        if name.is_empty() {
            return Err(ConfigError::new(key, "empty key segment"));
        }
        segments.push(Segment::Key(name.to_string()));
        let mut rest = rest;
        while let Some(r) = rest.strip_prefix('[') {
            let (idx, tail) = r
                .split_once(']')
                .ok_or_else(|| ConfigError::new(key, "unclosed `[` in key"))?;
            let i: usize = idx
                .parse()
                .map_err(|_| ConfigError::new(key, format!("`{idx}` is not an index")))?;
            segments.push(Segment::Index(i));
            rest = tail;
        }
        if !rest.is_empty() {
            return Err(ConfigError::new(key, "unexpected text after `]`"));
        }
    }
    let mut cur = root;
    let last = segments.len() - 1;
    for (n, seg) in segments.iter().enumerate() {
        let is_last = n == last;
        cur = match seg {
            Segment::Key(k) => {
                let table = cur
                    .as_table_mut()
                    .ok_or_else(|| ConfigError::new(key, format!("`{k}` is inside a non-table value")))?;
                if is_last {
                    table.insert(k.clone(), value);
                    return Ok(());
                }
                let next_is_index = matches!(segments.get(n + 1), Some(Segment::Index(_)));
                table.entry(k.clone()).or_insert_with(|| {
                    if next_is_index {
                        toml::Value::Array(Vec::new())
                    } else {
                        toml::Value::Table(toml::map::Map::new())
                    }
                })
            }
            Segment::Index(i) => {
                let arr = cur
                    .as_array_mut()
                    .ok_or_else(|| ConfigError::new(key, "indexing a value that is not an array"))?;
                let len = arr.len();
                if *i >= len {
                    return Err(ConfigError::new(
                        key,
                        format!("index {i} out of range; the array has {len} entries"),
                    ));
                }
                if is_last {
                    arr[*i] = value;
                    return Ok(());
                }
                &mut arr[*i]
            }
        };
    }
    Ok(())
}

enum Segment {
    Key(String),
    Index(usize),
}
