//! Files: named `f32` tensors in safetensors, JSON side files, and atomic writes (write a sibling
//! temporary file, then rename), so that an interrupted write never leaves a half file under the
//! real name.

use std::borrow::Cow;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

use safetensors::tensor::{Dtype, SafeTensors, View};

use crate::error::{Error, Result};

/// Writes `bytes` to `path` atomically, creating the parent directory: the workspace's one
/// [`spacebot_dyn::files::write_atomic`] (a synced temporary sibling renamed over `path`).
///
/// # Errors
/// [`Error::Io`] naming the file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    spacebot_dyn::files::write_atomic(path, bytes).map_err(|source| Error::Io { path: path.to_path_buf(), source })
}

/// The file in a run's folder that names its current save (see [`resolve_saved`]).
pub const CURRENT_FILE: &str = "CURRENT";

/// The prefix of a save's folder name (`save-000012`).
pub const SAVE_PREFIX: &str = "save-";

/// Where the files of `path` are now. A training run's folder holds its checkpoint, actor, `train.csv`
/// and `config.toml` in one save folder that `CURRENT` names, switched atomically at each save: for a
/// run folder this is that save folder; for a path under a run folder that does not exist by itself
/// (`run/best`, `run/train.csv`), the same path under the save folder; any other path is itself.
///
/// # Errors
/// [`Error::Checkpoint`] for a `CURRENT` that names no save folder.
pub fn resolve_saved(path: &Path) -> Result<PathBuf> {
    if let Some(save) = current_save(path)? {
        return Ok(save);
    }
    if !path.exists()
        && let (Some(parent), Some(name)) = (path.parent(), path.file_name())
        && let Some(save) = current_save(parent)?
    {
        return Ok(save.join(name));
    }
    Ok(path.to_path_buf())
}

/// The save folder that `dir/CURRENT` names, `None` without one.
///
/// # Errors
/// [`Error::Checkpoint`] for a `CURRENT` that is unreadable or names no save folder of `dir`.
pub fn current_save(dir: &Path) -> Result<Option<PathBuf>> {
    let pointer = dir.join(CURRENT_FILE);
    if !pointer.is_file() {
        return Ok(None);
    }
    let text = read(&pointer)?;
    let name = String::from_utf8_lossy(&text).trim().to_string();
    let valid = name.strip_prefix(SAVE_PREFIX).is_some_and(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()));
    let save = dir.join(&name);
    if !valid || !save.is_dir() {
        return Err(Error::Checkpoint {
            message: format!("{} names {name:?}, which is not a save folder of {}", pointer.display(), dir.display()),
        });
    }
    Ok(Some(save))
}

/// Reads a whole file.
///
/// # Errors
/// [`Error::Io`] naming the file.
pub fn read(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|source| Error::Io { path: path.to_path_buf(), source })
}

/// Reads a settings file in TOML: unknown keys and bad values are [`Error::InvalidConfig`] naming the
/// file and the key.
///
/// # Errors
/// [`Error::Io`] for an unreadable file; [`Error::InvalidConfig`].
#[cfg(feature = "training")]
pub fn read_toml<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let text = read(path)?;
    toml::from_str(&String::from_utf8_lossy(&text))
        .map_err(|e| Error::InvalidConfig { message: format!("{}: {e}", path.display()) })
}

/// One `f32` tensor to write.
struct F32View {
    shape: Vec<usize>,
    bytes: Vec<u8>,
}

impl View for F32View {
    fn dtype(&self) -> Dtype {
        Dtype::F32
    }
    fn shape(&self) -> &[usize] {
        &self.shape
    }
    fn data(&self) -> Cow<'_, [u8]> {
        Cow::Borrowed(&self.bytes)
    }
    fn data_len(&self) -> usize {
        self.bytes.len()
    }
}

/// Named `f32` tensors on their way to a safetensors file.
#[derive(Default)]
pub struct TensorWriter {
    tensors: Vec<(String, F32View)>,
    metadata: HashMap<String, String>,
}

