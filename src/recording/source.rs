//! Where a run's frames are: exactly one of the three forms the format
//! allows, `frames/` (numbered PNG or TIFF files), `frames.tif` /
//! `frames.tiff` (one multi-page TIFF), or `video.<ext>` (any container
//! and codec ffmpeg reads).

use std::path::{Path, PathBuf};

use super::format::layout;
use super::stack::Stack;
use super::video::Video;
use super::{invalid, io, RecordingError};

/// A run's frames.
#[derive(Debug, Clone, PartialEq)]
pub enum FrameSource {
    /// `frames/frame_NNNNNN.<ext>`, this extension.
    Files {
        /// `png`, `tif` or `tiff`.
        ext: String,
    },
    /// `frames.tif` or `frames.tiff`: page k is frame k.
    Stack(Stack),
    /// `video.<ext>`: frame k is the k-th decoded picture.
    Video(Video),
}

impl FrameSource {
    /// What it is, for messages: `frames/ (png)`, `a TIFF stack`, `a video (ffv1 gray)`.
    pub fn describe(&self) -> String {
        match self {
            FrameSource::Files { ext } => format!("frames/ ({ext} files)"),
            FrameSource::Stack(_) => "a TIFF stack".into(),
            FrameSource::Video(v) => format!("a video ({})", v.codec),
        }
    }
}

/// The run folder `dir`'s frames and their count: exactly one form, or
/// why not (naming what was found).
pub fn find(dir: &Path) -> Result<(FrameSource, usize), RecordingError> {
    let frames_dir = layout::frames(dir);
    let mut found: Vec<PathBuf> = Vec::new();
    if frames_dir.is_dir() {
        found.push(frames_dir.clone());
    }
    for entry in std::fs::read_dir(dir).map_err(io(dir))? {
        let name = entry.map_err(io(dir))?.file_name();
        let name = name.to_string_lossy();
        if name == "frames.tif"
            || name == "frames.tiff"
            || name
                .strip_prefix("video.")
                .is_some_and(|ext| !ext.is_empty())
        {
            found.push(dir.join(name.as_ref()));
        }
    }
    found.sort();
    let names = || {
        found
            .iter()
            .map(|p| {
                p.file_name()
                    .map_or(String::new(), |n| n.to_string_lossy().into_owned())
            })
            .collect::<Vec<_>>()
            .join(", ")
    };
    match found.len() {
        0 => Err(invalid(
            dir,
            "no frames: a run holds exactly one of frames/ (frame_000000.png, or .tif / .tiff, ...), \
             frames.tif (a TIFF stack) or video.<ext> (any video ffmpeg reads)",
        )),
        1 => {
            let path = &found[0];
            if path == &frames_dir {
                files(&frames_dir)
            } else if path.extension().is_some_and(|e| e == "tif" || e == "tiff")
                && path.file_stem().is_some_and(|s| s == "frames")
            {
                let stack = Stack::open(path)?;
                let n = stack.len();
                Ok((FrameSource::Stack(stack), n))
            } else {
                let video = Video::probe(path)?;
                let n = video.frames;
                Ok((FrameSource::Video(video), n))
            }
        }
        _ => Err(invalid(
            dir,
            format!(
                "frames in {} forms ({}): a run holds exactly one of frames/, frames.tif and video.<ext>",
                found.len(),
                names()
            ),
        )),
    }
}

/// `frames/`: its numbered files, one extension, their count to the last.
fn files(frames: &Path) -> Result<(FrameSource, usize), RecordingError> {
    let mut indices = Vec::new();
    let mut extensions: Vec<String> = Vec::new();
    for entry in std::fs::read_dir(frames).map_err(io(frames))? {
        let name = entry
            .map_err(io(frames))?
            .file_name()
            .to_string_lossy()
            .into_owned();
        if let Some((k, ext)) = layout::parse_frame_name(&name) {
            indices.push(k);
            if !extensions.iter().any(|e| e == ext) {
                extensions.push(ext.to_string());
            }
        }
    }
    indices.sort_unstable();
    if indices.is_empty() {
        return Err(invalid(
            frames,
            "no frames (frame_000000.png, or .tif / .tiff, ...)",
        ));
    }
    if extensions.len() > 1 {
        extensions.sort();
        return Err(invalid(
            frames,
            format!(
                "frames of several kinds ({}): one run's frames must share one extension",
                extensions.join(", ")
            ),
        ));
    }
    let ext = extensions.remove(0);
    // A frame missing between others is a frame that cannot be read, as a
    // truncated one is (flagged and named when its run is measured); more
    // missing than present is a folder that is not one run's frames.
    let last = indices.last().copied().unwrap_or(0);
    let missing = last + 1 - indices.len();
    if missing > indices.len() {
        let first_gap = indices
            .iter()
            .enumerate()
            .find(|(i, k)| i != *k)
            .map_or(0, |(i, _)| i);
        return Err(RecordingError::Frame {
            path: frames.join(layout::frame_name(first_gap, &ext)),
            frame: first_gap,
            message: format!(
                "missing, with {missing} others: frames must be numbered from 000000 without gaps ({} found, last {last})",
                indices.len(),
            ),
        });
    }
    Ok((FrameSource::Files { ext }, last + 1))
}
