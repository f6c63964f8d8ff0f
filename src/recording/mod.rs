//! Reading a recording exactly as `docs/recording-format.md` lays it
//! out: `setup.toml`, and per run `run.toml`, `daq.csv` and the frames.
//! Every error names the file and the line, key or frame; what is odd but
//! usable becomes a warning the run carries to its summary.

pub mod daq;
pub mod force;
pub mod format;
pub mod sync;

pub use daq::{parse_daq, scan_daq, DaqFile, DaqLog, DaqSamples, DaqSummary, Sample};

use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;

use rayon::prelude::*;

use crate::recording::format::{layout, RunSettings, Setup};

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

/// Parse a TOML file into `T`; keys `T` does not know are returned as
/// warnings (labs add their own notes), not refused.
fn read_toml<T: DeserializeOwned>(path: &Path) -> Result<(T, Vec<String>), RecordingError> {
    let text = std::fs::read_to_string(path).map_err(io(path))?;
    parse_toml(&text, path)
}

/// [`read_toml`] on text; `path` names it in errors.
fn parse_toml<T: DeserializeOwned>(
    text: &str,
    path: &Path,
) -> Result<(T, Vec<String>), RecordingError> {
    let mut unknown = Vec::new();
    let value = serde_ignored::deserialize(toml::Deserializer::new(text), |key| {
        unknown.push(key.to_string())
    })
    .map_err(|e: toml::de::Error| invalid(path, e.to_string().trim_end().replace('\n', " ")))?;
    let name = path
        .file_name()
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
    let warnings = unknown
        .into_iter()
        .map(|key| format!("{name}: unknown key `{key}` ignored"))
        .collect();
    Ok((value, warnings))
}

/// An exposure longer than the frame period by at most this fraction is a
/// full period written rounded (0.0166667 s at 60 fps).
const EXPOSURE_ROUNDING: f64 = 1e-3;

/// Check the rig constants: positive where they must be, an exposure no
/// longer than the frame period (a rounded full period is taken as one,
/// with a warning in `warnings`).
fn validate_setup(
    path: &Path,
    s: &mut Setup,
    warnings: &mut Vec<String>,
) -> Result<(), RecordingError> {
    let positive = [
        ("wire.diameter_mm", s.wire.diameter_mm),
        ("wire.bending_rigidity_n_mm2", s.wire.bending_rigidity_n_mm2),
        ("wire.extrusion_length_mm", s.wire.extrusion_length_mm),
        ("camera.fps", s.camera.fps),
        ("camera.exposure_s", s.camera.exposure()),
        ("daq.rate_hz", s.daq.rate_hz),
        ("daq.load_n_per_count", s.daq.load_n_per_count),
        ("fluid.viscosity_pa_s", s.fluid.viscosity_pa_s),
        ("fluid.density_kg_m3", s.fluid.density_kg_m3),
    ];
    for (key, value) in positive {
        if !(value.is_finite() && value > 0.0) {
            return Err(invalid(
                path,
                format!("`{key}` = {value}: must be a positive number"),
            ));
        }
    }
    // A wire as thick as a tenth of what is extruded is no slender beam.
    if s.wire.diameter_mm > 0.1 * s.wire.extrusion_length_mm {
        return Err(invalid(
            path,
            format!(
                "`wire.diameter_mm` = {}: must be below a tenth of `wire.extrusion_length_mm` = {} (a slender wire)",
                s.wire.diameter_mm, s.wire.extrusion_length_mm
            ),
        ));
    }
    let rois = s
        .camera
        .view
        .iter()
        .map(|v| (format!("view `{}` roi", v.name), v.roi))
        .chain([("camera.led roi".to_string(), s.camera.led.roi)]);
    for (key, roi) in rois {
        let [_, _, w, h]: [u32; 4] = roi.into();
        if w == 0 || h == 0 {
            return Err(invalid(
                path,
                format!("{key} {roi} is empty: its width and height must be at least 1 px"),
            ));
        }
    }
    let period = 1.0 / s.camera.fps;
    if s.camera.exposure() > period && s.camera.exposure() <= period * (1.0 + EXPOSURE_ROUNDING) {
        warnings.push(format!(
            "setup.toml: camera.exposure_s = {} is the frame period 1 / fps = {period:.9} as written rounded: taken as a full period",
            s.camera.exposure()
        ));
        s.camera.exposure_s = Some(period);
    }
    if s.camera.exposure() > period {
        return Err(invalid(
            path,
            format!(
                "`camera.exposure_s` = {}: longer than the frame period 1 / fps = {} (by more than 0.1 %, so not a rounded full period)",
                s.camera.exposure(),
                1.0 / s.camera.fps
            ),
        ));
    }
    if !(1..=24).contains(&s.daq.bits) {
        return Err(invalid(
            path,
            format!("`daq.bits` = {}: must be 1 to 24", s.daq.bits),
        ));
    }
    let names: Vec<&str> = s.camera.view.iter().map(|v| v.name.as_str()).collect();
    if names != ["front", "mirror"] && names != ["mirror", "front"] {
        return Err(invalid(
            path,
            format!("`camera.view`: expected a `front` and a `mirror` view, found {names:?}"),
        ));
    }
    for v in &s.camera.view {
        if !(v.mm_per_px.is_finite() && v.mm_per_px > 0.0) {
            return Err(invalid(
                path,
                format!(
                    "view `{}`: `mm_per_px` = {}: must be positive",
                    v.name, v.mm_per_px
                ),
            ));
        }
        let [c0, r0, w, h] = v.roi.to_f64();
        let [c, r] = v.nozzle_px;
        if w < 1.0
            || h < 1.0
            || !(c0 - 0.5 <= c && c <= c0 + w - 0.5 && r0 - 0.5 <= r && r <= r0 + h - 0.5)
        {
            return Err(invalid(
                path,
                format!(
                    "view `{}`: nozzle_px {:?} is not inside its roi {}",
                    v.name, v.nozzle_px, v.roi
                ),
            ));
        }
    }
    Ok(())
}

