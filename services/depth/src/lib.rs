//! Monocular depth: mobile PyDNet (`models/pydnet_v1_448x640.onnx`, docs/models.md) run
//! through OpenCV's dnn module, turned into an 8-bit depth image.
//!
//! Shapes: an RGB8 frame `h × w × 3` is resized to the model's fixed 640×448, scaled to
//! [0, 1] into the NHWC tensor `[1, 448, 640, 3]`; the output `out0` `[1, 448, 640, 1]` is a
//! relative depth (larger = farther, not metres). [`to_depth_u8`] maps it to 0..255 between
//! two percentiles (the model emits isolated outliers, which min/max would let squash
//! everything else), and the 8-bit image is resized back to the frame's size (bilinear).
//! 255 is far, 0 is near.
//!
//! ```no_run
//! use gcnloc_depth::MonoDepth;
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let mut depth = MonoDepth::load(None, Default::default())?;
//! let (w, h) = (1080, 800);
//! let rgb = vec![128u8; w * h * 3];
//! let mut out = vec![0u8; w * h];
//! depth.depth_image(&rgb, w as u32, h as u32, &mut out)?;
//! # Ok(()) }
//! ```

/// The version of the code that makes this attribute's images, raised whenever a change
/// alters them: gcnloc's descriptor cache keys on it (with the settings and the model file),
/// and shared/offline/tests/golden.rs fails when the images change and this does not.
pub const VERSION: u32 = 1;

use gcnloc_vision::{self as model, tensor_shape, tensor_values, ModelError, OnnxNet};
use opencv::core::{Mat, Size};
use opencv::imgproc;
use opencv::prelude::*;
use std::path::Path;

/// The model file in `models/`.
pub const MODEL_FILE: &str = "pydnet_v1_448x640.onnx";
/// The model's fixed input size.
pub const INPUT_W: u32 = 640;
pub const INPUT_H: u32 = 448;
const OUTPUT: &str = "out0";

