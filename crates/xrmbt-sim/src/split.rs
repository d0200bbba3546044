//! The split of the motion capture by subject (`split.json` beside this crate's
//! `Cargo.toml`): test subjects are reported only, validation subjects are where every
//! choice is made, the rest are trained on.

use crate::{Error, Result};
use std::path::Path;

/// One part of the split.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Part {
    Train,
    Validation,
    Test,
}

impl Part {
    pub fn name(self) -> &'static str {
        match self {
            Part::Train => "train",
            Part::Validation => "validation",
            Part::Test => "test",
        }
    }

    /// `train`, `validation` (or `val`) or `test`.
    pub fn parse(name: &str) -> Result<Part> {
        match name {
            "train" => Ok(Part::Train),
            "validation" | "val" => Ok(Part::Validation),
            "test" => Ok(Part::Test),
            other => Err(Error::Invalid(format!(
                "`{other}` is not a split: train, validation or test"
            ))),
        }
    }
}

/// Subjects (`cmu_02`, `deepmimic`, …) by part. A subject in neither `validation` nor `test`
/// is a training subject; `train` lists the ones known today.
#[derive(Clone, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
pub struct SubjectSplit {
    pub train: Vec<String>,
    pub validation: Vec<String>,
    pub test: Vec<String>,
}

impl SubjectSplit {
    /// The project's split, `split.json`.
    pub fn standard() -> SubjectSplit {
        Self::parse(Path::new("split.json"), include_str!("../split.json"))
            .expect("the bundled split.json is valid (tested)")
    }

    pub fn load(path: &Path) -> Result<SubjectSplit> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::parse(path, &text)
    }

    fn parse(path: &Path, text: &str) -> Result<SubjectSplit> {
        let split: SubjectSplit =
            serde_json::from_str(text).map_err(|e| Error::parse(path, e.line(), e.to_string()))?;
        let parts = [&split.train, &split.validation, &split.test];
        for (a, first) in parts.iter().enumerate() {
            for second in &parts[a + 1..] {
                if let Some(s) = first.iter().find(|s| second.contains(s)) {
                    return Err(Error::parse(
                        path,
                        0,
                        format!("subject {s} is in two parts of the split"),
                    ));
                }
            }
        }
        if split.test.is_empty() || split.validation.is_empty() {
            return Err(Error::parse(
                path,
                0,
                "the split needs validation and test subjects",
            ));
        }
        Ok(split)
    }

    pub fn part_of(&self, subject: &str) -> Part {
        if self.test.iter().any(|s| s == subject) {
            Part::Test
        } else if self.validation.iter().any(|s| s == subject) {
            Part::Validation
        } else {
            Part::Train
        }
    }

    /// Whether a subject belongs to `part` (any subject not named elsewhere is in `Train`).
    pub fn contains(&self, part: Part, subject: &str) -> bool {
        self.part_of(subject) == part
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_standard_split_keeps_the_test_subjects_and_names_a_validation_set() {
        let s = SubjectSplit::standard();
        assert_eq!(s.test, ["cmu_02", "cmu_07"]);
        assert!((2..=3).contains(&s.validation.len()));
        assert_eq!(s.part_of("cmu_02"), Part::Test);
        assert_eq!(s.part_of(&s.validation[0]), Part::Validation);
        assert_eq!(s.part_of("cmu_01"), Part::Train);
        assert_eq!(s.part_of("someone_new"), Part::Train);
        for t in &s.train {
            assert_eq!(s.part_of(t), Part::Train, "{t}");
        }
    }

    #[test]
    fn a_subject_in_two_parts_or_a_missing_part_is_an_error() {
        let p = Path::new("s.json");
        let e = SubjectSplit::parse(p, r#"{"train":["a","b"],"validation":["b"],"test":["c"]}"#)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("subject b is in two parts") && e.contains("s.json"),
            "{e}"
        );
        let e = SubjectSplit::parse(p, r#"{"train":["a"],"validation":[],"test":["c"]}"#)
            .unwrap_err()
            .to_string();
        assert!(e.contains("needs validation and test"), "{e}");
        assert!(SubjectSplit::parse(p, "{").is_err());
        assert_eq!(Part::parse("val").unwrap(), Part::Validation);
        assert!(Part::parse("dev")
            .unwrap_err()
            .to_string()
            .contains("train, validation or test"));
    }
}
