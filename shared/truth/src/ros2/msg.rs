//! The standard ROS 2 messages gcnloc reads and writes, as CDR: their type names, their
//! definitions (the `.msg` text with its dependencies, as rosbag2 stores a schema and
//! rmw_zenoh's tools read it) and their type hashes (RIHS01, REP 2011: what Jazzy's rosbag2
//! and rmw_zenoh name a type by), the same as Jazzy's `sensor_msgs`, `geometry_msgs` and
//! `diagnostic_msgs` — both checked against the `rosbags` package's type store by
//! tests/ros2.rs.
//!
//! In (here, what a bag as a dataset needs): `sensor_msgs/msg/Image` and `CompressedImage`
//! ([`decode_image`]), `NavSatFix` ([`decode_fix`]), `nav_msgs/msg/Odometry`
//! ([`decode_odometry`]). Out: the contract's `ros2::msg` (gcnloc-contract), which writes
//! them of a gcnloc pose.

use super::cdr::Cdr;
use crate::dataset::{demosaic, Bayer};
use crate::geo::LatLon;

pub const IMAGE: &str = "sensor_msgs/msg/Image";
pub const COMPRESSED_IMAGE: &str = "sensor_msgs/msg/CompressedImage";
pub const NAV_SAT_FIX: &str = "sensor_msgs/msg/NavSatFix";
pub const ODOMETRY: &str = "nav_msgs/msg/Odometry";
pub const POSE_WITH_COVARIANCE_STAMPED: &str = "geometry_msgs/msg/PoseWithCovarianceStamped";
pub const DIAGNOSTIC_ARRAY: &str = "diagnostic_msgs/msg/DiagnosticArray";

/// A message type gcnloc writes: its name, its definition and its type hash.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MsgType {
    pub name: &'static str,
    /// The `.msg` text with its dependencies, each after a line of 80 `=` and `MSG: <type>`.
    pub definition: &'static str,
    /// `RIHS01_<sha256 of the type description>`.
    pub hash: &'static str,
}

/// The types gcnloc writes (and `CompressedImage`, which it reads).
pub const TYPES: &[MsgType] = &[
    MsgType {
        name: IMAGE,
        definition: include_str!("msg/Image.msg"),
        hash: "RIHS01_d31d41a9a4c4bc8eae9be757b0beed306564f7526c88ea6a4588fb9582527d47",
    },
    MsgType {
        name: COMPRESSED_IMAGE,
        definition: include_str!("msg/CompressedImage.msg"),
        hash: "RIHS01_15640771531571185e2efc8a100baf923961a4d15d5569652e6cb6691e8e371a",
    },
    MsgType {
        name: NAV_SAT_FIX,
        definition: include_str!("msg/NavSatFix.msg"),
        hash: "RIHS01_62223ab3fe210a15976021da7afddc9e200dc9ec75231c1b6a557fc598a65404",
    },
    MsgType {
        name: POSE_WITH_COVARIANCE_STAMPED,
        definition: include_str!("msg/PoseWithCovarianceStamped.msg"),
        hash: "RIHS01_26432f9803e43727d3c8f668d1fdb3c630f548af631e2f4e31382371bfea3b6e",
    },
    MsgType {
        name: DIAGNOSTIC_ARRAY,
        definition: include_str!("msg/DiagnosticArray.msg"),
        hash: "RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e",
    },
];

/// The type named `name` (one of [`TYPES`]).
pub fn msg_type(name: &str) -> Option<&'static MsgType> {
    TYPES.iter().find(|t| t.name == name)
}

/// One image of the bag, decoded: its header stamp (ns; 0 when the camera set none) and RGB8
/// pixels.
pub struct BagImage {
    pub stamp_ns: u64,
    pub rgb: image::RgbImage,
}

/// Decodes a message of `type_name` (Image or CompressedImage) to RGB8.
pub fn decode_image(type_name: &str, cdr: &[u8]) -> Result<BagImage, String> {
    let mut c = Cdr::new(cdr)?;
    let (stamp_ns, _) = c.header()?;
    let rgb = match type_name {
        IMAGE => {
            let height = c.u32()?;
            let width = c.u32()?;
            let encoding = c.string()?;
            let _big_endian = c.u8()?;
            let step = c.u32()? as usize;
            let data = c.bytes()?;
            raw_to_rgb(&encoding, width, height, step, data)?
        }
        COMPRESSED_IMAGE => {
            let format = c.string()?;
            let data = c.bytes()?;
            image::load_from_memory(data)
                .map_err(|e| format!("a {format:?} CompressedImage that does not decode: {e}"))?
                .to_rgb8()
        }
        other => return Err(format!("{other} is not an image type")),
    };
    Ok(BagImage { stamp_ns, rgb })
}