#[derive(Debug, thiserror::Error)]
pub enum DepthError {
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error(transparent)]
    Input(#[from] model::ImageInputError),
    #[error("the model gave `out0` of shape {0:?}, expected [1, 448, 640, 1]")]
    Shape(Vec<i32>),
    #[error(transparent)]
    Percentiles(#[from] gcnloc_contract::attributes::BadPercentiles),
    #[error("stereo: {0}")]
    Stereo(String),
    #[error("depth output has {actual} bytes, expected {expected}")]
    Output { expected: usize, actual: usize },
    #[error("OpenCV: {0}")]
    OpenCv(#[from] opencv::Error),
}

/// The PyDNet network.
pub struct DepthModel {
    net: OnnxNet,
}

impl DepthModel {
    /// Loads `path`, or `models/pydnet_v1_448x640.onnx` (see [`model::locate`]).
    pub fn load(path: Option<&Path>) -> Result<Self, DepthError> {
        let path = model::locate(path, MODEL_FILE)?;
        Ok(Self {
            net: OnnxNet::load(&path, &[OUTPUT])?,
        })
    }

    pub fn path(&self) -> &Path {
        self.net.path()
    }

    /// Relative depth (`448 × 640`, row-major) of an input tensor `[1, 448, 640, 3]`.
    pub fn depth_of_tensor(&mut self, tensor: &[f32]) -> Result<Vec<f32>, DepthError> {
        let outs = self
            .net
            .run(tensor, &[1, INPUT_H as i32, INPUT_W as i32, 3])?;
        let shape = tensor_shape(&outs[0]);
        let n = (INPUT_W * INPUT_H) as usize;
        let plausible = shape.iter().product::<i32>() as usize == n
            && shape.contains(&(INPUT_H as i32))
            && shape.contains(&(INPUT_W as i32));
        if !plausible {
            return Err(DepthError::Shape(shape));
        }
        Ok(tensor_values(&outs[0])?.to_vec())
    }
}

/// Resizes an RGB8 frame to 640×448 and writes the NHWC tensor (RGB, v / 255).
pub fn preprocess(
    rgb: &[u8],
    width: u32,
    height: u32,
    resized: &mut Mat,
    tensor: &mut Vec<f32>,
) -> Result<(), DepthError> {
    model::resize_rgb(rgb, width, height, INPUT_W, INPUT_H, resized)?;
    tensor.clear();
    tensor.extend(resized.data_bytes()?.iter().map(|&v| v as f32 / 255.0));
    Ok(())
}

/// An output buffer of `width × height` bytes, or the error that says it is not.
fn check_output(out: &[u8], width: u32, height: u32) -> Result<(), DepthError> {
    let expected = width as usize * height as usize;
    if out.len() != expected {
        return Err(DepthError::Output {
            expected,
            actual: out.len(),
        });
    }
    Ok(())
}

pub use gcnloc_contract::attributes::Percentiles;

/// The value below which `pct` percent of `values` lie (nearest rank), NaN ignored;
/// `scratch` is reused.
fn percentile(values: &[f32], pct: f32, scratch: &mut Vec<f32>) -> f32 {
    scratch.clear();
    scratch.extend(values.iter().copied().filter(|v| v.is_finite()));
    if scratch.is_empty() {
        return 0.0;
    }
    let k = ((pct / 100.0) * (scratch.len() - 1) as f32).round() as usize;
    *scratch.select_nth_unstable_by(k, |a, b| a.total_cmp(b)).1
}

/// Maps depth values to 0..255 linearly between the `pct` percentiles (clamped outside).
/// A constant image maps to 0 everywhere.
pub fn to_depth_u8(depth: &[f32], pct: Percentiles, out: &mut [u8], scratch: &mut Vec<f32>) {
    let lo = percentile(depth, pct.low, scratch);
    let hi = percentile(depth, pct.high, scratch);
    let scale = if hi > lo { 255.0 / (hi - lo) } else { 0.0 };
    for (o, &v) in out.iter_mut().zip(depth) {
        let x = if v.is_finite() { (v - lo) * scale } else { 0.0 };
        *o = x.clamp(0.0, 255.0).round() as u8;
    }
}

/// Frame to 8-bit depth image, with its buffers reused frame to frame.
pub struct MonoDepth {
    model: DepthModel,
    pct: Percentiles,
    resized: Mat,
    tensor: Vec<f32>,
    scratch: Vec<f32>,
    small: Vec<u8>,
}

impl MonoDepth {
    pub fn new(model: DepthModel, pct: Percentiles) -> Result<Self, DepthError> {
        Ok(Self {
            model,
            pct: pct.check()?,
            resized: Mat::default(),
            tensor: Vec::new(),
            scratch: Vec::new(),
            small: vec![0; (INPUT_W * INPUT_H) as usize],
        })
    }

    pub fn load(path: Option<&Path>, pct: Percentiles) -> Result<Self, DepthError> {
        Self::new(DepthModel::load(path)?, pct)
    }

    pub fn model_path(&self) -> &Path {
        self.model.path()
    }

    pub fn percentiles(&self) -> Percentiles {
        self.pct
    }

    /// The 8-bit depth image of an RGB8 frame, at the frame's size, into `out`
    /// (`width × height` bytes).
    pub fn depth_image(
        &mut self,
        rgb: &[u8],
        width: u32,
        height: u32,
        out: &mut [u8],
    ) -> Result<(), DepthError> {
        check_output(out, width, height)?;
        preprocess(rgb, width, height, &mut self.resized, &mut self.tensor)?;
        let depth = self.model.depth_of_tensor(&self.tensor)?;
        to_depth_u8(&depth, self.pct, &mut self.small, &mut self.scratch);
        let src = Mat::new_rows_cols_with_data(INPUT_H as i32, INPUT_W as i32, &self.small)?;
        let mut dst = Mat::new_rows_cols_with_data_mut(height as i32, width as i32, out)?;
        imgproc::resize(
            &src,
            &mut dst,
            Size::new(width as i32, height as i32),
            0.0,
            0.0,
            imgproc::INTER_LINEAR,
        )?;
        Ok(())
    }
}

/// Stereo block matching settings (OpenCV's semi-global matcher).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StereoSettings {
    /// Disparity search range at the matching resolution, pixels (a multiple of 16).
    pub num_disparities: i32,
    /// Matching block size, pixels (odd).
    pub block_size: i32,
    /// Matching resolution relative to the frame (0.5: half width and height, 4× cheaper).
    pub scale: f64,
}

impl Default for StereoSettings {
    fn default() -> Self {
        Self {
            num_disparities: 64,
            block_size: 5,
            scale: 0.5,
        }
    }
}

/// OpenCV's semi-global block matcher (its calib3d module, the `stereo` feature: on by default;
/// a build of only what the demo runs leaves it out, see docs/performance.md).
#[cfg(feature = "stereo")]
type Matcher = opencv::core::Ptr<opencv::calib3d::StereoSGBM>;
#[cfg(not(feature = "stereo"))]
type Matcher = ();

/// Whether this build has stereo matching (`gcnloc-depth --stereo`).
pub const HAS_STEREO: bool = cfg!(feature = "stereo");

/// What a build without the `stereo` feature says when asked for stereo depth.
pub const NO_STEREO: &str = "this build has no stereo matching: gcnloc-depth's `stereo` feature \
     (OpenCV's calib3d) was left out — build gcnloc-depth itself (cargo build --release -p \
     gcnloc-depth, or --workspace)";

/// Depth from a rectified stereo pair: disparity by semi-global block matching, then
/// 1 / disparity mapped to 0 (near) .. 255 (far) between the same percentiles as the
/// monocular model. Pixels without a match (disparity ≤ 0: no texture, occlusions, sky) are
/// drawn 255, far.
pub struct StereoDepth {
    sgbm: Matcher,
    settings: StereoSettings,
    pct: Percentiles,
    scratch: Vec<f32>,
}

impl StereoDepth {
    pub fn new(settings: StereoSettings, pct: Percentiles) -> Result<Self, DepthError> {
        let bad = |what: String| DepthError::Stereo(what);
        if settings.num_disparities <= 0 || settings.num_disparities % 16 != 0 {
            return Err(bad(format!(
                "disparities {} is not a positive multiple of 16",
                settings.num_disparities
            )));
        }
        if settings.block_size < 1 || settings.block_size % 2 == 0 {
            return Err(bad(format!(
                "block size {} is not odd",
                settings.block_size
            )));
        }
        if !(settings.scale > 0.0 && settings.scale <= 1.0) {
            return Err(bad(format!("scale {} is not in (0, 1]", settings.scale)));
        }
        if !HAS_STEREO {
            return Err(bad(NO_STEREO.to_string()));
        }
        #[cfg(not(feature = "stereo"))]
        #[allow(clippy::let_unit_value)]
        let sgbm: Matcher = ();
        // The usual smoothness penalties for 3 channels: 8·3·b² and 32·3·b².
        #[cfg(feature = "stereo")]
        let b = settings.block_size;
        #[cfg(feature = "stereo")]
        let sgbm = opencv::calib3d::StereoSGBM::create(
            0,
            settings.num_disparities,
            b,
            8 * 3 * b * b,
            32 * 3 * b * b,
            1,
            63,
            10,
            100,
            2,
            opencv::calib3d::StereoSGBM_MODE_SGBM_3WAY,
        )?;
        Ok(Self {
            sgbm,
            settings,
            pct: pct.check()?,
            scratch: Vec::new(),
        })
    }

    /// The matcher's disparity of a pair at its resolution (16-bit fixed point).
    #[cfg(feature = "stereo")]
    fn match_pair(&mut self, l: &Mat, r: &Mat) -> Result<Mat, DepthError> {
        let mut disp16 = Mat::default();
        opencv::calib3d::StereoMatcherTrait::compute(&mut self.sgbm, l, r, &mut disp16)?;
        Ok(disp16)
    }

    #[cfg(not(feature = "stereo"))]
    fn match_pair(&mut self, _l: &Mat, _r: &Mat) -> Result<Mat, DepthError> {
        let () = self.sgbm;
        Err(DepthError::Stereo(NO_STEREO.to_string()))
    }

    /// Disparity of the left image, pixels at the frame's resolution, row-major
    /// (`height × width`); NaN where there is no match.
    pub fn disparity(
        &mut self,
        left: &[u8],
        right: &[u8],
        width: u32,
        height: u32,
    ) -> Result<Vec<f32>, DepthError> {
        let sw = ((width as f64 * self.settings.scale).round() as u32).max(1);
        let sh = ((height as f64 * self.settings.scale).round() as u32).max(1);
        let (mut l, mut r) = (Mat::default(), Mat::default());
        model::resize_rgb(left, width, height, sw, sh, &mut l)?;
        model::resize_rgb(right, width, height, sw, sh, &mut r)?;
        let disp16 = self.match_pair(&l, &r)?;
        // Fixed point with 4 fractional bits, at the matching resolution.
        let mut small = Mat::default();
        disp16.convert_to(
            &mut small,
            opencv::core::CV_32F,
            1.0 / 16.0 / self.settings.scale,
            0.0,
        )?;
        let mut full = Mat::default();
        imgproc::resize(
            &small,
            &mut full,
            Size::new(width as i32, height as i32),
            0.0,
            0.0,
            imgproc::INTER_NEAREST,
        )?;
        Ok(full
            .data_typed::<f32>()?
            .iter()
            .map(|&d| if d > 0.0 { d } else { f32::NAN })
            .collect())
    }

    /// The 8-bit depth image of a stereo pair into `out` (`width × height` bytes).
    pub fn depth_image(
        &mut self,
        left: &[u8],
        right: &[u8],
        width: u32,
        height: u32,
        out: &mut [u8],
    ) -> Result<(), DepthError> {
        check_output(out, width, height)?;
        let inverse: Vec<f32> = self
            .disparity(left, right, width, height)?
            .into_iter()
            .map(|d| 1.0 / d)
            .collect();
        to_depth_u8(&inverse, self.pct, out, &mut self.scratch);
        for (o, v) in out.iter_mut().zip(&inverse) {
            if !v.is_finite() {
                *o = 255;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_ignore_outliers_and_constant_images_are_zero() {
        let mut depth: Vec<f32> = (0..1000).map(|i| i as f32 / 1000.0).collect();
        depth[10] = 1e9; // an isolated outlier
        depth[20] = f32::NAN;
        let mut out = vec![0u8; depth.len()];
        let mut scratch = Vec::new();
        to_depth_u8(&depth, Percentiles::default(), &mut out, &mut scratch);
        assert_eq!(out[10], 255);
        assert_eq!(out[20], 0);
        // The middle of the range lands near the middle of 0..255, not squashed near 0 as
        // min/max normalisation with the outlier would give.
        assert!((out[500] as i32 - 128).abs() <= 3, "{}", out[500]);
        assert_eq!(out[0], 0);
        assert_eq!(out[999], 255);
        let flat = vec![0.7f32; 50];
        let mut out = vec![9u8; 50];
        to_depth_u8(&flat, Percentiles::default(), &mut out, &mut scratch);
        assert!(out.iter().all(|&v| v == 0));
        assert!(Percentiles {
            low: 50.0,
            high: 10.0
        }
        .check()
        .is_err());
    }

    /// A textured pair: the right image is the left shifted by `near` pixels in the left
    /// half of the frame and by `far` pixels in the right half (two planes).
    fn pair(w: usize, h: usize, near: usize, far: usize) -> (Vec<u8>, Vec<u8>) {
        // Deterministic noise texture in 3×3 blocks, so it survives matching at half size.
        let tex = |x: usize, y: usize| -> u8 {
            let v = ((x / 3) * 7919 + (y / 3) * 104_729) % 251;
            (v as u8).wrapping_mul(37)
        };
        let mut left = vec![0u8; w * h * 3];
        let mut right = vec![0u8; w * h * 3];
        for y in 0..h {
            for x in 0..w {
                left[(y * w + x) * 3..][..3].fill(tex(x + 200, y));
                // A point at left column x + d appears at right column x.
                let d = if x < w / 2 { near } else { far };
                right[(y * w + x) * 3..][..3].fill(tex(x + d + 200, y));
            }
        }
        (left, right)
    }

    #[test]
    #[cfg(feature = "stereo")]
    fn stereo_finds_the_shift_and_near_is_darker_than_far() {
        // SGBM leaves the leftmost num_disparities columns (at its resolution) unmatched:
        // the regions below keep clear of them.
        let (w, h) = (640usize, 160usize);
        let (left, right) = pair(w, h, 24, 8);
        let mut s = StereoDepth::new(StereoSettings::default(), Percentiles::default()).unwrap();
        let disp = s.disparity(&left, &right, w as u32, h as u32).unwrap();
        let disp = &disp;
        let median_in = |x0: usize, x1: usize| {
            let mut v: Vec<f32> = (h / 4..3 * h / 4)
                .flat_map(|y| (x0..x1).map(move |x| disp[y * w + x]))
                .filter(|d| d.is_finite())
                .collect();
            v.sort_by(f32::total_cmp);
            v[v.len() / 2]
        };
        let (near, far) = (median_in(200, 300), median_in(400, 560));
        assert!((near - 24.0).abs() <= 2.0, "near disparity {near}");
        assert!((far - 8.0).abs() <= 2.0, "far disparity {far}");
        let mut out = vec![0u8; w * h];
        s.depth_image(&left, &right, w as u32, h as u32, &mut out)
            .unwrap();
        let out = &out;
        let mean = |x0: usize, x1: usize| {
            let sum: f64 = (h / 4..3 * h / 4)
                .flat_map(|y| (x0..x1).map(move |x| out[y * w + x] as f64))
                .sum();
            sum / ((h / 2) * (x1 - x0)) as f64
        };
        let (near, far) = (mean(200, 300), mean(400, 560));
        assert!(near + 100.0 < far, "near {near}, far {far}");
        let bad = StereoSettings {
            num_disparities: 20,
            ..Default::default()
        };
        assert!(StereoDepth::new(bad, Percentiles::default()).is_err());
    }
}
