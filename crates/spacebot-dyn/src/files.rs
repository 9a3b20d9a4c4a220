//! Files that are never half written: the workspace's one [`write_atomic`], a directory written whole
//! ([`DirWriter`]), and the cleaning of temporaries a killed process left behind.
//!
//! A file is written under a temporary sibling name (`.NAME.PID.tmp`), synced, renamed over its real
//! name, and the folder is synced, so that a reader sees the old file or the new one, never a part.
//! A directory is filled under `.NAME.PID.tmp`, each file and the folder synced, then renamed whole.
//!
//! Every filesystem operation here passes through [`fault`], a test hook that can make the `n`-th
//! operation and all after it fail, as a `kill -9` at that instant would: the tests of checkpoint writes
//! use it to stop a write between any two operations.

use std::io::Write;
use std::path::{Path, PathBuf};

/// The fault-injection hook: a per-thread countdown of filesystem operations.
pub mod fault {
    use std::cell::Cell;

    thread_local! {
        static LEFT: Cell<Option<usize>> = const { Cell::new(None) };
        static DONE: Cell<usize> = const { Cell::new(0) };
        static REFUSED: Cell<bool> = const { Cell::new(false) };
    }

    /// Lets `ops` more filesystem operations of this thread succeed; the next and every later one
    /// fails (a process killed at that instant does nothing more) until [`disarm`].
    pub fn arm(ops: usize) {
        LEFT.with(|l| l.set(Some(ops)));
        DONE.with(|d| d.set(0));
        REFUSED.with(|r| r.set(false));
    }

    /// Stops injecting faults; returns how many operations succeeded since [`arm`] (or the last
    /// `disarm`).
    pub fn disarm() -> usize {
        LEFT.with(|l| l.set(None));
        REFUSED.with(|r| r.set(false));
        DONE.with(|d| d.replace(0))
    }

    /// Counts this thread's filesystem operations from now on without failing any (see [`disarm`]).
    pub fn count() {
        arm(usize::MAX);
    }

    /// Whether the hook has refused an operation since [`arm`].
    pub fn fired() -> bool {
        REFUSED.with(Cell::get)
    }

    /// Called before each operation.
    pub(crate) fn check(what: &str, path: &std::path::Path) -> std::io::Result<()> {
        LEFT.with(|l| match l.get() {
            Some(0) => {
                REFUSED.with(|r| r.set(true));
                Err(std::io::Error::other(format!("injected fault before {what} {}", path.display())))
            }
            Some(n) => {
                l.set(Some(n - 1));
                DONE.with(|d| d.set(d.get() + 1));
                Ok(())
            }
            None => Ok(()),
        })
    }
}

/// The suffix of every temporary name.
const TMP_SUFFIX: &str = ".tmp";

/// The temporary sibling of `path` for this process: `.NAME.PID.tmp`.
pub fn temporary_of(path: &Path) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    path.with_file_name(format!(".{name}.{}{TMP_SUFFIX}", std::process::id()))
}

/// Whether `name` is a temporary name of [`temporary_of`] (any process's).
pub fn is_temporary(name: &str) -> bool {
    name.starts_with('.') && name.ends_with(TMP_SUFFIX) && name.len() > 1 + TMP_SUFFIX.len()
}

/// `std::fs::create_dir_all` through the hook.
///
/// # Errors
/// The I/O error.
pub fn create_dir_all(dir: &Path) -> std::io::Result<()> {
    fault::check("creating", dir)?;
    std::fs::create_dir_all(dir)
}

/// `std::fs::rename` through the hook.
///
/// # Errors
/// The I/O error.
pub fn rename(from: &Path, to: &Path) -> std::io::Result<()> {
    fault::check("renaming to", to)?;
    std::fs::rename(from, to)
}

/// Removes a file or a directory tree, through the hook; a missing one is not an error.
///
/// # Errors
/// The I/O error.
pub fn remove(path: &Path) -> std::io::Result<()> {
    fault::check("removing", path)?;
    let result = match std::fs::symlink_metadata(path) {
        Ok(m) if m.is_dir() => std::fs::remove_dir_all(path),
        Ok(_) => std::fs::remove_file(path),
        Err(e) => Err(e),
    };
    match result {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        other => other,
    }
}

/// Syncs the directory `dir` (its entries: names created, renamed, removed), through the hook.
///
/// # Errors
/// The I/O error.
pub fn sync_dir(dir: &Path) -> std::io::Result<()> {
    fault::check("syncing", dir)?;
    std::fs::File::open(dir)?.sync_all()
}

/// Writes and syncs a new file at `path` (not atomic by itself: for files inside a [`DirWriter`]).
///
/// # Errors
/// The I/O error.
pub fn write_synced(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    fault::check("writing", path)?;
    let mut file = std::fs::File::create(path)?;
    file.write_all(bytes)?;
    fault::check("syncing", path)?;
    file.sync_all()
}

/// The folder of `path` (`.` for a bare name).
fn parent_of(path: &Path) -> &Path {
    path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."))
}

