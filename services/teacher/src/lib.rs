//! The teacher (docs/method.md §4): a global descriptor per attribute image, a map database per
//! attribute, class-specific nearest-neighbour distances, and the reciprocal-rank vectors
//! handed to the student.
//!
//! A teacher is anything that implements [`Teacher`] (`teacher.rs`); [`create`] builds one
//! from its spec, the `--teacher` option (`registry.rs`). Adding one is a new module with an
//! `impl Teacher` and one line in [`create`].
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
pub mod registry;
pub mod teacher;
pub mod thumbnail;
pub mod vlad;

pub use registry::{create, create_from_id, for_map, split_specs, DEFAULT_TEACHER, TEACHERS};
pub use teacher::{RgbImage, Teacher, TeacherError};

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
