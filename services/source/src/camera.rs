//! Cameras, video files and streams through OpenCV's videoio: what `gcnloc-source --camera`
//! reads instead of a dataset folder.
//!
//! A spec names one of four kinds, each opened with the one backend that reads it (so an
//! error says what was tried, not "could not open"):
//!
//! | spec | kind | backend | at its end |
//! | --- | --- | --- | --- |
//! | `/dev/video0` | a V4L2 device | V4L2 | lost: reopened |
//! | `rtsp://…`, `http://…`, `https://…`, `udp://…`, `tcp://…` | a network stream | FFmpeg | lost: reopened |
//! | `gst:<pipeline ending in appsink>` | a GStreamer pipeline | GStreamer | lost: reopened |
//! | any other path (`drive.mp4`, `.avi`, `.mkv`) | a video file | FFmpeg | the end of the run |
//!
//! ```
//! use gcnloc_source::camera::{CameraSpec, SourceKind};
//! assert_eq!(CameraSpec::parse("/dev/video2").unwrap().kind(), SourceKind::Device);
//! assert_eq!(CameraSpec::parse("rtsp://cam.local/1").unwrap().kind(), SourceKind::Stream);
//! assert_eq!(CameraSpec::parse("gst:videotestsrc ! appsink").unwrap().kind(), SourceKind::Gstreamer);
//! let file = CameraSpec::parse("drive.mp4").unwrap();
//! assert!(!file.is_live()); // its end is the end of the run, not a lost camera
//! assert!(CameraSpec::parse("gst:").is_err());
//! ```

use opencv::core::{Mat, Vector};
use opencv::prelude::*;
use opencv::{imgproc, videoio};
use std::path::PathBuf;
use std::time::Duration;

/// What a `--camera` spec names.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SourceKind {
    /// A V4L2 device (`/dev/video*`).
    Device,
    /// A network stream FFmpeg reads (RTSP, HTTP, UDP, TCP).
    Stream,
    /// A GStreamer pipeline that ends in `appsink`.
    Gstreamer,
    /// A video file.
    File,
}

impl SourceKind {
    pub fn name(self) -> &'static str {
        match self {
            SourceKind::Device => "V4L2 device",
            SourceKind::Stream => "stream",
            SourceKind::Gstreamer => "GStreamer pipeline",
            SourceKind::File => "video file",
        }
    }

    /// The backend that opens it: (OpenCV's id, its name).
    fn backend(self) -> (i32, &'static str) {
        match self {
            SourceKind::Device => (videoio::CAP_V4L2, "V4L2"),
            SourceKind::Stream | SourceKind::File => (videoio::CAP_FFMPEG, "FFMPEG"),
            SourceKind::Gstreamer => (videoio::CAP_GSTREAMER, "GSTREAMER"),
        }
    }
}

/// A parsed `--camera` spec.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CameraSpec {
    kind: SourceKind,
    /// What OpenCV opens: the device path, the URL, the pipeline or the file.
    target: String,
}

/// A camera, stream or file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum CameraError {
    #[error("--camera {0:?}: empty (a device such as /dev/video0, a video file, rtsp://… or gst:<pipeline>)")]
    Empty(String),
    #[error("--camera {spec}: this build's OpenCV has no {backend} backend, which a {kind} needs (it has: {have})")]
    NoBackend {
        spec: String,
        kind: &'static str,
        backend: &'static str,
        have: String,
    },
    #[error("--camera {spec}: no such file")]
    NoFile { spec: String },
    #[error("--camera {spec}: the {kind} could not be opened (tried OpenCV's {backend} backend{within})")]
    Open {
        spec: String,
        kind: &'static str,
        backend: &'static str,
        within: String,
    },
    #[error("--camera {spec}: opened, but its first frame could not be read within {timeout_s} s (tried OpenCV's {backend} backend)")]
    NoFirstFrame {
        spec: String,
        backend: &'static str,
        timeout_s: f64,
    },
    #[error("--camera {spec}: a {channels}-channel {depth}-bit frame; only 8-bit grey, BGR and BGRA frames are read")]
    Format {
        spec: String,
        channels: i32,
        depth: &'static str,
    },
    #[error("--camera {spec}: {0}", spec = .1)]
    OpenCv(opencv::Error, String),
}

