//! Canny edges of an RGB frame, as in the authors' code: OpenCV's Canny on the grey image,
//! thresholds 100/200, 3×3 Sobel aperture, L1 gradient norm.
//!
//! The filter reads the RGB pixels and writes the edge image in place, straight from and
//! into shared memory: the only buffer it owns is the grey image, reused frame to frame.
//!
//! ```
//! use gcnloc_canny::{CannyFilter, CannyParams};
//! let (w, h) = (8, 4);
//! let mut rgb = vec![0u8; w * h * 3];
//! for y in 0..h { for x in w / 2..w { rgb[(y * w + x) * 3..][..3].fill(255); } }
//! let mut edges = vec![0u8; w * h];
//! CannyFilter::new(CannyParams::default()).apply(&rgb, w as u32, h as u32, &mut edges).unwrap();
//! assert!(edges.iter().any(|&e| e == 255)); // the vertical step is an edge
//! assert!(edges.iter().all(|&e| e == 0 || e == 255));
//! ```

/// The version of the code that makes this attribute's images, raised whenever a change
/// alters them: gcnloc's descriptor cache keys on it (with the settings and the model file),
/// and shared/offline/tests/golden.rs fails when the images change and this does not.
pub const VERSION: u32 = 1;

use opencv::core::{Mat, CV_8UC1};
use opencv::imgproc;
use opencv::prelude::*;

pub use gcnloc_contract::attributes::CannyParams;

/// Why a frame could not be filtered.
#[derive(Debug, thiserror::Error)]
pub enum CannyError {
    #[error("{what} has {actual} bytes, expected {expected} for {width}x{height}")]
    Size {
        what: &'static str,
        width: u32,
        height: u32,
        expected: usize,
        actual: usize,
    },
    #[error("Canny aperture must be 3, 5 or 7, not {0}")]
    Aperture(i32),
    #[error("OpenCV: {0}")]
    OpenCv(#[from] opencv::Error),
}

/// Canny edges of RGB8 frames into 8-bit edge images (0 or 255).
pub struct CannyFilter {
    params: CannyParams,
    gray: Mat,
}

impl CannyFilter {
    pub fn new(params: CannyParams) -> Self {
        Self {
            params,
            gray: Mat::default(),
        }
    }

    pub fn params(&self) -> CannyParams {
        self.params
    }

    /// Edges of `rgb` (`width × height × 3` bytes, RGB) written into `edges`
    /// (`width × height` bytes).
    pub fn apply(
        &mut self,
        rgb: &[u8],
        width: u32,
        height: u32,
        edges: &mut [u8],
    ) -> Result<(), CannyError> {
        let pixels = width as usize * height as usize;
        check_size("RGB input", rgb.len(), pixels * 3, width, height)?;
        check_size("edge output", edges.len(), pixels, width, height)?;
        if ![3, 5, 7].contains(&self.params.aperture) {
            return Err(CannyError::Aperture(self.params.aperture));
        }
        let (w, h) = (width as i32, height as i32);
        let flat = Mat::new_rows_cols_with_data(h, w * 3, rgb)?;
        let rgb = flat.reshape(3, h)?;
        imgproc::cvt_color(&rgb, &mut self.gray, imgproc::COLOR_RGB2GRAY, 0)?;
        let mut out = Mat::new_rows_cols_with_data_mut(h, w, edges)?;
        debug_assert_eq!(out.typ(), CV_8UC1);
        let before = out.data();
        imgproc::canny(
            &self.gray,
            &mut out,
            self.params.low,
            self.params.high,
            self.params.aperture,
            self.params.l2_gradient,
        )?;
        // OpenCV writes into the given buffer when size and type match, which they do.
        debug_assert_eq!(before, out.data());
        Ok(())
    }
}

fn check_size(
    what: &'static str,
    actual: usize,
    expected: usize,
    width: u32,
    height: u32,
) -> Result<(), CannyError> {
    if actual == expected {
        Ok(())
    } else {
        Err(CannyError::Size {
            what,
            width,
            height,
            expected,
            actual,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrong_sizes_are_errors() {
        let mut f = CannyFilter::new(CannyParams::default());
        let e = f.apply(&[0; 10], 2, 2, &mut [0; 4]).unwrap_err();
        assert!(
            e.to_string()
                .contains("RGB input has 10 bytes, expected 12"),
            "{e}"
        );
        let e = f.apply(&[0; 12], 2, 2, &mut [0; 5]).unwrap_err();
        assert!(e.to_string().contains("edge output"), "{e}");
        let mut f = CannyFilter::new(CannyParams {
            aperture: 4,
            ..Default::default()
        });
        assert!(matches!(
            f.apply(&[0; 12], 2, 2, &mut [0; 4]),
            Err(CannyError::Aperture(4))
        ));
    }

    #[test]
    fn a_flat_image_has_no_edges_and_a_square_has_its_outline() {
        let (w, h) = (32usize, 32usize);
        let mut f = CannyFilter::new(CannyParams::default());
        let mut edges = vec![7u8; w * h];
        f.apply(&vec![90; w * h * 3], w as u32, h as u32, &mut edges)
            .unwrap();
        assert!(edges.iter().all(|&e| e == 0));
        let mut rgb = vec![0u8; w * h * 3];
        for y in 8..24 {
            for x in 8..24 {
                rgb[(y * w + x) * 3..][..3].fill(200);
            }
        }
        f.apply(&rgb, w as u32, h as u32, &mut edges).unwrap();
        let on: Vec<(usize, usize)> = (0..w * h)
            .filter(|&i| edges[i] == 255)
            .map(|i| (i % w, i / w))
            .collect();
        assert!(!on.is_empty());
        // Every edge pixel lies on the square's border (within a pixel), none inside or far out.
        for (x, y) in on {
            let near = |v: usize| (7..=8).contains(&v) || (23..=24).contains(&v);
            let inside = |v: usize| (7..=24).contains(&v);
            assert!(
                (near(x) && inside(y)) || (near(y) && inside(x)),
                "edge at {x},{y}"
            );
        }
    }
}
