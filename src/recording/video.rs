//! A run's frames as one video file (`video.<ext>`: AVI, MKV, MOV, MP4,
//! Phantom's CINE, anything ffmpeg reads), decoded by the `ffmpeg` program
//! as a subprocess that streams raw grey pictures on a pipe: frame k is the
//! k-th decoded picture, its grey the luma, kept at 16 bits when the codec
//! holds more than 8. `ffprobe` gives the size, the count and the rate
//! first. Never the whole video in memory, never a folder of frames.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::mpsc::{sync_channel, Receiver};

use super::frames::{Frame, FrameNote, Samples};
use super::RecordingError;

/// Pictures the pipe's reader may hold ahead of the tracer.
const AHEAD: usize = 8;
/// The container's rate may differ from setup.toml's fps by this fraction
/// before a warning names both.
const RATE_TOLERANCE: f64 = 0.001;

/// A video's stream, as ffprobe reads it.
#[derive(Debug, Clone, PartialEq)]
pub struct Video {
    /// The file.
    pub path: PathBuf,
    /// Picture size (px).
    pub width: u32,
    /// Picture height (px).
    pub height: u32,
    /// Pictures the stream holds (its packets, counted by ffprobe).
    pub frames: usize,
    /// The container's frame rate (1/s), where it gives one.
    pub rate_hz: Option<f64>,
    /// Whether the codec's luma has more than 8 bits (read as 16-bit grey).
    pub sixteen: bool,
    /// The codec and its pixel format, for messages (`ffv1 gray`).
    pub codec: String,
}

/// What to say when ffmpeg or ffprobe cannot be run.
fn not_found(path: &Path, program: &str, e: &std::io::Error) -> RecordingError {
    let message = if e.kind() == std::io::ErrorKind::NotFound {
        format!(
            "`{program}` is not on PATH: videos are decoded by ffmpeg; install it (Debian or Ubuntu: \
             apt-get install -y ffmpeg; macOS: brew install ffmpeg), or give the run's frames as \
             PNG files or a TIFF stack"
        )
    } else {
        format!("cannot run `{program}`: {e}")
    };
    super::invalid(path, message)
}

/// `a/b` or a plain number as a rate; `None` for 0 or N/A.
fn parse_rate(text: &str) -> Option<f64> {
    let rate = match text.split_once('/') {
        Some((a, b)) => a.trim().parse::<f64>().ok()? / b.trim().parse::<f64>().ok()?,
        None => text.trim().parse().ok()?,
    };
    (rate.is_finite() && rate > 0.0).then_some(rate)
}

impl Video {
    /// Read the video's first video stream with ffprobe.
    pub fn probe(path: &Path) -> Result<Self, RecordingError> {
        let out = Command::new("ffprobe")
            .args(["-v", "error", "-select_streams", "v:0", "-count_packets", "-show_entries"])
            .arg("stream=codec_name,width,height,pix_fmt,avg_frame_rate,r_frame_rate,nb_read_packets,bits_per_raw_sample")
            .args(["-of", "default=noprint_wrappers=1"])
            .arg(path)
            .stdin(Stdio::null())
            .output()
            .map_err(|e| not_found(path, "ffprobe", &e))?;
        let text = String::from_utf8_lossy(&out.stdout);
        let field = |name: &str| {
            text.lines()
                .find_map(|l| l.strip_prefix(name)?.strip_prefix('='))
                .map(str::trim)
                .filter(|v| !v.is_empty() && *v != "N/A")
        };
        let bad = |why: &str| {
            let stderr = String::from_utf8_lossy(&out.stderr);
            let first = stderr.lines().next().unwrap_or("").trim();
            super::invalid(
                path,
                if first.is_empty() {
                    format!("ffprobe finds no video stream ({why})")
                } else {
                    format!("ffprobe cannot read it ({why}): {first}")
                },
            )
        };
        let number = |name: &str| field(name).and_then(|v| v.parse::<u64>().ok());
        let (Some(width), Some(height)) = (number("width"), number("height")) else {
            return Err(bad("no picture size"));
        };
        let frames = number("nb_read_packets").ok_or_else(|| bad("no picture count"))? as usize;
        if frames == 0 || width == 0 || height == 0 {
            return Err(bad("no pictures"));
        }
        let pix_fmt = field("pix_fmt").unwrap_or("unknown");
        let bits = number("bits_per_raw_sample").unwrap_or(8);
        // A pixel format of more than 8 bits a sample names them (gray16le,
        // yuv420p10le, gray12le, rgb48be).
        let deep = ["9", "10", "12", "14", "16", "48", "64"]
            .iter()
            .any(|b| pix_fmt.contains(&format!("{b}le")) || pix_fmt.contains(&format!("{b}be")));
        Ok(Self {
            path: path.to_path_buf(),
            width: width as u32,
            height: height as u32,
            frames,
            rate_hz: field("avg_frame_rate")
                .and_then(parse_rate)
                .or_else(|| field("r_frame_rate").and_then(parse_rate)),
            sixteen: bits > 8 || deep,
            codec: format!(
                "{} {pix_fmt}",
                field("codec_name").unwrap_or("unknown codec")
            ),
        })
    }

