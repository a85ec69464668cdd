//! Your own drive as a dataset: `video:<file>[,track=<gpx|nmea|csv>][,every=<m>][,step=<n>][,start=<ISO time>]`.
//!
//! The frames of a video, sampled by distance along a GPS track (`every` metres, default
//! [`DEFAULT_EVERY_M`]: a frame is kept when it is at least that far along the track from the
//! last kept one) or, without a track, every `step`-th frame (default 1). With a track, each
//! frame is placed at the video's start (`start=`, else the MP4's creation time) plus its own
//! time in the file; frames outside the track's span are skipped and counted. The kept frames
//! are written once as PNG into a cache folder (`$XDG_CACHE_HOME/gcnloc/video/<key>`, else
//! `~/.cache/…`; the key hashes the video's path, size and modification time, the track's
//! bytes and the options), so that every reader of a dataset — build-map's workers, the
//! descriptor cache, an outside teacher that opens a map's frames — reads files as for any
//! other dataset.
//!
//! This crate links no video decoder: a program that reads videos installs one at start
//! ([`install_decoder`]). `gcnloc-source` installs OpenCV's (`gcnloc-vision`), in process;
//! the `gcnloc` command installs a [`SubprocessDecoder`] that runs `gcnloc-source
//! --decode-video` (OpenCV's video libraries — FFmpeg, GStreamer, some 250 shared libraries
//! and ~40 MB of resident memory — stay out of every other command). Without one a `video:`
//! spec is refused saying so.

use super::{extracted, odometry_from_positions, DatasetError, FrameReader, FrameRecord, Skipped};
use crate::geo::{distance_m, LatLon};
use crate::track::{mp4_creation_ns, parse_iso8601_ns, Track};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// What frames without a position were outside of.
const TRACK_SPAN: &str = "the track's time span";

/// Metres between kept frames along a track, by default.
pub const DEFAULT_EVERY_M: f64 = 10.0;

/// One decoded frame, as a [`VideoDecoder`] hands it over.
pub struct DecodedFrame<'a> {
    /// The frame's number in the file, from 0.
    pub number: u64,
    /// Its time in the file, ms from the start, when the decoder knows it.
    pub media_ms: Option<f64>,
    pub width: u32,
    pub height: u32,
    /// RGB8, rows top to bottom.
    pub rgb: &'a [u8],
}