/// Writes `bytes` to `path` atomically, creating its folder: a temporary sibling is written and synced,
/// renamed over `path`, and the folder synced. On failure the temporary is removed (where the process
/// still can); a reader sees either the old file or the new one.
///
/// # Errors
/// Any I/O error of the write, the rename or the sync.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let parent = parent_of(path);
    create_dir_all(parent)?;
    let tmp = temporary_of(path);
    let result = write_synced(&tmp, bytes).and_then(|()| rename(&tmp, path)).and_then(|()| sync_dir(parent));
    if result.is_err() {
        let _ = remove(&tmp);
    }
    result
}

/// Removes the temporaries ([`is_temporary`]) that a killed writer left in `dir`; returns how many.
/// A missing `dir` has none.
///
/// # Errors
/// The I/O error of reading `dir` or of a removal.
pub fn remove_temporaries(dir: &Path) -> std::io::Result<usize> {
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(0),
        Err(e) => return Err(e),
    };
    let mut removed = 0;
    for entry in entries {
        let entry = entry?;
        if entry.file_name().to_str().is_some_and(is_temporary) {
            remove(&entry.path())?;
            removed += 1;
        }
    }
    Ok(removed)
}

/// A directory written whole: files go into a temporary sibling folder, and [`DirWriter::commit`]
/// syncs it and renames it to its real name, which must not exist yet. Dropped uncommitted, the
/// temporary folder is removed.
#[derive(Debug)]
pub struct DirWriter {
    tmp: PathBuf,
    target: PathBuf,
    committed: bool,
}

impl DirWriter {
    /// Starts the directory `target` (its parent is created).
    ///
    /// # Errors
    /// The I/O error of creating the temporary folder.
    pub fn new(target: &Path) -> std::io::Result<Self> {
        create_dir_all(parent_of(target))?;
        let tmp = temporary_of(target);
        remove(&tmp)?;
        create_dir_all(&tmp)?;
        Ok(Self { tmp, target: target.to_path_buf(), committed: false })
    }

    /// Where the files go until the commit.
    pub fn path(&self) -> &Path {
        &self.tmp
    }

    /// Writes and syncs `name` (a relative path, whose folders are created) in the directory.
    ///
    /// # Errors
    /// The I/O error.
    pub fn write(&self, name: &str, bytes: &[u8]) -> std::io::Result<()> {
        let path = self.tmp.join(name);
        let folder = parent_of(&path);
        if folder != self.tmp {
            create_dir_all(folder)?;
        }
        write_synced(&path, bytes)
    }

    /// Syncs the directory (and each sub-folder `sub`), renames it to its real name and syncs the parent.
    ///
    /// # Errors
    /// The I/O error; the real name already existing is one.
    pub fn commit(mut self, subfolders: &[&str]) -> std::io::Result<PathBuf> {
        for sub in subfolders {
            sync_dir(&self.tmp.join(sub))?;
        }
        sync_dir(&self.tmp)?;
        if self.target.exists() {
            return Err(std::io::Error::new(
                std::io::ErrorKind::AlreadyExists,
                format!("{} already exists", self.target.display()),
            ));
        }
        rename(&self.tmp, &self.target)?;
        self.committed = true;
        sync_dir(parent_of(&self.target))?;
        Ok(self.target.clone())
    }
}

/// Writes the directory `dir` whole with `files` (relative names and their bytes): into a
/// [`DirWriter`] first, then in place of any older `dir`, which must hold nothing but files of that
/// list (an earlier version of the same unit, or nothing): it is renamed aside, the new one renamed into
/// place, the old one removed. A reader sees the old folder or the new one, never a mix; a kill between
/// the two renames leaves both complete, under temporary names that [`remove_temporaries`] of the parent
/// clears. A `dir` holding anything else is refused and left as it was.
///
/// # Errors
/// The I/O error; [`std::io::ErrorKind::AlreadyExists`] naming the first entry of `dir` that is not
/// one of `files`.
pub fn write_dir(dir: &Path, files: &[(&str, &[u8])]) -> std::io::Result<()> {
    let mut aside = None;
    if dir.exists() {
        for entry in std::fs::read_dir(dir)? {
            let name = entry?.file_name().to_string_lossy().into_owned();
            if !files.iter().any(|(f, _)| *f == name) && !is_temporary(&name) {
                return Err(std::io::Error::new(
                    std::io::ErrorKind::AlreadyExists,
                    format!(
                        "{} holds `{name}`, which is not part of what is written there; nothing was written",
                        dir.display()
                    ),
                ));
            }
        }
        let name = dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        aside = Some(temporary_of(&dir.with_file_name(format!("{name}-old"))));
    }
    let unit = DirWriter::new(dir)?;
    for (name, bytes) in files {
        unit.write(name, bytes)?;
    }
    if let Some(aside) = &aside {
        remove(aside)?;
        rename(dir, aside)?;
    }
    unit.commit(&[])?;
    if let Some(aside) = &aside {
        remove(aside)?;
    }
    Ok(())
}

impl Drop for DirWriter {
    fn drop(&mut self) {
        if !self.committed {
            let _ = remove(&self.tmp);
        }
    }
}
