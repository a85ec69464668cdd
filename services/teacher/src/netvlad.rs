//! The `netvlad` teacher: a NetVLAD layer ([`crate::vlad`]) over the local features of a
//! pretrained street-scene CNN — the `features` output (`[1, 256, H/8, W/8]`) of
//! `models/espnet_cityscapes.onnx` — with its centres from k-means on the map's features,
//! as the NetVLAD paper initialises them (there are no trained NetVLAD weights here).
//!
//! Spec: `netvlad[:k=<K>,size=<W>x<H>,pca=<D>]` (defaults K = 16, 256×128, no PCA; see
//! docs/results.md for why). Descriptor: K × 256 values, or D after PCA-whitening
//! ([`crate::pca`]) fitted on the map. It must be fitted on the map ([`Teacher::fit`]) before
//! it describes; the centres, α and the whitening travel in the map bundle ([`Teacher::state`]).

use crate::pca::Whitening;
use crate::vlad::{l2_normalise_rows, Vlad};
use crate::{RgbImage, Teacher, TeacherError};
use gcnloc_vision::espnet::{preprocess, WorkSize};
use gcnloc_vision::{locate, tensor_shape, tensor_values, OnnxNet};
use opencv::core::Mat;

/// The version of the descriptor code ([`Teacher::version`]; the network file is named by
/// its CRC there).
pub const VERSION: u32 = 1;
const CHANNELS: usize = 256;
/// Local features kept per image for k-means (every n-th location).
const SAMPLE_STEP: usize = 8;
/// Map images k-means learns from (evenly spread over the map).
const FIT_IMAGES: usize = 64;

pub struct NetVlad {
    net: OnnxNet,
    /// CRC-32 of the network file.
    model_crc: u32,
    size: WorkSize,
    k: usize,
    /// PCA-whitening to this many dimensions (0: none).
    pca: usize,
    vlad: Option<Vlad>,
    whitening: Option<Whitening>,
    vlad_buf: Vec<f32>,
    resized: Mat,
    tensor: Vec<f32>,
}

impl NetVlad {
    /// Parses `k=<K>,size=<W>x<H>,pca=<D>` (all optional) and loads the network.
    pub fn open(options: &str) -> Result<Self, TeacherError> {
        let bad = |why: String| TeacherError::Spec(format!("netvlad:{options}: {why}"));
        let mut pca = 0usize;
        let (mut k, mut size) = (
            16usize,
            WorkSize {
                width: 256,
                height: 128,
            },
        );
        for o in options.split(',').filter(|o| !o.is_empty()) {
            match o.split_once('=') {
                Some(("k", v)) => {
                    k = v
                        .parse()
                        .ok()
                        .filter(|&k| k >= 2)
                        .ok_or_else(|| bad(format!("k {v:?} is not a number ≥ 2")))?
                }
                Some(("size", v)) => size = WorkSize::parse(v).map_err(|e| bad(e.to_string()))?,
                Some(("pca", v)) => {
                    pca = v
                        .parse()
                        .ok()
                        .filter(|&d| d >= 1)
                        .ok_or_else(|| bad(format!("pca {v:?} is not a number ≥ 1")))?
                }
                _ => return Err(bad(format!("unknown option {o:?} (k=, size=, pca=)"))),
            }
        }
        if pca > k * CHANNELS {
            return Err(bad(format!(
                "pca {pca} is more than the {} values of the VLAD vector",
                k * CHANNELS
            )));
        }
        let path =
            locate(None, gcnloc_vision::espnet::MODEL_FILE).map_err(|e| bad(e.to_string()))?;
        let net = OnnxNet::load(&path, &["features"]).map_err(|e| bad(e.to_string()))?;
        let model_crc = std::fs::read(&path)
            .map(|bytes| crc32fast::hash(&bytes))
            .map_err(|e| bad(format!("{}: {e}", path.display())))?;
        Ok(Self {
            net,
            model_crc,
            size,
            k,
            pca,
            vlad: None,
            whitening: None,
            vlad_buf: Vec::new(),
            resized: Mat::default(),
            tensor: Vec::new(),
        })
    }

    /// The local features of an image: one L2-normalised row of 256 values per location.
    fn locals(&mut self, rgb: &[u8], width: u32, height: u32) -> Result<Vec<f32>, TeacherError> {
        let spec = |e: String| TeacherError::Spec(format!("netvlad: {e}"));
        preprocess(
            rgb,
            width,
            height,
            self.size,
            &mut self.resized,
            &mut self.tensor,
        )
        .map_err(|e| spec(e.to_string()))?;
        let outs = self
            .net
            .run(
                &self.tensor,
                &[1, 3, self.size.height as i32, self.size.width as i32],
            )
            .map_err(|e| spec(e.to_string()))?;
        let shape = tensor_shape(&outs[0]);
        if shape.len() != 4 || shape[1] as usize != CHANNELS {
            return Err(spec(format!(
                "features of shape {shape:?}, expected [1, 256, h, w]"
            )));
        }
        let m = (shape[2] * shape[3]) as usize;
        let v = tensor_values(&outs[0])?;
        let mut rows = vec![0f32; m * CHANNELS];
        for c in 0..CHANNELS {
            for (loc, x) in v[c * m..(c + 1) * m].iter().enumerate() {
                rows[loc * CHANNELS + c] = *x;
            }
        }
        l2_normalise_rows(&mut rows, CHANNELS);
        Ok(rows)
    }
}