/// What decodes a video file, frame after frame.
pub trait VideoDecoder: Send + Sync {
    /// Calls `each` with every frame of `path` in order; `each` returns false to stop. An error
    /// says why the file cannot be decoded (it names nothing: the caller names the file).
    fn decode(
        &self,
        path: &Path,
        each: &mut dyn FnMut(DecodedFrame<'_>) -> Result<bool, String>,
    ) -> Result<(), String>;
}

/// Writes one decoded frame as [`SubprocessDecoder`] reads it: frame number (u64), time in
/// the file in ms (f64, NaN when unknown), width, height (u32), then the RGB bytes; little
/// endian.
pub fn write_frame(out: &mut impl std::io::Write, f: &DecodedFrame<'_>) -> std::io::Result<()> {
    out.write_all(&f.number.to_le_bytes())?;
    out.write_all(&f.media_ms.unwrap_or(f64::NAN).to_le_bytes())?;
    out.write_all(&f.width.to_le_bytes())?;
    out.write_all(&f.height.to_le_bytes())?;
    out.write_all(f.rgb)
}

/// A decoder in another process: `program --decode-video FILE` writes every frame to its
/// stdout ([`write_frame`]), and says on stderr, with a non-zero exit, why it cannot.
pub struct SubprocessDecoder {
    pub program: PathBuf,
}

impl VideoDecoder for SubprocessDecoder {
    fn decode(
        &self,
        path: &Path,
        each: &mut dyn FnMut(DecodedFrame<'_>) -> Result<bool, String>,
    ) -> Result<(), String> {
        use std::io::Read;
        let mut child = std::process::Command::new(&self.program)
            .arg("--decode-video")
            .arg(path)
            .stdin(std::process::Stdio::null())
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .map_err(|e| format!("cannot run {}: {e}", self.program.display()))?;
        let mut out = std::io::BufReader::new(child.stdout.take().expect("piped"));
        let mut err_pipe = child.stderr.take().expect("piped");
        let said = std::thread::spawn(move || {
            let mut s = String::new();
            let _ = err_pipe.read_to_string(&mut s);
            s
        });
        let mut head = [0u8; 24];
        let mut rgb = Vec::new();
        let mut stopped = false;
        let mut failed = None;
        loop {
            match out.read_exact(&mut head) {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => break,
                Err(e) => {
                    failed = Some(e.to_string());
                    break;
                }
            }
            let mut r = crate::bytes::Reader(&head);
            let (number, ms, width, height) = (r.u64(), r.f64(), r.u32(), r.u32());
            rgb.resize(width as usize * height as usize * 3, 0);
            if let Err(e) = out.read_exact(&mut rgb) {
                failed = Some(format!("frame {number} cut short: {e}"));
                break;
            }
            let frame = DecodedFrame {
                number,
                media_ms: ms.is_finite().then_some(ms),
                width,
                height,
                rgb: &rgb,
            };
            if !each(frame)? {
                stopped = true;
                break;
            }
        }
        drop(out);
        if stopped {
            let _ = child.kill();
        }
        let status = child.wait().map_err(|e| e.to_string())?;
        let said = said.join().unwrap_or_default();
        let said = said.lines().last().unwrap_or("").trim().to_string();
        match (failed, status.success() || stopped) {
            (Some(e), _) => Err(format!("{e} ({said})")),
            (None, false) => Err(match said.is_empty() {
                true => format!(
                    "{} --decode-video failed ({status})",
                    self.program.display()
                ),
                false => said,
            }),
            (None, true) => Ok(()),
        }
    }
}

static DECODER: OnceLock<Box<dyn VideoDecoder>> = OnceLock::new();

/// Installs the decoder `video:` datasets are read with (once; later calls do nothing).
pub fn install_decoder(decoder: Box<dyn VideoDecoder>) {
    let _ = DECODER.set(decoder);
}

/// The options of a `video:` spec.
#[derive(Debug, Clone, PartialEq)]
pub struct VideoOptions {
    pub track: Option<PathBuf>,
    pub every_m: f64,
    pub step: u64,
    pub start_ns: Option<u64>,
}

impl VideoOptions {
    /// Parses the options after the file (`track=…`, `every=…`, `step=…`, `start=…`).
    pub fn parse(options: &[&str]) -> Result<Self, String> {
        let mut o = VideoOptions {
            track: None,
            every_m: DEFAULT_EVERY_M,
            step: 1,
            start_ns: None,
        };
        let (mut every, mut step) = (false, false);
        for opt in options {
            match opt.split_once('=') {
                Some(("track", v)) => o.track = Some(PathBuf::from(v)),
                Some(("every", v)) => {
                    every = true;
                    o.every_m = v
                        .parse()
                        .ok()
                        .filter(|m: &f64| m.is_finite() && *m > 0.0)
                        .ok_or_else(|| format!("every must be a positive number of metres, not {v:?}"))?;
                }
                Some(("step", v)) => {
                    step = true;
                    o.step = v
                        .parse()
                        .ok()
                        .filter(|n: &u64| *n >= 1)
                        .ok_or_else(|| format!("step must be a whole number of frames ≥ 1, not {v:?}"))?;
                }
                Some(("start", v)) => o.start_ns = Some(parse_iso8601_ns(v)?),
                _ => {
                    return Err(format!(
                        "unknown video option {opt:?} (track=<gpx|nmea|csv>, every=<metres>, step=<frames>, start=<ISO time>)"
                    ))
                }
            }
        }
        match (&o.track, every, step) {
            (None, true, _) => Err("every= samples by distance along a track: give track=".into()),
            (Some(_), _, true) => Err(
                "step= is for a video without a track (with one, every= samples by distance)"
                    .into(),
            ),
            _ => Ok(o),
        }
    }
}

pub struct VideoDataset {
    spec: String,
    frames: Vec<FrameRecord>,
    skipped: Vec<Skipped>,
}

impl VideoDataset {
    pub fn open(spec: &str, file: &Path, options: &[&str]) -> Result<Self, DatasetError> {
        let bad = |reason: String| DatasetError::BadOption {
            spec: spec.to_string(),
            reason,
        };
        let o = VideoOptions::parse(options).map_err(bad)?;
        // The video is there (named if not) before its track is read.
        std::fs::metadata(file).map_err(DatasetError::read(file))?;
        let track = match &o.track {
            Some(t) => Some(Track::read(t).map_err(|e| DatasetError::Invalid {
                path: t.clone(),
                reason: e.reason.clone(),
            })?),
            None => None,
        };
        let start_ns = match (&track, o.start_ns) {
            (None, _) => None,
            (Some(_), Some(s)) => Some(s),
            (Some(_), None) => Some(mp4_creation_ns(file).ok_or_else(|| DatasetError::Invalid {
                path: file.to_path_buf(),
                reason: "the video says no creation time (an MP4's moov/mvhd): give start=<ISO time> in the spec".into(),
            })?),
        };
        // The cache key: the video as it is on disk, the track's bytes, the options.
        let mut h = crc32fast::Hasher::new();
        extracted::hash_file(&mut h, file)?;
        if let Some(t) = &o.track {
            h.update(&std::fs::read(t).map_err(DatasetError::read(t))?);
        }
        // v2: the index has an odometry column.
        h.update(format!("{} {} {:?} v2", o.every_m, o.step, start_ns).as_bytes());
        let root = extracted::cache_root("video").ok_or_else(|| DatasetError::Invalid {
            path: file.to_path_buf(),
            reason: "no $XDG_CACHE_HOME or $HOME for the video's frames".into(),
        })?;
        let name = file.file_stem().and_then(|n| n.to_str()).unwrap_or("video");
        let dir = root.join(format!("{name}-{:08x}", h.finalize()));
        let index = dir.join("frames.csv");
        let (mut frames, skipped) = match std::fs::read_to_string(&index) {
            Ok(text) => extracted::read_index(&dir, &index, &text, TRACK_SPAN)?,
            Err(_) => Self::extract(file, &dir, &index, track.as_ref(), start_ns, &o)?,
        };
        if frames.is_empty() {
            return Err(DatasetError::Invalid {
                path: file.to_path_buf(),
                reason: match &o.track {
                    Some(t) => format!(
                        "no frame of the video is inside the track {}'s time span (the video starts at {}): do they overlap?",
                        t.display(),
                        start_ns.map_or("?".into(), |s| format!("{:.3} s after the epoch", s as f64 / 1e9))
                    ),
                    None => "no frames".into(),
                },
            });
        }
        odometry_from_positions(&mut frames);
        Ok(Self {
            spec: spec.to_string(),
            frames,
            skipped,
        })
    }

