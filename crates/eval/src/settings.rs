//! `eval-settings.json`: the evaluation settings chosen for a checkpoint, kept beside it.
//!
//! ```json
//! {"eval_flags": ["--min-score", "0.6", "--cosine-gate", "0.2"],
//!  "chosen_by": "experiments/recipe/evaluate.sh on the tuning plants"}
//! ```
//! The settings are stored as `cargo xtask eval` flags, not as [`crate::Options`] fields,
//! because that is how a user reproduces a row by hand (the same words on the command line),
//! and because the runner that writes them (`experiments/recipe/evaluate.sh`) chooses them
//! as flags. Reading them into options is the command line's job; this module finds and
//! reads the file and says where the settings came from.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::EvalError;

/// The settings file's name inside a checkpoint folder.
pub const SETTINGS_FILE: &str = "eval-settings.json";

/// One `eval-settings.json`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SettingsFile {
    /// `cargo xtask eval` arguments, e.g. `["--min-score", "0.6"]`.
    pub eval_flags: Vec<String>,
    /// Who chose them (a script and the plants it chose on).
    #[serde(default)]
    pub chosen_by: Option<String>,
}

/// The settings a checkpoint's evaluation runs with, and where they came from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChosenSettings {
    /// The flags (empty: every default, the paper's settings).
    pub eval_flags: Vec<String>,
    /// A line for the user, e.g. `assets/tiny-3d/eval-settings.json, chosen by ...`.
    pub origin: String,
}

impl SettingsFile {
    /// Reads `path`; errors name the file.
    pub fn read(path: &Path) -> Result<Self, EvalError> {
        let text = std::fs::read_to_string(path).map_err(|e| EvalError::io(path, e))?;
        serde_json::from_str(&text).map_err(|source| EvalError::Json {
            path: path.to_path_buf(),
            source,
        })
    }

    /// The settings of a checkpoint folder: `explicit` when given, else the folder's
    /// [`SETTINGS_FILE`], else (only when there is no such entry at all) the paper's (no
    /// flags), with a line saying which. A settings file that exists but cannot be read is
    /// an error naming it.
    pub fn for_checkpoint(
        model_dir: &Path,
        explicit: Option<&Path>,
    ) -> Result<ChosenSettings, EvalError> {
        let path: PathBuf = match explicit {
            Some(p) => p.to_path_buf(),
            None => {
                let p = model_dir.join(SETTINGS_FILE);
                // Only a missing file means the paper's settings. One that exists but cannot
                // be read (a dangling link, a folder, no permission) is an error naming it:
                // evaluating with other settings than the chosen ones would go unnoticed.
                match std::fs::symlink_metadata(&p) {
                    Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                        return Ok(ChosenSettings {
                            eval_flags: Vec::new(),
                            origin: format!(
                                "the paper's settings ({} has no {SETTINGS_FILE})",
                                model_dir.display()
                            ),
                        });
                    }
                    Err(e) => return Err(EvalError::io(&p, e)),
                    Ok(_) => p,
                }
            }
        };
        let file = Self::read(&path)?;
        let by = file
            .chosen_by
            .map_or(String::new(), |b| format!(", chosen by {b}"));
        Ok(ChosenSettings {
            eval_flags: file.eval_flags,
            origin: format!("{}{by}", path.display()),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_checkpoint_without_a_file_gets_the_papers_settings_and_one_with_a_file_its_flags() {
        let dir = tempfile::tempdir().unwrap();
        let none = SettingsFile::for_checkpoint(dir.path(), None).unwrap();
        assert!(none.eval_flags.is_empty());
        assert!(none.origin.contains("paper") && none.origin.contains(SETTINGS_FILE));

        let file = SettingsFile {
            eval_flags: vec!["--min-score".into(), "0.6".into()],
            chosen_by: Some("the tuning plants".into()),
        };
        let path = dir.path().join(SETTINGS_FILE);
        std::fs::write(&path, serde_json::to_string(&file).unwrap()).unwrap();
        let got = SettingsFile::for_checkpoint(dir.path(), None).unwrap();
        assert_eq!(got.eval_flags, file.eval_flags);
        assert!(
            got.origin.ends_with(", chosen by the tuning plants"),
            "{}",
            got.origin
        );

        // An explicit file wins over the folder's.
        let other = dir.path().join("other.json");
        std::fs::write(&other, r#"{"eval_flags": ["--cosine-gate", "0.3"]}"#).unwrap();
        let got = SettingsFile::for_checkpoint(dir.path(), Some(&other)).unwrap();
        assert_eq!(got.eval_flags, ["--cosine-gate", "0.3"]);
        assert_eq!(got.origin, other.display().to_string());
    }

    #[test]
    fn a_bad_or_missing_file_is_an_error_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        let bad = dir.path().join("bad.json");
        for text in [
            "not json",
            r#"{"eval_flags": "--min-score"}"#,
            r#"{"eval_flags": [], "extra": 1}"#,
        ] {
            std::fs::write(&bad, text).unwrap();
            let e = SettingsFile::for_checkpoint(dir.path(), Some(&bad)).unwrap_err();
            assert!(e.to_string().contains("bad.json"), "{text}: {e}");
        }
        let missing = dir.path().join("missing.json");
        let e = SettingsFile::for_checkpoint(dir.path(), Some(&missing)).unwrap_err();
        assert!(e.to_string().contains("missing.json"), "{e}");
    }

    /// A checkpoint's settings file that exists but cannot be read is an error naming it,
    /// not the paper's settings in silence.
    #[test]
    fn a_settings_file_that_exists_but_cannot_be_read_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(SETTINGS_FILE);
        std::fs::create_dir(&path).unwrap();
        let e = SettingsFile::for_checkpoint(dir.path(), None).unwrap_err();
        assert!(e.to_string().contains(SETTINGS_FILE), "{e}");
        std::fs::remove_dir(&path).unwrap();
        #[cfg(unix)]
        {
            std::os::unix::fs::symlink(dir.path().join("gone.json"), &path).unwrap();
            let e = SettingsFile::for_checkpoint(dir.path(), None).unwrap_err();
            assert!(e.to_string().contains(SETTINGS_FILE), "{e}");
        }
    }
}
