//! Semantic segmentation of street scenes: ESPNet trained on Cityscapes
//! (`models/espnet_cityscapes.onnx`, docs/models.md), run through OpenCV's dnn module.
//!
//! Shapes: an RGB8 frame `h × w × 3` is resized to the working size `H × W` (multiples of
//! 8), turned into the input tensor `[1, 3, H, W]` (BGR, `((v − mean) / std) / 255`, exactly
//! as the model was trained), and the `logits` output `[1, 20, H, W]` becomes class ids
//! `H × W` by argmax. [`render`] scales the ids back to the frame's size (nearest neighbour,
//! so every pixel is a real class) and colours them with the Cityscapes palette: that colour
//! image is the attribute image the teacher sees.
//!
//! ```no_run
//! use gcnloc_segment::{render, Segmenter, WorkSize};
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let mut seg = Segmenter::load(None, WorkSize::new(256, 128)?)?;
//! let (w, h) = (1080, 800);
//! let rgb = vec![128u8; w * h * 3];
//! let ids = seg.class_ids(&rgb, w as u32, h as u32)?.to_vec();
//! let mut colour = vec![0u8; w * h * 3];
//! let mut ids_full = vec![0u8; w * h];
//! render(&ids, seg.work_size(), w as u32, h as u32, Some(&mut colour), Some(&mut ids_full));
//! # Ok(()) }
//! ```

/// The version of the code that makes this attribute's images, raised whenever a change
/// alters them: gcnloc's descriptor cache keys on it (with the settings and the model file),
/// and shared/offline/tests/golden.rs fails when the images change and this does not.
pub const VERSION: u32 = 1;

pub use gcnloc_vision::espnet::{preprocess, WorkSize, WorkSizeError, MODEL_FILE};
use gcnloc_vision::{self as model, tensor_shape, tensor_values, ModelError, OnnxNet};
use opencv::core::Mat;
use std::path::Path;

/// The working size every tool uses unless told otherwise (chosen by measurement, see
/// docs/performance.md): the service, build-map and the offline paths must agree, or a
/// map's segmentation descriptors would not match the live ones (the bundle records it).
pub const DEFAULT_SIZE: &str = gcnloc_contract::attributes::DEFAULT_SEGMENT_SIZE;
/// Classes: 19 Cityscapes classes and 19 = unlabelled.
pub const CLASSES: usize = 20;

/// Cityscapes colours (RGB) of class ids 0..19 (19, unlabelled, is black).
pub const PALETTE: [[u8; 3]; CLASSES] = [
    [128, 64, 128],  // road
    [244, 35, 232],  // sidewalk
    [70, 70, 70],    // building
    [102, 102, 156], // wall
    [190, 153, 153], // fence
    [153, 153, 153], // pole
    [250, 170, 30],  // traffic light
    [220, 220, 0],   // traffic sign
    [107, 142, 35],  // vegetation
    [152, 251, 152], // terrain
    [70, 130, 180],  // sky
    [220, 20, 60],   // person
    [255, 0, 0],     // rider
    [0, 0, 142],     // car
    [0, 0, 70],      // truck
    [0, 60, 100],    // bus
    [0, 80, 100],    // train
    [0, 0, 230],     // motorcycle
    [119, 11, 32],   // bicycle
    [0, 0, 0],       // unlabelled
];

