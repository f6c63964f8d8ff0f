//! The out folder: held by one `spaghetti run` at a time (an operating
//! system lock), cleared of what a killed run left, and kept free of stale
//! files by a manifest of what the last run wrote.

use std::path::{Path, PathBuf};

use super::atomic::{write_atomic, OutputError, TMP_PREFIX, TMP_SUFFIX};

/// The lock file in an out folder.
pub const LOCK_FILE: &str = ".spaghetti.lock";
/// The list of files the last run wrote into an out folder (one relative
/// path per line), so the next run removes its own stale ones and nothing else.
pub const MANIFEST_FILE: &str = ".spaghetti-manifest";

/// An out folder held by this process: one run at a time writes into it.
/// The lock is the operating system's (`flock`) on [`LOCK_FILE`], so it
/// goes with the process however it ends; a killed run's temporary files
/// are removed by the next run that takes the lock.
#[derive(Debug)]
pub struct OutFolder {
    path: PathBuf,
    _lock: std::fs::File,
}

impl OutFolder {
    /// Create `out` if need be, take its lock (refused with
    /// [`OutputError::Busy`] if another process holds it), and remove the
    /// temporary files a killed run left.
    pub fn lock(out: &Path) -> Result<Self, OutputError> {
        let io = |path: &Path| {
            let path = path.to_path_buf();
            move |source| OutputError::Io { path, source }
        };
        std::fs::create_dir_all(out).map_err(io(out))?;
        let lock_path = out.join(LOCK_FILE);
        let file = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&lock_path)
            .map_err(io(&lock_path))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                return Err(OutputError::Busy {
                    path: out.to_path_buf(),
                    lock: lock_path,
                })
            }
            Err(std::fs::TryLockError::Error(e)) => return Err(io(&lock_path)(e)),
        }
        for f in files_under(out) {
            let name = f.file_name().and_then(|n| n.to_str()).unwrap_or("");
            if name.starts_with(TMP_PREFIX) && name.ends_with(TMP_SUFFIX) {
                std::fs::remove_file(&f).map_err(io(&f))?;
            }
        }
        Ok(Self {
            path: out.to_path_buf(),
            _lock: file,
        })
    }

    /// The folder.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// Every regular file under `dir` (recursively; symlinks not followed).
fn files_under(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in entries.flatten() {
            match e.file_type() {
                Ok(t) if t.is_dir() => stack.push(e.path()),
                Ok(t) if t.is_file() => out.push(e.path()),
                _ => {}
            }
        }
    }
    out.sort();
    out
}

/// Identity of each regular file under `dir` (relative path, inode): a
/// file [`write_atomic`] writes is a new inode renamed into place.
#[cfg(unix)]
pub(super) fn identities(dir: &Path) -> std::collections::BTreeMap<PathBuf, u64> {
    use std::os::unix::fs::MetadataExt;
    files_under(dir)
        .into_iter()
        .filter_map(|p| {
            let ino = std::fs::symlink_metadata(&p).ok()?.ino();
            Some((p.strip_prefix(dir).ok()?.to_path_buf(), ino))
        })
        .collect()
}

#[cfg(not(unix))]
pub(super) fn identities(dir: &Path) -> std::collections::BTreeMap<PathBuf, u64> {
    files_under(dir)
        .into_iter()
        .filter_map(|p| {
            let stamp = std::fs::metadata(&p).ok()?.modified().ok()?;
            let ns = stamp.duration_since(std::time::UNIX_EPOCH).ok()?.as_nanos() as u64;
            Some((p.strip_prefix(dir).ok()?.to_path_buf(), ns))
        })
        .collect()
}

/// After a run has written into `out` (whose files were `before`): remove
/// what the previous run's manifest lists and this run did not write again
/// (its stale files, and folders they leave empty), then record what this
/// run wrote. A file no manifest lists is never touched.
pub(super) fn replace_manifest(
    out: &Path,
    before: &std::collections::BTreeMap<PathBuf, u64>,
) -> Result<(), OutputError> {
    let manifest = out.join(MANIFEST_FILE);
    let previous = std::fs::read_to_string(&manifest).unwrap_or_default();
    let after = identities(out);
    let written: Vec<&PathBuf> = after
        .iter()
        .filter(|(p, ino)| before.get(*p) != Some(ino))
        .map(|(p, _)| p)
        .filter(|p| p.as_os_str() != MANIFEST_FILE && p.as_os_str() != LOCK_FILE)
        .collect();
    for line in previous.lines().filter(|l| !l.is_empty()) {
        let rel = Path::new(line);
        // Only plain relative paths below `out`: a hand-edited manifest
        // cannot make a run remove anything outside its folder.
        let safe = rel
            .components()
            .all(|c| matches!(c, std::path::Component::Normal(_)));
        if !safe || written.iter().any(|w| w.as_path() == rel) {
            continue;
        }
        let path = out.join(rel);
        if path.symlink_metadata().is_ok_and(|m| m.is_file()) {
            std::fs::remove_file(&path).map_err(|source| OutputError::Io {
                path: path.clone(),
                source,
            })?;
            let mut dir = path.parent();
            while let Some(d) = dir.filter(|d| *d != out) {
                if std::fs::remove_dir(d).is_err() {
                    break;
                }
                dir = d.parent();
            }
        }
    }
    write_atomic(&manifest, |w| {
        for p in &written {
            writeln!(w, "{}", p.display())?;
        }
        Ok(())
    })
}
