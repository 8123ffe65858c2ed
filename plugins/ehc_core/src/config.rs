//! Configuration rules shared by every plugin: TOML files, layered, strictly checked.
//!
//! A run's configuration is `configs/default.toml` (every parameter, with its unit and source)
//! overlaid by a scenario file that names only what it changes. Tables merge key by key; any other
//! value (arrays included) in the overlay replaces the base value. A table whose variant key
//! ([`VARIANT_KEYS`], e.g. `shape`) the overlay changes is replaced whole.
//!
//! Each section is a `serde` struct with `deny_unknown_fields`; [`load_layered`] reports
//! * unknown keys and wrong types with the dotted key path and the file at fault, and
//! * out-of-range values through each section's [`Validate`] impl, all of them at once.
use std::fmt;
use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;

/// One problem found in a configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfigIssue {
    /// Dotted key path, e.g. `sim.drone.mass_kg`.
    pub key: String,
    /// What is wrong.
    pub message: String,
}

/// A configuration that could not be used. Its `Display` names the file and every key at fault.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read config file {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The file was refused before parsing (too large, not text).
    #[error(transparent)]
    Refused(#[from] crate::limits::LimitError),
    /// The file is not valid TOML.
    #[error("{path} is not valid TOML: {message}")]
    Syntax {
        /// The file.
        path: PathBuf,
        /// The parser's message (with line and column).
        message: String,
    },
    /// A key is unknown, missing or of the wrong type.
    #[error("{path}: key `{key}`: {message}")]
    Schema {
        /// The file at fault.
        path: PathBuf,
        /// Dotted key path.
        key: String,
        /// What is wrong.
        message: String,
    },
    /// Values out of their allowed range.
    #[error("{path}: {}", format_issues(.issues))]
    Invalid {
        /// The file that set the values (the overlay when there is one).
        path: PathBuf,
        /// Every problem found.
        issues: Vec<ConfigIssue>,
    },
}

fn format_issues(issues: &[ConfigIssue]) -> String {
    issues.iter().map(|i| format!("key `{}`: {}", i.key, i.message)).collect::<Vec<_>>().join("; ")
}

/// Range and consistency checks of a config section.
pub trait Validate {
    /// Report every problem to `v`; keys are relative to the section (`v` adds its prefix).
    fn validate(&self, v: &mut Validator);
}

/// Collects [`ConfigIssue`]s under a key prefix.
#[derive(Debug, Default)]
pub struct Validator {
    prefix: String,
    issues: Vec<ConfigIssue>,
}

impl Validator {
    /// An empty validator at the root.
    pub fn new() -> Self {
        Self::default()
    }

    /// Validate `section` with its keys under `name` (e.g. `"sim.drone"`).
    pub fn section(&mut self, name: &str, section: &impl Validate) {
        let full = self.key(name);
        let saved = std::mem::replace(&mut self.prefix, full);
        section.validate(self);
        self.prefix = saved;
    }

    fn key(&self, key: &str) -> String {
        if self.prefix.is_empty() { key.to_string() } else { format!("{}.{key}", self.prefix) }
    }

    /// Record a problem with `key`.
    pub fn fail(&mut self, key: &str, message: impl fmt::Display) {
        self.issues.push(ConfigIssue { key: self.key(key), message: message.to_string() });
    }

    /// `value` must be finite and within `[min, max]`.
    pub fn range(&mut self, key: &str, value: f64, min: f64, max: f64) {
        if !value.is_finite() || value < min || value > max {
            self.fail(key, format!("{value} is out of range [{min}, {max}]"));
        }
    }

    /// `value` must be finite and strictly greater than `min`.
    pub fn above(&mut self, key: &str, value: f64, min: f64) {
        if !value.is_finite() || value <= min {
            self.fail(key, format!("{value} must be greater than {min}"));
        }
    }

    /// How many problems have been found so far.
    pub fn issue_count(&self) -> usize {
        self.issues.len()
    }

    /// The problems found so far.
    pub fn into_issues(self) -> Vec<ConfigIssue> {
        self.issues
    }
}

/// Read and parse one TOML file into a table.
pub fn read_table(path: &Path) -> Result<toml::Table, ConfigError> {
    if !path.exists() {
        let source = std::io::Error::new(std::io::ErrorKind::NotFound, "no such file");
        return Err(ConfigError::Read { path: path.to_path_buf(), source });
    }
    let text = crate::limits::read_text_bounded(path, crate::limits::MAX_CONFIG_BYTES)?;
    text.parse::<toml::Table>()
        .map_err(|e| ConfigError::Syntax { path: path.to_path_buf(), message: e.to_string() })
}

/// Keys that name the variant of a tagged table (e.g. `shape = "circle"`): when an overlay
/// changes one, its table replaces the base's whole, since the other keys belong to the old variant.
pub const VARIANT_KEYS: [&str; 2] = ["shape", "kind"];

/// Merge `overlay` into `base`: tables recursively (unless the overlay changes a variant key),
/// everything else replaced.
pub fn merge_tables(base: &mut toml::Table, overlay: toml::Table) {
    for (key, value) in overlay {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) if !changes_variant(b, &o) => {
                merge_tables(b, o)
            }
            (_, v) => {
                base.insert(key, v);
            }
        }
    }
}

