//! Writing outputs. [`write`](fn@write) writes a finished [`Campaign`]: the contract's
//! `friction.json`, `summary.csv` and `runs/<id>/timeseries.csv`, then
//! `master_curves.csv`, the figures (`figures`, PNG and SVG),
//! `report.html` (`html`) and `provenance.json` ([`tables`]). It computes
//! nothing. Every file is written to a temporary file in its own folder and
//! renamed into place, so a reader (or a killed run) never sees a
//! half-written file.

mod figures;
mod html;
mod overlay;
pub mod plot;
pub mod tables;
pub mod terminal;

use std::io::Write;

use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::campaign::friction::FrictionReport;
use crate::model::ModelComparison;
use crate::pipeline::{since, Campaign};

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

/// The lock file in an out folder.
pub const LOCK_FILE: &str = ".spaghetti.lock";
/// The list of files the last run wrote into an out folder (one relative
/// path per line), so the next run removes its own stale ones and nothing else.
pub const MANIFEST_FILE: &str = ".spaghetti-manifest";
/// Temporary files are `.spaghetti-*.tmp` until renamed into place.
const TMP_PREFIX: &str = ".spaghetti-";
const TMP_SUFFIX: &str = ".tmp";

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
fn identities(dir: &Path) -> std::collections::BTreeMap<PathBuf, u64> {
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
fn identities(dir: &Path) -> std::collections::BTreeMap<PathBuf, u64> {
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
fn replace_manifest(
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
/// (while one flush waits for the disk, the others need not). Measured on
/// data-samples (`spaghetti run`, 2 threads, eight alternations, medians)
/// while an `fsync` took 2 ms here: 4 threads 0.425 s, 16 threads 0.360 s,
/// no `fsync` at all 0.355 s; while it took 0.6 ms, 4, 8, 16 and 32
/// threads all within 0.28 to 0.29 s (no `fsync`: 0.27 s).
const IO_THREADS: usize = 16;

/// Run `work` with a [`Deferred`] whose files [`IO_THREADS`] threads write,
/// make durable and rename into place meanwhile; return its result once
/// every file is in place, with the first failure (by path) if any failed.
///
/// Each file's `fsync` waited for the disk (a few ms here): done on the
/// threads that draw the figures, it left both cores idle for a quarter of
/// `spaghetti run` on data-samples. The files are as atomic and as durable
/// as before, and in place when the scope returns.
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

/// A number for a CSV or a table: 9 significant digits, no trailing zeros.
pub fn num(x: f64) -> String {
    if !x.is_finite() {
        return String::new();
    }
    if x == 0.0 {
        return "0".into();
    }
    let digits = (8 - x.abs().log10().floor() as i64).clamp(0, 15) as usize;
    let s = format!("{x:.digits$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// An optional number for a CSV: empty when `None`.
pub fn opt(x: Option<f64>) -> String {
    x.map_or_else(String::new, num)
}

/// A figure's error as an output error.
fn plot_error(path: &Path, e: plot::PlotError) -> OutputError {
    match e {
        plot::PlotError::Output(o) => o,
        other => OutputError::Io {
            path: path.to_path_buf(),
            source: std::io::Error::other(other.to_string()),
        },
    }
}

/// Write every output of `campaign` into its out folder, which `folder`
/// holds: as much as it holds (only `summary.csv` when no run was
/// measured), then remove the previous run's stale files (its manifest)
/// and record this run's. Returns the files' stage time (s).
pub fn write(campaign: &Campaign, folder: &OutFolder) -> Result<f64, OutputError> {
    let writer = Writer::start(folder);
    let runs = writer.runs(campaign);
    let figures = writer.campaign_figures(campaign, campaign.model.as_ref());
    let written = writer.finish(campaign, runs, figures)?;
    match written.run_file_failed {
        Some(e) => Err(e),
        None => Ok(written.seconds),
    }
}

/// What [`Writer::campaign_figures`] did: the time it took (s).
#[derive(Debug)]
pub struct CampaignFigures {
    seconds: f64,
}

/// What [`Writer::finish`] wrote.
#[derive(Debug)]
pub struct Written {
    /// The outputs' time (s).
    pub seconds: f64,
    /// Why a run's file could not be written, when one could not: the
    /// campaign's files were written all the same, and name it among the
    /// campaign's problems ([`run_file_problem`]).
    pub run_file_failed: Option<OutputError>,
}

/// The problem the campaign's files name when a run's file could not be
/// written.
pub fn run_file_problem(e: &OutputError) -> String {
    format!("{e} (the campaign's own files were written)")
}

/// [`write`] in steps, so that the runs' own files (time series, figures,
/// overlays: they need zeta but not the model) can be written while the
/// model is made, and the campaign's figures while the runs' files still
/// are: [`Writer::runs`] and [`Writer::campaign_figures`], then
/// [`Writer::finish`].
#[derive(Debug)]
pub struct Writer<'a> {
    folder: &'a OutFolder,
    /// The out folder's files before this run wrote any (for the manifest).
    before: std::collections::BTreeMap<PathBuf, u64>,
}

/// What [`Writer::runs`] wrote: each run's overlay frame (its number and
/// time, s), in run order, and the time it took (s).
#[derive(Debug)]
pub struct RunFilesWritten {
    overlays: Vec<Option<(usize, f64)>>,
    seconds: f64,
}

impl<'a> Writer<'a> {
    /// Note what `folder` holds before anything is written.
    pub fn start(folder: &'a OutFolder) -> Self {
        Self {
            before: identities(folder.path()),
            folder,
        }
    }

    /// Each measured run's files, in parallel.
    pub fn runs(&self, campaign: &Campaign) -> Result<RunFilesWritten, OutputError> {
        let t = Instant::now();
        let out = &campaign.config.out;
        let friction = match &campaign.friction {
            Some(Ok(f)) => Some(f),
            _ => None,
        };
        let window_of = |id: &str| {
            let f = friction?;
            let i = f.runs.iter().position(|r| r == id)?;
            f.windows_s.get(i).copied()
        };
        let overlays = if campaign.curves.is_none() {
            Vec::new()
        } else {
            let setup = &campaign.dataset.setup;
            let (drawn, written) = deferred(|d| {
                let dest = Dest::Later(d);
                campaign
                    .scaled_runs()
                    .par_iter()
                    .map(|p| {
                        let dir = out.join("runs").join(p.id());
                        tables::timeseries(dest, &dir.join("timeseries.csv"), p)?;
                        figures::run_figures(dest, &dir, p, setup, window_of(p.id()))?;
                        let path = dir.join("frame_overlay.png");
                        overlay::write_overlay(dest, &path, &campaign.dataset, p)
                            .map_err(|e| plot_error(&dir, e))
                    })
                    .collect::<Result<Vec<_>, OutputError>>()
            });
            written?;
            drawn?
        };
        Ok(RunFilesWritten {
            overlays,
            seconds: since(t),
        })
    }

    /// The campaign's figures (master curves, friction fit, critical
    /// lengths, simulation), in parallel, with `model` the model stage's
    /// comparison (not yet in `campaign` when drawn beside [`Writer::runs`]).
    /// Nothing to draw without master curves.
    pub fn campaign_figures(
        &self,
        campaign: &Campaign,
        model: Option<&ModelComparison>,
    ) -> Result<CampaignFigures, OutputError> {
        let t = Instant::now();
        let Some(curves) = &campaign.curves else {
            return Ok(CampaignFigures { seconds: 0.0 });
        };
        let runs = campaign.scaled_runs();
        let friction = match &campaign.friction {
            Some(Ok(f)) => Some(f),
            _ => None,
        };
        // Every file is its own, so the bytes do not depend on the order.
        let figures_dir = campaign.config.out.join("figures");
        let simulation = model.and_then(|m| m.model.as_ref());
        type Job<'j> = Box<dyn Fn(Dest) -> Result<(), OutputError> + Sync + 'j>;
        let jobs: Vec<Job> = vec![
            Box::new(|dest| {
                figures::master_figures(
                    dest,
                    &figures_dir,
                    &runs,
                    &curves.all,
                    simulation,
                    model.and_then(|m| m.fitted.as_ref()),
                )
            }),
            Box::new(|dest| match friction {
                Some(f) if f.fit.is_some() => {
                    figures::friction_figure(dest, &figures_dir.join("friction_fit"), &runs, f)
                }
                _ => Ok(()),
            }),
            Box::new(|dest| {
                figures::critical_length_figure(
                    dest,
                    &figures_dir.join("critical_length"),
                    &runs,
                    model.and_then(|m| m.comparison.model_critical_length_star),
                )
            }),
            Box::new(|dest| match simulation {
                Some(m) => figures::simulation_figure(dest, &figures_dir.join("simulation"), m),
                None => Ok(()),
            }),
        ];
        let (drawn, written) = deferred(|d| {
            let dest = Dest::Later(d);
            jobs.par_iter().try_for_each(|job| job(dest))
        });
        written?;
        drawn?;
        Ok(CampaignFigures { seconds: since(t) })
    }

    /// The campaign's files (with `runs`, what [`Writer::runs`] wrote, and
    /// `figures`, what [`Writer::campaign_figures`] did), then the
    /// manifest. Returns the outputs' time (s): every step's, not the
    /// model's beside them. When a run's file could not be written,
    /// the campaign's are still written, naming it among their problems,
    /// and the error comes back in [`Written::run_file_failed`]; an error
    /// is returned when a campaign's file could not be written.
    pub fn finish(
        self,
        campaign: &Campaign,
        runs: Result<RunFilesWritten, OutputError>,
        figures: Result<CampaignFigures, OutputError>,
    ) -> Result<Written, OutputError> {
        let (written, failed) = match runs {
            Ok(w) => (w, None),
            Err(e) => {
                let none = RunFilesWritten {
                    overlays: vec![None; campaign.scaled_runs().len()],
                    seconds: 0.0,
                };
                (none, Some(e))
            }
        };
        let problem = failed.as_ref().map(run_file_problem);
        let seconds = write_campaign_files(campaign, written, figures, problem)?;
        replace_manifest(self.folder.path(), &self.before)?;
        Ok(Written {
            seconds,
            run_file_failed: failed,
        })
    }
}

/// The campaign's own files of [`write`], the runs' (`written`) done, with
/// `problem` among the campaign's. Returns the time of both (s).
fn write_campaign_files(
    campaign: &Campaign,
    written: RunFilesWritten,
    figures: Result<CampaignFigures, OutputError>,
    problem: Option<String>,
) -> Result<f64, OutputError> {
    let problems: Vec<String> = campaign.problems.iter().cloned().chain(problem).collect();
    let t = Instant::now();
    let overlays = written.overlays;
    let out = &campaign.config.out;
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| OutputError::Io { path, source }
    };
    let summary = out.join("summary.csv");
    let Some(curves) = &campaign.curves else {
        // No run was measured: the summary says why each failed.
        tables::write_summary(Dest::Now, &summary, &campaign.outcomes, "")?;
        return Ok(written.seconds + since(t));
    };
    let runs = campaign.scaled_runs();
    let setup = &campaign.dataset.setup;
    std::fs::create_dir_all(out).map_err(io(out))?;
    // The campaign's files through I/O threads, their fsyncs together (one
    // after the other, they were a few ms each at the end of the run).
    let (made, files) = deferred(|d| -> Result<f64, OutputError> {
        let dest = Dest::Later(d);
        let friction: Result<&FrictionReport, String> = match &campaign.friction {
            Some(Ok(f)) => Ok(f),
            Some(Err(e)) => Err(e.to_string()),
            None => Err("no run was measured".into()),
        };
        match &friction {
            Ok(f) => tables::write_json(dest, &out.join("friction.json"), f)?,
            Err(why) => tables::write_json(
                dest,
                &out.join("friction.json"),
                &tables::NoFriction {
                    zeta_pa_s: None,
                    error: why,
                    how_to_go_on: "give zeta as friction.zeta_pa_s in pipeline.toml (Pa s), or name the runs to fit it from in friction.runs",
                },
            )?,
        }
        let note = problems.join("; ");
        let figures_s = figures?.seconds;
        let model = campaign.model.as_ref();
        let simulation = model.and_then(|m| m.model.as_ref());
        tables::write_summary(dest, &summary, &campaign.outcomes, &note)?;
        tables::write_master_csv(dest, &out.join("master_curves.csv"), curves)?;
        let outputs_s = written.seconds + figures_s + since(t);
        let friction_figure = friction.as_ref().is_ok_and(|f| f.fit.is_some());
        html::write_html(
            dest,
            &out.join("report.html"),
            &html::Page {
                friction,
                runs: &runs,
                outcomes: &campaign.outcomes,
                collapse: &curves.collapse,
                comparison: model.map(|m| &m.comparison),
                problems: &problems,
                simulation_figure: simulation.is_some(),
                friction_figure,
                overlays: &overlays,
                setup,
                config: &campaign.config,
            },
        )?;
        let mut stage_times_s = campaign.times.clone();
        stage_times_s.outputs_s = outputs_s;
        let provenance = tables::Provenance {
            crate_version: env!("CARGO_PKG_VERSION"),
            config: &campaign.config,
            inputs: &campaign.inputs,
            stage_times_s,
            collapse: &curves.collapse,
            comparison: model.map(|m| &m.comparison),
            problems: &problems,
            total_s: since(campaign.started),
        };
        tables::write_json(dest, &out.join("provenance.json"), &provenance)?;
        Ok(outputs_s)
    });
    let outputs_s = made?;
    files?;
    Ok(outputs_s)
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
