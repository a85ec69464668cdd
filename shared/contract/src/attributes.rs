//! How the attribute images are made (docs/method.md §3): the settings of the Canny,
//! segmentation and depth filters. The filter services take them as options, build-map
//! records them in the map bundle ([`AttributeSettings`]), and a query's attribute images
//! must be made with its map's settings or its descriptors do not match the map's.

use serde::{Deserialize, Serialize};
use std::fmt;

/// Canny settings (see OpenCV's `cv::Canny`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CannyParams {
    /// Lower hysteresis threshold.
    pub low: f64,
    /// Upper hysteresis threshold.
    pub high: f64,
    /// Sobel aperture: 3, 5 or 7.
    pub aperture: i32,
    /// Use the L2 gradient norm instead of L1.
    pub l2_gradient: bool,
}

impl Default for CannyParams {
    /// The authors' settings: 100/200, aperture 3, L1.
    fn default() -> Self {
        Self {
            low: 100.0,
            high: 200.0,
            aperture: 3,
            l2_gradient: false,
        }
    }
}

/// The depth percentiles that become 0 and 255 in a depth image.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Percentiles {
    pub low: f32,
    pub high: f32,
}

impl Default for Percentiles {
    /// 2 % and 98 %: wide enough for the scene, past the outliers.
    fn default() -> Self {
        Self {
            low: 2.0,
            high: 98.0,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("percentiles must satisfy 0 <= low < high <= 100, not {0} and {1}")]
pub struct BadPercentiles(pub f32, pub f32);

impl Percentiles {
    pub fn check(self) -> Result<Self, BadPercentiles> {
        if (0.0..100.0).contains(&self.low) && self.low < self.high && self.high <= 100.0 {
            Ok(self)
        } else {
            Err(BadPercentiles(self.low, self.high))
        }
    }
}

/// The size the attribute images (Canny, segmentation, depth) are made at. An attribute of a
/// 1080×800 camera frame is another image than the same attribute of a map's 64×32 frame (the
/// edges and regions of detail the small frame does not have), and its descriptors do not
/// match the map's: measured with `gcnloc bench live`, the nearest map image's top-1 for
/// Canny 0.231 at the map's size and 0.040 at 1080×800, for segmentation 0.111 and 0.075. So a
/// map records the size its attribute images were made at, and every frame, map or query, of
/// any size, is resized to it first (area-averaged when it shrinks, bilinear when it grows;
/// the segmentation and depth models then resize that to their own input as before).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum AttributeSize {
    /// Each frame at its own size (maps of frames of mixed sizes, and the attribute services
    /// unless the launcher or `--attribute-size` tells them the map's).
    #[default]
    Frame,
    /// The size of the map's first frame (`gcnloc build-map --attribute-size map`, the default):
    /// resolved to [`AttributeSize::At`] when the map is built.
    Map,
    /// Width × height.
    At(u32, u32),
}

/// A frame size `WxH`, width and height 8 to 8192 (a camera's, a map's).
pub fn parse_wxh(s: &str) -> Result<(u32, u32), String> {
    let bad = || format!("{s:?}: a size WxH (e.g. 64x32)");
    let (w, h) = s.split_once('x').ok_or_else(bad)?;
    let (w, h): (u32, u32) = (w.parse().map_err(|_| bad())?, h.parse().map_err(|_| bad())?);
    if !(8..=8192).contains(&w) || !(8..=8192).contains(&h) {
        return Err(format!("{s:?}: width and height must be 8 to 8192"));
    }
    Ok((w, h))
}

impl AttributeSize {
    /// `frame`, `map` or `WxH`.
    pub fn parse(s: &str) -> Result<Self, String> {
        match s {
            "frame" => return Ok(Self::Frame),
            "map" => return Ok(Self::Map),
            _ => {}
        }
        let (w, h) = parse_wxh(s).map_err(|e| format!("{e}, `map` or `frame`"))?;
        Ok(Self::At(w, h))
    }

    /// An attribute service's `--attribute-size`: a size WxH only.
    pub fn parse_size(s: &str) -> Result<Self, String> {
        match Self::parse(s)? {
            Self::At(w, h) => Ok(Self::At(w, h)),
            _ => Err(format!("{s:?}: a size WxH (e.g. 64x32)")),
        }
    }

