//! Output folders: checked writable before any work starts, and never clobbered by accident.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

/// The files and folders by which a folder holds a model, an ensemble or a training run.
const MARKERS: [&str; 6] =
    ["CURRENT", "checkpoint.json", "actor.json", "ensemble.json", "manifest.json", "distil.toml"];

/// What of a run or model a `--force` replaces.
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
/// Naming the folder when it cannot be created or written.
pub fn writable(dir: &Path) -> Result<()> {
    spacebot_dyn::files::create_dir_all(dir)
        .with_context(|| format!("cannot create the output folder {}", dir.display()))?;
    let probe = spacebot_dyn::files::temporary_of(&dir.join("write-test"));
    std::fs::write(&probe, b"").with_context(|| format!("the output folder {} is not writable", dir.display()))?;
    std::fs::remove_file(&probe).with_context(|| format!("removing {}", probe.display()))?;
    Ok(())
}

/// Prepares `dir` for a new model or run of `command`: refused when it holds another one unless
/// `force`, which removes that one's files (its save folders and snapshots too); then [`writable`].
///
/// # Errors
/// The refusal, naming what `dir` holds; as [`writable`].
pub fn claim(dir: &Path, force: bool, command: &str) -> Result<()> {
    if let Some(marker) = occupant(dir) {
        if !force {
            let hint = if matches!(marker, "CURRENT" | "checkpoint.json") && command == "train" {
                format!(" (continue it with --resume {})", dir.display())
            } else {
                String::new()
            };
            bail!(
                "{} already holds a model or run ({marker}){hint}: choose another --out, or pass --force to replace it",
                dir.display()
            );
        }
        let mut doomed: Vec<PathBuf> = RUN_FILES.iter().map(|f| dir.join(f)).collect();
        doomed.push(dir.join("snapshots"));
        if let Ok(entries) = std::fs::read_dir(dir) {
            for entry in entries.flatten() {
                let name = entry.file_name().to_string_lossy().into_owned();
                if name.starts_with(spacebot_rl::io::SAVE_PREFIX) || spacebot_dyn::files::is_temporary(&name) {
                    doomed.push(entry.path());
                }
            }
        }
        for path in doomed {
            spacebot_dyn::files::remove(&path).with_context(|| format!("--force: removing {}", path.display()))?;
        }
        println!("--force: replaced the model or run in {}", dir.display());
    }
    writable(dir)
}
