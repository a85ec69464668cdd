//! The HOG teacher: OpenCV's histogram of oriented gradients over the whole image, as one
//! detection window. Training-free.
//!
//! Shapes: RGB8 → grey → `128 × 64` (area average down, bilinear up) → one window of
//! 16 × 16 blocks with an 8-pixel stride, 8 × 8 cells, 9 orientation bins, L2-Hys block
//! normalisation → 15 × 7 blocks × 4 cells × 9 bins = 3780 values.

use crate::{RgbImage, Teacher, TeacherError};
use opencv::core::{Mat, Point, Size, Vector};
use opencv::objdetect::{HOGDescriptor, HOGDescriptor_HistogramNormType};
use opencv::prelude::*;

/// The version of the descriptor code ([`Teacher::version`]).
pub const VERSION: u32 = 1;
pub const WIDTH: i32 = 128;
pub const HEIGHT: i32 = 64;

pub struct Hog {
    hog: HOGDescriptor,
    dim: usize,
    grey: Mat,
    small: Mat,
    values: Vector<f32>,
}

impl Hog {
    pub fn new() -> Result<Self, TeacherError> {
        let hog = HOGDescriptor::new(
            Size::new(WIDTH, HEIGHT),
            Size::new(16, 16),
            Size::new(8, 8),
            Size::new(8, 8),
            9,
            1,
            -1.0,
            HOGDescriptor_HistogramNormType::L2Hys,
            0.2,
            false,
            64,
            false,
        )?;
        let dim = hog.get_descriptor_size()?;
        Ok(Self {
            hog,
            dim,
            grey: Mat::default(),
            small: Mat::default(),
            values: Vector::new(),
        })
    }
}

impl Teacher for Hog {
    fn id(&self) -> String {
        format!("hog:{WIDTH}x{HEIGHT},block=16,stride=8,cell=8,bins=9")
    }

    fn version(&self) -> String {
        format!("hog/{VERSION}")
    }

    fn dim(&self) -> usize {
        self.dim
    }

    fn compute(&mut self, image: RgbImage<'_>, out: &mut [f32]) -> Result<(), TeacherError> {
        let (rgb, width, height) = (image.pixels, image.width, image.height);
        crate::grey_resized(
            rgb,
            width,
            height,
            (WIDTH, HEIGHT),
            &mut self.grey,
            &mut self.small,
        )?;
        self.hog.compute(
            &self.small,
            &mut self.values,
            Size::new(8, 8),
            Size::new(0, 0),
            &Vector::<Point>::new(),
        )?;
        if self.values.len() != self.dim {
            return Err(TeacherError::Output {
                expected: self.dim,
                actual: self.values.len(),
            });
        }
        for (o, v) in out.iter_mut().zip(self.values.iter()) {
            *o = v;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hog_has_3780_values_and_tells_edges_apart() {
        let mut t = Hog::new().unwrap();
        assert_eq!(t.dim(), 3780);
        let (w, h) = (256u32, 128u32);
        let stripes = |vertical: bool| -> Vec<u8> {
            (0..(w * h) as usize)
                .flat_map(|i| {
                    let (x, y) = (i % w as usize, i / w as usize);
                    let on = if vertical { x / 16 % 2 } else { y / 16 % 2 };
                    [on as u8 * 200; 3]
                })
                .collect()
        };
        let (mut a, mut b, mut c) = (vec![0f32; 3780], vec![0f32; 3780], vec![0f32; 3780]);
        t.describe(&stripes(true), w, h, &mut a).unwrap();
        t.describe(&stripes(true), w, h, &mut b).unwrap();
        t.describe(&stripes(false), w, h, &mut c).unwrap();
        let dist =
            |x: &[f32], y: &[f32]| x.iter().zip(y).map(|(p, q)| (p - q).powi(2)).sum::<f32>();
        assert_eq!(dist(&a, &b), 0.0);
        assert!(dist(&a, &c) > 1.0, "{}", dist(&a, &c));
        assert!(t.describe(&stripes(true), w, h, &mut a[..10]).is_err());
    }
}
