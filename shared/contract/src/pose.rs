//! Where a place is, and the `pose` a robot acts on: a localization's place class turned into
//! metres, a heading and an uncertainty (docs/protocol.md, `pose`).
//!
//! `gcnloc build-map` keeps each place class's [`PlacePose`], made from the positions of its
//! map frames ([`MapPlaces::from_frames`]):
//! - the **origin** of the map's local frame: the first map frame with a position; x is
//!   metres east of it, y metres north ([`gcnloc_truth::geo::offset_m`]);
//! - a place's **centre**: the mean of its frames' positions (latitude/longitude, and x, y);
//! - its **heading**: the direction of the route through it, from its first frame to its last
//!   (radians counter-clockwise from east, as ROS's REP 103 yaw; with one frame, from the
//!   frame before it to the frame after it);
//! - its **extent**: the half-lengths along and across that heading that hold its frames;
//! - its **distance along the route**: the mean of its frames' odometry.
//!
//! A map without positions (Nordland) has only the distance along the route: its poses say so
//! (`positioned` false) and carry that distance as x.
//!
//! A pose's covariance is the place's extent as a uniform spread (variance = half-length² / 3,
//! at least [`MIN_HALF_EXTENT_M`] each way), rotated to the heading, and divided by the
//! answer's probability (floored at [`MIN_PROBABILITY`]) so that an unsure answer is a wide
//! one; the heading's variance is [`HEADING_SIGMA_RAD`]² divided the same way.
//!
//! ```
//! use gcnloc_truth::geo::LatLon;
//! use gcnloc_contract::pose::{MapFramePosition, MapPlaces};
//! // Two places of two frames each, on a road north from (60°N, 10°E), 10 m apart.
//! let north = |m: f64| Some(LatLon::new(60.0 + m / 111_412.0, 10.0));
//! let frames: Vec<MapFramePosition> = (0..4)
//!     .map(|i| MapFramePosition { class: i / 2, position: north(10.0 * i as f64), odometry_m: 10.0 * i as f64 })
//!     .collect();
//! let map = MapPlaces::from_frames(&frames, 2);
//! let p = &map.places[1];
//! assert!((p.y_m - 25.0).abs() < 0.01 && p.x_m.abs() < 1e-6, "{p:?}");
//! assert!((p.heading_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-6); // north
//! assert_eq!(p.route_m, 25.0);
//! let pose = map.pose(1, 0.5);
//! // Along the heading (north, y): half-length 5 m → 25/3 m², over p = 0.5.
//! assert!((pose.covariance[4] - 2.0 * 25.0 / 3.0).abs() < 0.01, "{:?}", pose.covariance);
//! ```

use crate::graph::{GraphError, Reader};
use gcnloc_truth::geo::{offset_m, LatLon};
use serde::{Deserialize, Serialize};

/// The smallest half-extent a place is given, metres: no place is known to a point.
pub const MIN_HALF_EXTENT_M: f64 = 1.0;
/// The heading's standard deviation for a sure answer, radians (about 6°).
pub const HEADING_SIGMA_RAD: f64 = 0.1;
/// Probabilities below this widen a pose no further.
pub const MIN_PROBABILITY: f64 = 0.01;

/// Where one place class of the map is. Fields a map cannot give are NaN (and two places
/// are equal when each field is the same number or unknown in both: a bundle read back is
/// the bundle written).
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct PlacePose {
    /// The centre, WGS84 degrees.
    pub latitude: f64,
    pub longitude: f64,
    /// The centre, metres east and north of the map's origin.
    pub x_m: f64,
    pub y_m: f64,
    /// The route's direction through the place, radians counter-clockwise from east.
    pub heading_rad: f64,
    /// Half-lengths along and across the heading that hold the place's frames, metres
    /// (for a map without positions, `along` is half the place's stretch of the route).
    pub along_half_m: f64,
    pub across_half_m: f64,
    /// The centre's distance along the route, metres (the mean odometry of its frames).
    pub route_m: f64,
}

impl PartialEq for PlacePose {
    fn eq(&self, o: &Self) -> bool {
        let same = |a: f64, b: f64| a == b || (a.is_nan() && b.is_nan());
        same(self.latitude, o.latitude)
            && same(self.longitude, o.longitude)
            && same(self.x_m, o.x_m)
            && same(self.y_m, o.y_m)
            && same(self.heading_rad, o.heading_rad)
            && same(self.along_half_m, o.along_half_m)
            && same(self.across_half_m, o.across_half_m)
            && same(self.route_m, o.route_m)
    }
}

