//! OpenCV's FFmpeg backend as the decoder of `video:` datasets
//! ([`gcnloc_truth::dataset::VideoDecoder`]): [`install`] at a program's start, or run it
//! for another process ([`OpenCvVideo`] behind `gcnloc-source --decode-video`).

use gcnloc_truth::dataset::{DecodedFrame, VideoDecoder};
use opencv::core::Mat;
use opencv::prelude::*;
use opencv::{imgproc, videoio};
use std::path::Path;

/// Decodes with OpenCV's FFmpeg backend.
pub struct OpenCvVideo;

/// OpenCV's conversion to RGB of a frame a backend gave with `channels` (grey, BGR, BGRA).
pub fn to_rgb_code(channels: i32) -> i32 {
    match channels {
        1 => imgproc::COLOR_GRAY2RGB,
        4 => imgproc::COLOR_BGRA2RGB,
        _ => imgproc::COLOR_BGR2RGB,
    }
}

/// A frame's time in its file, from what the backend `said` (`CAP_PROP_POS_MSEC`), the last
/// frame's time and the frame rate: FFmpeg's backend can say 0 for a file's last frames (seen
/// here from the 149th of an H.264 MP4's 150), so a time that does not move on is the last
/// one plus a frame period.
///
/// ```
/// use gcnloc_vision::video::media_ms;
/// assert_eq!(media_ms(0.0, None, Some(10.0)), Some(0.0));
/// assert_eq!(media_ms(100.0, Some(0.0), Some(10.0)), Some(100.0));
/// assert_eq!(media_ms(0.0, Some(100.0), Some(10.0)), Some(200.0));
/// assert_eq!(media_ms(f64::NAN, None, None), None);
/// ```
pub fn media_ms(said: f64, last: Option<f64>, fps: Option<f64>) -> Option<f64> {
    let said = (said.is_finite() && said >= 0.0).then_some(said);
    match (said, last, fps) {
        (Some(ms), Some(last), _) if ms > last => Some(ms),
        (Some(ms), None, _) => Some(ms),
        (_, Some(last), Some(fps)) if fps > 0.0 => Some(last + 1e3 / fps),
        _ => said,
    }
}

impl VideoDecoder for OpenCvVideo {
    fn decode(
        &self,
        path: &Path,
        each: &mut dyn FnMut(DecodedFrame<'_>) -> Result<bool, String>,
    ) -> Result<(), String> {
        let name = path.to_str().ok_or("a path that is not UTF-8")?;
        let cv = |e: opencv::Error| e.to_string();
        let mut cap = videoio::VideoCapture::from_file(name, videoio::CAP_FFMPEG).map_err(cv)?;
        if !cap.is_opened().map_err(cv)? {
            return Err("OpenCV's FFmpeg backend cannot open it".into());
        }
        let fps = cap.get(videoio::CAP_PROP_FPS).ok();
        let (mut bgr, mut rgb) = (Mat::default(), Mat::default());
        let (mut number, mut last_ms) = (0u64, None::<f64>);
        while cap.read(&mut bgr).map_err(cv)? {
            if bgr.empty() {
                break;
            }
            imgproc::cvt_color(&bgr, &mut rgb, to_rgb_code(bgr.channels()), 0).map_err(cv)?;
            let said = cap.get(videoio::CAP_PROP_POS_MSEC).unwrap_or(f64::NAN);
            let media_ms = media_ms(said, last_ms, fps);
            last_ms = media_ms;
            let frame = DecodedFrame {
                number,
                media_ms,
                width: rgb.cols() as u32,
                height: rgb.rows() as u32,
                rgb: rgb.data_bytes().map_err(cv)?,
            };
            if !each(frame)? {
                break;
            }
            number += 1;
        }
        if number == 0 {
            return Err("no frame could be decoded".into());
        }
        Ok(())
    }
}

/// Makes `video:` datasets readable in this process (OpenCV's FFmpeg backend).
pub fn install() {
    gcnloc_truth::dataset::install_decoder(Box::new(OpenCvVideo));
}
