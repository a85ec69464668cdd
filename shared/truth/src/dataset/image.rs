//! Reading a frame's image: straight into a caller's buffer (for the source: shared memory),
//! with the conversion a dataset needs (grey or RGBA to RGB; RobotCar's raw Bayer mosaic
//! demosaiced and cropped).

use super::bayer::demosaic_gbrg;
use image::{ColorType, ImageDecoder, ImageReader};
use std::io::Cursor;
use std::path::{Path, PathBuf};

/// An image file that could not be read or decoded.
#[derive(Debug, thiserror::Error)]
#[error("cannot read image {path}: {reason}")]
pub struct ImageError {
    pub path: PathBuf,
    pub reason: String,
}

impl ImageError {
    fn new(path: &Path, reason: impl ToString) -> Self {
        Self {
            path: path.to_path_buf(),
            reason: reason.to_string(),
        }
    }
}

/// Checks an image file without decoding its pixels: its header decodes, and a PNG ends with
/// its `IEND` chunk, a JPEG with its end marker (a file cut short fails here). Returns its
/// width and height.
pub fn check_image_file(path: &Path) -> Result<(u32, u32), String> {
    use std::io::{Read, Seek, SeekFrom};
    let mut file = std::fs::File::open(path).map_err(|e| e.to_string())?;
    let len = file.metadata().map_err(|e| e.to_string())?.len();
    if len == 0 {
        return Err("empty file (0 bytes)".into());
    }
    let mut head = [0u8; 8];
    file.read_exact(&mut head).map_err(|e| e.to_string())?;
    // The header from the same open file (one open per frame at start-up).
    file.seek(SeekFrom::Start(0)).map_err(|e| e.to_string())?;
    let (width, height) = ImageReader::new(std::io::BufReader::new(&mut file))
        .with_guessed_format()
        .map_err(|e| e.to_string())?
        .into_dimensions()
        .map_err(|e| e.to_string())?;
    const PNG: [u8; 8] = [0x89, b'P', b'N', b'G', 0x0d, 0x0a, 0x1a, 0x0a];
    const IEND: [u8; 12] = [0, 0, 0, 0, b'I', b'E', b'N', b'D', 0xae, 0x42, 0x60, 0x82];
    let tail_must_be: Option<&[u8]> = if head == PNG {
        Some(&IEND)
    } else if head[..2] == [0xff, 0xd8] {
        Some(&[0xff, 0xd9])
    } else {
        None
    };
    if let Some(end) = tail_must_be {
        let mut tail = vec![0u8; end.len()];
        let cut = len < end.len() as u64
            || file.seek(SeekFrom::End(-(end.len() as i64))).is_err()
            || file.read_exact(&mut tail).is_err()
            || tail != end;
        if cut {
            return Err(format!(
                "the file is cut short ({len} bytes, no end marker after the image data)"
            ));
        }
    }
    Ok((width, height))
}

/// Decodes the pixels into a buffer of the right size.
type Decode = Box<dyn FnOnce(&mut [u8]) -> Result<(), String>>;

/// An image file whose header has been read: its size is known, its pixels not yet decoded.
pub struct PendingImage {
    path: PathBuf,
    decoder: Decode,
    /// Size of the RGB image that [`Self::decode_rgb_into`] writes (after any crop).
    pub width: u32,
    pub height: u32,
}

/// Pixels cut off each side of an image.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Crop {
    pub left: u32,
    pub right: u32,
    pub top: u32,
    pub bottom: u32,
}

impl Crop {
    /// The paper's RobotCar crop: 1280×960 → 1080×800 (100 px off left and right, 160 px
    /// off the bottom, where the car's bonnet is).
    pub const ROBOTCAR: Crop = Crop {
        left: 100,
        right: 100,
        top: 0,
        bottom: 160,
    };

    /// The size left after the crop, or `None` when nothing would be left.
    pub fn apply(&self, width: u32, height: u32) -> Option<(u32, u32)> {
        let w = width.checked_sub(self.left + self.right)?;
        let h = height.checked_sub(self.top + self.bottom)?;
        (w > 0 && h > 0).then_some((w, h))
    }
}

fn decoder_for(path: &Path) -> Result<impl ImageDecoder, ImageError> {
    let bytes = std::fs::read(path).map_err(|e| ImageError::new(path, e))?;
    ImageReader::new(Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| ImageError::new(path, e))?
        .into_decoder()
        .map_err(|e| ImageError::new(path, e))
}

impl PendingImage {
    /// Reads the file and its header; the pixels decode as RGB8.
    pub fn open(path: &Path) -> Result<Self, ImageError> {
        let decoder = decoder_for(path)?;
        let (width, height) = decoder.dimensions();
        let direct = decoder.color_type() == ColorType::Rgb8;
        let decode = move |out: &mut [u8]| -> Result<(), String> {
            if direct {
                decoder.read_image(out).map_err(|e| e.to_string())
            } else {
                // Grey, RGBA or 16-bit files: convert through a buffer.
                let img = image::DynamicImage::from_decoder(decoder).map_err(|e| e.to_string())?;
                out.copy_from_slice(img.to_rgb8().as_raw());
                Ok(())
            }
        };
        Ok(Self::pending(path, width, height, decode))
    }

    /// An image of `width × height` RGB pixels that `decode` writes when asked.
    fn pending(
        path: &Path,
        width: u32,
        height: u32,
        decode: impl FnOnce(&mut [u8]) -> Result<(), String> + 'static,
    ) -> Self {
        Self {
            path: path.to_path_buf(),
            decoder: Box::new(decode),
            width,
            height,
        }
    }