impl Teacher for NetVlad {
    fn id(&self) -> String {
        let pca = if self.pca > 0 {
            format!(",pca={}", self.pca)
        } else {
            String::new()
        };
        format!("netvlad:k={},size={}{pca}", self.k, self.size)
    }

    fn version(&self) -> String {
        format!("netvlad/{VERSION},model={:08x}", self.model_crc)
    }

    fn dim(&self) -> usize {
        if self.pca > 0 {
            self.pca
        } else {
            self.k * CHANNELS
        }
    }

    fn needs_fit(&self) -> bool {
        true
    }

    /// k-means needs few images; a PCA to D dimensions needs more than D.
    fn fit_images(&self) -> usize {
        FIT_IMAGES.max(2 * self.pca + 1)
    }

    fn fit(&mut self, images: &[(Vec<u8>, u32, u32)]) -> Result<(), TeacherError> {
        let mut sample = Vec::new();
        let mut all_locals = Vec::new();
        for (rgb, w, h) in images {
            let l = self.locals(rgb, *w, *h)?;
            sample.extend(l.chunks_exact(CHANNELS).step_by(SAMPLE_STEP).flatten());
            if self.pca > 0 {
                all_locals.push(l);
            }
        }
        if sample.len() / CHANNELS < self.k {
            return Err(TeacherError::Spec(format!(
                "netvlad: {} local features from {} images are too few for k = {}",
                sample.len() / CHANNELS,
                images.len(),
                self.k
            )));
        }
        let vlad = Vlad::fit(&sample, CHANNELS, self.k, 1, 10);
        if self.pca > 0 {
            let raw = self.k * CHANNELS;
            let mut vectors = vec![0f32; all_locals.len() * raw];
            for (l, out) in all_locals.iter().zip(vectors.chunks_exact_mut(raw)) {
                vlad.encode(l, out);
            }
            self.whitening = Some(
                Whitening::fit(&vectors, raw, self.pca)
                    .map_err(|e| TeacherError::Spec(format!("netvlad: {e}")))?,
            );
        }
        self.vlad = Some(vlad);
        Ok(())
    }

    /// α, the K × 256 centres, then the whitening (mean and D axes) if there is one.
    fn state(&self) -> Vec<f32> {
        let Some(v) = self.vlad.as_ref() else {
            return Vec::new();
        };
        let mut state: Vec<f32> = std::iter::once(v.alpha)
            .chain(v.centres.iter().copied())
            .collect();
        if let Some(w) = &self.whitening {
            state.extend(w.state());
        }
        state
    }

    fn restore(&mut self, state: &[f32]) -> Result<(), TeacherError> {
        let raw = self.k * CHANNELS;
        let pca_values = if self.pca > 0 {
            raw * (self.pca + 1)
        } else {
            0
        };
        if state.len() != 1 + raw + pca_values {
            return Err(TeacherError::Spec(format!(
                "netvlad: a state of {} values, expected {} (α, {} × 256 centres{})",
                state.len(),
                1 + raw + pca_values,
                self.k,
                if self.pca > 0 {
                    ", PCA mean and axes"
                } else {
                    ""
                }
            )));
        }
        self.vlad = Some(Vlad {
            k: self.k,
            d: CHANNELS,
            alpha: state[0],
            centres: state[1..1 + raw].to_vec(),
        });
        if self.pca > 0 {
            self.whitening = Some(
                Whitening::restore(&state[1 + raw..], raw, self.pca)
                    .map_err(|e| TeacherError::Spec(format!("netvlad: {e}")))?,
            );
        }
        Ok(())
    }

    fn compute(&mut self, image: RgbImage<'_>, out: &mut [f32]) -> Result<(), TeacherError> {
        let (rgb, width, height) = (image.pixels, image.width, image.height);
        let locals = self.locals(rgb, width, height)?;
        let vlad = self.vlad.as_ref().ok_or_else(|| {
            TeacherError::Spec("netvlad: not fitted on a map (build the map with it)".into())
        })?;
        match &self.whitening {
            None => vlad.encode(&locals, out),
            Some(w) => {
                self.vlad_buf.resize(self.k * CHANNELS, 0.0);
                vlad.encode(&locals, &mut self.vlad_buf);
                w.project(&self.vlad_buf, out);
            }
        }
        Ok(())
    }
}
