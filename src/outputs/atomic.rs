//! Every output file is written atomically: rendered, written to a
//! temporary file in its own folder, flushed to the disk and renamed into
//! place, so that a reader (or a killed run) never sees a half-written
//! file. [`Dest`] says whether that happens there and then or on the I/O
//! threads of a [`deferred`] scope.

use std::io::Write;
use std::path::{Path, PathBuf};

/// Why an output could not be written.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// Creating, writing or renaming `path` failed.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// Another process holds the out folder's lock.
    #[error("{path} is in use by another `spaghetti run` (it holds {lock}): wait for it to end, or choose another --out")]
    Busy {
        /// The out folder.
        path: PathBuf,
        /// Its lock file.
        lock: PathBuf,
    },
}

/// Temporary files are `.spaghetti-*.tmp` until renamed into place.
pub(super) const TMP_PREFIX: &str = ".spaghetti-";
pub(super) const TMP_SUFFIX: &str = ".tmp";

/// Where an output file goes: written, made durable and renamed into
/// place before the call returns ([`Dest::Now`]), or rendered into memory
/// and handed to the I/O threads of a [`deferred`] scope, which do the
/// same before the scope ends ([`Dest::Later`]).
#[derive(Clone, Copy)]
pub enum Dest<'a> {
    /// [`write_atomic`] there and then.
    Now,
    /// Through the scope's I/O threads.
    Later(&'a Deferred),
}

impl Dest<'_> {
    /// Write `bytes` into `path` as [`write_atomic`] does.
    pub fn write_bytes(self, path: &Path, bytes: Vec<u8>) -> Result<(), OutputError> {
        match self {
            Dest::Now => write_atomic(path, |w| w.write_all(&bytes)),
            Dest::Later(deferred) => {
                deferred.put(path.to_path_buf(), bytes);
                Ok(())
            }
        }
    }

    /// Write `path` as [`write_atomic`] does, now or through the I/O threads.
    pub fn write(
        self,
        path: &Path,
        fill: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
    ) -> Result<(), OutputError> {
        match self {
            Dest::Now => write_atomic(path, fill),
            Dest::Later(_) => {
                let mut bytes = Vec::new();
                fill(&mut bytes).map_err(|source| OutputError::Io {
                    path: path.to_path_buf(),
                    source,
                })?;
                self.write_bytes(path, bytes)
            }
        }
    }
}

/// Files rendered into memory, waiting for an I/O thread of a [`deferred`]
/// scope to write them with [`write_atomic`].
pub struct Deferred {
    queue: std::sync::mpsc::Sender<(PathBuf, Vec<u8>)>,
}

impl Deferred {
    fn put(&self, path: PathBuf, bytes: Vec<u8>) {
        // The receivers live until every sender is gone: a send cannot fail.
        let _ = self.queue.send((path, bytes));
    }
}

/// I/O threads of a [`deferred`] scope: each mostly waits in `fsync`, so
/// many keep many files in flight without taking a core from the work
/// (while one flush waits for the disk, the others need not; the counts
/// tried are in docs/benchmarks.md, session 12).
const IO_THREADS: usize = 16;

/// Run `work` with a [`Deferred`] whose files [`IO_THREADS`] threads write,
/// make durable and rename into place meanwhile; return its result once
/// every file is in place, with the first failure (by path) if any failed.
///
/// Each file's `fsync` waits for the disk: done on the threads that draw
/// the figures, it left both cores idle. The files are as atomic and as
/// durable, and in place when the scope returns.
pub fn deferred<R>(work: impl FnOnce(&Deferred) -> R) -> (R, Result<(), OutputError>) {
    let (queue, files) = std::sync::mpsc::channel::<(PathBuf, Vec<u8>)>();
    let files = std::sync::Mutex::new(files);
    std::thread::scope(|scope| {
        let writers: Vec<_> = (0..IO_THREADS)
            .map(|_| {
                scope.spawn(|| {
                    let mut failed = Vec::new();
                    loop {
                        // Held only to take the next file, not to write it.
                        let next = files.lock().map(|f| f.recv());
                        let Ok(Ok((path, bytes))) = next else {
                            break;
                        };
                        if let Err(e) = write_atomic(&path, |w| w.write_all(&bytes)) {
                            failed.push((path, e));
                        }
                    }
                    failed
                })
            })
            .collect();
        // The Deferred, and with it the queue's only sender, is gone once
        // `work` returns: the writers end when the queue is empty.
        let result = work(&Deferred { queue });
        let mut failed: Vec<(PathBuf, OutputError)> = writers
            .into_iter()
            .flat_map(|w| w.join().expect("an output writer does not panic"))
            .collect();
        failed.sort_by(|a, b| a.0.cmp(&b.0));
        let status = match failed.into_iter().next() {
            Some((_, e)) => Err(e),
            None => Ok(()),
        };
        (result, status)
    })
}

