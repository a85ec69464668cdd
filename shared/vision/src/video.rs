//! OpenCV's FFmpeg backend as the decoder of `video:` datasets
//! ([`gcnloc_shared::dataset::VideoDecoder`]): [`install`] at a program's start, or run it
//! for another process ([`OpenCvVideo`] behind `gcnloc-source --decode-video`).

use gcnloc_shared::dataset::{DecodedFrame, VideoDecoder};
use opencv::core::Mat;
use opencv::prelude::*;
use opencv::{imgproc, videoio};
use std::path::Path;

/// Decodes with OpenCV's FFmpeg backend.
pub struct OpenCvVideo;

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
        let fps = cap.get(videoio::CAP_PROP_FPS).unwrap_or(0.0);
        let (mut bgr, mut rgb) = (Mat::default(), Mat::default());
        let (mut number, mut last_ms) = (0u64, None::<f64>);
        while cap.read(&mut bgr).map_err(cv)? {
            if bgr.empty() {
                break;
            }
            let code = match bgr.channels() {
                1 => imgproc::COLOR_GRAY2RGB,
                4 => imgproc::COLOR_BGRA2RGB,
                _ => imgproc::COLOR_BGR2RGB,
            };
            imgproc::cvt_color(&bgr, &mut rgb, code, 0).map_err(cv)?;
            let ms = cap.get(videoio::CAP_PROP_POS_MSEC).unwrap_or(f64::NAN);
            // As the camera source: a time that does not move on (FFmpeg says 0 for a file's
            // last frames) is the last one plus a frame period.
            let media_ms = match (ms.is_finite() && ms >= 0.0, last_ms) {
                (true, Some(last)) if ms > last => Some(ms),
                (true, None) => Some(ms),
                (_, Some(last)) if fps > 0.0 => Some(last + 1e3 / fps),
                _ => None,
            };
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
    gcnloc_shared::dataset::install_decoder(Box::new(OpenCvVideo));
}