/// Parse and check the text of a `setup.toml`: the rig constants and the
/// warnings about unknown keys.
pub fn parse_setup(text: &str, path: &Path) -> Result<(Setup, Vec<String>), RecordingError> {
    let (mut setup, mut warnings): (Setup, _) = parse_toml(text, path)?;
    validate_setup(path, &mut setup, &mut warnings)?;
    Ok((setup, warnings))
}

/// Parse the text of a `run.toml`.
pub fn parse_run_settings(
    text: &str,
    path: &Path,
) -> Result<(RunSettings, Vec<String>), RecordingError> {
    parse_toml(text, path)
}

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
}

impl Dataset {
    /// Read `setup.toml` and list `runs/`.
    pub fn open(root: &Path) -> Result<Self, RecordingError> {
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
        })
    }

    /// The folder of run `id`.
    pub fn run_dir(&self, id: &str) -> PathBuf {
        layout::run_dir(&self.root, id)
    }

    /// How many entries the runs' frame folders hold (for progress).
    pub fn frame_files(&self) -> u64 {
        self.run_ids
            .iter()
            .map(|id| {
                std::fs::read_dir(layout::frames(&self.run_dir(id))).map_or(0, |d| d.count() as u64)
            })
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
            paths.extend((0..files.frame_count).map(|k| files.frame_path(k)));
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
/// SHA-256: SHA-256 was a tenth of a run's CPU time on data-samples (perf;
/// `sha256sum` reads 140 MB/s on this machine, which has no SHA
/// extensions), BLAKE3 is 0.7 %; as collision-resistant, checked with
/// `b3sum`.
fn hash_file(path: &Path) -> Result<(u64, String), String> {
    let meta = std::fs::metadata(path).map_err(|e| e.to_string())?;
    if !meta.is_file() {
        return Err("not a regular file: not read".into());
    }
    let mut file = std::fs::File::open(path).map_err(|e| e.to_string())?;
    let mut hasher = blake3::Hasher::new();
    let bytes = std::io::copy(&mut file, &mut hasher).map_err(|e| e.to_string())?;
    Ok((bytes, hasher.finalize().to_hex().to_string()))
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
    /// Number of frames, numbered 0..count without gaps.
    pub frame_count: usize,
    /// The frames' extension (`png`, `tif` or `tiff`), one per run.
    pub frame_ext: String,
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
    let frames = layout::frames(&dir);
    let mut indices = Vec::new();
    let mut extensions: Vec<String> = Vec::new();
    for entry in std::fs::read_dir(&frames).map_err(io(&frames))? {
        let name = entry
            .map_err(io(&frames))?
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
            &frames,
            "no frames (frame_000000.png, or .tif / .tiff, ...)",
        ));
    }
    if extensions.len() > 1 {
        extensions.sort();
        return Err(invalid(
            &frames,
            format!(
                "frames of several kinds ({}): one run's frames must share one extension",
                extensions.join(", ")
            ),
        ));
    }
    let frame_ext = extensions.remove(0);
    let path_of = |k: usize| frames.join(format!("frame_{k:06}.{frame_ext}"));
    if let Some(missing) = indices
        .iter()
        .enumerate()
        .find(|(i, k)| i != *k)
        .map(|(i, _)| i)
    {
        return Err(RecordingError::Frame {
            path: path_of(missing),
            frame: missing,
            message: format!(
                "missing: frames must be numbered from 000000 without gaps ({} found, last {})",
                indices.len(),
                indices.last().copied().unwrap_or(0)
            ),
        });
    }
    Ok(RunFiles {
        id: id.to_string(),
        dir,
        settings,
        frame_count: indices.len(),
        frame_ext,
        warnings,
    })
}

