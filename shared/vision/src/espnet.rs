//! What the segment service and the teacher's `netvlad` share of ESPNet
//! (`models/espnet_cityscapes.onnx`, docs/models.md): the model file, the working size it runs
//! at and its input tensor. Segmentation reads the network's `logits`, NetVLAD its
//! `features`; both feed it the same tensor.

use crate::{resize_rgb, ImageInputError};
use opencv::core::Mat;
use opencv::prelude::*;

/// The model file in `models/`.
pub const MODEL_FILE: &str = "espnet_cityscapes.onnx";

/// Training-set statistics, in B, G, R order, as published with the model
/// (docs/models.md); parsed to the same f32 values the reference tensors were made with.
#[allow(clippy::excessive_precision)]
const MEAN_BGR: [f32; 3] = [72.3923111, 82.90893555, 73.15840149];
#[allow(clippy::excessive_precision)]
const STD_BGR: [f32; 3] = [45.3192215, 46.15289307, 44.91483307];

/// The size the model runs at: width and height, multiples of 8.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WorkSize {
    pub width: u32,
    pub height: u32,
}

/// A working size the model cannot run at, as given.
#[derive(Debug, thiserror::Error)]
#[error("working size {0:?}: width and height must be positive multiples of 8, as WxH")]
pub struct WorkSizeError(pub String);

impl WorkSize {
    pub fn new(width: u32, height: u32) -> Result<Self, WorkSizeError> {
        if width == 0 || height == 0 || !width.is_multiple_of(8) || !height.is_multiple_of(8) {
            return Err(WorkSizeError(format!("{width}x{height}")));
        }
        Ok(Self { width, height })
    }

    /// Parses `WxH`, e.g. `512x256`.
    pub fn parse(s: &str) -> Result<Self, WorkSizeError> {
        let bad = || WorkSizeError(s.to_string());
        let (w, h) = s.split_once('x').ok_or_else(bad)?;
        Self::new(w.parse().map_err(|_| bad())?, h.parse().map_err(|_| bad())?)
    }
}

impl std::fmt::Display for WorkSize {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}x{}", self.width, self.height)
    }
}

/// Resizes an RGB8 frame to `work` ([`resize_rgb`]) and writes the model's input tensor
/// `[1, 3, H, W]` into `tensor` (BGR planes, `((v − mean) / std) / 255`).
pub fn preprocess(
    rgb: &[u8],
    width: u32,
    height: u32,
    work: WorkSize,
    resized: &mut Mat,
    tensor: &mut Vec<f32>,
) -> Result<(), ImageInputError> {
    resize_rgb(rgb, width, height, work.width, work.height, resized)?;
    let n = work.width as usize * work.height as usize;
    let px = resized.data_bytes()?;
    tensor.clear();
    tensor.resize(3 * n, 0.0);
    let (b, rest) = tensor.split_at_mut(n);
    let (g, r) = rest.split_at_mut(n);
    for (i, p) in px.chunks_exact(3).enumerate() {
        // Input pixels are R G B; the planes are B G R.
        b[i] = (p[2] as f32 - MEAN_BGR[0]) / STD_BGR[0] / 255.0;
        g[i] = (p[1] as f32 - MEAN_BGR[1]) / STD_BGR[1] / 255.0;
        r[i] = (p[0] as f32 - MEAN_BGR[2]) / STD_BGR[2] / 255.0;
    }
    Ok(())
}
