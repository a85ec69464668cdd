//! The teacher (docs/method.md §4): a global descriptor per attribute image, a map database per
//! attribute, class-specific nearest-neighbour distances, and the reciprocal-rank vectors
//! handed to the student.
//!
//! A teacher is anything that implements [`Teacher`]; [`create`] builds one from its name
//! (the `--teacher` option). Adding one is a new module with an `impl Teacher` and one line
//! in [`create`].
//!
//! ```
//! use gcnloc_teacher::{create, database::{Exclude, MapDatabase}, ranking::reciprocal_ranks};
//! let mut t = create("thumbnail").unwrap();
//! let (w, h) = (128u32, 64u32);
//! let image = |shift: usize| -> Vec<u8> {
//!     (0..(w * h) as usize).flat_map(|i| [((i % w as usize + shift) * 2 % 256) as u8; 3]).collect()
//! };
//! // A two-image map, one image per class; the query is the first image again.
//! let mut descriptors = vec![0f32; 2 * t.dim()];
//! let dim = t.dim();
//! t.describe(&image(0), w, h, &mut descriptors[..dim]).unwrap();
//! t.describe(&image(40), w, h, &mut descriptors[dim..]).unwrap();
//! let db = MapDatabase::new(t.dim(), descriptors.clone(), vec![0, 1], 2).unwrap();
//! let d = db.class_distances(&descriptors[..dim], Exclude::None).unwrap();
//! assert_eq!(reciprocal_ranks(&d), [1.0, 0.5]);
//! ```

pub mod database;
pub mod hog;
pub mod netvlad;
pub mod onnx;
pub mod pca;
pub mod project;
pub mod ranker;
pub mod ranking;
pub mod seqslam;
pub mod thumbnail;
pub mod vlad;

/// Why a teacher cannot describe an image.
#[derive(Debug, thiserror::Error)]
pub enum TeacherError {
    #[error("unknown teacher {0:?} (available: {TEACHERS})")]
    Unknown(String),
    #[error("image of {actual} bytes, expected {expected} for {width}x{height} RGB")]
    Image {
        width: u32,
        height: u32,
        expected: usize,
        actual: usize,
    },
    #[error("descriptor buffer of {actual} values, the teacher gives {expected}")]
    Output { expected: usize, actual: usize },
    #[error("teacher {0}")]
    Spec(String),
    #[error("OpenCV: {0}")]
    OpenCv(#[from] opencv::Error),
}

/// build-map's and eval's default teacher: `auto`, by the map's size ([`for_map`]).
pub const DEFAULT_TEACHER: &str = "auto";

/// The teacher spec `spec` stands for on a map of `images` images: `auto` is `hog`, or
/// `hog+pca=256` for a large map ([`gcnloc_shared::map::LARGE_MAP_IMAGES`]); any other spec
/// is itself.
pub fn for_map(spec: &str, images: usize) -> &str {
    match spec {
        "auto" if images >= gcnloc_shared::map::LARGE_MAP_IMAGES => "hog+pca=256",
        "auto" => "hog",
        other => other,
    }
}

/// The teachers [`create`] knows.
pub const TEACHERS: &str =
    "hog, thumbnail, netvlad[:k=K,size=WxH,pca=D], onnx:<file>[,size=WxH][,scale=s][,mean=r/g/b][,bgr][,l2], and any of them +pca=D (PCA-whitened to D values, fitted on the map)";

/// A comma-separated list of teacher specs (`gcnloc eval --teachers`, `gcnloc bench
/// teacher`): a spec's own options also use commas (`onnx:m.onnx,size=64x32,l2`,
/// `netvlad:k=16,size=256x128`), so a part starts a new spec only when it begins with a
/// teacher's name (`hog`, `thumbnail`, `netvlad`, `onnx:`, `auto`, with any `+pca=D`);
/// others belong to the spec before. Empty parts are dropped.
pub fn split_specs(list: &str) -> Vec<String> {
    let starts_spec = |p: &str| {
        let name = p.split([':', '+']).next().unwrap_or(p);
        matches!(name, "hog" | "thumbnail" | "netvlad" | "auto") || p.starts_with("onnx:")
    };
    let mut specs: Vec<String> = Vec::new();
    for part in list.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        match specs.last_mut() {
            Some(last) if !starts_spec(part) => {
                last.push(',');
                last.push_str(part);
            }
            _ => specs.push(part.to_string()),
        }
    }
    specs
}

