//! Every input file's identity for `provenance.json`: its size and BLAKE3
//! hash, taken where it was read when it was (the frames as they were
//! decoded, `daq.csv` as it was checked), else streamed here.

use std::path::{Path, PathBuf};

use rayon::prelude::*;

use super::dataset::{open_run, Dataset};
use super::format::layout;

/// An input file's identity, for `provenance.json`.
#[derive(Debug, Clone, serde::Serialize)]
pub struct InputFile {
    /// Path relative to the dataset's root.
    pub path: String,
    /// Size (bytes).
    pub bytes: u64,
    /// BLAKE3 hash, hex (`b3sum`); empty when the file could not be read (see `note`).
    pub blake3: String,
    /// Why the file has no hash (not a regular file, unreadable).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
}

/// A file's size and hash, taken where it was read.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FileHash {
    /// Size (bytes).
    pub bytes: u64,
    /// BLAKE3 hash, hex.
    pub blake3: String,
}

/// The files the pipeline reads, sorted, with their sizes and BLAKE3 hashes:
/// setup.toml, and per run its run.toml, daq.csv and frames. Nothing else
/// in the dataset is opened (an unrelated 4 GB file costs nothing, a FIFO
/// cannot hang the run); a file that cannot be hashed keeps its entry with
/// a note.
///
/// `known` holds the hashes taken as files were read (the frames as they
/// were decoded, daq.csv as it was checked): those are not read again.
pub fn input_files(
    dataset: &Dataset,
    known: &std::collections::BTreeMap<PathBuf, FileHash>,
) -> Vec<InputFile> {
    let root = &dataset.root;
    let mut paths = vec![layout::setup(root)];
    for id in &dataset.run_ids {
        let dir = dataset.run_dir(id);
        paths.push(layout::run_settings(&dir));
        paths.push(layout::daq(&dir));
        if let Ok(files) = open_run(dataset, id) {
            paths.extend(files.frame_source_paths());
        }
    }
    paths.sort();
    paths
        .par_iter()
        .filter(|p| p.symlink_metadata().is_ok())
        .map(|p| {
            let hashed = match known.get(p) {
                Some(h) => Ok((h.bytes, h.blake3.clone())),
                None => hash_file(p),
            };
            let (bytes, blake3, note) = match hashed {
                Ok((bytes, hash)) => (bytes, hash, None),
                Err(note) => (0, String::new(), Some(note)),
            };
            InputFile {
                path: p.strip_prefix(root).unwrap_or(p).display().to_string(),
                bytes,
                blake3,
                note,
            }
        })
        .collect()
}

/// Size and BLAKE3 hash (hex) of a regular file, streamed. BLAKE3, not
/// SHA-256: as collision-resistant, checked with `b3sum`, and a small
/// fraction of SHA-256's cost on machines without SHA extensions
/// (docs/benchmarks.md).
pub(crate) fn hash_file(path: &Path) -> Result<(u64, String), String> {
    let meta = std::fs::metadata(path).map_err(|e| e.to_string())?;
    if !meta.is_file() {
        return Err("not a regular file: not read".into());
    }
    let mut file = std::fs::File::open(path).map_err(|e| e.to_string())?;
    let mut hasher = blake3::Hasher::new();
    let bytes = std::io::copy(&mut file, &mut hasher).map_err(|e| e.to_string())?;
    Ok((bytes, hasher.finalize().to_hex().to_string()))
}
