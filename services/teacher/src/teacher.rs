//! What a teacher is: an image → global descriptor function ([`Teacher`]), the image it
//! takes ([`RgbImage`]) and why it cannot describe one ([`TeacherError`]).

/// Why a teacher cannot describe an image.
#[derive(Debug, thiserror::Error)]
pub enum TeacherError {
    /// A spec no teacher answers to, and the specs the registry knows.
    #[error("unknown teacher {0:?} (available: {1})")]
    Unknown(String, &'static str),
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