    /// Decodes the video, keeps the sampled frames as PNG in `dir` and writes the index last
    /// (a folder without one is an extraction cut short: done again).
    fn extract(
        file: &Path,
        dir: &Path,
        index: &Path,
        track: Option<&Track>,
        start_ns: Option<u64>,
        o: &VideoOptions,
    ) -> Result<(Vec<FrameRecord>, Vec<Skipped>), DatasetError> {
        let decoder = DECODER.get().ok_or_else(|| DatasetError::Invalid {
            path: file.to_path_buf(),
            reason: "this program reads no videos (no video decoder is installed)".into(),
        })?;
        let _ = std::fs::remove_dir_all(dir);
        std::fs::create_dir_all(dir).map_err(DatasetError::read(dir))?;
        let (mut frames, mut skipped) = (Vec::new(), Vec::new());
        let mut text = String::from(extracted::INDEX_HEADER);
        let mut last: Option<LatLon> = None;
        let mut outside = 0u64;
        let mut failed: Option<String> = None;
        let what = |n: u64| format!("{} frame {n}", file.display());
        decoder
            .decode(file, &mut |f| {
                let (stamp_ns, position) = match (track, start_ns) {
                    (Some(t), Some(start)) => {
                        let Some(ms) = f.media_ms else {
                            return Err(format!("frame {} has no time in the file", f.number));
                        };
                        let at = start + (ms * 1e6).round() as u64;
                        match t.at(at) {
                            Some(p) => (Some(at), Some(p)),
                            None => {
                                outside += 1;
                                return Ok(true);
                            }
                        }
                    }
                    _ => (None, None),
                };
                let keep = match (position, last) {
                    (Some(p), Some(prev)) => distance_m(prev, p) >= o.every_m - 1e-3,
                    (Some(_), None) => true,
                    (None, _) => f.number % o.step == 0,
                };
                if !keep {
                    return Ok(true);
                }
                let png = dir.join(format!("{:07}.png", f.number));
                let Some(img) = image::RgbImage::from_raw(f.width, f.height, f.rgb.to_vec()) else {
                    failed = Some(format!(
                        "frame {}: {} bytes for {}×{}",
                        f.number,
                        f.rgb.len(),
                        f.width,
                        f.height
                    ));
                    return Ok(false);
                };
                if let Err(e) = img.save(&png) {
                    failed = Some(format!("{}: {e}", png.display()));
                    return Ok(false);
                }
                last = position.or(last);
                let record = FrameRecord {
                    stamp_ns,
                    position,
                    ..FrameRecord::at(frames.len(), png)
                };
                text += &extracted::index_line(&record, f.number);
                frames.push(record);
                Ok(true)
            })
            .map_err(|reason| DatasetError::Invalid {
                path: file.to_path_buf(),
                reason: format!("cannot decode it: {reason}"),
            })?;
        if let Some(reason) = failed {
            return Err(DatasetError::Invalid {
                path: dir.to_path_buf(),
                reason,
            });
        }
        extracted::finish_index(
            index,
            text,
            !frames.is_empty(),
            (outside, TRACK_SPAN),
            what(0),
            &mut skipped,
        )?;
        Ok((frames, skipped))
    }
}

impl FrameReader for VideoDataset {
    fn describe(&self) -> String {
        self.spec.clone()
    }
    fn frames(&self) -> &[FrameRecord] {
        &self.frames
    }
    fn skipped(&self) -> &[Skipped] {
        &self.skipped
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn options_are_checked_and_name_what_is_wrong() {
        assert_eq!(VideoOptions::parse(&[]).unwrap().step, 1);
        let o =
            VideoOptions::parse(&["track=a.gpx", "every=5", "start=2026-06-01T10:00:00Z"]).unwrap();
        assert_eq!(
            (o.every_m, o.start_ns),
            (5.0, Some(1_780_308_000_000_000_000))
        );
        for (opts, want) in [
            (vec!["every=5"], "track="),
            (vec!["track=a.gpx", "step=2"], "without a track"),
            (vec!["step=0"], "step"),
            (vec!["track=a.gpx", "every=-1"], "every"),
            (vec!["speed=3"], "speed=3"),
        ] {
            let e = VideoOptions::parse(&opts).unwrap_err();
            assert!(e.contains(want), "{opts:?}: {e}");
        }
    }
}