impl CameraSpec {
    pub fn parse(spec: &str) -> Result<Self, CameraError> {
        let s = spec.trim();
        let (kind, target) = if let Some(pipeline) = s.strip_prefix("gst:") {
            (SourceKind::Gstreamer, pipeline.trim())
        } else if [
            "rtsp://", "rtsps://", "http://", "https://", "udp://", "tcp://", "rtmp://",
        ]
        .iter()
        .any(|p| s.starts_with(p))
        {
            (SourceKind::Stream, s)
        } else if s.starts_with("/dev/video") {
            (SourceKind::Device, s)
        } else {
            (SourceKind::File, s)
        };
        if target.is_empty() {
            return Err(CameraError::Empty(spec.to_string()));
        }
        Ok(Self {
            kind,
            target: target.to_string(),
        })
    }

    pub fn kind(&self) -> SourceKind {
        self.kind
    }

    /// Whether the source's end means it was lost (a camera, a stream), to be reopened; a
    /// file's end is the end of the run.
    pub fn is_live(&self) -> bool {
        self.kind != SourceKind::File
    }
}

impl std::fmt::Display for CameraSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.kind {
            SourceKind::Gstreamer => write!(f, "gst:{}", self.target),
            _ => f.write_str(&self.target),
        }
    }
}

/// What is asked of a device (`--camera-size`, `--camera-fps`) and how long opening and
/// reading may take before the source is taken as lost.
#[derive(Debug, Clone, Copy)]
pub struct Ask {
    pub size: Option<(u32, u32)>,
    pub fps: Option<f64>,
    pub timeout: Duration,
}

/// The backends this build's OpenCV has, for cameras, streams and files: what the source
/// says at start.
pub fn backends() -> String {
    let names = |list: opencv::Result<Vector<videoio::VideoCaptureAPIs>>| -> String {
        let names: Vec<String> = list
            .map(|v| {
                v.iter()
                    .filter_map(|api| videoio::get_backend_name(api).ok())
                    .collect()
            })
            .unwrap_or_default();
        if names.is_empty() {
            "none".into()
        } else {
            names.join(", ")
        }
    };
    format!(
        "cameras: {}; streams and files: {}",
        names(videoio::get_camera_backends()),
        names(videoio::get_stream_backends())
    )
}

fn has_backend(id: i32) -> bool {
    let Ok(list) = videoio::get_backends() else {
        return false;
    };
    list.iter().any(|api| api as i32 == id)
}

/// An open camera, stream or file, and the last frame grabbed from it.
pub struct Camera {
    spec: CameraSpec,
    cap: videoio::VideoCapture,
    frame: Mat,
    /// What the device or file actually gives (which may differ from what was asked).
    pub width: u32,
    pub height: u32,
    /// Frames per second the backend reports; `None` when it reports none (many streams).
    pub fps: Option<f64>,
    /// The backend's own name for what opened it.
    pub backend: String,
    /// A grabbed frame not yet handed out: `open` reads the first one to learn the size.
    pending: Option<Grabbed>,
    /// The last frame's time in the file (see [`Camera::grab`]).
    last_media_ms: Option<f64>,
}

/// One grabbed frame's stamps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grabbed {
    /// When the grab returned, ns since the Unix epoch (`CLOCK_REALTIME`).
    pub stamp_ns: u64,
    /// When the work on this frame began: a file's before its grab (which decodes it), a live
    /// source's when the grab returned (its grab waits for the camera, no work of ours).
    pub started: std::time::Instant,
    /// The frame's own time in the file or stream, ms from its start, when it has one.
    pub media_ms: Option<f64>,
}