    /// The size a `width × height` frame's attribute images are made at.
    pub fn of(self, width: u32, height: u32) -> (u32, u32) {
        match self {
            Self::At(w, h) => (w, h),
            Self::Frame | Self::Map => (width, height),
        }
    }
}

impl fmt::Display for AttributeSize {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Frame => write!(f, "each frame's own size"),
            Self::Map => write!(f, "the map's size"),
            Self::At(w, h) => write!(f, "{w}x{h}"),
        }
    }
}

/// The segmentation's working size every tool uses unless told otherwise (chosen by
/// measurement, see docs/performance.md).
pub const DEFAULT_SEGMENT_SIZE: &str = "512x256";

/// Everything besides the frame that changes an attribute image: what a map bundle records
/// of how its attribute images were made.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AttributeSettings {
    pub canny: CannyParams,
    /// The size the attribute images are made at.
    pub attribute_size: AttributeSize,
    /// The segmentation's working size, `WxH` (`gcnloc-segment --size`).
    pub segment_size: String,
    pub depth: Percentiles,
}

impl Default for AttributeSettings {
    fn default() -> Self {
        Self {
            canny: CannyParams::default(),
            attribute_size: AttributeSize::Frame,
            segment_size: DEFAULT_SEGMENT_SIZE.to_string(),
            depth: Percentiles::default(),
        }
    }
}

/// A query whose attribute images would be made otherwise than its map's.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{what}: the map's {attribute} images were made with {map}, this one's with {query} (make them the same, or rebuild the map with these settings)")]
pub struct SettingsMismatch {
    /// Who makes the query's images (a service, an option).
    pub what: String,
    pub attribute: &'static str,
    pub map: String,
    pub query: String,
}

impl AttributeSettings {
    /// The settings of one attribute, as people read them (empty for RGB).
    pub fn describe(&self, attribute: crate::messages::Attribute) -> String {
        use crate::messages::Attribute;
        match attribute {
            Attribute::Rgb => String::new(),
            Attribute::Canny => format!("{} at {}", self.canny, self.attribute_size),
            Attribute::Segment => format!(
                "segment size {} at {}",
                self.segment_size, self.attribute_size
            ),
            Attribute::Depth => format!("{} at {}", self.depth, self.attribute_size),
        }
    }

    /// Refuses `query` when it makes any of `attributes` otherwise than `self` (the map's),
    /// naming both settings.
    pub fn check_query(
        &self,
        query: &AttributeSettings,
        attributes: &[crate::messages::Attribute],
        what: &str,
    ) -> Result<(), SettingsMismatch> {
        for &a in attributes {
            let (m, q) = (self.describe(a), query.describe(a));
            if m != q {
                return Err(SettingsMismatch {
                    what: what.to_string(),
                    attribute: a.name(),
                    map: m,
                    query: q,
                });
            }
        }
        Ok(())
    }
}

impl fmt::Display for CannyParams {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "Canny {}/{} aperture {} {}",
            self.low,
            self.high,
            self.aperture,
            if self.l2_gradient { "L2" } else { "L1" }
        )
    }
}

impl fmt::Display for Percentiles {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "depth percentiles {}–{}", self.low, self.high)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::messages::Attribute;

    #[test]
    fn a_query_made_otherwise_is_refused_with_both_settings() {
        let map = AttributeSettings::default();
        let mut q = map.clone();
        assert!(map.check_query(&q, &Attribute::ALL, "x").is_ok());
        q.canny.high = 150.0;
        let e = map
            .check_query(&q, &Attribute::DEFAULT, "gcnloc-canny")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("100/200") && e.contains("100/150") && e.contains("canny"),
            "{e}"
        );
        // Only the attributes asked about count.
        assert!(map
            .check_query(&q, &[Attribute::Rgb, Attribute::Segment], "x")
            .is_ok());
        // The size Canny images are made at is a setting like the thresholds.
        let mut q = map.clone();
        q.attribute_size = AttributeSize::At(64, 32);
        let e = map
            .check_query(&q, &Attribute::DEFAULT, "gcnloc-canny")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("at 64x32") && e.contains("each frame's own size"),
            "{e}"
        );
        assert_eq!(AttributeSize::parse("64x32"), Ok(AttributeSize::At(64, 32)));
        assert_eq!(AttributeSize::parse("map"), Ok(AttributeSize::Map));
        assert!(AttributeSize::parse("64x3")
            .unwrap_err()
            .contains("8 to 8192"));
        assert!(AttributeSize::parse("64").unwrap_err().contains("WxH"));
        assert!(Percentiles {
            low: 50.0,
            high: 10.0
        }
        .check()
        .is_err());
    }
}