/// The places of a map bundle, by class id, and the origin of their local frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct MapPlaces {
    /// The first map frame's position: x, y are metres east and north of it. `None` when the
    /// map has no positions (then x is the distance along the route).
    pub origin: Option<(f64, f64)>,
    pub places: Vec<PlacePose>,
}

/// What [`MapPlaces::from_frames`] reads of one map frame, in route order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapFramePosition {
    pub class: u32,
    pub position: Option<LatLon>,
    pub odometry_m: f64,
}

impl MapPlaces {
    /// The places of `classes` classes from the map's frames (in route order). The map is
    /// positioned when every frame has a position.
    pub fn from_frames(frames: &[MapFramePosition], classes: usize) -> Self {
        let positioned = !frames.is_empty() && frames.iter().all(|f| f.position.is_some());
        let origin = positioned.then(|| frames[0].position).flatten();
        let xy: Vec<(f64, f64)> = frames
            .iter()
            .map(|f| match (origin, f.position) {
                (Some(o), Some(p)) => offset_m(o, p),
                _ => (f64::NAN, f64::NAN),
            })
            .collect();
        let places = (0..classes as u32)
            .map(|c| {
                let members: Vec<usize> = (0..frames.len())
                    .filter(|&i| frames[i].class == c)
                    .collect();
                place(frames, &xy, &members)
            })
            .collect();
        Self {
            origin: origin.map(|o| (o.latitude, o.longitude)),
            places,
        }
    }

    pub fn is_positioned(&self) -> bool {
        self.origin.is_some()
    }

    /// The pose of an answer: place `class` with `probability`.
    pub fn pose(&self, class: u32, probability: f32) -> PoseEstimate {
        let nan = PlacePose {
            latitude: f64::NAN,
            longitude: f64::NAN,
            x_m: f64::NAN,
            y_m: f64::NAN,
            heading_rad: f64::NAN,
            along_half_m: f64::NAN,
            across_half_m: f64::NAN,
            route_m: f64::NAN,
        };
        let p = self.places.get(class as usize).copied().unwrap_or(nan);
        let widen = 1.0 / (probability as f64).clamp(MIN_PROBABILITY, 1.0);
        let spread = |half: f64| half.max(MIN_HALF_EXTENT_M).powi(2) / 3.0 * widen;
        let (along, across) = (spread(p.along_half_m), spread(p.across_half_m));
        let heading_var = HEADING_SIGMA_RAD.powi(2) * widen;
        if self.is_positioned() {
            // R diag(along, across) Rᵀ, R the rotation by the heading.
            let (s, c) = p.heading_rad.sin_cos();
            let xx = c * c * along + s * s * across;
            let yy = s * s * along + c * c * across;
            let xy = c * s * (along - across);
            PoseEstimate {
                positioned: true,
                x_m: p.x_m,
                y_m: p.y_m,
                heading_rad: p.heading_rad,
                covariance: [xx, xy, 0.0, xy, yy, 0.0, 0.0, 0.0, heading_var],
                latitude: p.latitude,
                longitude: p.longitude,
                route_m: p.route_m,
            }
        } else {
            // Only the distance along the route is known: x is that, y and the heading are
            // not known (NaN variance would poison a filter: a huge one says "ignore").
            PoseEstimate {
                positioned: false,
                x_m: p.route_m,
                y_m: 0.0,
                heading_rad: 0.0,
                covariance: [
                    along,
                    0.0,
                    0.0,
                    0.0,
                    UNKNOWN_VARIANCE,
                    0.0,
                    0.0,
                    0.0,
                    UNKNOWN_VARIANCE,
                ],
                latitude: f64::NAN,
                longitude: f64::NAN,
                route_m: p.route_m,
            }
        }
    }
}

/// The variance given to what a map without positions cannot say (y, heading): large enough
/// that any filter ignores it, finite so that none breaks on it.
pub const UNKNOWN_VARIANCE: f64 = 1e12;