/// An RGB8 image a teacher describes: `height × width × 3` bytes, checked.
#[derive(Debug, Clone, Copy)]
pub struct RgbImage<'a> {
    pub pixels: &'a [u8],
    pub width: u32,
    pub height: u32,
}

/// An image → global descriptor function, compared by L2.
pub trait Teacher: Send {
    /// The name and the settings that identify it (stored with a map: a database is only
    /// valid for the teacher that built it).
    fn id(&self) -> String;
    /// The version of the code that computes its descriptors (and of any model file it
    /// reads that its id does not name), raised whenever a change alters them: the
    /// descriptor cache keys on it, so a changed teacher never reuses stale descriptors, and
    /// shared/offline/tests/golden.rs fails when the output changes and this does not.
    fn version(&self) -> String;
    /// Descriptor length D.
    fn dim(&self) -> usize;
    /// The descriptor of `image` into `out`, whose sizes [`Teacher::describe`] has checked
    /// (D values).
    fn compute(&mut self, image: RgbImage<'_>, out: &mut [f32]) -> Result<(), TeacherError>;
    /// The descriptor of an RGB8 image (`height × width × 3`; grey attribute images as R=G=B)
    /// into `out` (D values): the sizes checked, then [`Teacher::compute`].
    fn describe(
        &mut self,
        rgb: &[u8],
        width: u32,
        height: u32,
        out: &mut [f32],
    ) -> Result<(), TeacherError> {
        check_sizes(rgb, width, height, out, self.dim())?;
        let image = RgbImage {
            pixels: rgb,
            width,
            height,
        };
        self.compute(image, out)
    }
    /// Whether the teacher learns from the map before it describes (NetVLAD's centres).
    fn needs_fit(&self) -> bool {
        false
    }
    /// How many map images (evenly spread) [`Teacher::fit`] wants per attribute.
    fn fit_images(&self) -> usize {
        0
    }
    /// Learns from attribute images of the map (RGB8: pixels, width, height).
    fn fit(&mut self, _images: &[(Vec<u8>, u32, u32)]) -> Result<(), TeacherError> {
        Ok(())
    }
    /// What it learned, stored with the map per attribute; empty for training-free teachers.
    fn state(&self) -> Vec<f32> {
        Vec::new()
    }
    /// Takes back what [`Teacher::state`] gave.
    fn restore(&mut self, _state: &[f32]) -> Result<(), TeacherError> {
        Ok(())
    }
}

/// The teacher named `spec` (see [`TEACHERS`]).
pub fn create(spec: &str) -> Result<Box<dyn Teacher>, TeacherError> {
    if let Some(split) = project::split(spec) {
        let (inner, d) = split?;
        return Ok(Box::new(project::Projected::new(create(inner)?, d)?));
    }
    match spec {
        "hog" => Ok(Box::new(hog::Hog::new()?)),
        "thumbnail" => Ok(Box::new(thumbnail::Thumbnail::default())),
        "netvlad" => Ok(Box::new(netvlad::NetVlad::open("")?)),
        other => {
            if let Some(rest) = other.strip_prefix("onnx:") {
                Ok(Box::new(onnx::OnnxTeacher::open(rest)?))
            } else if let Some(rest) = other.strip_prefix("netvlad:") {
                Ok(Box::new(netvlad::NetVlad::open(rest)?))
            } else {
                Err(TeacherError::Unknown(other.to_string()))
            }
        }
    }
}

/// The teacher that a map bundle's teacher id names. The id is itself a spec for teachers
/// whose settings are options (netvlad); otherwise the teacher is found by its name and its
/// id must be the bundle's (a map built by differently-configured code is refused).
pub fn create_from_id(id: &str) -> Result<Box<dyn Teacher>, TeacherError> {
    if let Some(split) = project::split(id) {
        let (inner, d) = split?;
        return Ok(Box::new(project::Projected::new(
            create_from_id(inner)?,
            d,
        )?));
    }
    if let Ok(t) = create(id) {
        return Ok(t);
    }
    if id.starts_with("onnx:") {
        return Err(TeacherError::Spec(format!(
            "the map was built by teacher {id:?}, an ONNX model: its id names the file but \
             not where it is, so give the spec it was built with (--teacher onnx:<file>,…)"
        )));
    }
    let name = id.split(':').next().unwrap_or_default();
    let t = create(name)?;
    if t.id() != id {
        return Err(TeacherError::Spec(format!(
            "the map was built by teacher {id:?}; this gcnloc's {name} is {:?}: rebuild the map",
            t.id()
        )));
    }
    Ok(t)
}

/// A one-channel attribute image (Canny, depth) as RGB8 with R = G = B, the form every
/// teacher takes.
pub fn grey_to_rgb(grey: &[u8]) -> Vec<u8> {
    grey.iter().flat_map(|&v| [v, v, v]).collect()
}

/// The `(x, y, w, h)` box of an RGB8 image `width` pixels wide, as its own RGB8 image (the
/// box must lie inside the image).
pub fn crop_rgb(rgb: &[u8], width: u32, (x, y, w, h): (u32, u32, u32, u32)) -> Vec<u8> {
    let row = width as usize * 3;
    (y as usize..(y + h) as usize)
        .flat_map(|r| {
            let start = r * row + x as usize * 3;
            rgb[start..start + w as usize * 3].iter().copied()
        })
        .collect()
}

/// An RGB8 image as grey, resized to `out_w × out_h` (area averaging when shrinking,
/// bilinear when growing) into `small`; `grey` is a reused buffer.
pub(crate) fn grey_resized(
    rgb: &[u8],
    width: u32,
    height: u32,
    (out_w, out_h): (i32, i32),
    grey: &mut opencv::core::Mat,
    small: &mut opencv::core::Mat,
) -> Result<(), TeacherError> {
    use opencv::imgproc;
    use opencv::prelude::*;
    let src = opencv::core::Mat::new_rows_cols_with_data(height as i32, width as i32 * 3, rgb)?;
    let src = src.reshape(3, height as i32)?;
    imgproc::cvt_color(&src, grey, imgproc::COLOR_RGB2GRAY, 0)?;
    let interpolation = if width as i32 > out_w || height as i32 > out_h {
        imgproc::INTER_AREA
    } else {
        imgproc::INTER_LINEAR
    };
    imgproc::resize(
        &*grey,
        small,
        opencv::core::Size::new(out_w, out_h),
        0.0,
        0.0,
        interpolation,
    )?;
    Ok(())
}

fn check_sizes(
    rgb: &[u8],
    width: u32,
    height: u32,
    out: &[f32],
    dim: usize,
) -> Result<(), TeacherError> {
    let expected = width as usize * height as usize * 3;
    if rgb.len() != expected || width == 0 || height == 0 {
        return Err(TeacherError::Image {
            width,
            height,
            expected,
            actual: rgb.len(),
        });
    }
    if out.len() != dim {
        return Err(TeacherError::Output {
            expected: dim,
            actual: out.len(),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::split_specs;

    #[test]
    fn a_spec_list_keeps_each_specs_own_options() {
        assert_eq!(
            split_specs("hog, onnx:m.onnx,size=64x32,l2,netvlad:k=16,size=256x128,hog+pca=256,"),
            [
                "hog",
                "onnx:m.onnx,size=64x32,l2",
                "netvlad:k=16,size=256x128",
                "hog+pca=256"
            ]
        );
        assert_eq!(split_specs("thumbnail"), ["thumbnail"]);
        assert!(split_specs(" , ").is_empty());
    }
}
