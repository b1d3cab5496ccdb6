//! Configuration in two stages: raw TOML documents (`Raw*`, serde, every field defaulted, unknown
//! keys refused), then validated, typed configs whose invariants the rest of the code relies on.
//!
//! Defaults are embedded: no file is needed. Every key is documented in `config/README.md`.

pub mod daemon;
pub mod plant;

#[cfg(test)]
mod key_docs;

use handeye_contract::ipc::IpcSettings;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Errors while loading a configuration.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{file}: cannot read config: {cause}")]
    Io {
        /// File path.
        file: String,
        /// OS error.
        cause: std::io::Error,
    },
    /// TOML syntax error, unknown key or wrong type (the message names line, column and key).
    #[error("{file}: {reason}")]
    Parse {
        /// File path.
        file: String,
        /// Parser message.
        reason: String,
    },
    /// A value is out of range or inconsistent.
    #[error("{file}: key `{key}`: {reason}")]
    Invalid {
        /// File path (or `<defaults>`).
        file: String,
        /// Dotted key, e.g. `generator.d1`.
        key: String,
        /// Why.
        reason: String,
    },
}

/// Parses TOML text into a raw document; `file` names it in errors. A value the raw document
/// refuses (a wrong type, or a string that is none of an enum's accepted values) is reported
/// with its dotted key, e.g. "key `servo.trigger`: ... unknown variant `sometimes`, expected one
/// of `fixed-rate`, `frame`, `lockstep`".
pub fn parse_toml<T: for<'de> Deserialize<'de>>(text: &str, file: &str) -> Result<T, ConfigError> {
    toml::from_str(text).map_err(|e| {
        let msg = e.to_string().trim_end().replace('\n', "\n  ");
        let key = e.span().and_then(|span| key_at(text, span));
        ConfigError::Parse {
            file: file.into(),
            reason: match key {
                Some(k) => format!("key `{k}`: {msg}"),
                None => msg,
            },
        }
    })
}

/// The dotted key whose value (or key) spans `span` in the TOML `text`, when the text parses as
/// TOML at all (e.g. `mapping.controller`, `targets[2].time_s`).
fn key_at(text: &str, span: std::ops::Range<usize>) -> Option<String> {
    use toml::de::{DeTable, DeValue};
    let within = |outer: std::ops::Range<usize>| outer.start <= span.start && span.end <= outer.end;
    fn walk_value(
        v: &DeValue<'_>,
        path: &mut String,
        within: &dyn Fn(std::ops::Range<usize>) -> bool,
    ) -> bool {
        match v {
            DeValue::Table(t) => walk_table(t, path, within),
            DeValue::Array(a) => {
                let len = path.len();
                for (i, item) in a.iter().enumerate() {
                    path.push_str(&format!("[{i}]"));
                    if walk_value(item.get_ref(), path, within)
                        || (!matches!(item.get_ref(), DeValue::Table(_)) && within(item.span()))
                    {
                        return true;
                    }
                    path.truncate(len);
                }
                false
            }
            _ => false,
        }
    }
    fn walk_table(
        t: &DeTable<'_>,
        path: &mut String,
        within: &dyn Fn(std::ops::Range<usize>) -> bool,
    ) -> bool {
        for (k, v) in t.iter() {
            let len = path.len();
            if !path.is_empty() {
                path.push('.');
            }
            path.push_str(k.get_ref());
            if within(k.span()) || walk_value(v.get_ref(), path, within) {
                return true;
            }
            if !matches!(v.get_ref(), DeValue::Table(_) | DeValue::Array(_)) && within(v.span()) {
                return true;
            }
            path.truncate(len);
        }
        false
    }
    let doc = DeTable::parse(text).ok()?;
    let mut path = String::new();
    walk_table(doc.get_ref(), &mut path, &within).then_some(path)
}

/// Reads a TOML file into a raw document.
pub fn read_toml<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T, ConfigError> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
        file: file.clone(),
        cause: source,
    })?;
    parse_toml(&text, &file)
}

/// A helper that builds [`ConfigError::Invalid`] for one file.
#[derive(Debug, Clone)]
pub struct Check {
    /// File being validated.
    pub file: String,
}

