//! Reading a recording exactly as `docs/recording-format.md` lays it
//! out: the names and types of the format ([`format`]), `setup.toml` and
//! `run.toml` ([`setup`]), the dataset and its runs ([`dataset`]), the
//! frames ([`frames`]) in files, a TIFF stack ([`stack`]) or a video
//! ([`video`]), whichever a run holds ([`source`]), `daq.csv` ([`daq`]), the LED's switch-on in both
//! ([`sync`]), the load cell's force ([`force`]), and every input file's
//! hash ([`provenance`]). Every error names the file and the line, key or
//! frame; what is odd but usable becomes a warning the run carries to its
//! summary.

pub mod daq;
pub mod dataset;
pub mod force;
pub mod force_fit;
pub mod format;
pub mod frames;
pub mod provenance;
pub mod setup;
pub mod source;
pub mod stack;
pub mod sync;
pub mod video;

pub use daq::{parse_daq, scan_daq, DaqFile, DaqLog, DaqSamples, DaqSummary, Sample};
pub use dataset::{check_rois_on_first_frame, open_run, Dataset, RunFiles};
pub use frames::{
    check_rois, decode_frame, decode_frame_top, read_frame, read_frame_file, Frame, FrameNote,
    Grey, Samples,
};
pub use provenance::{input_files, FileHash, InputFile};
pub use setup::{parse_run_settings, parse_setup};

use std::path::{Path, PathBuf};

/// Why a recording cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    /// A file or folder cannot be read.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    /// A file is readable but wrong.
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong, naming the key.
        message: String,
    },
    /// A line of a CSV file is wrong.
    #[error("{path}, line {line}: {message}")]
    Line {
        /// The file.
        path: PathBuf,
        /// Line number (1 is the header).
        line: u64,
        /// What is wrong.
        message: String,
    },
    /// A frame cannot be used.
    #[error("{path} (frame {frame}): {message}")]
    Frame {
        /// The frame's file.
        path: PathBuf,
        /// Frame number.
        frame: usize,
        /// What is wrong.
        message: String,
    },
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> RecordingError + '_ {
    move |source| RecordingError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn invalid(path: &Path, message: impl Into<String>) -> RecordingError {
    RecordingError::Invalid {
        path: path.to_path_buf(),
        message: message.into(),
    }
}
