//! A frame decoded from its file: 8- or 16-bit grey PNG or TIFF (colour
//! converted to its luma), its samples kept as the file stores them; and
//! the first rows alone of a PNG ([`decode_frame_top`], tested against the
//! whole decode, [`decode_frame`]).

use std::path::{Path, PathBuf};

use super::dataset::RunFiles;
use super::format::{Roi, Setup};
use super::provenance::FileHash;
use super::source::FrameSource;
use super::{invalid, io, RecordingError};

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
pub trait Grey: Copy + PartialOrd + Send + Sync + 'static {
    /// One count of the file's samples, on the 8-bit scale (grey levels):
    /// the finest step a frame of this depth can show.
    const LSB: f32;
    /// Its grey level on the 8-bit scale (0 to 255; a 16-bit sample divided by 257).
    fn grey(self) -> f32;
    /// The sample itself (counts).
    fn count(self) -> u32;
}

impl Grey for u8 {
    const LSB: f32 = 1.0;
    #[inline(always)]
    fn grey(self) -> f32 {
        f32::from(self)
    }
    #[inline(always)]
    fn count(self) -> u32 {
        u32::from(self)
    }
}

impl Grey for u16 {
    const LSB: f32 = 1.0 / 257.0;
    #[inline(always)]
    fn grey(self) -> f32 {
        f32::from(self) / 257.0
    }
    #[inline(always)]
    fn count(self) -> u32 {
        u32::from(self)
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

/// A frame or a view whose samples span fewer counts than this is blank:
/// all white or all black, a dropped or saturated frame. In the file's own
/// counts, whatever its depth and however few of its bits the sensor
/// fills: a frame that shows anything (a wire, a nozzle, the sensor's
/// noise) spans more.
pub const BLANK_SPAN_COUNTS: u32 = 2;

/// Whether the samples of `rows` span fewer than [`BLANK_SPAN_COUNTS`]
/// counts. A usable image shows its span within its first pixels, so the
/// scan stops at the first row that does.
pub fn is_blank<'a, T: Grey>(rows: impl IntoIterator<Item = &'a [T]>) -> bool {
    let mut span: Option<(T, T)> = None;
    for row in rows {
        for &p in row {
            let (lo, hi) = span.get_or_insert((p, p));
            *lo = if p < *lo { p } else { *lo };
            *hi = if p > *hi { p } else { *hi };
        }
        if span.is_some_and(|(lo, hi)| hi.count() - lo.count() >= BLANK_SPAN_COUNTS) {
            return false;
        }
    }
    true
}

/// Whether the view `roi` of a frame's `samples`, `width` (px) a row, is
/// blank ([`is_blank`]).
pub fn roi_is_blank<T: Grey>(samples: &[T], width: usize, roi: Roi) -> bool {
    is_blank(roi.row_spans(width as u32).map(|span| &samples[span]))
}

impl Frame {
    /// Whether the whole frame is blank ([`is_blank`]), judged 256 samples
    /// at a time.
    pub fn is_blank(&self) -> bool {
        match &self.samples {
            Samples::Eight(s) => is_blank(s.chunks(256)),
            Samples::Sixteen(s) => is_blank(s.chunks(256)),
        }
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

/// Read and decode frame `index` of a run, whatever holds it: its file (a
/// path that is not a regular file, a FIFO or a folder, is refused before
/// it is opened: reading a FIFO would wait forever), its stack's page, its
/// video's picture.
pub fn read_frame(files: &RunFiles, index: usize) -> Result<(Frame, FrameNote), RecordingError> {
    match &files.source {
        FrameSource::Files { .. } => {
            let (path, bytes) = frame_bytes(files, index)?;
            decode_frame(&bytes, &path, index)
        }
        FrameSource::Stack(stack) => stack.read_page(index),
        FrameSource::Video(video) => video.read_one(index),
    }
}

/// A frame file's path and bytes, undecoded, with its size and BLAKE3 hash
/// from those bytes, for provenance: a frame is read once. Frames in
/// files only (a stack's or a video's file is hashed whole).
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
    // frame (docs/benchmarks.md, session 13).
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
    let meta = match std::fs::metadata(&path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(RecordingError::Frame {
                path,
                frame: index,
                message: format!(
                    "missing: no such file, while frames before and after it are there (they are numbered from 000000 to {} without gaps)",
                    files.frame_count - 1
                ),
            })
        }
        m => m.map_err(io(&path))?,
    };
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
    Ok(dynamic_to_frame(img))
}

/// A decoded image as a frame: grey kept at its depth, colour as its
/// 16-bit luma.
pub(super) fn dynamic_to_frame(img: image::DynamicImage) -> (Frame, FrameNote) {
    let (width, height) = (img.width(), img.height());
    let (samples, note) = match img {
        image::DynamicImage::ImageLuma8(g) => (Samples::Eight(g.into_raw()), FrameNote::Grey),
        image::DynamicImage::ImageLuma16(g) => (Samples::Sixteen(g.into_raw()), FrameNote::Grey),
        other => (
            Samples::Sixteen(other.to_luma16().into_raw()),
            FrameNote::Colour,
        ),
    };
    (
        Frame {
            width,
            height,
            samples,
        },
        note,
    )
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

    #[test]
    fn blank_is_a_span_under_two_counts_anywhere_in_the_frame() {
        let eight = |p: Vec<u8>| Frame::eight(p.len() as u32, 1, p);
        let mut pixels = vec![100u8; 5000];
        assert!(eight(pixels.clone()).is_blank());
        pixels[4999] = 101;
        assert!(eight(pixels.clone()).is_blank());
        // A single pixel two levels off, past the first blocks, is enough.
        pixels[4321] = 98;
        assert!(!eight(pixels).is_blank());
        assert!(eight(Vec::new()).is_blank());
        // 16-bit, counts alike: a saturated 12-bit sensor (4095), then one
        // count off; then two counts off, which is not blank.
        let sixteen = |p: Vec<u16>| Frame {
            width: p.len() as u32,
            height: 1,
            samples: Samples::Sixteen(p),
        };
        let mut deep = vec![4095u16; 5000];
        deep[4000] = 4094;
        assert!(sixteen(deep.clone()).is_blank());
        deep[4001] = 4093;
        assert!(!sixteen(deep).is_blank());
    }

    #[test]
    fn a_views_blankness_is_that_of_its_roi_alone() {
        // A 10 x 6 frame, flat but for a dark pixel at (7, 4).
        let mut pixels = vec![200u8; 60];
        pixels[4 * 10 + 7] = 20;
        let inside: Roi = [5, 2, 4, 4].into();
        let outside: Roi = [0, 0, 5, 6].into();
        assert!(!roi_is_blank(&pixels, 10, inside));
        assert!(roi_is_blank(&pixels, 10, outside));
    }
}