    /// A warning when the container's rate and setup.toml's `fps` differ by
    /// more than 0.1 %.
    pub fn rate_warning(&self, fps: f64) -> Option<String> {
        let rate = self.rate_hz?;
        ((rate / fps - 1.0).abs() > RATE_TOLERANCE).then(|| {
            format!(
                "{}: the container's frame rate is {rate:.4} /s, setup.toml's fps {fps}: the frames are timed by setup.toml's",
                self.path.display()
            )
        })
    }

    /// Bytes of one raw picture.
    fn picture_bytes(&self) -> usize {
        self.width as usize * self.height as usize * if self.sixteen { 2 } else { 1 }
    }

    /// ffmpeg's arguments for raw grey pictures on stdout, after `filters`.
    fn command(&self, filters: &[&str]) -> Command {
        let mut c = Command::new("ffmpeg");
        c.args(["-v", "error", "-nostdin", "-i"])
            .arg(&self.path)
            .args(["-map", "0:v:0"])
            .args(filters)
            .args(["-f", "rawvideo", "-pix_fmt"])
            .arg(if self.sixteen { "gray16le" } else { "gray" })
            .arg("-")
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        c
    }

    /// One raw picture as a frame.
    fn frame(&self, bytes: &[u8]) -> Frame {
        let samples = if self.sixteen {
            Samples::Sixteen(
                bytes
                    .chunks_exact(2)
                    .map(|b| u16::from_le_bytes([b[0], b[1]]))
                    .collect(),
            )
        } else {
            Samples::Eight(bytes.to_vec())
        };
        Frame {
            width: self.width,
            height: self.height,
            samples,
        }
    }

    fn frame_error(&self, k: usize, message: String) -> RecordingError {
        RecordingError::Frame {
            path: self.path.clone(),
            frame: k,
            message,
        }
    }

    /// Picture `k` alone (ffmpeg decodes the pictures before it and keeps
    /// that one): for the few frames read again after the streaming.
    pub fn read_one(&self, k: usize) -> Result<(Frame, FrameNote), RecordingError> {
        let select = format!("select=eq(n\\,{k})");
        let out = self
            .command(&["-vf", &select, "-fps_mode", "passthrough", "-frames:v", "1"])
            .output()
            .map_err(|e| not_found(&self.path, "ffmpeg", &e))?;
        let n = self.picture_bytes();
        if out.stdout.len() < n {
            let stderr = String::from_utf8_lossy(&out.stderr);
            return Err(self.frame_error(
                k,
                format!(
                    "ffmpeg gives no picture {k} ({} pictures listed){}",
                    self.frames,
                    stderr
                        .lines()
                        .next()
                        .map_or(String::new(), |l| format!(": {l}"))
                ),
            ));
        }
        Ok((self.frame(&out.stdout[..n]), FrameNote::Grey))
    }

