//! Output folders: the library's rules (`spacebot_rl::outdir`), with the command line's message.

use std::path::Path;

use anyhow::Result;

/// Creates `dir` and proves it writable ([`spacebot_rl::outdir::writable`]).
///
/// # Errors
/// Naming the folder when it cannot be created or written.
pub fn writable(dir: &Path) -> Result<()> {
    Ok(spacebot_rl::outdir::writable(dir)?)
}

/// Prepares `dir` for a new model or run of `command` ([`spacebot_rl::outdir::claim`]), saying so when
/// `--force` replaced one.
///
/// # Errors
/// The refusal, naming what `dir` holds, or the folder's errors.
pub fn claim(dir: &Path, force: bool, command: &str) -> Result<()> {
    if spacebot_rl::outdir::claim(dir, force, command)? {
        println!("--force: replaced the model or run in {}", dir.display());
    }
    Ok(())
}