impl Camera {
    /// Opens `spec` with its backend, asks a device for `ask`'s size and rate, and grabs the
    /// first frame (to learn the size). Every failure names the spec and the backend tried.
    pub fn open(spec: &CameraSpec, ask: &Ask) -> Result<Self, CameraError> {
        let (backend, backend_name) = spec.kind.backend();
        let name = spec.to_string();
        if !has_backend(backend) {
            return Err(CameraError::NoBackend {
                spec: name,
                kind: spec.kind.name(),
                backend: backend_name,
                have: backends(),
            });
        }
        if spec.kind == SourceKind::File && !PathBuf::from(&spec.target).is_file() {
            return Err(CameraError::NoFile { spec: name });
        }
        let cv = |e| CameraError::OpenCv(e, name.clone());
        let timeout_ms = ask.timeout.as_millis().min(i32::MAX as u128) as i32;
        // FFmpeg honours both time-outs (a stream that never answers must not hold the start).
        let params: Vector<i32> = match spec.kind {
            SourceKind::Stream | SourceKind::File => Vector::from_slice(&[
                videoio::CAP_PROP_OPEN_TIMEOUT_MSEC,
                timeout_ms,
                videoio::CAP_PROP_READ_TIMEOUT_MSEC,
                timeout_ms,
            ]),
            _ => Vector::new(),
        };
        let mut cap = videoio::VideoCapture::from_file_with_params(&spec.target, backend, &params)
            .map_err(cv)?;
        if !cap.is_opened().map_err(cv)? {
            return Err(CameraError::Open {
                spec: name,
                kind: spec.kind.name(),
                backend: backend_name,
                within: match spec.kind {
                    SourceKind::Stream => format!(", {} s to answer", ask.timeout.as_secs_f64()),
                    _ => String::new(),
                },
            });
        }
        if spec.kind == SourceKind::Device {
            // Asked of the driver; what it gives is read back below and reported.
            if let Some((w, h)) = ask.size {
                cap.set(videoio::CAP_PROP_FRAME_WIDTH, w as f64)
                    .map_err(cv)?;
                cap.set(videoio::CAP_PROP_FRAME_HEIGHT, h as f64)
                    .map_err(cv)?;
            }
            if let Some(fps) = ask.fps {
                cap.set(videoio::CAP_PROP_FPS, fps).map_err(cv)?;
            }
        }
        let backend = cap
            .get_backend_name()
            .unwrap_or_else(|_| backend_name.to_string());
        let fps = cap.get(videoio::CAP_PROP_FPS).map_err(cv)?;
        let mut camera = Self {
            spec: spec.clone(),
            cap,
            frame: Mat::default(),
            width: 0,
            height: 0,
            fps: (fps.is_finite() && fps > 0.0).then_some(fps),
            backend,
            pending: None,
            last_media_ms: None,
        };
        let first = camera
            .grab_frame()?
            .ok_or_else(|| CameraError::NoFirstFrame {
                spec: name.clone(),
                backend: backend_name,
                timeout_s: ask.timeout.as_secs_f64(),
            })?;
        camera.pending = Some(first);
        Ok(camera)
    }

    /// Skips to frame `index` of a file (a restarted source goes on after the last frame
    /// the pipeline saw). Live sources cannot seek: it does nothing there.
    pub fn seek(&mut self, index: u64) -> Result<(), CameraError> {
        if self.spec.is_live() || index == 0 {
            return Ok(());
        }
        let name = self.spec.to_string();
        self.cap
            .set(videoio::CAP_PROP_POS_FRAMES, index as f64)
            .map_err(|e| CameraError::OpenCv(e, name))?;
        self.pending = None;
        self.last_media_ms = None;
        Ok(())
    }

    /// Back to a file's first frame (`--loop`).
    pub fn seek_start(&mut self) -> Result<(), CameraError> {
        let name = self.spec.to_string();
        self.cap
            .set(videoio::CAP_PROP_POS_FRAMES, 0.0)
            .map_err(|e| CameraError::OpenCv(e, name))?;
        self.pending = None;
        self.last_media_ms = None;
        Ok(())
    }

    /// The frames of a file, as its container says (`None` for a live source, or a file
    /// that does not say).
    pub fn frame_count(&self) -> Option<u64> {
        let n = self.cap.get(videoio::CAP_PROP_FRAME_COUNT).ok()?;
        (!self.spec.is_live() && n.is_finite() && n >= 1.0).then_some(n as u64)
    }

