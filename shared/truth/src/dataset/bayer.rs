//! Demosaicing of raw Bayer images (RobotCar's Bumblebee cameras store GBRG mosaics): the
//! bilinear interpolation of OpenCV's `cvtColor(…, COLOR_BayerGR2RGB)`, written out in Rust
//! so that reading a dataset needs no OpenCV. gcnloc-vision's tests check it against OpenCV
//! byte for byte on random mosaics of even and odd sizes.
//!
//! Each output pixel takes its own colour from the mosaic and the other two from the mean of
//! its neighbours of that colour (rounded half up): at a green site, the two above/below and
//! the two left/right; at a red or blue site, the four diagonal ones and the four beside it.
//! The border pixels copy their inner neighbour (the first and last column of each row, then
//! the first and last row); a mosaic narrower or lower than 3 pixels gives black.

/// The colour filter of a Bayer mosaic, by its first two rows' first two pixels (ROS 2's
/// `bayer_gbrg8` … names).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Bayer {
    /// G B / R G (RobotCar's).
    Gbrg,
    /// R G / G B.
    Rggb,
    /// B G / G R.
    Bggr,
    /// G R / B G.
    Grbg,
}

impl Bayer {
    /// The column and row by which the mosaic is GBRG's shifted.
    fn shift(self) -> (usize, usize) {
        match self {
            Bayer::Gbrg => (0, 0),
            Bayer::Rggb => (0, 1),
            Bayer::Bggr => (1, 0),
            Bayer::Grbg => (1, 1),
        }
    }
}

/// Demosaics a GBRG mosaic (`width × height` bytes, rows G B G B… / R G R G…) to RGB8
/// (`width × height × 3` bytes).
pub fn demosaic_gbrg(mosaic: &[u8], width: u32, height: u32) -> Vec<u8> {
    demosaic(mosaic, width, height, Bayer::Gbrg)
}

/// Demosaics a mosaic of any of the four Bayer filters to RGB8, as [`demosaic_gbrg`] does.
pub fn demosaic(mosaic: &[u8], width: u32, height: u32, pattern: Bayer) -> Vec<u8> {
    let (dx, dy) = pattern.shift();
    let (w, h) = (width as usize, height as usize);
    assert_eq!(mosaic.len(), w * h, "a mosaic of {w}x{h} bytes");
    let mut rgb = vec![0u8; w * h * 3];
    if w < 3 || h < 3 {
        return rgb;
    }
    let m = |i: usize| mosaic[i] as u32;
    let mean2 = |a: usize, b: usize| ((m(a) + m(b) + 1) >> 1) as u8;
    let mean4 =
        |a: usize, b: usize, c: usize, d: usize| ((m(a) + m(b) + m(c) + m(d) + 2) >> 2) as u8;
    // Row y of a GBRG mosaic is a G B row when y is even, R G when odd (the others are it
    // shifted by a column, a row or both). `far` is the channel (0 =
    // red, 2 = blue) that sits on the rows above and below a green site of this row.
    for y in 1..h - 1 {
        let (above, row, below) = ((y - 1) * w, y * w, (y + 1) * w);
        let blue_row = (y + dy) % 2 == 0;
        // On a G B row, the colour above/below a green site is red; on an R G row, blue.
        let (vertical, horizontal) = if blue_row { (0, 2) } else { (2, 0) };
        for x in 1..w - 1 {
            let out = (row + x) * 3;
            let green_site = ((x + dx) % 2 == 0) == blue_row;
            if green_site {
                rgb[out + vertical] = mean2(above + x, below + x);
                rgb[out + 1] = mosaic[row + x];
                rgb[out + horizontal] = mean2(row + x - 1, row + x + 1);
            } else {
                // A blue site on a G B row, a red one on an R G row; the diagonal neighbours
                // hold the other colour.
                let (own, diagonal) = if blue_row { (2, 0) } else { (0, 2) };
                rgb[out + diagonal] =
                    mean4(above + x - 1, above + x + 1, below + x - 1, below + x + 1);
                rgb[out + 1] = mean4(above + x, row + x - 1, row + x + 1, below + x);
                rgb[out + own] = mosaic[row + x];
            }
        }
        let (first, last) = (row * 3, (row + w - 1) * 3);
        rgb.copy_within(first + 3..first + 6, first);
        rgb.copy_within(last - 3..last, last);
    }
    let stride = w * 3;
    rgb.copy_within(stride..2 * stride, 0);
    rgb.copy_within((h - 2) * stride..(h - 1) * stride, (h - 1) * stride);
    rgb
}
