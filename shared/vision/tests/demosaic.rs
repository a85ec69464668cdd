//! gcnloc-truth demosaics RobotCar's Bayer images without OpenCV; these tests hold it to
//! OpenCV's own bilinear conversion, byte for byte.

use gcnloc_truth::dataset::{demosaic, demosaic_gbrg, Bayer};
use gcnloc_truth::rng::Rng;
use opencv::core::Mat;
use opencv::imgproc;
use opencv::prelude::*;

/// OpenCV's answer: a GBRG mosaic is OpenCV's `BayerGR` (it names a pattern by the second
/// and third pixels of its second row).
fn opencv_demosaic(mosaic: &[u8], w: i32, h: i32) -> Vec<u8> {
    opencv_demosaic_as(mosaic, w, h, imgproc::COLOR_BayerGR2RGB)
}

/// OpenCV's conversion `code` of a mosaic.
fn opencv_demosaic_as(mosaic: &[u8], w: i32, h: i32, code: i32) -> Vec<u8> {
    let src = Mat::new_rows_cols_with_data(h, w, mosaic).unwrap();
    let mut rgb = vec![0u8; mosaic.len() * 3];
    let mut flat = Mat::new_rows_cols_with_data_mut(h, w * 3, &mut rgb).unwrap();
    let mut dst = flat.reshape_mut(3, h).unwrap();
    imgproc::cvt_color(&src, &mut dst, code, 0).unwrap();
    rgb
}

/// A mosaic of pseudo-random bytes (the project's generator, a fixed seed).
fn noise(n: usize, seed: u64) -> Vec<u8> {
    let mut rng = Rng::new(seed);
    (0..n).map(|_| rng.below(256) as u8).collect()
}

#[test]
fn bilinear_demosaic_equals_opencv_on_every_byte() {
    // Even and odd sizes, the smallest with an inside, a camera-shaped one, and wide SIMD runs.
    for (i, (w, h)) in [
        (3, 3),
        (4, 3),
        (3, 4),
        (5, 7),
        (8, 6),
        (17, 9),
        (64, 33),
        (1280, 10),
    ]
    .into_iter()
    .enumerate()
    {
        let mosaic = noise(w * h, 0x9E37_79B9 + i as u64);
        let ours = demosaic_gbrg(&mosaic, w as u32, h as u32);
        let theirs = opencv_demosaic(&mosaic, w as i32, h as i32);
        let first = ours.iter().zip(&theirs).position(|(a, b)| a != b);
        assert!(
            first.is_none(),
            "{w}x{h}: byte {} (pixel {}, channel {}) is {} here, {} in OpenCV",
            first.unwrap(),
            first.unwrap() / 3,
            first.unwrap() % 3,
            ours[first.unwrap()],
            theirs[first.unwrap()]
        );
    }
}

#[test]
fn extreme_values_round_as_opencv_does() {
    // All 0 / 255 stripes: the means round half up in both.
    let (w, h) = (12usize, 8usize);
    let mosaic: Vec<u8> = (0..w * h)
        .map(|i| if (i / 3) % 2 == 0 { 255 } else { 0 })
        .collect();
    assert_eq!(
        demosaic_gbrg(&mosaic, w as u32, h as u32),
        opencv_demosaic(&mosaic, w as i32, h as i32)
    );
}

/// The other three filters (ROS 2's `bayer_rggb8`, `bayer_bggr8`, `bayer_grbg8`): GBRG shifted
/// by a row, a column or both, each equal to OpenCV's conversion of it (named, as above, by
/// the second row's second and third pixels).
#[test]
fn every_bayer_filter_equals_opencv_on_every_byte() {
    for (pattern, code) in [
        (Bayer::Gbrg, imgproc::COLOR_BayerGR2RGB),
        (Bayer::Rggb, imgproc::COLOR_BayerBG2RGB),
        (Bayer::Bggr, imgproc::COLOR_BayerRG2RGB),
        (Bayer::Grbg, imgproc::COLOR_BayerGB2RGB),
    ] {
        for (i, (w, h)) in [(3, 3), (5, 7), (8, 6), (17, 9), (64, 33)]
            .into_iter()
            .enumerate()
        {
            let mosaic = noise(w * h, 0x5EED + i as u64);
            let ours = demosaic(&mosaic, w as u32, h as u32, pattern);
            let theirs = opencv_demosaic_as(&mosaic, w as i32, h as i32, code);
            let first = ours.iter().zip(&theirs).position(|(a, b)| a != b);
            assert!(
                first.is_none(),
                "{pattern:?} {w}x{h}: byte {first:?} differs"
            );
        }
    }
}
