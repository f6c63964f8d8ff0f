//! A run's frames as one multi-page TIFF (`frames.tif` or `frames.tiff`,
//! what ImageJ and Fiji save): page k is frame k. The pages' directories
//! are found once, by walking the file's chain of them; a page is decoded
//! by the same TIFF decoder as a single-frame file, handed the file with
//! its header pointing at that page's directory (so any page is read
//! alone, in any order, on any thread, without the pages before it).

use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use super::frames::{dynamic_to_frame, Frame, FrameNote};
use super::{io, RecordingError};

/// Most pages a stack may list (a directory chain that loops or runs wild
/// in a damaged file is cut here).
const MAX_PAGES: usize = 10_000_000;

/// A multi-page TIFF's layout.
#[derive(Debug, Clone, PartialEq)]
pub struct Stack {
    /// The file.
    pub path: PathBuf,
    /// Byte offset of each page's directory.
    pages: Vec<u64>,
    /// Little-endian (`II`) or big-endian (`MM`).
    little_endian: bool,
    /// BigTIFF (64-bit offsets).
    big: bool,
    /// Why the chain of pages ended before its last said it would (a
    /// truncated or damaged file): the pages before are read.
    pub cut: Option<String>,
}

/// A TIFF file's bytes whose header's first-directory offset reads as
/// another page's: the decoder takes that page for the first.
struct FirstPage<R> {
    inner: R,
    /// Where the inner reader is (bytes).
    pos: u64,
    /// Where the header's offset lies, and what it reads as.
    at: u64,
    offset: Vec<u8>,
}

impl<R: Read> Read for FirstPage<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        let end = self.pos + n as u64;
        let (lo, hi) = (self.at, self.at + self.offset.len() as u64);
        for p in self.pos.max(lo)..end.min(hi) {
            buf[(p - self.pos) as usize] = self.offset[(p - lo) as usize];
        }
        self.pos = end;
        Ok(n)
    }
}

impl<R: Seek> Seek for FirstPage<R> {
    fn seek(&mut self, to: SeekFrom) -> std::io::Result<u64> {
        self.pos = self.inner.seek(to)?;
        Ok(self.pos)
    }
}

impl Stack {
    /// Read the stack's header and walk its directories.
    pub fn open(path: &Path) -> Result<Self, RecordingError> {
        let bad = |message: String| super::invalid(path, message);
        let mut f = BufReader::new(std::fs::File::open(path).map_err(io(path))?);
        let len = f.get_ref().metadata().map_err(io(path))?.len();
        let mut header = [0u8; 16];
        f.read_exact(&mut header[..8])
            .map_err(|_| bad("too short for a TIFF header".into()))?;
        let little_endian = match &header[..2] {
            b"II" => true,
            b"MM" => false,
            _ => return Err(bad("not a TIFF file (no II or MM at its start)".into())),
        };
        let u16_at = |b: &[u8]| {
            let a = [b[0], b[1]];
            if little_endian {
                u16::from_le_bytes(a)
            } else {
                u16::from_be_bytes(a)
            }
        };
        let u32_at = |b: &[u8]| {
            let a = [b[0], b[1], b[2], b[3]];
            u64::from(if little_endian {
                u32::from_le_bytes(a)
            } else {
                u32::from_be_bytes(a)
            })
        };
        let u64_at = |b: &[u8]| {
            let a: [u8; 8] = b[..8].try_into().expect("8 bytes");
            if little_endian {
                u64::from_le_bytes(a)
            } else {
                u64::from_be_bytes(a)
            }
        };
        let big = match u16_at(&header[2..4]) {
            42 => false,
            43 => {
                f.read_exact(&mut header[8..16])
                    .map_err(|_| bad("too short for a BigTIFF header".into()))?;
                true
            }
            v => return Err(bad(format!("not a TIFF file (version {v}, not 42 or 43)"))),
        };
        let mut next = if big {
            u64_at(&header[8..16])
        } else {
            u32_at(&header[4..8])
        };
        let mut pages = Vec::new();
        let mut cut = None;
        while next != 0 {
            if next >= len || pages.len() >= MAX_PAGES {
                cut = Some(format!(
                    "page {}'s directory at byte {next} lies past the file's end ({len} bytes)",
                    pages.len()
                ));
                break;
            }
            if pages.last().is_some_and(|&p| next <= p) {
                cut = Some(format!(
                    "page {}'s directory points back into the file",
                    pages.len()
                ));
                break;
            }
            f.seek(SeekFrom::Start(next)).map_err(io(path))?;
            let (count_len, entry_len, offset_len) = if big { (8, 20, 8) } else { (2, 12, 4) };
            let mut count = [0u8; 8];
            let mut offset = [0u8; 8];
            let read = f.read_exact(&mut count[..count_len]).and_then(|()| {
                let entries = if big {
                    u64_at(&count)
                } else {
                    u64::from(u16_at(&count))
                };
                f.seek(SeekFrom::Current((entries * entry_len) as i64))?;
                f.read_exact(&mut offset[..offset_len])
            });
            if read.is_err() {
                cut = Some(format!("page {}'s directory is cut short", pages.len()));
                break;
            }
            pages.push(next);
            next = if big {
                u64_at(&offset)
            } else {
                u32_at(&offset)
            };
        }
        if pages.is_empty() {
            return Err(bad(match cut {
                Some(why) => format!("no page can be read: {why}"),
                None => "a TIFF without a page".into(),
            }));
        }
        Ok(Self {
            path: path.to_path_buf(),
            pages,
            little_endian,
            big,
            cut,
        })
    }

