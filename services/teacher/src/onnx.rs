//! The `onnx:<file>` teacher: any ONNX model that maps an image to a vector, run through
//! OpenCV's dnn — a real NetVLAD export, or a user's own network.
//!
//! Spec: `onnx:<file>[,size=WxH][,scale=<s>][,mean=<r>/<g>/<b>][,bgr][,l2]`. The image is
//! resized to `size` (default 224x224), each value becomes `(v − mean_c) · scale` (default
//! mean 0, scale 1/255), channels in RGB order unless `bgr`, as the tensor `[1, 3, H, W]`;
//! the model's first output, flattened, is the descriptor (L2-normalised with `l2`). Its
//! length is found by running the model once at load. The id carries the file's CRC-32, so
//! a map is tied to the exact model file that described it.

use crate::{RgbImage, Teacher, TeacherError};
use gcnloc_vision::{resize_rgb, tensor_values, OnnxNet};
use opencv::core::Mat;
use opencv::prelude::*;
use std::path::{Path, PathBuf};

pub struct OnnxTeacher {
    net: OnnxNet,
    file: PathBuf,
    crc: u32,
    width: u32,
    height: u32,
    scale: f32,
    mean: [f32; 3],
    bgr: bool,
    l2: bool,
    dim: usize,
    resized: Mat,
    tensor: Vec<f32>,
}

fn bad(spec: &str, why: impl std::fmt::Display) -> TeacherError {
    TeacherError::Spec(format!("{spec}: {why}"))
}

impl OnnxTeacher {
    /// Parses the part of the spec after `onnx:` and loads the model.
    pub fn open(spec: &str) -> Result<Self, TeacherError> {
        let mut parts = spec.split(',');
        let file = PathBuf::from(parts.next().unwrap_or_default());
        let (mut width, mut height, mut scale, mut mean) =
            (224u32, 224u32, 1.0f32 / 255.0, [0f32; 3]);
        let (mut bgr, mut l2) = (false, false);
        for p in parts {
            match p.split_once('=') {
                Some(("size", v)) => {
                    let (w, h) = v
                        .split_once('x')
                        .ok_or_else(|| bad(spec, format!("size {v:?} is not WxH")))?;
                    width = w.parse().map_err(|_| bad(spec, format!("size {v:?}")))?;
                    height = h.parse().map_err(|_| bad(spec, format!("size {v:?}")))?;
                    if width == 0 || height == 0 {
                        return Err(bad(spec, "size must be positive"));
                    }
                }
                Some(("scale", v)) => {
                    scale = v.parse().map_err(|_| bad(spec, format!("scale {v:?}")))?
                }
                Some(("mean", v)) => {
                    let m: Vec<f32> = v
                        .split('/')
                        .map(|x| x.parse::<f32>())
                        .collect::<Result<_, _>>()
                        .map_err(|_| bad(spec, format!("mean {v:?}")))?;
                    mean = m
                        .try_into()
                        .map_err(|_| bad(spec, "mean needs three values r/g/b"))?;
                }
                None if p == "bgr" => bgr = true,
                None if p == "l2" => l2 = true,
                _ => {
                    return Err(bad(
                        spec,
                        format!("unknown option {p:?} (size=, scale=, mean=, bgr, l2)"),
                    ))
                }
            }
        }
        let bytes = std::fs::read(&file)
            .map_err(|e| bad(spec, format!("cannot read {}: {e}", file.display())))?;
        let net = OnnxNet::load(&file, &[]).map_err(|e| bad(spec, e))?;
        let mut t = Self {
            net,
            crc: crc32fast::hash(&bytes),
            file,
            width,
            height,
            scale,
            mean,
            bgr,
            l2,
            dim: 0,
            resized: Mat::default(),
            tensor: Vec::new(),
        };
        // One dry run finds the descriptor length (and that the model runs at this size).
        let probe = vec![0u8; (width * height * 3) as usize];
        t.dim = t.forward(&probe, width, height)?.len();
        if t.dim == 0 {
            return Err(bad(spec, "the model's output is empty"));
        }
        Ok(t)
    }

    fn forward(&mut self, rgb: &[u8], width: u32, height: u32) -> Result<Vec<f32>, TeacherError> {
        resize_rgb(
            rgb,
            width,
            height,
            self.width,
            self.height,
            &mut self.resized,
        )
        .map_err(|e| TeacherError::Spec(e.to_string()))?;
        let n = (self.width * self.height) as usize;
        self.tensor.clear();
        self.tensor.resize(3 * n, 0.0);
        let px = self.resized.data_bytes()?;
        for (i, p) in px.chunks_exact(3).enumerate() {
            for (c, (&v, m)) in p.iter().zip(self.mean).enumerate() {
                let plane = if self.bgr { 2 - c } else { c };
                self.tensor[plane * n + i] = (v as f32 - m) * self.scale;
            }
        }
        let outs = self
            .net
            .run(&self.tensor, &[1, 3, self.height as i32, self.width as i32])
            .map_err(|e| TeacherError::Spec(e.to_string()))?;
        let first = outs
            .first()
            .ok_or_else(|| TeacherError::Spec(format!("{}: no output", self.file.display())))?;
        Ok(tensor_values(first)?.to_vec())
    }

    pub fn file(&self) -> &Path {
        &self.file
    }
}

/// The version of the descriptor code ([`Teacher::version`]; the model is named by its id's
/// CRC).
pub const VERSION: u32 = 1;

impl Teacher for OnnxTeacher {
    fn id(&self) -> String {
        let name = self
            .file
            .file_name()
            .and_then(|n| n.to_str())
            .unwrap_or("model");
        format!(
            "onnx:{name},crc={:08x},size={}x{},scale={},mean={}/{}/{}{}{}",
            self.crc,
            self.width,
            self.height,
            self.scale,
            self.mean[0],
            self.mean[1],
            self.mean[2],
            if self.bgr { ",bgr" } else { "" },
            if self.l2 { ",l2" } else { "" }
        )
    }

    fn version(&self) -> String {
        format!("onnx/{VERSION}")
    }

    fn dim(&self) -> usize {
        self.dim
    }

    fn compute(&mut self, image: RgbImage<'_>, out: &mut [f32]) -> Result<(), TeacherError> {
        let (rgb, width, height) = (image.pixels, image.width, image.height);
        let v = self.forward(rgb, width, height)?;
        if v.len() != self.dim {
            return Err(TeacherError::Output {
                expected: self.dim,
                actual: v.len(),
            });
        }
        out.copy_from_slice(&v);
        if self.l2 {
            crate::vlad::l2_normalise_rows(out, self.dim);
        }
        Ok(())
    }
}
