//! The SeqSLAM-style teacher: a down-sampled, patch-normalised grey thumbnail, compared by
//! L2 (OpenSeqSLAM's image difference, as a descriptor). Training-free.
//!
//! Shapes: RGB8 `h × w × 3` → grey → `64 × 32` (area average) → every `8 × 8` patch
//! shifted to mean 0 and scaled to standard deviation 1 → 2048 values, row-major. A flat
//! patch (a tunnel, a night sky) becomes zeros, never NaN.

use crate::{RgbImage, Teacher, TeacherError};
use opencv::core::Mat;
use opencv::prelude::*;

/// The version of the descriptor code ([`Teacher::version`]).
pub const VERSION: u32 = 1;
pub const WIDTH: usize = 64;
pub const HEIGHT: usize = 32;
pub const PATCH: usize = 8;

#[derive(Default)]
pub struct Thumbnail {
    grey: Mat,
    small: Mat,
}

impl Teacher for Thumbnail {
    fn id(&self) -> String {
        format!("thumbnail:{WIDTH}x{HEIGHT},patch={PATCH}")
    }

    fn version(&self) -> String {
        format!("thumbnail/{VERSION}")
    }

    fn dim(&self) -> usize {
        WIDTH * HEIGHT
    }

    fn compute(&mut self, image: RgbImage<'_>, out: &mut [f32]) -> Result<(), TeacherError> {
        let (rgb, width, height) = (image.pixels, image.width, image.height);
        let size = (WIDTH as i32, HEIGHT as i32);
        crate::grey_resized(rgb, width, height, size, &mut self.grey, &mut self.small)?;
        let px = self.small.data_bytes()?;
        patch_normalise(px, out);
        Ok(())
    }
}

/// Normalises each `PATCH × PATCH` block of a `WIDTH × HEIGHT` grey image into `out`.
fn patch_normalise(px: &[u8], out: &mut [f32]) {
    for py in (0..HEIGHT).step_by(PATCH) {
        for qx in (0..WIDTH).step_by(PATCH) {
            let idx = |dy: usize, dx: usize| (py + dy) * WIDTH + qx + dx;
            let cells = || (0..PATCH).flat_map(|dy| (0..PATCH).map(move |dx| (dy, dx)));
            let n = (PATCH * PATCH) as f32;
            let mean = cells().map(|(dy, dx)| px[idx(dy, dx)] as f32).sum::<f32>() / n;
            let var = cells()
                .map(|(dy, dx)| (px[idx(dy, dx)] as f32 - mean).powi(2))
                .sum::<f32>()
                / n;
            let std = var.sqrt();
            for (dy, dx) in cells() {
                out[idx(dy, dx)] = if std > 1e-3 {
                    (px[idx(dy, dx)] as f32 - mean) / std
                } else {
                    0.0
                };
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn patches_have_zero_mean_unit_std_and_flat_ones_are_zero() {
        let mut px = vec![0u8; WIDTH * HEIGHT];
        for (i, p) in px.iter_mut().enumerate() {
            // Left half a gradient, right half flat.
            *p = if i % WIDTH < WIDTH / 2 {
                (i % 251) as u8
            } else {
                77
            };
        }
        let mut out = vec![f32::NAN; WIDTH * HEIGHT];
        patch_normalise(&px, &mut out);
        assert!(out.iter().all(|v| v.is_finite()));
        let patch: Vec<f32> = (0..PATCH)
            .flat_map(|dy| (0..PATCH).map(move |dx| (dy, dx)))
            .map(|(dy, dx)| out[dy * WIDTH + dx])
            .collect();
        let mean = patch.iter().sum::<f32>() / 64.0;
        let var = patch.iter().map(|v| (v - mean).powi(2)).sum::<f32>() / 64.0;
        assert!(
            mean.abs() < 1e-4 && (var - 1.0).abs() < 1e-3,
            "{mean} {var}"
        );
        assert!(out[WIDTH - 1] == 0.0 && out[WIDTH * HEIGHT - 1] == 0.0);
    }
}
