//! GPS positions to metres: a local projection on the WGS84 ellipsoid.
//!
//! Over the few hundred metres between two frames (or across one place class), the Earth is
//! flat enough to treat a degree of latitude and a degree of longitude as fixed lengths at
//! the mean latitude: one degree of latitude is `M·π/180` metres (M, the meridional radius
//! of curvature) and one degree of longitude is `N·cos φ·π/180` (N, the prime-vertical
//! radius). At Oxford (51.75°N) that is about 111.26 km and 69.06 km; a public
//! implementation of the paper swaps the two, which makes east–west moves 1.6× too long.
//!
//! ```
//! use gcnloc_truth::geo::{distance_m, LatLon};
//! // 0.001° of longitude at 51.75°N is about 69 m, not 111 m.
//! let d = distance_m(LatLon::new(51.75, -1.26), LatLon::new(51.75, -1.259));
//! assert!((d - 69.06).abs() < 0.01, "{d}");
//! ```

/// A WGS84 position in degrees.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LatLon {
    pub latitude: f64,
    pub longitude: f64,
}

impl LatLon {
    pub fn new(latitude: f64, longitude: f64) -> Self {
        Self {
            latitude,
            longitude,
        }
    }

    /// A position that is known: both coordinates finite and in range.
    pub fn is_valid(&self) -> bool {
        self.latitude.is_finite()
            && self.longitude.is_finite()
            && self.latitude.abs() <= 90.0
            && self.longitude.abs() <= 180.0
    }
}

/// WGS84 semi-major axis, metres.
const A_M: f64 = 6_378_137.0;
/// WGS84 flattening.
const F: f64 = 1.0 / 298.257_223_563;

/// Metres per degree of latitude and of longitude at `latitude_deg`: (north, east).
pub fn metres_per_degree(latitude_deg: f64) -> (f64, f64) {
    let e2 = F * (2.0 - F);
    let phi = latitude_deg.to_radians();
    let w = 1.0 - e2 * phi.sin().powi(2);
    let meridional = A_M * (1.0 - e2) / w.powf(1.5);
    let prime_vertical = A_M / w.sqrt();
    let per_rad_to_per_deg = std::f64::consts::PI / 180.0;
    (
        meridional * per_rad_to_per_deg,
        prime_vertical * phi.cos() * per_rad_to_per_deg,
    )
}

/// Offset of `to` from `from` in metres, (east, north), projected at their mean latitude.
pub fn offset_m(from: LatLon, to: LatLon) -> (f64, f64) {
    let (north_per_deg, east_per_deg) = metres_per_degree(0.5 * (from.latitude + to.latitude));
    (
        (to.longitude - from.longitude) * east_per_deg,
        (to.latitude - from.latitude) * north_per_deg,
    )
}

/// Distance in metres between two nearby positions (accurate to well under 0.1 % up to a
/// few kilometres).
pub fn distance_m(from: LatLon, to: LatLon) -> f64 {
    let (east, north) = offset_m(from, to);
    east.hypot(north)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Reference distances: Karney's geodesic on WGS84 (geographiclib 2.0,
    /// `Geodesic.WGS84.Inverse`), computed outside this code.
    #[test]
    fn distances_at_oxford_match_the_geodesic() {
        let cases = [
            ((51.75, -1.26), (51.751, -1.26), 111.262_607_804_557_08),
            ((51.75, -1.26), (51.75, -1.259), 69.059_930_220_979_78),
            ((51.75, -1.26), (51.7523, -1.2551), 424.253_842_118_228_3),
            ((51.752, -1.2577), (51.754, -1.249), 640.668_425_567_009_1),
        ];
        for ((a_lat, a_lon), (b_lat, b_lon), geodesic) in cases {
            let d = distance_m(LatLon::new(a_lat, a_lon), LatLon::new(b_lat, b_lon));
            assert!(
                (d - geodesic).abs() < 1e-4 * geodesic,
                "{a_lat},{a_lon} → {b_lat},{b_lon}: {d} m, geodesic {geodesic} m"
            );
        }
    }

    #[test]
    fn east_is_shorter_than_north_at_51_75() {
        let (north, east) = metres_per_degree(51.75);
        // The swap of the two factors would fail here.
        assert!(east < north);
        assert!((east / north - 0.6207).abs() < 0.001, "{}", east / north);
        let (e, n) = offset_m(LatLon::new(51.75, -1.26), LatLon::new(51.7501, -1.2601));
        assert!(e < 0.0 && n > 0.0);
    }

    #[test]
    fn invalid_positions_are_recognised() {
        assert!(LatLon::new(51.7, -1.2).is_valid());
        assert!(!LatLon::new(f64::NAN, -1.2).is_valid());
        assert!(!LatLon::new(91.0, 0.0).is_valid());
    }
}
