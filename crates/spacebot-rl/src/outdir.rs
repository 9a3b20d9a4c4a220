//! Output folders of models and runs: checked writable before any work starts, and never clobbered by
//! accident. The command line and the Python package follow these rules alike.

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// The files and folders by which a folder holds a model, an ensemble or a training run.
const MARKERS: [&str; 6] =
    ["CURRENT", "checkpoint.json", "actor.json", "ensemble.json", "manifest.json", "distil.toml"];

/// What of a run or model a `force` replaces.
const RUN_FILES: [&str; 12] = [
    "CURRENT",
    "checkpoint.json",
    "checkpoint.safetensors",
    "actor.json",
    "actor.safetensors",
    "ensemble.json",
    "manifest.json",
    "distil.toml",
    "distil.csv",
    "train.csv",
    "config.toml",
    "best",
];

/// The first marker `dir` holds, if any.
pub fn occupant(dir: &Path) -> Option<&'static str> {
    MARKERS.into_iter().find(|m| dir.join(m).exists())
}

/// Creates `dir` and proves it writable by writing and removing a temporary file.
///
/// # Errors
/// [`Error::InvalidConfig`] naming the folder when it cannot be created or written.
pub fn writable(dir: &Path) -> Result<()> {
    let refuse = |what: &str, e: std::io::Error| Error::InvalidConfig {
        message: format!("the output folder {} {what}: {e}", dir.display()),
    };
    spacebot_dyn::files::create_dir_all(dir).map_err(|e| refuse("cannot be created", e))?;
    let probe = spacebot_dyn::files::temporary_of(&dir.join("write-test"));
    std::fs::write(&probe, b"").map_err(|e| refuse("is not writable", e))?;
    std::fs::remove_file(&probe).map_err(|e| refuse("is not writable (its probe file stays)", e))?;
    Ok(())
}

/// Prepares `dir` for a new model or run of `command` (a name for the message): refused when it holds
/// another one unless `force`, which removes that one's files (its save folders and snapshots too);
/// then [`writable`]. Returns whether a model or run was replaced.
///
/// # Errors
/// [`Error::InvalidConfig`] with the refusal, naming what `dir` holds; as [`writable`].
pub fn claim(dir: &Path, force: bool, command: &str) -> Result<bool> {
    let mut replaced = false;
    if let Some(marker) = occupant(dir) {
        if !force {
            let hint = if matches!(marker, "CURRENT" | "checkpoint.json") && command == "train" {
                format!(" (continue it with --resume {})", dir.display())
            } else {
                String::new()
            };
            return Err(Error::InvalidConfig {
                message: format!(
                    "{} already holds a model or run ({marker}){hint}: choose another --out, or pass --force to \
                     replace it",
                    dir.display()
                ),
            });
        }
        let mut doomed: Vec<PathBuf> = RUN_FILES.iter().map(|f| dir.join(f)).collect();
        doomed.push(dir.join("snapshots"));
        if let Ok(entries) = std::fs::read_dir(dir) {
            for entry in entries.flatten() {
                let name = entry.file_name().to_string_lossy().into_owned();
                if name.starts_with(crate::io::SAVE_PREFIX) || spacebot_dyn::files::is_temporary(&name) {
                    doomed.push(entry.path());
                }
            }
        }
        for path in doomed {
            spacebot_dyn::files::remove(&path)
                .map_err(|e| Error::InvalidConfig { message: format!("force: removing {}: {e}", path.display()) })?;
        }
        replaced = true;
    }
    writable(dir)?;
    Ok(replaced)
}