    /// How many pages (frames) it holds.
    pub fn len(&self) -> usize {
        self.pages.len()
    }

    /// Whether it holds none (never, once opened).
    pub fn is_empty(&self) -> bool {
        self.pages.is_empty()
    }

    /// Decode page `k` as frame `k`.
    pub fn read_page(&self, k: usize) -> Result<(Frame, FrameNote), RecordingError> {
        let frame_error = |message: String| RecordingError::Frame {
            path: self.path.clone(),
            frame: k,
            message,
        };
        let &ifd = self.pages.get(k).ok_or_else(|| {
            frame_error(format!("no page {k}: the stack has {}", self.pages.len()))
        })?;
        let file = std::fs::File::open(&self.path).map_err(io(&self.path))?;
        let (at, offset) = if self.big {
            (8, self.bytes(ifd))
        } else {
            (4, self.bytes(ifd)[..4].to_vec())
        };
        let reader = BufReader::new(FirstPage {
            inner: file,
            pos: 0,
            at,
            offset,
        });
        let img = image::ImageReader::with_format(reader, image::ImageFormat::Tiff)
            .decode()
            .map_err(|e| frame_error(format!("page {k} cannot be decoded: {e}")))?;
        Ok(dynamic_to_frame(img))
    }

    /// `offset` in the file's byte order, 8 bytes (the first 4 for a
    /// classic TIFF's 32-bit offsets).
    fn bytes(&self, offset: u64) -> Vec<u8> {
        match (self.little_endian, self.big) {
            (true, true) => offset.to_le_bytes().to_vec(),
            (false, true) => offset.to_be_bytes().to_vec(),
            (true, false) => (offset as u32).to_le_bytes().to_vec(),
            (false, false) => (offset as u32).to_be_bytes().to_vec(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A stack of `n` pages, page k filled with k and a gradient.
    fn write_stack(path: &Path, n: u8, sixteen: bool) {
        let mut w = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
        let mut enc = tiff::encoder::TiffEncoder::new(&mut w).unwrap();
        for k in 0..n {
            if sixteen {
                let data: Vec<u16> = (0..12u16).map(|i| 1000 * u16::from(k) + i).collect();
                enc.write_image::<tiff::encoder::colortype::Gray16>(4, 3, &data)
                    .unwrap();
            } else {
                let data: Vec<u8> = (0..12u8).map(|i| 10 * k + i).collect();
                enc.write_image::<tiff::encoder::colortype::Gray8>(4, 3, &data)
                    .unwrap();
            }
        }
    }

    #[test]
    fn every_page_is_read_alone_in_any_order() {
        let dir = tempfile::tempdir().unwrap();
        for sixteen in [false, true] {
            let path = dir.path().join("frames.tif");
            write_stack(&path, 5, sixteen);
            let stack = Stack::open(&path).unwrap();
            assert_eq!(stack.len(), 5);
            for k in [4usize, 0, 2, 3, 1] {
                let (frame, note) = stack.read_page(k).unwrap();
                assert_eq!((frame.width, frame.height, note), (4, 3, FrameNote::Grey));
                let mut grey = Vec::new();
                frame.extend_grey(0, 12, &mut grey);
                let want: Vec<f32> = (0..12)
                    .map(|i| {
                        if sixteen {
                            (1000.0 * k as f32 + i as f32) / 257.0
                        } else {
                            (10 * k + i) as f32
                        }
                    })
                    .collect();
                assert_eq!(grey, want, "page {k}");
            }
            assert!(stack.read_page(5).is_err());
        }
    }

    #[test]
    fn a_cut_stack_is_named_as_such() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("frames.tif");
        write_stack(&path, 4, false);
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() - 20]).unwrap();
        // The pages whose directories are whole are read, the cut said.
        let stack = Stack::open(&path).unwrap();
        assert!(
            stack.cut.is_some() || stack.read_page(3).is_err(),
            "{stack:?}"
        );
        assert!(stack.read_page(0).is_ok());
        std::fs::write(&path, b"not a tiff at all").unwrap();
        let e = Stack::open(&path).unwrap_err().to_string();
        assert!(e.contains("frames.tif") && e.contains("not a TIFF"), "{e}");
    }
}