    /// Reads a raw Bayer image (8-bit, one channel, GBRG: the first row is G B G B…, the
    /// second R G R G…, as RobotCar's Bumblebee cameras store them); the pixels decode as
    /// demosaiced RGB8 with `crop` applied.
    pub fn open_bayer_gbrg(path: &Path, crop: Crop) -> Result<Self, ImageError> {
        let decoder = decoder_for(path)?;
        let (full_w, full_h) = decoder.dimensions();
        if decoder.color_type() != ColorType::L8 {
            return Err(ImageError::new(
                path,
                format!(
                    "not a raw Bayer image: expected 8-bit single-channel pixels, found {:?}",
                    decoder.color_type()
                ),
            ));
        }
        let (width, height) = crop.apply(full_w, full_h).ok_or_else(|| {
            ImageError::new(
                path,
                format!("{full_w}x{full_h} is too small for the crop {crop:?}"),
            )
        })?;
        let decode = move |out: &mut [u8]| -> Result<(), String> {
            let mut mosaic = vec![0u8; full_w as usize * full_h as usize];
            decoder.read_image(&mut mosaic).map_err(|e| e.to_string())?;
            let rgb = demosaic_gbrg(&mosaic, full_w, full_h);
            copy_crop(&rgb, full_w, crop, width, height, out);
            Ok(())
        };
        Ok(Self::pending(path, width, height, decode))
    }

    /// Bytes of the RGB8 image.
    pub fn rgb_bytes(&self) -> usize {
        self.width as usize * self.height as usize * 3
    }

    /// Decodes the pixels as RGB8 into `out`, which must be [`Self::rgb_bytes`] long.
    pub fn decode_rgb_into(self, out: &mut [u8]) -> Result<(), ImageError> {
        if out.len() != self.rgb_bytes() {
            return Err(ImageError::new(
                &self.path,
                format!(
                    "buffer of {} bytes for a {}x{} RGB image",
                    out.len(),
                    self.width,
                    self.height
                ),
            ));
        }
        let path = self.path;
        (self.decoder)(out).map_err(|reason| ImageError { path, reason })
    }
}

fn copy_crop(rgb: &[u8], full_w: u32, crop: Crop, width: u32, height: u32, out: &mut [u8]) {
    let row_out = width as usize * 3;
    for (y, dst) in out
        .chunks_exact_mut(row_out)
        .enumerate()
        .take(height as usize)
    {
        let start = ((y + crop.top as usize) * full_w as usize + crop.left as usize) * 3;
        dst.copy_from_slice(&rgb[start..start + row_out]);
    }
}

/// Reads a whole image as RGB8 (width, height, pixels).
pub fn read_rgb(path: &Path) -> Result<(u32, u32, Vec<u8>), ImageError> {
    decode_all(PendingImage::open(path)?)
}

/// Decodes a pending image into a new buffer (width, height, pixels).
pub fn decode_all(img: PendingImage) -> Result<(u32, u32, Vec<u8>), ImageError> {
    let (w, h) = (img.width, img.height);
    let mut buf = vec![0; img.rgb_bytes()];
    img.decode_rgb_into(&mut buf)?;
    Ok((w, h, buf))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A GBRG mosaic of an image that is `colour` everywhere.
    fn mosaic_of(colour: [u8; 3], w: usize, h: usize) -> Vec<u8> {
        let [r, g, b] = colour;
        (0..h)
            .flat_map(|y| {
                (0..w).map(move |x| match (y % 2, x % 2) {
                    (0, 0) | (1, 1) => g,
                    (0, 1) => b,
                    _ => r,
                })
            })
            .collect()
    }

    #[test]
    fn gbrg_demosaics_to_the_colour_it_was_made_of() {
        for colour in [[200, 100, 30], [10, 240, 90], [0, 0, 255], [255, 0, 0]] {
            let (w, h) = (8, 6);
            let rgb = demosaic_gbrg(&mosaic_of(colour, w, h), w as u32, h as u32);
            // Away from the border, bilinear interpolation of a flat colour is exact.
            for y in 1..h - 1 {
                for x in 1..w - 1 {
                    let i = (y * w + x) * 3;
                    assert_eq!(&rgb[i..i + 3], &colour, "pixel {x},{y}");
                }
            }
        }
    }

    #[test]
    fn the_crop_keeps_the_right_window() {
        assert_eq!(Crop::ROBOTCAR.apply(1280, 960), Some((1080, 800)));
        assert_eq!(Crop::ROBOTCAR.apply(200, 960), None);
        let (w, h) = (6u32, 5u32);
        let rgb: Vec<u8> = (0..w * h * 3).map(|i| i as u8).collect();
        let crop = Crop {
            left: 1,
            right: 2,
            top: 1,
            bottom: 1,
        };
        let (cw, ch) = crop.apply(w, h).unwrap();
        let mut out = vec![0; (cw * ch * 3) as usize];
        copy_crop(&rgb, w, crop, cw, ch, &mut out);
        // Row 1, column 1 of the source is the first output pixel.
        assert_eq!(&out[..3], &rgb[(6 + 1) * 3..(6 + 1) * 3 + 3]);
        assert_eq!(out.len(), 3 * 3 * 3);
        assert_eq!(out[out.len() - 1], rgb[(3 * 6 + 3) * 3 + 2]);
    }
}