/// One decoded frame, row-major, its samples kept as the file stores them
/// (a quarter of the memory of grey levels as `f32` for an 8-bit frame,
/// and so a quarter of the cache the tracer reads them through); read
/// them as grey levels on the 8-bit scale through [`Grey::grey`].
#[derive(Debug, Clone)]
pub struct Frame {
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
    /// The samples, row-major.
    pub samples: Samples,
}

/// A frame's samples at the depth of its file.
#[derive(Debug, Clone, PartialEq)]
pub enum Samples {
    /// 8-bit: the grey level itself (0 to 255).
    Eight(Vec<u8>),
    /// 16-bit, or a colour frame's 16-bit luma: 257 times the grey level.
    Sixteen(Vec<u16>),
}

/// A frame's sample type.
pub trait Grey: Copy + Send + Sync + 'static {
    /// Its grey level on the 8-bit scale (0 to 255; a 16-bit sample divided by 257).
    fn grey(self) -> f32;
}

impl Grey for u8 {
    #[inline(always)]
    fn grey(self) -> f32 {
        f32::from(self)
    }
}

impl Grey for u16 {
    #[inline(always)]
    fn grey(self) -> f32 {
        f32::from(self) / 257.0
    }
}

impl Frame {
    /// An 8-bit frame.
    pub fn eight(width: u32, height: u32, samples: Vec<u8>) -> Self {
        Self {
            width,
            height,
            samples: Samples::Eight(samples),
        }
    }

    /// Append pixels `start..start + n` (row-major) to `out`, as grey
    /// levels on the 8-bit scale.
    pub fn extend_grey(&self, start: usize, n: usize, out: &mut Vec<f32>) {
        match &self.samples {
            Samples::Eight(s) => out.extend(s[start..start + n].iter().map(|v| v.grey())),
            Samples::Sixteen(s) => out.extend(s[start..start + n].iter().map(|v| v.grey())),
        }
    }

    /// Free the samples (the frame's size is kept).
    pub fn drop_samples(&mut self) {
        self.samples = Samples::Eight(Vec::new());
    }
}