#[derive(Debug, thiserror::Error)]
pub enum SegmentError {
    #[error(transparent)]
    WorkSize(#[from] WorkSizeError),
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error("the model gave logits of shape {0:?}, expected [1, 20, H, W]")]
    Shape(Vec<i32>),
    #[error(transparent)]
    Input(#[from] model::ImageInputError),
    #[error("OpenCV: {0}")]
    OpenCv(#[from] opencv::Error),
}

/// The ESPNet network.
pub struct SegmentModel {
    net: OnnxNet,
}

impl SegmentModel {
    /// Loads `path`, or `models/espnet_cityscapes.onnx` (see [`model::locate`]).
    pub fn load(path: Option<&Path>) -> Result<Self, SegmentError> {
        let path = model::locate(path, MODEL_FILE)?;
        Ok(Self {
            net: OnnxNet::load(&path, &["logits"])?,
        })
    }

    pub fn path(&self) -> &Path {
        self.net.path()
    }

    /// Class ids (`h × w`) of a preprocessed input tensor `[1, 3, h, w]`.
    pub fn class_ids_of_tensor(
        &mut self,
        tensor: &[f32],
        width: u32,
        height: u32,
    ) -> Result<Vec<u8>, SegmentError> {
        let outs = self.net.run(tensor, &[1, 3, height as i32, width as i32])?;
        let logits = &outs[0];
        let shape = tensor_shape(logits);
        if shape != [1, CLASSES as i32, height as i32, width as i32] {
            return Err(SegmentError::Shape(shape));
        }
        Ok(argmax(
            tensor_values(logits)?,
            width as usize * height as usize,
        ))
    }
}

/// Argmax over the class planes of `[20, n]` logits (ties: the lower id).
fn argmax(logits: &[f32], n: usize) -> Vec<u8> {
    let mut best = logits[..n].to_vec();
    let mut ids = vec![0u8; n];
    for c in 1..CLASSES {
        let plane = &logits[c * n..(c + 1) * n];
        for ((b, id), &v) in best.iter_mut().zip(ids.iter_mut()).zip(plane) {
            if v > *b {
                *b = v;
                *id = c as u8;
            }
        }
    }
    ids
}

/// Segmentation of frames at one working size, with its buffers reused frame to frame.
pub struct Segmenter {
    model: SegmentModel,
    work: WorkSize,
    resized: Mat,
    tensor: Vec<f32>,
    ids: Vec<u8>,
}

impl Segmenter {
    pub fn new(model: SegmentModel, work: WorkSize) -> Self {
        Self {
            model,
            work,
            resized: Mat::default(),
            tensor: Vec::new(),
            ids: Vec::new(),
        }
    }

    /// Loads the model (see [`SegmentModel::load`]).
    pub fn load(path: Option<&Path>, work: WorkSize) -> Result<Self, SegmentError> {
        Ok(Self::new(SegmentModel::load(path)?, work))
    }

    pub fn work_size(&self) -> WorkSize {
        self.work
    }

    pub fn model_path(&self) -> &Path {
        self.model.path()
    }

    /// Class ids at the working size (`H × W`) of an RGB8 frame (`height × width × 3`).
    pub fn class_ids(
        &mut self,
        rgb: &[u8],
        width: u32,
        height: u32,
    ) -> Result<&[u8], SegmentError> {
        preprocess(
            rgb,
            width,
            height,
            self.work,
            &mut self.resized,
            &mut self.tensor,
        )?;
        self.ids =
            self.model
                .class_ids_of_tensor(&self.tensor, self.work.width, self.work.height)?;
        Ok(&self.ids)
    }

    /// The segmentation of an RGB8 frame at the frame's size: the Cityscapes colour image
    /// (`height × width × 3`) and/or the class ids (`height × width`) — what the segment
    /// service publishes and build-map describes.
    pub fn segment_into(
        &mut self,
        rgb: &[u8],
        width: u32,
        height: u32,
        colour: Option<&mut [u8]>,
        ids: Option<&mut [u8]>,
    ) -> Result<(), SegmentError> {
        let work = self.work;
        let class_ids = self.class_ids(rgb, width, height)?;
        render(class_ids, work, width, height, colour, ids);
        Ok(())
    }
}

/// Scales class ids from the working size to `out_w × out_h` (nearest neighbour) and writes
/// the Cityscapes colour image (`out_w × out_h × 3`, RGB) and/or the ids (`out_w × out_h`).
/// Ids outside 0..19 (none come from the model) are drawn as unlabelled.
pub fn render(
    ids: &[u8],
    work: WorkSize,
    out_w: u32,
    out_h: u32,
    mut colour: Option<&mut [u8]>,
    mut ids_out: Option<&mut [u8]>,
) {
    let (ww, wh) = (work.width as usize, work.height as usize);
    let (ow, oh) = (out_w as usize, out_h as usize);
    // Source column of each output column: the pixel whose centre is nearest.
    let xs: Vec<usize> = (0..ow)
        .map(|x| ((2 * x + 1) * ww / (2 * ow)).min(ww - 1))
        .collect();
    for y in 0..oh {
        let sy = ((2 * y + 1) * wh / (2 * oh)).min(wh - 1);
        let row = &ids[sy * ww..(sy + 1) * ww];
        if let Some(c) = colour.as_deref_mut() {
            for (x, px) in c[y * ow * 3..(y + 1) * ow * 3]
                .chunks_exact_mut(3)
                .enumerate()
            {
                let id = (row[xs[x]] as usize).min(CLASSES - 1);
                px.copy_from_slice(&PALETTE[id]);
            }
        }
        if let Some(o) = ids_out.as_deref_mut() {
            for (x, v) in o[y * ow..(y + 1) * ow].iter_mut().enumerate() {
                *v = row[xs[x]].min(CLASSES as u8 - 1);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn work_sizes_must_be_multiples_of_8() {
        assert_eq!(
            WorkSize::parse("512x256").unwrap(),
            WorkSize::new(512, 256).unwrap()
        );
        for bad in ["512x250", "0x8", "512", "ax8", "-8x8"] {
            assert!(WorkSize::parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn argmax_takes_the_largest_logit_and_the_lower_id_on_ties() {
        let n = 3;
        let mut logits = vec![0.0f32; CLASSES * n];
        logits[5 * n] = 2.0; // pixel 0: class 5
        logits[19 * n + 1] = 1.0; // pixel 1: class 19
        logits[2 * n + 2] = 1.0; // pixel 2: a tie between 2 and 7
        logits[7 * n + 2] = 1.0;
        assert_eq!(argmax(&logits, n), [5, 19, 2]);
    }

    #[test]
    fn rendering_upscales_by_nearest_neighbour_in_palette_colours() {
        let work = WorkSize::new(8, 8).unwrap();
        // Left half class 0 (road), right half class 10 (sky).
        let ids: Vec<u8> = (0..64).map(|i| if i % 8 < 4 { 0 } else { 10 }).collect();
        let (w, h) = (20u32, 10u32);
        let mut colour = vec![0u8; (w * h * 3) as usize];
        let mut out = vec![0u8; (w * h) as usize];
        render(&ids, work, w, h, Some(&mut colour), Some(&mut out));
        assert_eq!(
            &out[..20],
            &[0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 10, 10, 10, 10, 10, 10, 10, 10, 10, 10]
        );
        assert_eq!(&colour[..3], &PALETTE[0]);
        assert_eq!(&colour[(19 * 3)..(20 * 3)], &PALETTE[10]);
        assert!(colour
            .chunks_exact(3)
            .all(|p| PALETTE.iter().any(|c| c == p)));
    }

    #[test]
    fn preprocessing_is_bgr_planes_normalised_twice() {
        let (w, h) = (8u32, 8u32);
        let rgb: Vec<u8> = (0..w * h).flat_map(|_| [200u8, 100, 50]).collect();
        let mut resized = Mat::default();
        let mut t = Vec::new();
        preprocess(
            &rgb,
            w,
            h,
            WorkSize::new(8, 8).unwrap(),
            &mut resized,
            &mut t,
        )
        .unwrap();
        let n = 64;
        assert!((t[0] - (50.0 - 72.392) / 45.319 / 255.0).abs() < 1e-6);
        assert!((t[n] - (100.0 - 82.909) / 46.153 / 255.0).abs() < 1e-6);
        assert!((t[2 * n + 5] - (200.0 - 73.158) / 44.915 / 255.0).abs() < 1e-6);
        let e = preprocess(
            &rgb[1..],
            w,
            h,
            WorkSize::new(8, 8).unwrap(),
            &mut resized,
            &mut t,
        );
        assert!(e.is_err());
    }
}
