//! A dataset opened: its rig constants and its runs, and each run's
//! settings and frame files (numbered from 0 without gaps, one extension a
//! run).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use super::format::{layout, RunSettings, Setup};
use super::frames::{check_rois, read_frame};
use super::setup::{read_toml, validate_setup};
use super::source::FrameSource;
use super::{invalid, io, RecordingError};

/// An opened dataset: its rig constants and its runs.
#[derive(Debug, Clone)]
pub struct Dataset {
    /// The campaign's folder.
    pub root: PathBuf,
    /// setup.toml: the rig constants.
    pub setup: Setup,
    /// Warnings about setup.toml, for every run's summary.
    pub setup_warnings: Vec<String>,
    /// The folders under `runs/`, sorted: run ids, and names that cannot
    /// be one (their runs fail in [`open_run`], saying why).
    pub run_ids: Vec<String>,
    /// Each run's frames once found: a video is probed by ffprobe (which
    /// reads the whole file to count its pictures), a stack's pages walked,
    /// once a campaign, however often its run is opened.
    sources: SourceCache,
}

/// Run folder -> its frames and their count, shared by a dataset's clones.
#[derive(Debug, Clone, Default)]
struct SourceCache(Arc<Mutex<BTreeMap<PathBuf, (FrameSource, usize)>>>);

impl SourceCache {
    /// The frames of the run in `dir`, found once (a failure is not kept:
    /// it is said again where the run is opened).
    fn find(&self, dir: &Path) -> Result<(FrameSource, usize), RecordingError> {
        let known = self.0.lock().ok().and_then(|m| m.get(dir).cloned());
        if let Some(found) = known {
            return Ok(found);
        }
        let found = super::source::find(dir)?;
        if let Ok(mut m) = self.0.lock() {
            m.insert(dir.to_path_buf(), found.clone());
        }
        Ok(found)
    }
}

impl Dataset {
    /// Read `setup.toml` and list `runs/`.
    pub fn open(root: &Path) -> Result<Self, RecordingError> {
        check_layout(root)?;
        let setup_path = layout::setup(root);
        let (mut setup, mut setup_warnings): (Setup, _) = read_toml(&setup_path)?;
        validate_setup(&setup_path, &mut setup, &mut setup_warnings)?;
        let runs = layout::runs(root);
        let mut run_ids = Vec::new();
        for entry in std::fs::read_dir(&runs).map_err(io(&runs))? {
            let entry = entry.map_err(io(&runs))?;
            // Symlinks followed; one that leads nowhere is listed, so that
            // its run fails saying so. Plain files in runs/ are not runs.
            let followed = std::fs::metadata(entry.path());
            let is_link = entry.file_type().is_ok_and(|t| t.is_symlink());
            if followed.as_ref().is_ok_and(|m| m.is_dir()) || (is_link && followed.is_err()) {
                run_ids.push(entry.file_name().to_string_lossy().into_owned());
            }
        }
        run_ids.sort();
        if run_ids.is_empty() {
            return Err(invalid(&runs, "no run folders"));
        }
        Ok(Self {
            root: root.to_path_buf(),
            setup,
            setup_warnings,
            run_ids,
            sources: SourceCache::default(),
        })
    }

    /// The folder of run `id`.
    pub fn run_dir(&self, id: &str) -> PathBuf {
        layout::run_dir(&self.root, id)
    }

    /// How many frames the runs hold (for progress).
    pub fn frame_files(&self) -> u64 {
        self.run_ids
            .iter()
            .map(|id| open_run(self, id).map_or(0, |f| f.frame_count as u64))
            .sum()
    }
}

/// Check the ROIs against the first readable frame of the campaign, before
/// any work (a run whose frames differ in size fails on its own).
pub fn check_rois_on_first_frame(dataset: &Dataset) -> Result<(), RecordingError> {
    if let Some((frame, _)) = dataset
        .run_ids
        .iter()
        .find_map(|id| read_frame(&open_run(dataset, id).ok()?, 0).ok())
    {
        check_rois(
            &layout::setup(&dataset.root),
            &dataset.setup,
            frame.width,
            frame.height,
        )?;
    }
    Ok(())
}