impl Check {
    /// New checker for `file`.
    pub fn new(file: &str) -> Self {
        Self { file: file.into() }
    }
    /// An error for `key`.
    pub fn err(&self, key: &str, reason: impl Into<String>) -> ConfigError {
        ConfigError::Invalid {
            file: self.file.clone(),
            key: key.into(),
            reason: reason.into(),
        }
    }
    /// `v` must be finite and within `[lo, hi]`.
    pub fn range(&self, key: &str, v: f64, lo: f64, hi: f64) -> Result<f64, ConfigError> {
        if !v.is_finite() {
            return Err(self.err(key, "value is not finite"));
        }
        if v < lo || v > hi {
            return Err(self.err(key, format!("{v} is outside [{lo}, {hi}]")));
        }
        Ok(v)
    }
    /// `v` must be finite and > 0 and <= hi.
    pub fn positive(&self, key: &str, v: f64, hi: f64) -> Result<f64, ConfigError> {
        if !v.is_finite() {
            return Err(self.err(key, "value is not finite"));
        }
        if v <= 0.0 || v > hi {
            return Err(self.err(key, format!("{v} must be > 0 and <= {hi}")));
        }
        Ok(v)
    }
    /// Every component finite and within `[lo, hi]`.
    pub fn vec3(&self, key: &str, v: [f64; 3], lo: f64, hi: f64) -> Result<[f64; 3], ConfigError> {
        for (i, x) in v.iter().enumerate() {
            self.range(&format!("{key}[{i}]"), *x, lo, hi)?;
        }
        Ok(v)
    }
}

/// `[ipc]`: where the processes meet. Shared by all three binaries.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RawIpc {
    /// Prefix of every service name.
    pub service_prefix: String,
    /// iceoryx2 resource-name prefix (`global.prefix`).
    pub iceoryx2_prefix: String,
    /// iceoryx2 root directory; empty = iceoryx2 default.
    pub iceoryx2_root: String,
}

impl Default for RawIpc {
    fn default() -> Self {
        let d = IpcSettings::default();
        Self {
            service_prefix: d.service_prefix,
            iceoryx2_prefix: d.iceoryx2_prefix,
            iceoryx2_root: d.iceoryx2_root,
        }
    }
}

impl RawIpc {
    /// Validates the section.
    pub fn validate(&self, c: &Check) -> Result<IpcSettings, ConfigError> {
        let ok_chars = |s: &str| {
            s.chars()
                .all(|ch| ch.is_ascii_alphanumeric() || "_-/.".contains(ch))
        };
        if self.service_prefix.is_empty() || !ok_chars(&self.service_prefix) {
            return Err(c.err(
                "ipc.service_prefix",
                "must be non-empty and use only letters, digits, '_', '-', '.', '/'",
            ));
        }
        if self.iceoryx2_prefix.is_empty()
            || !self
                .iceoryx2_prefix
                .chars()
                .all(|ch| ch.is_ascii_alphanumeric() || "_-.".contains(ch))
        {
            return Err(c.err(
                "ipc.iceoryx2_prefix",
                "must be non-empty and use only letters, digits, '_', '-', '.'",
            ));
        }
        if !self.iceoryx2_root.is_empty() && !self.iceoryx2_root.starts_with('/') {
            return Err(c.err("ipc.iceoryx2_root", "must be an absolute path or empty"));
        }
        let s = IpcSettings {
            service_prefix: self.service_prefix.clone(),
            iceoryx2_prefix: self.iceoryx2_prefix.clone(),
            iceoryx2_root: self.iceoryx2_root.clone(),
        };
        s.iceoryx2_config().map_err(|e| {
            // The reason is the error's source (iceoryx2's own error), kept apart by IpcError.
            let reason = match std::error::Error::source(&e) {
                Some(why) => format!("{e}: {why}"),
                None => e.to_string(),
            };
            c.err("ipc", reason)
        })?;
        Ok(s)
    }
}

/// Overrides applied from the command line on top of a file (tests use these).
#[derive(Debug, Clone, Default)]
pub struct IpcOverrides {
    /// `--prefix`.
    pub service_prefix: Option<String>,
    /// `--iox-root`.
    pub iceoryx2_root: Option<String>,
}

impl IpcOverrides {
    /// Applies the overrides to a raw section.
    pub fn apply(&self, raw: &mut RawIpc) {
        if let Some(p) = &self.service_prefix {
            raw.service_prefix = p.clone();
        }
        if let Some(r) = &self.iceoryx2_root {
            raw.iceoryx2_root = r.clone();
        }
    }
}