/// What decoding a frame found worth saying.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameNote {
    /// 8- or 16-bit greyscale, as the format says.
    Grey,
    /// A colour frame, converted to its luma.
    Colour,
}

impl RunFiles {
    /// `<run>/frames/frame_NNNNNN.<ext>` of frame `index`.
    pub fn frame_path(&self, index: usize) -> PathBuf {
        layout::frames(&self.dir).join(format!("frame_{index:06}.{}", self.frame_ext))
    }
}

/// Read and decode frame `index` of a run. A path that is not a regular
/// file (a FIFO, a folder) is refused before it is opened: reading a FIFO
/// would wait forever.
pub fn read_frame(files: &RunFiles, index: usize) -> Result<(Frame, FrameNote), RecordingError> {
    let (path, bytes) = frame_bytes(files, index)?;
    decode_frame(&bytes, &path, index)
}

/// A frame file's path and bytes, undecoded, with its size and BLAKE3 hash
/// from those bytes, for provenance: a frame is read once.
pub fn read_frame_file(
    files: &RunFiles,
    index: usize,
) -> Result<(PathBuf, Vec<u8>, FileHash), RecordingError> {
    let (path, bytes) = frame_bytes(files, index)?;
    let hash = FileHash {
        bytes: bytes.len() as u64,
        blake3: blake3::hash(&bytes).to_hex().to_string(),
    };
    Ok((path, bytes, hash))
}

/// The first `rows` rows of a PNG frame, for what lies in them alone (the
/// LED of a frame past the motor's stop, the rows the views need): only
/// they are inflated and unfiltered, their samples the same as
/// [`decode_frame`]'s. Returns the frame of those rows (its height `rows`,
/// or the file's own if smaller) and the file's height (px); `None` when
/// the file is not a PNG of 8- or 16-bit grey without interlacing or
/// transparency, for [`decode_frame`] to decode whole. The file's chunks
/// are still read to their end and their CRCs checked, but damage to the
/// compressed rows past those goes unseen.
pub fn decode_frame_top(
    bytes: &[u8],
    path: &Path,
    index: usize,
    rows: u32,
) -> Result<Option<(Frame, u32)>, RecordingError> {
    // The IHDR chunk is first, 13 bytes: width, height, depth, colour
    // type, compression, filter, interlace.
    const IHDR: [u8; 8] = [0, 0, 0, 13, b'I', b'H', b'D', b'R'];
    let tiff = matches!(
        path.extension().and_then(|e| e.to_str()),
        Some("tif" | "tiff")
    );
    if tiff || bytes.len() < 33 || bytes[8..16] != IHDR || bytes[28] != 0 {
        return Ok(None);
    }
    let height = u32::from_be_bytes([bytes[20], bytes[21], bytes[22], bytes[23]]);
    let rows = rows.min(height);
    if rows == 0 {
        return Ok(None);
    }
    // Read as the PNG of its first rows: the same bytes but for the height
    // its IHDR declares (and that chunk's CRC). png ignores the compressed
    // data past the rows declared, as libpng does; asked for its first rows
    // row by row, it inflated 32 KB past each one it handed out (it
    // unfilters in place, behind the inflater's window): most of a small
    // frame, 144 us of 248 for data-samples' LED.
    let mut top = bytes.to_vec();
    top[20..24].copy_from_slice(&rows.to_be_bytes());
    let crc = crc32fast::hash(&top[12..29]);
    top[29..33].copy_from_slice(&crc.to_be_bytes());
    let err = |e: png::DecodingError| RecordingError::Frame {
        path: path.to_path_buf(),
        frame: index,
        message: format!("cannot decode the PNG: {e}"),
    };
    let mut decoder = png::Decoder::new(std::io::Cursor::new(&top[..]));
    // As `image` reads a PNG: low depths and palettes expanded, 16 bits
    // kept (big-endian).
    decoder.set_transformations(png::Transformations::EXPAND);
    let mut reader = decoder.read_info().map_err(err)?;
    let width = reader.info().width;
    let depth = match reader.output_color_type() {
        (png::ColorType::Grayscale, png::BitDepth::Eight) => 1,
        (png::ColorType::Grayscale, png::BitDepth::Sixteen) => 2,
        _ => return Ok(None),
    };
    let mut data = vec![0u8; width as usize * rows as usize * depth];
    reader.next_frame(&mut data).map_err(err)?;
    let samples = match depth {
        1 => Samples::Eight(data),
        _ => Samples::Sixteen(
            data.chunks_exact(2)
                .map(|b| u16::from_be_bytes([b[0], b[1]]))
                .collect(),
        ),
    };
    Ok(Some((
        Frame {
            width,
            height: rows,
            samples,
        },
        height,
    )))
}