    /// Every picture in order, decoded by one ffmpeg process whose pipe is
    /// read on its own thread.
    pub fn stream(&self) -> Result<VideoStream, RecordingError> {
        let mut child = self
            .command(&[])
            .spawn()
            .map_err(|e| not_found(&self.path, "ffmpeg", &e))?;
        let mut stdout = child.stdout.take().expect("piped stdout");
        let mut stderr = child.stderr.take().expect("piped stderr");
        let n = self.picture_bytes();
        let (tx, rx) = sync_channel::<Vec<u8>>(AHEAD);
        let reader = std::thread::spawn(move || loop {
            let mut buf = vec![0u8; n];
            if stdout.read_exact(&mut buf).is_err() || tx.send(buf).is_err() {
                break;
            }
        });
        let errors = std::thread::spawn(move || {
            let mut text = String::new();
            let _ = stderr.read_to_string(&mut text);
            text
        });
        Ok(VideoStream {
            video: self.clone(),
            rx,
            child,
            reader: Some(reader),
            errors: Some(errors),
            next: 0,
            ended: None,
        })
    }
}

/// The pictures of one ffmpeg process, in order.
pub struct VideoStream {
    video: Video,
    rx: Receiver<Vec<u8>>,
    child: std::process::Child,
    reader: Option<std::thread::JoinHandle<()>>,
    errors: Option<std::thread::JoinHandle<String>>,
    next: usize,
    /// Why the pictures ended early, once they have.
    ended: Option<String>,
}

impl VideoStream {
    /// The next picture, as frame `k` (the count so far), or why there is
    /// none: a picture ffmpeg could not give is an undecodable frame, and
    /// so is every one after it that the container lists.
    pub fn next_frame(&mut self) -> Result<Frame, RecordingError> {
        let k = self.next;
        self.next += 1;
        if self.ended.is_none() {
            match self.rx.recv() {
                Ok(bytes) => return Ok(self.video.frame(&bytes)),
                Err(_) => {
                    let _ = self.child.wait();
                    let stderr = self
                        .errors
                        .take()
                        .and_then(|h| h.join().ok())
                        .unwrap_or_default();
                    let first = stderr.lines().next().unwrap_or("").trim().to_string();
                    self.ended = Some(format!(
                        "ffmpeg decoded only {k} of the {} pictures the container lists{}",
                        self.video.frames,
                        if first.is_empty() {
                            String::new()
                        } else {
                            format!(": {first}")
                        }
                    ));
                }
            }
        }
        Err(self
            .video
            .frame_error(k, self.ended.clone().unwrap_or_default()))
    }
}

impl VideoStream {
    /// What ffmpeg said on its error stream while it decoded the pictures
    /// read, when it said anything and they did not end early (that is
    /// said as undecodable frames): a damaged picture it concealed (FFV1 at
    /// level 3 checks each slice's CRC) is given whole, so only its words
    /// tell. `None` when it was silent.
    pub fn finish(mut self) -> Option<String> {
        if self.ended.is_some() {
            return None;
        }
        // Pictures beyond the frames read are not wanted: a process still
        // writing them is stopped.
        drop(std::mem::replace(&mut self.rx, sync_channel(0).1));
        if !matches!(self.child.try_wait(), Ok(Some(_))) {
            let _ = self.child.kill();
        }
        let _ = self.child.wait();
        let text = self.errors.take()?.join().ok()?;
        // ffmpeg opens a line with `[decoder @ 0x...]`: an address that
        // differs from run to run, left out so the message does not.
        let lines: Vec<&str> = text
            .lines()
            .map(|l| match l.trim().split_once("] ") {
                Some((tag, rest)) if tag.starts_with('[') && tag.contains(" @ ") => rest,
                _ => l.trim(),
            })
            .filter(|l| !l.is_empty())
            .collect();
        let first = lines.first()?;
        Some(format!(
            "{}: ffmpeg reported {} problem(s) while decoding, the first: {first}; \
             the pictures were used as it gave them (a damaged one may be wrong)",
            self.video.path.display(),
            lines.len()
        ))
    }
}

impl Drop for VideoStream {
    fn drop(&mut self) {
        // A run that stops reading early (it failed) must not leave ffmpeg
        // writing into a full pipe.
        let _ = self.child.kill();
        let _ = self.child.wait();
        drop(std::mem::replace(&mut self.rx, sync_channel(0).1));
        if let Some(r) = self.reader.take() {
            let _ = r.join();
        }
        if let Some(e) = self.errors.take() {
            let _ = e.join();
        }
    }
}
