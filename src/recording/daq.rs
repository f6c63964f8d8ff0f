//! `daq.csv` read as a stream, as often as a stage needs it, held whole
//! only when it is short: memory stays flat however long the log
//! (docs/pipeline.md gives the figures).
//!
//! The first read checks every line ([`scan_daq`]); the stages after it
//! (the LED's edge, the tare, each frame's exposure mean, the motor's stop,
//! the force series) each read it again through [`DaqSamples`], parsing
//! the same lines the same way. A log of at most [`HOLD_SAMPLES`] samples
//! is kept by the first read and the later ones go through it instead of
//! the file: parsing the same few thousand lines again and again was a
//! visible part of the vision stage. A [`DaqLog`] in memory is a source
//! too, for tests.

use std::ops::ControlFlow;
use std::path::{Path, PathBuf};

use crate::recording::format::DAQ_HEADER;
use crate::recording::{invalid, io, RecordingError};

/// The DAQ log in memory: one entry per sample, on the DAQ's clock.
#[derive(Debug, Clone, Default)]
pub struct DaqLog {
    /// DAQ time (s).
    pub time_s: Vec<f64>,
    /// Raw load-cell counts.
    pub load_count: Vec<f64>,
    /// Raw LED drive counts.
    pub led_count: Vec<f64>,
}

/// One sample: its index from 0, DAQ time (s), load and LED counts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Index of the sample (0 is the first line after the header).
    pub index: usize,
    /// DAQ time (s).
    pub time_s: f64,
    /// Raw load-cell count.
    pub load: f64,
    /// Raw LED drive count.
    pub led: f64,
}

/// A DAQ log that can be read in order, again and again.
pub trait DaqSamples: Sync {
    /// Call `each` with every sample in order until it breaks.
    fn for_each_sample(
        &self,
        each: &mut dyn FnMut(Sample) -> ControlFlow<()>,
    ) -> Result<(), RecordingError>;
}

impl DaqSamples for DaqLog {
    fn for_each_sample(
        &self,
        each: &mut dyn FnMut(Sample) -> ControlFlow<()>,
    ) -> Result<(), RecordingError> {
        for (index, ((&time_s, &load), &led)) in self
            .time_s
            .iter()
            .zip(&self.load_count)
            .zip(&self.led_count)
            .enumerate()
        {
            if each(Sample {
                index,
                time_s,
                load,
                led,
            })
            .is_break()
            {
                break;
            }
        }
        Ok(())
    }
}

/// What the checking read of a log found.
#[derive(Debug, Clone, PartialEq)]
pub struct DaqSummary {
    /// Number of samples.
    pub samples: usize,
    /// Time of the first sample (s).
    pub first_s: f64,
    /// Time of the last sample (s).
    pub last_s: f64,
}

impl DaqSummary {
    /// Mean sample rate (Hz) from the first to the last sample.
    pub fn rate_hz(&self) -> f64 {
        (self.samples - 1) as f64 / (self.last_s - self.first_s)
    }
}

/// A log of at most this many samples is held in memory after its first
/// read (three f64 each: 6.3 MB); a longer one is read from the file again
/// by each stage.
pub const HOLD_SAMPLES: usize = 1 << 18;

/// `daq.csv` on disk, checked once, read again by every stage (from memory
/// when it is short).
#[derive(Debug, Clone)]
pub struct DaqFile {
    path: PathBuf,
    bits: u32,
    rate_hz: f64,
    max_gap_s: f64,
    /// What the checking read found.
    pub summary: DaqSummary,
    /// The samples, when there are at most [`HOLD_SAMPLES`].
    held: Option<Held>,
    /// The file's size and hash, from the bytes the checking read parsed
    /// (provenance does not read the file again).
    pub hash: crate::recording::FileHash,
}

/// A reader that hashes what it reads, and counts it.
struct Hashing<R> {
    inner: R,
    hasher: blake3::Hasher,
    bytes: u64,
}

impl<R: std::io::Read> std::io::Read for Hashing<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.hasher.update(&buf[..n]);
        self.bytes += n as u64;
        Ok(n)
    }
}

/// A short log's samples, shared by the clones of its [`DaqFile`].
#[derive(Clone)]
struct Held(std::sync::Arc<DaqLog>);

impl std::fmt::Debug for Held {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} samples held", self.0.time_s.len())
    }
}

impl DaqFile {
    /// Whether the samples are held in memory (the log is short).
    pub fn is_held(&self) -> bool {
        self.held.is_some()
    }
}