/// A place's geometry from its member frames (indices into `frames`, in route order).
fn place(frames: &[MapFramePosition], xy: &[(f64, f64)], members: &[usize]) -> PlacePose {
    let mean = |v: &mut dyn Iterator<Item = f64>| {
        let (sum, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
        if n == 0 {
            f64::NAN
        } else {
            sum / n as f64
        }
    };
    let route_m = mean(&mut members.iter().map(|&i| frames[i].odometry_m));
    let odometry_half = members
        .iter()
        .map(|&i| (frames[i].odometry_m - route_m).abs())
        .fold(f64::NAN, f64::max);
    let positions: Vec<LatLon> = members.iter().filter_map(|&i| frames[i].position).collect();
    if positions.len() != members.len() || members.is_empty() {
        return PlacePose {
            latitude: f64::NAN,
            longitude: f64::NAN,
            x_m: f64::NAN,
            y_m: f64::NAN,
            heading_rad: f64::NAN,
            along_half_m: odometry_half,
            across_half_m: f64::NAN,
            route_m,
        };
    }
    let latitude = mean(&mut positions.iter().map(|p| p.latitude));
    let longitude = mean(&mut positions.iter().map(|p| p.longitude));
    let x_m = mean(&mut members.iter().map(|&i| xy[i].0));
    let y_m = mean(&mut members.iter().map(|&i| xy[i].1));
    let (first, last) = (members[0], members[members.len() - 1]);
    // One frame (or a place where the car stood still): the route through it from the
    // frames around it.
    let (a, b) = if xy[first] != xy[last] {
        (first, last)
    } else {
        (first.saturating_sub(1), (last + 1).min(frames.len() - 1))
    };
    let heading_rad = (xy[b].1 - xy[a].1).atan2(xy[b].0 - xy[a].0);
    let (s, c) = heading_rad.sin_cos();
    let (mut along, mut across) = (0f64, 0f64);
    for &i in members {
        let (dx, dy) = (xy[i].0 - x_m, xy[i].1 - y_m);
        along = along.max((c * dx + s * dy).abs());
        across = across.max((c * dy - s * dx).abs());
    }
    PlacePose {
        latitude,
        longitude,
        x_m,
        y_m,
        heading_rad,
        along_half_m: along,
        across_half_m: across,
        route_m,
    }
}

/// A localization's answer as a position ([`MapPlaces::pose`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseEstimate {
    /// Whether x, y, the heading and latitude/longitude are a position (the map has
    /// positions); otherwise x is the distance along the route.
    pub positioned: bool,
    pub x_m: f64,
    pub y_m: f64,
    pub heading_rad: f64,
    /// 3×3, row-major, over (x, y, heading): m², m·rad, rad².
    pub covariance: [f64; 9],
    pub latitude: f64,
    pub longitude: f64,
    pub route_m: f64,
}

/// The `pose` topic's payload (docs/protocol.md): one per localization, with its frame id.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub last_frame_id: u64,
    pub class: u32,
    pub probability: f32,
    /// The student said "I don't know" (the localization's `unknown`).
    pub unknown: bool,
    pub estimate: PoseEstimate,
    /// The capture stamp of the graph's last frame, ns.
    pub stamp_ns: u64,
}

impl Pose {
    /// Payload bytes: id, class, probability, flags, 4 padding, then 8-byte values:
    /// x, y, heading, 9 covariance entries, latitude, longitude, route distance, stamp.
    pub const BYTES: usize = 8 + 4 + 4 + 4 + 4 + 8 * (3 + 9 + 3) + 8;
    /// Flag bit: the student abstains.
    pub const UNKNOWN: u32 = 1;
    /// Flag bit: x, y, heading and latitude/longitude are a position.
    pub const POSITIONED: u32 = 2;

    /// Writes the payload (little endian) into `out`, which it clears first.
    pub fn write(&self, out: &mut Vec<u8>) {
        out.clear();
        let e = &self.estimate;
        out.extend_from_slice(&self.last_frame_id.to_le_bytes());
        out.extend_from_slice(&self.class.to_le_bytes());
        out.extend_from_slice(&self.probability.to_le_bytes());
        let flags = if self.unknown { Self::UNKNOWN } else { 0 }
            | if e.positioned { Self::POSITIONED } else { 0 };
        out.extend_from_slice(&flags.to_le_bytes());
        out.extend_from_slice(&0u32.to_le_bytes());
        for v in [e.x_m, e.y_m, e.heading_rad]
            .iter()
            .chain(&e.covariance)
            .chain(&[e.latitude, e.longitude, e.route_m])
        {
            out.extend_from_slice(&v.to_le_bytes());
        }
        out.extend_from_slice(&self.stamp_ns.to_le_bytes());
    }