/// A frame file's path and bytes.
fn frame_bytes(files: &RunFiles, index: usize) -> Result<(PathBuf, Vec<u8>), RecordingError> {
    let path = files.frame_path(index);
    let meta = std::fs::metadata(&path).map_err(io(&path))?;
    if !meta.is_file() {
        return Err(RecordingError::Frame {
            path,
            frame: index,
            message: "not a regular file".into(),
        });
    }
    let bytes = std::fs::read(&path).map_err(io(&path))?;
    Ok((path, bytes))
}

/// Decode a PNG's or TIFF's bytes (the format by the path's extension).
pub fn decode_frame(
    bytes: &[u8],
    path: &Path,
    index: usize,
) -> Result<(Frame, FrameNote), RecordingError> {
    let (format, name) = match path.extension().and_then(|e| e.to_str()) {
        Some("tif" | "tiff") => (image::ImageFormat::Tiff, "TIFF"),
        _ => (image::ImageFormat::Png, "PNG"),
    };
    let img =
        image::load_from_memory_with_format(bytes, format).map_err(|e| RecordingError::Frame {
            path: path.to_path_buf(),
            frame: index,
            message: format!("cannot decode the {name}: {e}"),
        })?;
    let (width, height) = (img.width(), img.height());
    let (samples, note) = match img {
        image::DynamicImage::ImageLuma8(g) => (Samples::Eight(g.into_raw()), FrameNote::Grey),
        image::DynamicImage::ImageLuma16(g) => (Samples::Sixteen(g.into_raw()), FrameNote::Grey),
        other => (
            Samples::Sixteen(other.to_luma16().into_raw()),
            FrameNote::Colour,
        ),
    };
    Ok((
        Frame {
            width,
            height,
            samples,
        },
        note,
    ))
}

