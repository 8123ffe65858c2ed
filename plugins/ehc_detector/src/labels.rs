//! The model's class labels: `coco_labels.txt`, one `index  name` per line.
use std::collections::BTreeMap;
use std::path::Path;

use crate::error::DetectorError;

/// COCO class id of an elephant in the model's labels.
pub const ELEPHANT_CLASS_ID: u16 = 21;

/// Class id ↔ name.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LabelMap {
    names: BTreeMap<u16, String>,
}

impl LabelMap {
    /// Reads a labels file.
    pub fn read(path: &Path) -> Result<Self, DetectorError> {
        let text = ehc_core::limits::read_text_bounded(path, ehc_core::limits::MAX_TEXT_BYTES)
            .map_err(|e| DetectorError::Labels { path: path.to_owned(), message: e.to_string() })?;
        Self::parse(&text).map_err(|message| DetectorError::Labels { path: path.to_owned(), message })
    }

    /// Parses `index  name` lines (blank lines and `#` comments skipped).
    pub fn parse(text: &str) -> Result<Self, String> {
        let mut names = BTreeMap::new();
        for (n, line) in text.lines().enumerate() {
            let line = line.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let (index, name) = line
                .split_once(char::is_whitespace)
                .ok_or_else(|| format!("line {}: expected `index name`, got `{line}`", n + 1))?;
            let index: u16 =
                index.parse().map_err(|_| format!("line {}: `{index}` is not a class index", n + 1))?;
            let name = name.trim();
            if name.is_empty() {
                return Err(format!("line {}: class {index} has no name", n + 1));
            }
            if names.insert(index, name.to_owned()).is_some() {
                return Err(format!("line {}: class {index} appears twice", n + 1));
            }
        }
        if names.is_empty() {
            return Err("no labels".into());
        }
        Ok(Self { names })
    }

    /// The name of a class id.
    pub fn name(&self, class_id: u16) -> Option<&str> {
        self.names.get(&class_id).map(String::as_str)
    }

    /// The class id of a name.
    pub fn id(&self, name: &str) -> Option<u16> {
        self.names.iter().find(|(_, n)| n.as_str() == name).map(|(&i, _)| i)
    }

    /// The ids of `names`, or the first name that is not a label.
    pub fn ids<'a>(&self, names: impl IntoIterator<Item = &'a str>) -> Result<Vec<u16>, String> {
        names.into_iter().map(|n| self.id(n).ok_or_else(|| n.to_owned())).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_labels_parse_with_elephant_at_21() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/models/coco_labels.txt");
        let labels = LabelMap::read(&path).unwrap();
        assert_eq!(labels.id("elephant"), Some(ELEPHANT_CLASS_ID));
        assert_eq!(labels.ids(["person", "car", "truck"]).unwrap(), [0, 2, 7]);
        assert_eq!(labels.name(12), Some("stop sign"));
        assert_eq!(labels.name(11), None, "COCO's ids have gaps");
        assert_eq!(labels.ids(["person", "mammoth"]), Err("mammoth".to_owned()));
    }

    #[test]
    fn malformed_labels_name_the_line() {
        assert!(LabelMap::parse("0 person\nx cat").unwrap_err().contains("line 2"));
        assert!(LabelMap::parse("0 person\n0 cat").unwrap_err().contains("twice"));
        assert!(LabelMap::parse("7").unwrap_err().contains("line 1"));
        assert!(LabelMap::parse("").is_err());
        let err = LabelMap::read(Path::new("/nonexistent/labels.txt")).unwrap_err().to_string();
        assert!(err.contains("/nonexistent/labels.txt"), "{err}");
    }
}