fn changes_variant(base: &toml::Table, overlay: &toml::Table) -> bool {
    VARIANT_KEYS.iter().any(|k| overlay.get(*k).is_some_and(|v| base.get(*k) != Some(v)))
}

/// Deserialize `table` into `T`, naming `path` and the key path on failure.
pub fn from_table<T: DeserializeOwned>(table: toml::Table, path: &Path) -> Result<T, ConfigError> {
    let value = toml::Value::Table(table);
    serde_path_to_error::deserialize(value).map_err(|e| {
        let key = e.path().to_string();
        ConfigError::Schema {
            path: path.to_path_buf(),
            key: if key == "." { "(top level)".into() } else { key },
            message: e.into_inner().to_string(),
        }
    })
}

/// Load `base`, overlay `overlay` if given, deserialize and validate.
///
/// Errors name the file at fault: `base` if it alone is wrong, otherwise the overlay.
pub fn load_layered<T: DeserializeOwned + Validate>(
    base: &Path,
    overlay: Option<&Path>,
) -> Result<T, ConfigError> {
    let mut table = read_table(base)?;
    // The base must be complete and valid on its own, so any later error is the overlay's.
    let base_cfg: T = from_table(table.clone(), base)?;
    let Some(overlay) = overlay else {
        check(&base_cfg, base)?;
        return Ok(base_cfg);
    };
    merge_tables(&mut table, read_table(overlay)?);
    let cfg: T = from_table(table, overlay)?;
    check(&cfg, overlay)?;
    Ok(cfg)
}

fn check<T: Validate>(cfg: &T, path: &Path) -> Result<(), ConfigError> {
    let mut v = Validator::new();
    cfg.validate(&mut v);
    let issues = v.into_issues();
    if issues.is_empty() { Ok(()) } else { Err(ConfigError::Invalid { path: path.to_path_buf(), issues }) }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Inner {
        mass_kg: f64,
        name: String,
    }
    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Root {
        drone: Inner,
    }
    impl Validate for Root {
        fn validate(&self, v: &mut Validator) {
            struct D<'a>(&'a Inner);
            impl Validate for D<'_> {
                fn validate(&self, v: &mut Validator) {
                    v.range("mass_kg", self.0.mass_kg, 0.1, 50.0);
                }
            }
            v.section("drone", &D(&self.drone));
        }
    }

    fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    fn tmpdir(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("ehc-config-test-{tag}-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn overlay_overrides_base() {
        let d = tmpdir("ok");
        let base = write(&d, "base.toml", "[drone]\nmass_kg = 2.0\nname = \"a\"\n");
        let over = write(&d, "over.toml", "[drone]\nmass_kg = 3.5\n");
        let cfg: Root = load_layered(&base, Some(&over)).unwrap();
        assert_eq!(cfg.drone.mass_kg, 3.5);
        assert_eq!(cfg.drone.name, "a");
    }

    #[test]
    fn changing_a_variant_replaces_the_table() {
        let mut base: toml::Table = "[a]\nshape = 'circle'\nradius_m = 5.0\n".parse().unwrap();
        let over: toml::Table = "[a]\nshape = 'polygon'\nvertices_m = [[0.0, 0.0]]\n".parse().unwrap();
        merge_tables(&mut base, over);
        let a = base["a"].as_table().unwrap();
        assert!(a.get("radius_m").is_none());
        assert_eq!(a["shape"].as_str(), Some("polygon"));
        let mut base: toml::Table = "[a]\nshape = 'circle'\nradius_m = 5.0\n".parse().unwrap();
        merge_tables(&mut base, "[a]\nshape = 'circle'\nradius_m = 7.0\n".parse().unwrap());
        assert_eq!(base["a"]["radius_m"].as_float(), Some(7.0));
    }

    #[test]
    fn errors_name_key_and_file() {
        let d = tmpdir("bad");
        let base = write(&d, "base.toml", "[drone]\nmass_kg = 2.0\nname = \"a\"\n");
        let cases = [
            ("unknown.toml", "[drone]\nmas_kg = 3.0\n", "drone"),
            ("type.toml", "[drone]\nmass_kg = \"heavy\"\n", "drone.mass_kg"),
            ("range.toml", "[drone]\nmass_kg = 900.0\n", "drone.mass_kg"),
        ];
        for (file, text, key) in cases {
            let over = write(&d, file, text);
            let err = load_layered::<Root>(&base, Some(&over)).unwrap_err().to_string();
            assert!(err.contains(file), "{err}");
            assert!(err.contains(key), "{err}");
        }
        let unknown = write(&d, "u2.toml", "[drone]\nmas_kg = 3.0\n");
        let err = load_layered::<Root>(&base, Some(&unknown)).unwrap_err().to_string();
        assert!(err.contains("mas_kg"), "{err}");
        let syntax = write(&d, "syntax.toml", "[drone\n");
        let err = load_layered::<Root>(&base, Some(&syntax)).unwrap_err().to_string();
        assert!(err.contains("syntax.toml") && err.contains("TOML"), "{err}");
        let missing = d.join("nope.toml");
        let err = load_layered::<Root>(&base, Some(&missing)).unwrap_err().to_string();
        assert!(err.contains("nope.toml"), "{err}");
    }
}