/// Check that every view's and the LED's ROI lies inside a frame of this size.
pub fn check_rois(
    setup_path: &Path,
    setup: &Setup,
    width: u32,
    height: u32,
) -> Result<(), RecordingError> {
    for v in &setup.camera.view {
        if !v.roi.fits_in(width, height) {
            return Err(invalid(
                setup_path,
                format!(
                    "view `{}`: roi {} lies outside the {width}x{height} frames",
                    v.name, v.roi
                ),
            ));
        }
    }
    if !setup.camera.led.roi.fits_in(width, height) {
        return Err(invalid(
            setup_path,
            format!(
                "camera.led roi {} lies outside the {width}x{height} frames",
                setup.camera.led.roi
            ),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn encoded<P: image::PixelWithColorType>(
        img: &image::ImageBuffer<P, Vec<P::Subpixel>>,
    ) -> Vec<u8>
    where
        [P::Subpixel]: image::EncodableLayout,
    {
        let mut bytes = Vec::new();
        img.write_to(
            &mut std::io::Cursor::new(&mut bytes),
            image::ImageFormat::Png,
        )
        .unwrap();
        bytes
    }

    /// `top`'s samples are `whole`'s first `n`, at the same depth.
    fn assert_first_samples(top: &Frame, whole: &Frame, n: usize) {
        match (&top.samples, &whole.samples) {
            (Samples::Eight(a), Samples::Eight(b)) => assert_eq!(a[..], b[..n]),
            (Samples::Sixteen(a), Samples::Sixteen(b)) => assert_eq!(a[..], b[..n]),
            _ => panic!("the depths differ"),
        }
    }

    #[test]
    fn a_frames_top_rows_are_the_whole_decodes_first_rows() {
        let (w, h) = (37u32, 29u32);
        let level = |x: u32, y: u32| (x * 7 + y * y * 3 + (x ^ y)) % 256;
        let eight = image::GrayImage::from_fn(w, h, |x, y| image::Luma([level(x, y) as u8]));
        let sixteen =
            image::ImageBuffer::from_fn(w, h, |x, y| image::Luma([(level(x, y) * 251 + y) as u16]));
        let path = Path::new("frame_000003.png");
        for bytes in [encoded(&eight), encoded(&sixteen)] {
            let (whole, _) = decode_frame(&bytes, path, 3).unwrap();
            for rows in [1, 11, h, h + 5] {
                let (top, height) = decode_frame_top(&bytes, path, 3, rows).unwrap().unwrap();
                let r = rows.min(h) as usize;
                assert_eq!((top.width, top.height, height), (w, r as u32, h));
                assert_first_samples(&top, &whole, w as usize * r);
            }
        }
    }

    /// A grey PNG of `depth` bits written with png itself, its image data
    /// in IDAT chunks of at most `chunk` bytes.
    fn grey_png(w: u32, h: u32, depth: png::BitDepth, data: &[u8], chunk: usize) -> Vec<u8> {
        let mut bytes = Vec::new();
        let mut e = png::Encoder::new(&mut bytes, w, h);
        e.set_color(png::ColorType::Grayscale);
        e.set_depth(depth);
        let mut writer = e.write_header().unwrap();
        let mut stream = writer.stream_writer_with_size(chunk).unwrap();
        std::io::Write::write_all(&mut stream, data).unwrap();
        stream.finish().unwrap();
        drop(writer);
        bytes
    }

    #[test]
    fn a_frames_top_rows_are_also_those_of_low_depths_and_of_many_chunks() {
        let (w, h) = (40u32, 50u32);
        // 4 bits a pixel: two a byte, 20 bytes a row.
        let four: Vec<u8> = (0..20 * h).map(|i| (i * 37 % 256) as u8).collect();
        let sixteen: Vec<u8> = (0..2 * w * h).map(|i| (i * 91 % 253) as u8).collect();
        let path = Path::new("frame_000001.png");
        for bytes in [
            grey_png(w, h, png::BitDepth::Four, &four, 1 << 20),
            grey_png(w, h, png::BitDepth::Sixteen, &sixteen, 97),
        ] {
            let (whole, _) = decode_frame(&bytes, path, 1).unwrap();
            let (top, height) = decode_frame_top(&bytes, path, 1, 7).unwrap().unwrap();
            assert_eq!((top.height, height), (7, h));
            assert_first_samples(&top, &whole, (w * 7) as usize);
        }
    }

    #[test]
    fn a_colour_frame_or_a_tiff_is_left_to_the_whole_decode() {
        let rgb = image::RgbImage::from_fn(8, 6, |x, y| image::Rgb([x as u8, y as u8, 9]));
        let bytes = encoded(&rgb);
        assert!(decode_frame_top(&bytes, Path::new("f.png"), 0, 3)
            .unwrap()
            .is_none());
        let grey = encoded(&image::GrayImage::new(8, 6));
        assert!(decode_frame_top(&grey, Path::new("f.tif"), 0, 3)
            .unwrap()
            .is_none());
    }

    #[test]
    fn a_png_cut_short_names_its_file_and_frame() {
        let img = image::GrayImage::from_fn(64, 64, |x, y| image::Luma([(x * y) as u8]));
        let bytes = encoded(&img);
        let cut = &bytes[..bytes.len() / 3];
        let e = decode_frame_top(cut, Path::new("frame_000012.png"), 12, 64).unwrap_err();
        let text = e.to_string();
        assert!(text.contains("frame_000012.png"), "{text}");
    }
}