impl TensorWriter {
    /// An empty file.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds tensor `name` of `shape` (its product must be `data.len()`).
    pub fn add(&mut self, name: impl Into<String>, shape: &[usize], data: &[f32]) {
        debug_assert_eq!(shape.iter().product::<usize>(), data.len());
        let bytes = data.iter().flat_map(|v| v.to_le_bytes()).collect();
        self.tensors.push((name.into(), F32View { shape: shape.to_vec(), bytes }));
    }

    /// Adds a string to the header's `__metadata__`.
    pub fn meta(&mut self, key: &str, value: impl Into<String>) {
        self.metadata.insert(key.into(), value.into());
    }

    /// Writes the file atomically.
    ///
    /// # Errors
    /// [`Error::Io`]; [`Error::Checkpoint`] if safetensors refuses the data.
    pub fn write(self, path: &Path) -> Result<()> {
        write_atomic(path, &self.to_bytes()?)
    }

    /// The file's bytes.
    ///
    /// # Errors
    /// [`Error::Checkpoint`] if safetensors refuses the data.
    pub fn to_bytes(self) -> Result<Vec<u8>> {
        safetensors::serialize(self.tensors, Some(self.metadata))
            .map_err(|e| Error::Checkpoint { message: format!("safetensors refused the tensors: {e}") })
    }
}

/// A safetensors file read into memory.
pub struct TensorFile {
    path: PathBuf,
    bytes: Vec<u8>,
}

impl TensorFile {
    /// Reads and checks the header of `path`.
    ///
    /// # Errors
    /// [`Error::Io`]; [`Error::Checkpoint`] for a truncated or foreign file.
    pub fn open(path: &Path) -> Result<Self> {
        Self::from_bytes(path, read(path)?)
    }

    /// Checks the header of `bytes`, read from `path` (which errors name).
    ///
    /// # Errors
    /// [`Error::Checkpoint`] for a truncated or foreign file.
    pub fn from_bytes(path: &Path, bytes: Vec<u8>) -> Result<Self> {
        SafeTensors::deserialize(&bytes).map_err(|e| Error::Checkpoint {
            message: format!("{} is not a readable safetensors file ({e})", path.display()),
        })?;
        Ok(Self { path: path.to_path_buf(), bytes })
    }

    fn parsed(&self) -> Result<SafeTensors<'_>> {
        SafeTensors::deserialize(&self.bytes)
            .map_err(|e| Error::Checkpoint { message: format!("{}: {e}", self.path.display()) })
    }

    /// The header's metadata value for `key`.
    ///
    /// # Errors
    /// [`Error::Checkpoint`] if it is missing.
    pub fn meta(&self, key: &str) -> Result<String> {
        let (_, metadata) = SafeTensors::read_metadata(&self.bytes)
            .map_err(|e| Error::Checkpoint { message: format!("{}: {e}", self.path.display()) })?;
        metadata.metadata().as_ref().and_then(|m| m.get(key).cloned()).ok_or_else(|| Error::Checkpoint {
            message: format!("{} has no metadata entry {key:?}", self.path.display()),
        })
    }

    /// Tensor `name`, which must be `f32` of `shape`.
    ///
    /// # Errors
    /// [`Error::Checkpoint`] naming the tensor when it is missing, of another type or shape.
    pub fn get(&self, name: &str, shape: &[usize]) -> Result<Vec<f32>> {
        let parsed = self.parsed()?;
        let view = parsed
            .tensor(name)
            .map_err(|_| Error::Checkpoint { message: format!("{} has no tensor {name:?}", self.path.display()) })?;
        if view.dtype() != Dtype::F32 || view.shape() != shape {
            return Err(Error::Checkpoint {
                message: format!(
                    "{}: tensor {name:?} is {:?} {:?}, expected F32 {shape:?}",
                    self.path.display(),
                    view.dtype(),
                    view.shape()
                ),
            });
        }
        Ok(view.data().chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect())
    }
}