    /// The next frame, or `None` at the end of a file or when a live source stopped giving
    /// frames (lost, or a read time-out).
    pub fn grab(&mut self) -> Result<Option<Grabbed>, CameraError> {
        match self.pending.take() {
            Some(g) => Ok(Some(g)),
            None => self.grab_frame(),
        }
    }

    fn grab_frame(&mut self) -> Result<Option<Grabbed>, CameraError> {
        let name = || self.spec.to_string();
        let before = std::time::Instant::now();
        // A backend error on read is a lost source too (a stream cut mid-frame).
        let Ok(true) = self.cap.grab() else {
            return Ok(None);
        };
        let stamp_ns = gcnloc_transport::time::now_ns();
        let started = match self.spec.is_live() {
            true => std::time::Instant::now(),
            false => before,
        };
        let Ok(true) = self.cap.retrieve(&mut self.frame, 0) else {
            return Ok(None);
        };
        if self.frame.empty() {
            return Ok(None);
        }
        if self.frame.depth() != opencv::core::CV_8U || ![1, 3, 4].contains(&self.frame.channels())
        {
            return Err(CameraError::Format {
                spec: name(),
                channels: self.frame.channels(),
                depth: match self.frame.depth() {
                    opencv::core::CV_16U | opencv::core::CV_16S => "16",
                    opencv::core::CV_32F | opencv::core::CV_32S => "32",
                    opencv::core::CV_64F => "64",
                    _ => "8",
                },
            });
        }
        self.width = self.frame.cols() as u32;
        self.height = self.frame.rows() as u32;
        let said = self.cap.get(videoio::CAP_PROP_POS_MSEC).unwrap_or(f64::NAN);
        let media_ms = gcnloc_vision::video::media_ms(said, self.last_media_ms, self.fps);
        self.last_media_ms = media_ms;
        Ok(Some(Grabbed {
            stamp_ns,
            started,
            media_ms,
        }))
    }

    /// Bytes of the last frame as RGB8.
    pub fn rgb_bytes(&self) -> usize {
        self.width as usize * self.height as usize * 3
    }

    /// Writes the last grabbed frame into `out` as RGB8 (`width × height × 3` bytes, rows top
    /// to bottom): OpenCV converts from the backend's BGR (or grey, BGRA) straight into it.
    pub fn write_rgb(&self, out: &mut [u8]) -> Result<(), CameraError> {
        let name = || self.spec.to_string();
        let (w, h) = (self.width as i32, self.height as i32);
        let code = gcnloc_vision::video::to_rgb_code(self.frame.channels());
        let mut flat = Mat::new_rows_cols_with_data_mut(h, w * 3, out)
            .map_err(|e| CameraError::OpenCv(e, name()))?;
        let mut rgb = flat
            .reshape_mut(3, h)
            .map_err(|e| CameraError::OpenCv(e, name()))?;
        let before = rgb.data();
        imgproc::cvt_color(&self.frame, &mut rgb, code, 0)
            .map_err(|e| CameraError::OpenCv(e, name()))?;
        // OpenCV writes into the given buffer when size and type match, which they do.
        debug_assert_eq!(before, rgb.data());
        Ok(())
    }
}

/// Waits between attempts to reopen a lost source: doubling from `first` up to `most`.
///
/// ```
/// use gcnloc_source::camera::Backoff;
/// use std::time::Duration;
/// let mut b = Backoff::new(Duration::from_millis(100), Duration::from_millis(350));
/// let waits: Vec<u128> = (0..4).map(|_| b.next_wait().as_millis()).collect();
/// assert_eq!(waits, [100, 200, 350, 350]);
/// b.reset();
/// assert_eq!(b.next_wait(), Duration::from_millis(100));
/// ```
#[derive(Debug, Clone)]
pub struct Backoff {
    first: Duration,
    most: Duration,
    next: Duration,
}

impl Backoff {
    pub fn new(first: Duration, most: Duration) -> Self {
        Self {
            first,
            most,
            next: first,
        }
    }

    pub fn next_wait(&mut self) -> Duration {
        let wait = self.next;
        self.next = (self.next * 2).min(self.most);
        wait
    }

    pub fn reset(&mut self) {
        self.next = self.first;
    }
}