impl DaqSamples for DaqFile {
    fn for_each_sample(
        &self,
        each: &mut dyn FnMut(Sample) -> ControlFlow<()>,
    ) -> Result<(), RecordingError> {
        if let Some(Held(log)) = &self.held {
            return log.for_each_sample(each);
        }
        let file = std::fs::File::open(&self.path).map_err(io(&self.path))?;
        // The same parser and checks as the first read: the lines parse the
        // same way each time.
        stream(
            file,
            &self.path,
            self.bits,
            self.rate_hz,
            self.max_gap_s,
            each,
        )?;
        Ok(())
    }
}

/// Read `daq.csv` once, checking every line (numbers, time strictly
/// increasing, counts inside the ADC's range) and calling `each` with every
/// sample. A truncated last line is dropped with a warning; a gap longer
/// than `max_gap_s` is an error, a shorter one a warning.
pub fn scan_daq(
    path: &Path,
    bits: u32,
    rate_hz: f64,
    max_gap_s: f64,
    each: impl FnMut(Sample),
) -> Result<(DaqFile, Vec<String>), RecordingError> {
    scan_holding(path, bits, rate_hz, max_gap_s, HOLD_SAMPLES, each)
}

/// [`scan_daq`], holding the samples of a log of at most `hold`.
fn scan_holding(
    path: &Path,
    bits: u32,
    rate_hz: f64,
    max_gap_s: f64,
    hold: usize,
    mut each: impl FnMut(Sample),
) -> Result<(DaqFile, Vec<String>), RecordingError> {
    let mut file = Hashing {
        inner: std::fs::File::open(path).map_err(io(path))?,
        hasher: blake3::Hasher::new(),
        bytes: 0,
    };
    // Kept while there are at most `hold`, dropped past them.
    let mut kept = Some(DaqLog::default());
    let (summary, warnings) = stream(&mut file, path, bits, rate_hz, max_gap_s, &mut |s| {
        each(s);
        if let Some(log) = &mut kept {
            if log.time_s.len() < hold {
                log.time_s.push(s.time_s);
                log.load_count.push(s.load);
                log.led_count.push(s.led);
            } else {
                kept = None;
            }
        }
        ControlFlow::Continue(())
    })?;
    let summary = check_length(summary, path)?;
    // The parser has read to the end; whatever it left is hashed too.
    std::io::copy(&mut file, &mut std::io::sink()).map_err(io(path))?;
    Ok((
        DaqFile {
            path: path.to_path_buf(),
            bits,
            rate_hz,
            max_gap_s,
            summary,
            held: kept.map(|log| Held(std::sync::Arc::new(log))),
            hash: crate::recording::FileHash {
                bytes: file.bytes,
                blake3: file.hasher.finalize().to_hex().to_string(),
            },
        },
        warnings,
    ))
}

/// The whole log in memory, checked as [`scan_daq`] checks it; `path`
/// names `source` in errors.
pub fn parse_daq(
    source: impl std::io::Read,
    path: &Path,
    bits: u32,
    rate_hz: f64,
    max_gap_s: f64,
) -> Result<(DaqLog, Vec<String>), RecordingError> {
    let mut log = DaqLog::default();
    let (summary, warnings) = stream(source, path, bits, rate_hz, max_gap_s, &mut |s| {
        log.time_s.push(s.time_s);
        log.load_count.push(s.load);
        log.led_count.push(s.led);
        ControlFlow::Continue(())
    })?;
    check_length(summary, path)?;
    Ok((log, warnings))
}

fn check_length(summary: Option<DaqSummary>, path: &Path) -> Result<DaqSummary, RecordingError> {
    match summary {
        Some(s) if s.samples >= 10 => Ok(s),
        s => Err(invalid(
            path,
            format!(
                "only {} samples: a DAQ log needs a baseline, the LED's switch-on and the extrusion",
                s.map_or(0, |s| s.samples)
            ),
        )),
    }
}