/// The campaign folder's own layout, before anything in it is read: the
/// folder, its setup.toml and its runs/, each named when missing.
fn check_layout(root: &Path) -> Result<(), RecordingError> {
    if !root.exists() {
        return Err(invalid(
            root,
            "no such folder: `--data` (or pipeline.toml's `data`) names the campaign's folder, \
             the one holding setup.toml and runs/",
        ));
    }
    if !root.is_dir() {
        return Err(invalid(
            root,
            "not a folder: `--data` names the campaign's folder, the one holding setup.toml and runs/",
        ));
    }
    let setup = layout::setup(root);
    if !setup.is_file() {
        return Err(invalid(
            &setup,
            "missing: a campaign's folder holds setup.toml, the rig (camera, views, wire, DAQ; \
             docs/recording-format.md)",
        ));
    }
    let runs = layout::runs(root);
    if !runs.is_dir() {
        return Err(invalid(
            &runs,
            "missing: a campaign's folder holds runs/, a folder per run (run.toml, frames/, daq.csv)",
        ));
    }
    Ok(())
}

/// A run's settings and files.
#[derive(Debug, Clone)]
pub struct RunFiles {
    /// The run's folder name.
    pub id: String,
    /// The run's folder.
    pub dir: PathBuf,
    /// run.toml.
    pub settings: RunSettings,
    /// Number of frames, numbered 0..count (a file missing in between is
    /// read as an undecodable frame).
    pub frame_count: usize,
    /// Where its frames are: numbered files, a TIFF stack or a video.
    pub source: FrameSource,
    /// What is odd but usable in run.toml.
    pub warnings: Vec<String>,
}

/// Read `run.toml` and check the frames' numbering.
pub fn open_run(dataset: &Dataset, id: &str) -> Result<RunFiles, RecordingError> {
    let dir = dataset.run_dir(id);
    if !layout::is_run_id(id) {
        return Err(invalid(
            &dir,
            format!(
                "`{id}` is not a run id (letters, digits, `_` and `-` only): rename the folder"
            ),
        ));
    }
    if !dir.is_dir() {
        return Err(invalid(&dir, "a symlink to nothing: not a run folder"));
    }
    let path = layout::run_settings(&dir);
    if !path.exists() {
        return Err(invalid(
            &path,
            "missing: every run folder holds a run.toml, its motor's speed and its repeat \
             at that speed (`nominal_speed_mm_s = 90.0`, in mm/s, and `repeat = 1`), \
             notes optional (`notes = \"...\"`; docs/recording-format.md)",
        ));
    }
    let (settings, warnings): (RunSettings, _) = read_toml(&path)?;
    if !(settings.nominal_speed_mm_s.is_finite() && settings.nominal_speed_mm_s > 0.0) {
        return Err(invalid(
            &path,
            format!(
                "`nominal_speed_mm_s` = {}: must be a positive speed",
                settings.nominal_speed_mm_s
            ),
        ));
    }
    let mut warnings = warnings;
    let (source, frame_count) = dataset.sources.find(&dir)?;
    if let FrameSource::Video(v) = &source {
        warnings.extend(v.rate_warning(dataset.setup.camera.fps));
    }
    if let FrameSource::Stack(s) = &source {
        warnings.extend(s.cut.as_ref().map(|why| {
            format!(
                "{}: {why}: a truncated or damaged stack, its {} pages before read",
                s.path.display(),
                s.len()
            )
        }));
    }
    Ok(RunFiles {
        id: id.to_string(),
        dir,
        settings,
        frame_count,
        source,
        warnings,
    })
}

impl RunFiles {
    /// The file frame `index` is read from: `<run>/frames/frame_NNNNNN.<ext>`,
    /// or the run's stack or video.
    pub fn frame_path(&self, index: usize) -> PathBuf {
        match &self.source {
            FrameSource::Files { ext } => layout::frame(&self.dir, index, ext),
            FrameSource::Stack(s) => s.path.clone(),
            FrameSource::Video(v) => v.path.clone(),
        }
    }

    /// Where the run's frames are, for messages: `frames/`, the stack or
    /// the video.
    pub fn frames_location(&self) -> PathBuf {
        match &self.source {
            FrameSource::Files { .. } => layout::frames(&self.dir),
            FrameSource::Stack(_) | FrameSource::Video(_) => self.frame_path(0),
        }
    }

    /// Every file the run's frames are read from.
    pub fn frame_source_paths(&self) -> Vec<PathBuf> {
        match &self.source {
            FrameSource::Files { .. } => {
                (0..self.frame_count).map(|k| self.frame_path(k)).collect()
            }
            FrameSource::Stack(_) | FrameSource::Video(_) => vec![self.frame_path(0)],
        }
    }
}