    pub fn read(bytes: &[u8]) -> Result<Self, GraphError> {
        if bytes.len() != Self::BYTES {
            return Err(GraphError::Payload {
                what: "pose",
                actual: bytes.len(),
                expected: Self::BYTES,
            });
        }
        let mut r = Reader(bytes);
        let (last_frame_id, class, probability) = (r.u64(), r.u32(), r.f32());
        let flags = r.u32();
        let _pad = r.u32();
        let (x_m, y_m, heading_rad) = (r.f64(), r.f64(), r.f64());
        let mut covariance = [0.0; 9];
        for c in &mut covariance {
            *c = r.f64();
        }
        let (latitude, longitude, route_m) = (r.f64(), r.f64(), r.f64());
        Ok(Self {
            last_frame_id,
            class,
            probability,
            unknown: flags & Self::UNKNOWN != 0,
            estimate: PoseEstimate {
                positioned: flags & Self::POSITIONED != 0,
                x_m,
                y_m,
                heading_rad,
                covariance,
                latitude,
                longitude,
                route_m,
            },
            stamp_ns: r.u64(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn east_road(n: usize, per_class: usize) -> Vec<MapFramePosition> {
        // 10 m steps east along 51.75°N (69.06 m per 0.001° of longitude).
        (0..n)
            .map(|i| MapFramePosition {
                class: (i / per_class) as u32,
                position: Some(LatLon::new(51.75, -1.26 + i as f64 * 10.0 / 69_059.93)),
                odometry_m: 10.0 * i as f64,
            })
            .collect()
    }

    #[test]
    fn a_place_east_of_the_origin_heads_east_and_is_as_long_as_its_frames() {
        let map = MapPlaces::from_frames(&east_road(9, 3), 3);
        assert_eq!(map.origin, Some((51.75, -1.26)));
        let p = map.places[2];
        // Frames 6, 7, 8 at 60, 70, 80 m east: centre 70 m, half-length 10 m.
        assert!((p.x_m - 70.0).abs() < 0.01 && p.y_m.abs() < 0.01, "{p:?}");
        assert!(p.heading_rad.abs() < 1e-9, "{}", p.heading_rad);
        assert!((p.along_half_m - 10.0).abs() < 0.01 && p.across_half_m < 1e-6);
        let pose = map.pose(2, 1.0);
        // East-west spread (10² / 3) in xx, the 1 m floor across (1 / 3) in yy.
        assert!((pose.covariance[0] - 100.0 / 3.0).abs() < 0.01);
        assert!((pose.covariance[4] - 1.0 / 3.0).abs() < 1e-9);
        let unsure = map.pose(2, 0.25);
        assert!((unsure.covariance[0] - 4.0 * pose.covariance[0]).abs() < 1e-6);
        assert!((unsure.covariance[8] - 4.0 * HEADING_SIGMA_RAD.powi(2)).abs() < 1e-12);
    }

    #[test]
    fn a_one_frame_place_takes_the_heading_of_the_frames_around_it() {
        let map = MapPlaces::from_frames(&east_road(3, 1), 3);
        assert!(map.places[1].heading_rad.abs() < 1e-9);
        assert!(map.places[2].heading_rad.abs() < 1e-9); // the last: from the one before
    }

    #[test]
    fn a_map_without_positions_gives_the_distance_along_the_route() {
        let frames: Vec<MapFramePosition> = (0..4)
            .map(|i| MapFramePosition {
                class: i / 2,
                position: None,
                odometry_m: 20.0 * i as f64,
            })
            .collect();
        let map = MapPlaces::from_frames(&frames, 2);
        assert!(!map.is_positioned());
        let pose = map.pose(1, 1.0);
        assert!(!pose.positioned);
        assert_eq!((pose.x_m, pose.route_m), (50.0, 50.0));
        assert!(pose.latitude.is_nan() && pose.covariance[4] == UNKNOWN_VARIANCE);
        assert!((pose.covariance[0] - 100.0 / 3.0).abs() < 1e-9);
    }

    #[test]
    fn poses_round_trip_through_their_bytes() {
        let map = MapPlaces::from_frames(&east_road(6, 3), 2);
        let pose = Pose {
            last_frame_id: 41,
            class: 1,
            probability: 0.8,
            unknown: true,
            estimate: map.pose(1, 0.8),
            stamp_ns: 1_700_000_000_123_456_789,
        };
        let mut buf = Vec::new();
        pose.write(&mut buf);
        assert_eq!(buf.len(), Pose::BYTES);
        assert_eq!(Pose::read(&buf).ok(), Some(pose));
        let short = Pose::read(&buf[1..]).unwrap_err().to_string();
        assert_eq!(short, "a pose payload of 151 bytes, expected 152");
    }
}
