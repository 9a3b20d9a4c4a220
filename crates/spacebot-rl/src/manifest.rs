//! One manifest format for every saved directory of this crate: a model, an ensemble, a checkpoint.
//!
//! `manifest.json` names what the directory is, the configuration version it was written with, the
//! SHA-256 of each of its files and, for an ensemble, each member's directory (relative to this one)
//! with the SHA-256 of the member's own manifest. A loader verifies the hashes of the files it reads,
//! so that a flipped byte or a file from another moment is an error that names the file.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::error::{Error, Result};
use crate::io::{read, write_atomic};

/// The file name of a manifest.
pub const MANIFEST_FILE: &str = "manifest.json";

/// The `format` field of every manifest.
pub const MANIFEST_FORMAT: &str = "spacebot-manifest";

/// What a directory holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ManifestKind {
    /// One actor (`actor.safetensors`, `actor.json`), with its `config.toml` and `train.csv` if any.
    Model,
    /// A median ensemble (`ensemble.json`) of member models elsewhere.
    Ensemble,
    /// A training checkpoint.
    Checkpoint,
}

/// A member of an ensemble: its directory and the hash of its manifest.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ManifestMember {
    /// The member's directory, relative to the ensemble's.
    pub path: PathBuf,
    /// `sha256:<hex>` of the member's `manifest.json`.
    pub manifest: String,
}

/// `manifest.json`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// Always [`MANIFEST_FORMAT`].
    pub format: String,
    /// File format version (1).
    pub version: u32,
    /// What the directory holds.
    pub kind: ManifestKind,
    /// The version of the training configuration the directory's files were written with, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub config_version: Option<u32>,
    /// File name (in the directory) to `sha256:<hex>` of its bytes.
    pub files: BTreeMap<String, String>,
    /// An ensemble's members, in order.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub members: Vec<ManifestMember>,
}

/// `sha256:<hex>` of `bytes`.
pub fn content_hash(bytes: &[u8]) -> String {
    let digest = Sha256::digest(bytes);
    let mut out = String::with_capacity(7 + 64);
    out.push_str("sha256:");
    for b in digest {
        out.push_str(&format!("{b:02x}"));
    }
    out
}

impl Manifest {
    /// A manifest of `kind` over the files `names` of `dir` that exist (each hashed now).
    ///
    /// # Errors
    /// [`Error::Io`] for a file that cannot be read.
    pub fn of_files(dir: &Path, kind: ManifestKind, config_version: Option<u32>, names: &[&str]) -> Result<Self> {
        let mut contents = Vec::with_capacity(names.len());
        for name in names {
            let path = dir.join(name);
            if path.is_file() {
                contents.push((*name, read(&path)?));
            }
        }
        let contents: Vec<(&str, &[u8])> = contents.iter().map(|(n, b)| (*n, b.as_slice())).collect();
        Ok(Self::of_contents(kind, config_version, &contents))
    }

    /// A manifest of `kind` over files given by name and content (a writer that holds the bytes it
    /// writes need not read them back to hash them).
    pub fn of_contents(kind: ManifestKind, config_version: Option<u32>, contents: &[(&str, &[u8])]) -> Self {
        let files = contents.iter().map(|(name, bytes)| ((*name).to_string(), content_hash(bytes))).collect();
        Self { format: MANIFEST_FORMAT.into(), version: 1, kind, config_version, files, members: Vec::new() }
    }

    /// Whether `dir` holds a manifest.
    pub fn exists(dir: &Path) -> bool {
        dir.join(MANIFEST_FILE).is_file()
    }

    /// Removes `dir/manifest.json` if there is one (before its files are rewritten).
    ///
    /// # Errors
    /// [`Error::Io`].
    pub fn remove(dir: &Path) -> Result<()> {
        let path = dir.join(MANIFEST_FILE);
        match std::fs::remove_file(&path) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(Error::Io { path, source: e }),
            _ => Ok(()),
        }
    }

    /// Writes `dir/manifest.json` atomically.
    ///
    /// # Errors
    /// [`Error::Io`].
    pub fn save(&self, dir: &Path) -> Result<()> {
        write_atomic(&dir.join(MANIFEST_FILE), &self.to_bytes()?)
    }

    /// The bytes of `manifest.json`.
    ///
    /// # Errors
    /// [`Error::Checkpoint`] if serialisation fails.
    pub fn to_bytes(&self) -> Result<Vec<u8>> {
        serde_json::to_vec_pretty(self).map_err(|e| Error::Checkpoint { message: e.to_string() })
    }

    /// Reads `dir/manifest.json`, `None` when there is none (directories written before manifests).
    ///
    /// # Errors
    /// [`Error::Checkpoint`] naming the file for a malformed or foreign manifest.
    pub fn load(dir: &Path) -> Result<Option<Self>> {
        let path = dir.join(MANIFEST_FILE);
        if !path.is_file() {
            return Ok(None);
        }
        let bad = |message: String| Error::Checkpoint { message: format!("{}: {message}", path.display()) };
        let manifest: Self = serde_json::from_slice(&read(&path)?).map_err(|e| bad(e.to_string()))?;
        if manifest.format != MANIFEST_FORMAT || manifest.version != 1 {
            return Err(bad(format!(
                "not a {MANIFEST_FORMAT} version 1 file (format {:?}, version {})",
                manifest.format, manifest.version
            )));
        }
        Ok(Some(manifest))
    }

    /// `sha256:<hex>` of `dir/manifest.json` (how an ensemble names the manifest of a member).
    ///
    /// # Errors
    /// [`Error::Io`].
    pub fn hash_of(dir: &Path) -> Result<String> {
        Ok(content_hash(&read(&dir.join(MANIFEST_FILE))?))
    }

    /// Checks that each of `names` that the manifest lists has the listed hash in `dir`.
    ///
    /// # Errors
    /// [`Error::Checkpoint`] naming the first file whose content differs.
    pub fn verify(&self, dir: &Path, names: &[&str]) -> Result<()> {
        for name in names {
            if let Some(expected) = self.files.get(*name) {
                let path = dir.join(name);
                let actual = content_hash(&read(&path)?);
                if &actual != expected {
                    return Err(Error::Checkpoint {
                        message: format!(
                            "{}: content differs from its manifest ({actual}, the manifest says {expected}): the file \
                             was changed or damaged after it was written",
                            path.display()
                        ),
                    });
                }
            }
        }
        Ok(())
    }

    /// Checks every file the manifest lists.
    ///
    /// # Errors
    /// As [`Manifest::verify`].
    pub fn verify_all(&self, dir: &Path) -> Result<()> {
        let names: Vec<&str> = self.files.keys().map(String::as_str).collect();
        self.verify(dir, &names)
    }
}

/// `to` relative to the directory `from` (both made absolute against the current directory first), as
/// `../x/y`: how an ensemble refers to members beside it.
///
/// # Errors
/// [`Error::Io`] when either does not exist.
pub fn relative_path(from: &Path, to: &Path) -> Result<PathBuf> {
    let canon = |p: &Path| p.canonicalize().map_err(|source| Error::Io { path: p.to_path_buf(), source });
    let (from, to) = (canon(from)?, canon(to)?);
    let (a, b): (Vec<_>, Vec<_>) = (from.components().collect(), to.components().collect());
    let common = a.iter().zip(&b).take_while(|(x, y)| x == y).count();
    let mut out = PathBuf::new();
    for _ in common..a.len() {
        out.push("..");
    }
    for c in &b[common..] {
        out.push(c.as_os_str());
    }
    Ok(out)
}