/// The pixels of a `sensor_msgs/msg/Image` as RGB8.
fn raw_to_rgb(
    encoding: &str,
    width: u32,
    height: u32,
    step: usize,
    data: &[u8],
) -> Result<image::RgbImage, String> {
    let channels = match encoding {
        "rgb8" | "bgr8" => 3,
        "rgba8" | "bgra8" => 4,
        "mono8" | "bayer_gbrg8" | "bayer_rggb8" | "bayer_bggr8" | "bayer_grbg8" => 1,
        other => {
            return Err(format!(
                "image encoding {other:?} is not read (rgb8, bgr8, rgba8, bgra8, mono8, \
                 bayer_gbrg8, bayer_rggb8, bayer_bggr8, bayer_grbg8)"
            ))
        }
    };
    let (w, h) = (width as usize, height as usize);
    if w == 0 || h == 0 || step < w * channels || data.len() < step * (h - 1) + w * channels {
        return Err(format!(
            "a {width}×{height} {encoding} image with step {step} in {} bytes",
            data.len()
        ));
    }
    // The rows without their padding.
    let mut packed = Vec::with_capacity(w * h * channels);
    for y in 0..h {
        packed.extend_from_slice(&data[y * step..y * step + w * channels]);
    }
    let rgb: Vec<u8> = match encoding {
        "rgb8" => packed,
        "bgr8" => packed
            .chunks_exact(3)
            .flat_map(|p| [p[2], p[1], p[0]])
            .collect(),
        "rgba8" => packed
            .chunks_exact(4)
            .flat_map(|p| [p[0], p[1], p[2]])
            .collect(),
        "bgra8" => packed
            .chunks_exact(4)
            .flat_map(|p| [p[2], p[1], p[0]])
            .collect(),
        "mono8" => packed.iter().flat_map(|&g| [g, g, g]).collect(),
        bayer => {
            let pattern = match bayer {
                "bayer_rggb8" => Bayer::Rggb,
                "bayer_bggr8" => Bayer::Bggr,
                "bayer_grbg8" => Bayer::Grbg,
                _ => Bayer::Gbrg,
            };
            demosaic(&packed, width, height, pattern)
        }
    };
    image::RgbImage::from_raw(width, height, rgb).ok_or_else(|| "pixel count".to_string())
}

/// A `sensor_msgs/msg/NavSatFix`: its stamp and position, `None` when it says it has no fix
/// (status −1).
pub fn decode_fix(cdr: &[u8]) -> Result<Option<(u64, LatLon)>, String> {
    let mut c = Cdr::new(cdr)?;
    let (stamp, _) = c.header()?;
    let status = c.u8()? as i8;
    let _service = c.u16()?;
    let (lat, lon) = (c.f64()?, c.f64()?);
    if status < 0 || !(lat.is_finite() && lon.is_finite()) {
        return Ok(None);
    }
    Ok(Some((stamp, LatLon::new(lat, lon))))
}

/// A `nav_msgs/msg/Odometry`: its stamp and position (x, y in its frame, metres).
pub fn decode_odometry(cdr: &[u8]) -> Result<(u64, f64, f64), String> {
    let mut c = Cdr::new(cdr)?;
    let (stamp, _) = c.header()?;
    let _child = c.string()?;
    let (x, y) = (c.f64()?, c.f64()?);
    Ok((stamp, x, y))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// CDR little-endian bytes of an Image, built by hand field by field (the alignment as
    /// XCDR1 has it).
    fn image_cdr(encoding: &str, width: u32, height: u32, step: u32, data: &[u8]) -> Vec<u8> {
        fn put(b: &mut Vec<u8>, bytes: &[u8], align: usize) {
            while !(b.len() - 4).is_multiple_of(align) {
                b.push(0);
            }
            b.extend_from_slice(bytes);
        }
        let mut b = vec![0, 1, 0, 0];
        put(&mut b, &12i32.to_le_bytes(), 4);
        put(&mut b, &34u32.to_le_bytes(), 4);
        put(&mut b, &6u32.to_le_bytes(), 4);
        put(&mut b, b"camera\0", 1);
        put(&mut b, &height.to_le_bytes(), 4);
        put(&mut b, &width.to_le_bytes(), 4);
        put(&mut b, &(encoding.len() as u32 + 1).to_le_bytes(), 4);
        put(&mut b, encoding.as_bytes(), 1);
        put(&mut b, &[0], 1);
        put(&mut b, &[0], 1);
        put(&mut b, &step.to_le_bytes(), 4);
        put(&mut b, &(data.len() as u32).to_le_bytes(), 4);
        put(&mut b, data, 1);
        b
    }

    #[test]
    fn images_decode_from_cdr_in_each_encoding_and_padded_rows_are_cut() {
        // 2×1 pixels, rows padded to 8 bytes.
        let bgr = [3, 2, 1, 6, 5, 4, 0, 0];
        let img = decode_image(IMAGE, &image_cdr("bgr8", 2, 1, 8, &bgr)).unwrap();
        assert_eq!(img.stamp_ns, 12_000_000_034);
        assert_eq!(img.rgb.as_raw(), &[1, 2, 3, 4, 5, 6]);
        let mono = decode_image(IMAGE, &image_cdr("mono8", 2, 1, 2, &[7, 9])).unwrap();
        assert_eq!(mono.rgb.as_raw(), &[7, 7, 7, 9, 9, 9]);
        let e = decode_image(IMAGE, &image_cdr("16UC1", 2, 1, 4, &[0; 4]))
            .err()
            .unwrap();
        assert!(e.contains("\"16UC1\" is not read"), "{e}");
        let e = decode_image(IMAGE, &image_cdr("rgb8", 2, 2, 6, &[0; 6]))
            .err()
            .unwrap();
        assert!(e.contains("2×2 rgb8 image with step 6 in 6 bytes"), "{e}");
        let cut = image_cdr("rgb8", 2, 1, 6, &[0; 6]);
        let e = decode_image(IMAGE, &cut[..cut.len() - 3]).err().unwrap();
        assert!(e.contains("truncated"), "{e}");
        let e = decode_image(IMAGE, b"\x07\x07\x00\x00").err().unwrap();
        assert!(e.contains("not CDR"), "{e}");
    }

    #[test]
    fn each_definition_names_its_dependencies_after_the_separator() {
        for t in TYPES {
            assert!(
                t.hash.starts_with("RIHS01_") && t.hash.len() == 7 + 64,
                "{t:?}"
            );
            assert!(
                t.definition.contains("\nMSG: std_msgs/Header\n"),
                "{}",
                t.name
            );
        }
        assert!(msg_type(IMAGE).is_some() && msg_type(ODOMETRY).is_none());
    }
}
