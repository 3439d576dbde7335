//! `--set KEY=VALUE` overrides, applied to the parsed TOML table before validation.

use super::ConfigError;

/// Applies `KEY=VALUE`: the value is read as a TOML value (number, boolean, array,
/// quoted string), or taken as a bare string when it is not one.
pub(super) fn apply_override(table: &mut toml::Table, arg: &str) -> Result<(), ConfigError> {
    let (key, raw) = arg
        .split_once('=')
        .ok_or_else(|| ConfigError::BadOverride(arg.to_string()))?;
    let key = key.trim();
    if key.is_empty() || key.split('.').any(str::is_empty) {
        return Err(ConfigError::BadOverride(arg.to_string()));
    }
    let value = match format!("v = {raw}").parse::<toml::Table>() {
        Ok(mut t) => t
            .remove("v")
            .unwrap_or_else(|| toml::Value::String(raw.to_string())),
        Err(_) if looks_like_integer(raw.trim()) => {
            return Err(ConfigError::key(
                key,
                format!(
                    "{} is out of range: configuration integers are at most {} (2^63 - 1) \
                     and at least {}",
                    raw.trim(),
                    i64::MAX,
                    i64::MIN
                ),
            ));
        }
        Err(_) => toml::Value::String(raw.trim().to_string()),
    };
    let parts: Vec<&str> = key.split('.').collect();
    let (last, parents) = parts
        .split_last()
        .ok_or_else(|| ConfigError::BadOverride(arg.to_string()))?;
    let mut cursor = table;
    let mut walked = String::new();
    for part in parents {
        if !walked.is_empty() {
            walked.push('.');
        }
        walked.push_str(part);
        let entry = cursor
            .entry(part.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        cursor = entry.as_table_mut().ok_or_else(|| {
            ConfigError::key(&walked, "is not a table, cannot set a key inside it")
        })?;
    }
    cursor.insert(last.to_string(), value);
    Ok(())
}

/// Whether `s` is written as a decimal integer (optional sign, digits, `_` separators), so
/// that a failed parse means it is out of range rather than a bare string.
fn looks_like_integer(s: &str) -> bool {
    let digits = s.strip_prefix(['+', '-']).unwrap_or(s);
    digits.starts_with(|c: char| c.is_ascii_digit())
        && digits.chars().all(|c| c.is_ascii_digit() || c == '_')
}