/// `daq.csv`'s header: the number of its columns, where `time_s`,
/// `load_count` and `led_count` are among them (by name: DAQ software adds
/// channels and orders them as it likes), and a warning naming the others.
fn read_header<R: std::io::Read>(
    reader: &mut csv::Reader<R>,
    path: &Path,
) -> Result<(usize, [usize; 3], Vec<String>), RecordingError> {
    let header = reader
        .headers()
        .map_err(|e| invalid(path, format!("cannot read the header: {e}")))?
        .clone();
    if header.is_empty() || (header.len() == 1 && header[0].is_empty()) {
        return Err(invalid(
            path,
            "empty file: expected the header `time_s,load_count,led_count`",
        ));
    }
    let names: Vec<&str> = header.iter().map(str::trim).collect();
    let mut columns = [0usize; 3];
    for (slot, wanted) in columns.iter_mut().zip(DAQ_HEADER) {
        *slot = names.iter().position(|n| *n == wanted).ok_or_else(|| {
            RecordingError::Line {
                path: path.to_path_buf(),
                line: 1,
                message: format!(
                    "no `{wanted}` column in the header `{}` (expected `{}`, in any order, other columns allowed)",
                    names.join(","),
                    DAQ_HEADER.join(",")
                ),
            }
        })?;
    }
    let extra: Vec<&str> = names
        .iter()
        .copied()
        .filter(|n| !DAQ_HEADER.contains(n))
        .collect();
    let mut warnings = Vec::new();
    if !extra.is_empty() {
        warnings.push(format!(
            "daq.csv: extra column(s) `{}` ignored",
            extra.join("`, `")
        ));
    }
    Ok((names.len(), columns, warnings))
}

/// The one parser of `daq.csv`: every line checked, every sample given to
/// `each` until it breaks. Returns the samples read (`None`: none) and the
/// warnings. Records are reused, not allocated per line.
fn stream(
    source: impl std::io::Read,
    path: &Path,
    bits: u32,
    rate_hz: f64,
    max_gap_s: f64,
    each: &mut dyn FnMut(Sample) -> ControlFlow<()>,
) -> Result<(Option<DaqSummary>, Vec<String>), RecordingError> {
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(true)
        .flexible(true)
        .buffer_capacity(1 << 16)
        .from_reader(source);
    let (width, columns, mut warnings) = read_header(&mut reader, path)?;
    let max = f64::from(((1u64 << bits) - 1) as u32);
    let line_err = |line: u64, message: String| RecordingError::Line {
        path: path.to_path_buf(),
        line,
        message,
    };
    // Two records in turn: the current one, and the next, read ahead to
    // know whether the current one is the last (a truncated last line is
    // dropped, any other bad line is an error).
    let read = |reader: &mut csv::Reader<_>, record: &mut csv::ByteRecord| {
        reader
            .read_byte_record(record)
            .map_err(|e| invalid(path, e.to_string()))
    };
    let (mut current, mut next) = (csv::ByteRecord::new(), csv::ByteRecord::new());
    let mut have = read(&mut reader, &mut current)?;
    let (mut samples, mut first_s, mut previous) = (0usize, f64::NAN, f64::NAN);
    let mut gaps = 0usize;
    while have {
        let more = read(&mut reader, &mut next)?;
        let line = current.position().map_or(0, |p| p.line());
        let values = match parse_fields(&current, width, columns) {
            Ok(values) => values,
            Err(_) if !more => {
                warnings.push(format!("daq.csv: truncated last line {line} dropped"));
                break;
            }
            Err(message) => return Err(line_err(line, message)),
        };
        let [t, load, led] = values;
        for (name, v) in [("load_count", load), ("led_count", led)] {
            if v < 0.0 || v > max {
                return Err(line_err(
                    line,
                    format!("`{name}` = {v} is outside the {bits}-bit ADC's range 0..={max}"),
                ));
            }
        }
        if samples > 0 {
            if t <= previous {
                return Err(line_err(
                    line,
                    format!("time_s = {t} does not increase (previous sample {previous})"),
                ));
            }
            let step = t - previous;
            if step > 1.5 / rate_hz {
                if step > max_gap_s {
                    return Err(line_err(
                        line,
                        format!("a gap of {step:.4} s in the samples, longer than a frame period ({max_gap_s:.4} s)"),
                    ));
                }
                gaps += 1;
                if gaps == 1 {
                    warnings.push(format!(
                        "daq.csv: a gap of {step:.4} s in the samples before line {line}"
                    ));
                }
            }
        } else {
            first_s = t;
        }
        let sample = Sample {
            index: samples,
            time_s: t,
            load,
            led,
        };
        samples += 1;
        previous = t;
        if each(sample).is_break() {
            break;
        }
        std::mem::swap(&mut current, &mut next);
        have = more;
    }
    if gaps > 1 {
        warnings.push(format!("daq.csv: {gaps} gaps in the samples in all"));
    }
    let summary = (samples > 0).then_some(DaqSummary {
        samples,
        first_s,
        last_s: previous,
    });
    Ok((summary, warnings))
}