/// Write `path` atomically: `fill` writes the content into a temporary file
/// beside it, which then replaces `path` in one rename.
pub fn write_atomic(
    path: &Path,
    fill: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<(), OutputError> {
    let io = |source| OutputError::Io {
        path: path.to_path_buf(),
        source,
    };
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    std::fs::create_dir_all(dir).map_err(io)?;
    let mut builder = tempfile::Builder::new();
    builder.prefix(TMP_PREFIX).suffix(TMP_SUFFIX);
    // Created as any file is (0666 less the umask: 0644 under 022), not
    // tempfile's private 0600: outputs are for the lab to read.
    #[cfg(unix)]
    builder.permissions(std::os::unix::fs::PermissionsExt::from_mode(0o666));
    let mut tmp = builder.tempfile_in(dir).map_err(io)?;
    {
        let mut w = std::io::BufWriter::new(tmp.as_file_mut());
        fill(&mut w).map_err(io)?;
        w.flush().map_err(io)?;
    }
    tmp.as_file().sync_all().map_err(io)?;
    tmp.persist(path).map_err(|e| io(e.error))?;
    Ok(())
}

/// Write a CSV file atomically: a header, then `rows` of numbers written at
/// full precision (the shortest form that reads back to the same `f64`).
pub fn write_csv<R, I>(path: &Path, header: &[&str], rows: I) -> Result<(), OutputError>
where
    I: IntoIterator<Item = R>,
    R: AsRef<[f64]>,
{
    write_csv_fields(
        path,
        header,
        rows.into_iter().map(|row| {
            row.as_ref()
                .iter()
                .map(|v| v.to_string())
                .collect::<Vec<_>>()
        }),
    )
}

/// Write a CSV file atomically from rows of already formatted fields.
pub fn write_csv_fields<R, I>(path: &Path, header: &[&str], rows: I) -> Result<(), OutputError>
where
    I: IntoIterator<Item = R>,
    R: IntoIterator,
    R::Item: AsRef<[u8]>,
{
    write_csv_fields_to(Dest::Now, path, header, rows)
}

/// [`write_csv_fields`] to `dest`.
pub fn write_csv_fields_to<R, I>(
    dest: Dest,
    path: &Path,
    header: &[&str],
    rows: I,
) -> Result<(), OutputError>
where
    I: IntoIterator<Item = R>,
    R: IntoIterator,
    R::Item: AsRef<[u8]>,
{
    dest.write(path, |w| {
        let mut writer = csv::Writer::from_writer(w);
        writer.write_record(header)?;
        for row in rows {
            writer.write_record(row)?;
        }
        writer.flush()?;
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deferred_files_are_in_place_when_the_scope_returns_and_failures_are_named() {
        let dir = tempfile::tempdir().unwrap();
        let blocker = dir.path().join("not_a_folder");
        std::fs::write(&blocker, "a file, not a folder").unwrap();
        let (answer, status) = deferred(|d| {
            let dest = Dest::Later(d);
            for i in 0..40 {
                let path = dir.path().join(format!("sub/f{i:02}.txt"));
                dest.write_bytes(&path, vec![b'x'; i]).unwrap();
            }
            // Two that cannot be written (their folder is a file): the
            // first by path is the one reported, whichever thread met it.
            dest.write_bytes(&blocker.join("b.txt"), vec![1]).unwrap();
            dest.write_bytes(&blocker.join("a.txt"), vec![1]).unwrap();
            dest.write(&dir.path().join("g.csv"), |w| w.write_all(b"x,y\n"))
                .unwrap();
            42
        });
        assert_eq!(answer, 42);
        for i in 0..40 {
            let bytes = std::fs::read(dir.path().join(format!("sub/f{i:02}.txt"))).unwrap();
            assert_eq!(bytes, vec![b'x'; i]);
        }
        assert_eq!(std::fs::read(dir.path().join("g.csv")).unwrap(), b"x,y\n");
        let message = status.unwrap_err().to_string();
        let first = blocker.join("a.txt");
        assert!(
            message.starts_with(&format!("cannot write {}", first.display())),
            "{message}"
        );
        // Nothing half-written left behind.
        let leftovers = files_under(dir.path())
            .into_iter()
            .filter(|p| p.to_string_lossy().contains(TMP_PREFIX))
            .count();
        assert_eq!(leftovers, 0);
    }

    fn files_under(dir: &Path) -> Vec<PathBuf> {
        let mut out = Vec::new();
        for entry in std::fs::read_dir(dir).unwrap().flatten() {
            let path = entry.path();
            if path.is_dir() {
                out.extend(files_under(&path));
            } else {
                out.push(path);
            }
        }
        out
    }
}