/// The three numbers of a DAQ line (its `columns`, of `width` fields), or
/// what is wrong with it.
fn parse_fields(
    record: &csv::ByteRecord,
    width: usize,
    columns: [usize; 3],
) -> Result<[f64; 3], String> {
    if record.len() != width {
        return Err(format!(
            "expected {width} fields, as in the header, found {}",
            record.len()
        ));
    }
    let mut values = [0.0; 3];
    for ((value, column), name) in values.iter_mut().zip(columns).zip(DAQ_HEADER) {
        let field = record[column].trim_ascii();
        *value = parse_number(field).ok_or_else(|| {
            format!(
                "`{name}` is `{}`, not a number",
                String::from_utf8_lossy(field)
            )
        })?;
    }
    Ok(values)
}

/// A finite number: whole counts (most of a log's fields) read digit by
/// digit, exactly as `str::parse::<f64>` reads them below 2^53; anything
/// else by `str::parse::<f64>`.
fn parse_number(field: &[u8]) -> Option<f64> {
    if !field.is_empty() && field.len() <= 15 && field.iter().all(u8::is_ascii_digit) {
        let n = field
            .iter()
            .fold(0u64, |n, &d| 10 * n + u64::from(d - b'0'));
        return Some(n as f64);
    }
    std::str::from_utf8(field)
        .ok()?
        .parse::<f64>()
        .ok()
        .filter(|v| v.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A log of `lines` samples every `10^-decimals` s, the LED lit after
    /// sample `lit_after`, the load cycling over 7 counts.
    fn log_text(lines: u32, decimals: usize, lit_after: u32) -> String {
        let dt = 10f64.powi(-(decimals as i32));
        let mut text = String::from("time_s,load_count,led_count\n");
        for i in 0..lines {
            let led = if i > lit_after { 900 } else { 3 };
            text.push_str(&format!(
                "{:.*},{},{led}\n",
                decimals,
                f64::from(i) * dt,
                500 + i % 7
            ));
        }
        text
    }

    #[test]
    fn a_held_log_gives_the_samples_the_file_gives() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("daq.csv");
        std::fs::write(&path, log_text(500, 3, 200)).unwrap();
        let read = |file: &DaqFile| {
            let mut all = Vec::new();
            file.for_each_sample(&mut |s| {
                all.push(s);
                ControlFlow::Continue(())
            })
            .unwrap();
            all
        };
        let mut scanned = Vec::new();
        let (held, _) = scan_holding(&path, 10, 1000.0, 0.1, 500, |s| scanned.push(s)).unwrap();
        let (streamed, _) = scan_holding(&path, 10, 1000.0, 0.1, 499, |_| {}).unwrap();
        assert!(held.is_held() && !streamed.is_held());
        assert_eq!(scanned.len(), 500);
        assert_eq!(read(&held), scanned);
        assert_eq!(read(&streamed), scanned);
        // A stage that stops early stops at the same sample.
        let mut n = 0;
        held.for_each_sample(&mut |s| {
            n += 1;
            if s.index == 41 {
                ControlFlow::Break(())
            } else {
                ControlFlow::Continue(())
            }
        })
        .unwrap();
        assert_eq!(n, 42);
    }

    #[test]
    fn the_checking_read_hashes_every_byte_of_the_file() {
        // A log of 300 000 lines (past the held size and many of the
        // parser's buffers) ending in a truncated line, which the parser
        // drops: the hash is still the whole file's.
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("daq.csv");
        let mut text = log_text(300_000, 4, 2000);
        text.push_str("30.0001,5");
        std::fs::write(&path, &text).unwrap();
        let (file, warnings) = scan_daq(&path, 10, 10_000.0, 0.1, |_| {}).unwrap();
        assert!(!file.is_held());
        assert!(
            warnings.iter().any(|w| w.contains("truncated")),
            "{warnings:?}"
        );
        assert_eq!(file.hash.bytes, text.len() as u64);
        assert_eq!(
            file.hash.blake3,
            blake3::hash(text.as_bytes()).to_hex().as_str()
        );
    }

    #[test]
    fn whole_counts_read_as_the_float_parser_reads_them() {
        for text in ["0", "7", "1023", "000123", "999999999999999", "65535"] {
            assert_eq!(
                parse_number(text.as_bytes()),
                text.parse::<f64>().ok(),
                "{text}"
            );
        }
        for text in ["1.5", "-3", "1e3", "0.0004", " 12"] {
            assert_eq!(
                parse_number(text.as_bytes()),
                text.parse::<f64>().ok(),
                "{text}"
            );
        }
        for text in ["", "abc", "inf", "NaN", "1.2.3"] {
            assert_eq!(parse_number(text.as_bytes()), None, "{text}");
        }
    }
}
