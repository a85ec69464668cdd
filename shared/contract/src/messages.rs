//! Message layouts. Each topic carries a `#[repr(C)]` user header and a dynamically sized
//! byte slice (pixels, vectors) loaned from the publisher and written in place.
//!
//! Enumerations travel as plain `u32` fields: a value read from shared memory is data from
//! outside, so it is checked ([`FrameHeader::pixel_format`], [`FrameHeader::attribute`])
//! instead of being trusted as a Rust enum.

use iceoryx2::prelude::ZeroCopySend;
use std::fmt;

/// Marks "no ground-truth class" in [`FrameHeader::class_id`].
pub const NO_CLASS: u32 = u32::MAX;

/// The camera frame of the paper (RobotCar's 1280 × 960 Bumblebee frames cropped to 1080 ×
/// 800, `dataset::Crop::ROBOTCAR`): what image outputs are first sized for, what the SVSL
/// boxes are given on, and the benchmarks' default frame.
pub const CAMERA_WIDTH: u32 = 1080;
pub const CAMERA_HEIGHT: u32 = 800;

/// Layout of the pixel bytes that follow a [`FrameHeader`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum PixelFormat {
    /// 3 bytes per pixel, R G B, rows top to bottom, no padding.
    Rgb8 = 1,
    /// 1 byte per pixel.
    Gray8 = 2,
    /// 1 byte per pixel: a semantic class id (Cityscapes: 0..18, 19 = unlabelled).
    ClassId8 = 3,
    /// 4 bytes per value, little-endian f32: a vector of `width` values (height 1), e.g. a
    /// teacher's rank vector.
    F32 = 4,
    /// Opaque bytes whose layout the topic defines (`graph`, `localization`): `width` bytes,
    /// height 1.
    Bytes = 5,
}

impl PixelFormat {
    pub fn name(self) -> &'static str {
        match self {
            PixelFormat::Rgb8 => "rgb8",
            PixelFormat::Gray8 => "gray8",
            PixelFormat::ClassId8 => "class-id8",
            PixelFormat::F32 => "f32",
            PixelFormat::Bytes => "bytes",
        }
    }

    pub fn bytes_per_pixel(self) -> usize {
        match self {
            PixelFormat::Rgb8 => 3,
            PixelFormat::Gray8 | PixelFormat::ClassId8 | PixelFormat::Bytes => 1,
            PixelFormat::F32 => 4,
        }
    }

    /// Payload size in bytes of a `width` × `height` image.
    pub fn frame_bytes(self, width: u32, height: u32) -> usize {
        width as usize * height as usize * self.bytes_per_pixel()
    }
}

/// Which attribute image of a frame a message carries (docs/method.md §3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
#[repr(u32)]
pub enum Attribute {
    Rgb = 0,
    Canny = 1,
    Depth = 2,
    Segment = 3,
}

impl Attribute {
    pub const ALL: [Attribute; 4] = [
        Attribute::Rgb,
        Attribute::Canny,
        Attribute::Depth,
        Attribute::Segment,
    ];

    /// The attribute called `name` (`rgb`, `canny`, `depth`, `segment`).
    pub fn parse(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|a| a.name() == name)
    }

    pub fn name(self) -> &'static str {
        match self {
            Attribute::Rgb => "rgb",
            Attribute::Canny => "canny",
            Attribute::Depth => "depth",
            Attribute::Segment => "segment",
        }
    }

    /// The paper's K = 3 attributes of a frame, RGB first: the default everywhere a list
    /// of attributes is asked for.
    pub const DEFAULT: [Attribute; 3] = [Attribute::Rgb, Attribute::Canny, Attribute::Segment];
    /// [`Attribute::DEFAULT`] as a command line writes it.
    pub const DEFAULT_LIST: &'static str = "rgb,canny,segment";

    /// Parses a comma-separated list (`rgb,canny,segment`), naming an unknown entry.
    pub fn parse_list(s: &str) -> Result<Vec<Attribute>, String> {
        let list: Vec<Attribute> = s
            .split(',')
            .map(|a| {
                Attribute::parse(a.trim())
                    .ok_or_else(|| format!("unknown attribute {a:?} (rgb, canny, segment, depth)"))
            })
            .collect::<Result<_, _>>()?;
        if list.is_empty() {
            return Err("no attributes".into());
        }
        Ok(list)
    }

    /// Names joined by commas, as [`Attribute::parse_list`] reads them.
    pub fn list_name(list: &[Attribute]) -> String {
        list.iter().map(|a| a.name()).collect::<Vec<_>>().join(",")
    }
}

/// A comma-separated list of attributes as options take it (`rgb,canny,segment`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AttributeList(pub Vec<Attribute>);

impl std::str::FromStr for AttributeList {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Attribute::parse_list(s).map(AttributeList)
    }
}

impl fmt::Display for AttributeList {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&Attribute::list_name(&self.0))
    }
}

/// A header field that holds a value outside its enumeration.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("frame {frame_id}: field `{field}` has unknown value {value}")]
pub struct BadField {
    pub frame_id: u64,
    pub field: &'static str,
    pub value: u32,
}

/// Header of every image topic (`frame/rgb`, `frame/canny`, ...). The payload is
/// `width × height × bytes_per_pixel` bytes.
/// The type name iceoryx2 compares when a port opens: the name of before the split into
/// crates (`gcnloc_shared`), kept, so that a process built against the published protocol
/// (docs/protocol.md, `gcnloc protocol --json`) opens the same topics.
#[repr(C)]
#[derive(ZeroCopySend, Default, Debug, Clone, Copy, PartialEq)]
#[type_name("gcnloc_shared::messages::FrameHeader")]
pub struct FrameHeader {
    /// Id given by the source, increasing by one per published frame; every message derived
    /// from the frame carries it, so stages can be joined and gaps counted.
    pub frame_id: u64,
    /// Capture time, ns since the Unix epoch (for a replay: when the source published it).
    pub stamp_ns: u64,
    /// Index of the frame in its dataset (file order), for finding it again on disk.
    pub dataset_index: u64,
    /// WGS84 degrees; NaN when unknown.
    pub latitude: f64,
    /// WGS84 degrees; NaN when unknown.
    pub longitude: f64,
    /// Distance travelled since the start of the traversal, metres; NaN when unknown.
    pub odometry_m: f64,
    /// Ground-truth place class, or [`NO_CLASS`].
    pub class_id: u32,
    pub width: u32,
    pub height: u32,
    /// A [`PixelFormat`] as `u32`.
    pub pixel_format: u32,
    /// An [`Attribute`] as `u32`.
    pub attribute: u32,
    /// Frame ids from this publisher step by this much: N for each of N instances of a
    /// scaled-out stage (instance i publishes ids i, i+N, …), 1 otherwise (0 reads as 1).
    /// Readers use it to count gaps per publisher. Set by `gcnloc_transport::transport::FrameOutput`.
    pub id_stride: u32,
    /// Who made the payload, where it matters: for rank vectors, the map bundle's id (which
    /// covers the teacher that built it); 0 otherwise.
    pub producer_id: u32,
    /// For F32 vectors from a teacher: what the values are — 1 raw descriptor, 2 class
    /// distances, 3 ranks, 4 reciprocal ranks (see [`VectorKind`]); 0 otherwise.
    pub feature: u32,
    /// The process id of the publisher, so a reader (the launcher) can tell the messages of
    /// a restarted process from those of the one before it. Set by
    /// `gcnloc_transport::transport::FrameOutput`.
    pub publisher_pid: u32,
    /// Bit 0 ([`FrameHeader::SPARSE_IDS`]): this publisher's ids are not consecutive (a graph
    /// is known by the frame that ends its sequence), so readers count no gaps in them.
    pub flags: u32,
}

/// What the values of an F32 rank vector are ([`FrameHeader::feature`]); also the node
/// feature of a student's graphs (`graph::NodeFeature`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[repr(u32)]
pub enum VectorKind {
    Raw = 1,
    Distance = 2,
    Rank = 3,
    ReciprocalRank = 4,
    /// The nearest map images, nearest first: each value a map image's position in the
    /// bundle (a whole number below 2²⁴, exact in f32); −1 pads a list shorter than the
    /// message (`images/<attribute>`, the default student's input).
    NearestImages = 5,
}

impl VectorKind {
    pub const ALL: [VectorKind; 5] = [
        Self::Raw,
        Self::Distance,
        Self::Rank,
        Self::ReciprocalRank,
        Self::NearestImages,
    ];

    /// The name options and files use: raw, dist, rank, rr, images.
    pub fn name(self) -> &'static str {
        match self {
            Self::Raw => "raw",
            Self::Distance => "dist",
            Self::Rank => "rank",
            Self::ReciprocalRank => "rr",
            Self::NearestImages => "images",
        }
    }

    /// A teacher's node feature by name: rr (the paper's), rank, dist or raw.
    pub fn parse_node_feature(s: &str) -> Result<Self, String> {
        Self::ALL
            .into_iter()
            .filter(|k| *k != Self::NearestImages)
            .find(|k| k.name() == s)
            .ok_or_else(|| format!("unknown node feature {s:?} (rr, rank, dist, raw)"))
    }

    pub fn from_u32(v: u32) -> Option<Self> {
        match v {
            1 => Some(Self::Raw),
            2 => Some(Self::Distance),
            3 => Some(Self::Rank),
            4 => Some(Self::ReciprocalRank),
            5 => Some(Self::NearestImages),
            _ => None,
        }
    }

    /// The class a vector of this kind predicts (its best entry), if it ranks classes.
    pub fn predicted_class(self, values: &[f32]) -> Option<u32> {
        let best = |better: fn(f32, f32) -> bool| {
            let mut idx: Option<usize> = None;
            for (i, &v) in values.iter().enumerate() {
                if v.is_finite() && idx.is_none_or(|b| better(v, values[b])) {
                    idx = Some(i);
                }
            }
            idx.map(|i| i as u32)
        };
        match self {
            // Map images, not classes: the class needs the map.
            Self::Raw | Self::NearestImages => None,
            Self::Distance | Self::Rank => best(|a, b| a < b),
            Self::ReciprocalRank => best(|a, b| a > b),
        }
    }
}

impl FrameHeader {
    /// [`FrameHeader::flags`] bit: ids with gaps by design.
    pub const SPARSE_IDS: u32 = 1;

    pub fn pixel_format(&self) -> Result<PixelFormat, BadField> {
        match self.pixel_format {
            1 => Ok(PixelFormat::Rgb8),
            2 => Ok(PixelFormat::Gray8),
            3 => Ok(PixelFormat::ClassId8),
            4 => Ok(PixelFormat::F32),
            5 => Ok(PixelFormat::Bytes),
            value => Err(self.bad("pixel_format", value)),
        }
    }

    pub fn attribute(&self) -> Result<Attribute, BadField> {
        match self.attribute {
            0 => Ok(Attribute::Rgb),
            1 => Ok(Attribute::Canny),
            2 => Ok(Attribute::Depth),
            3 => Ok(Attribute::Segment),
            value => Err(self.bad("attribute", value)),
        }
    }

    /// The ground-truth class, if the source knows it.
    pub fn class(&self) -> Option<u32> {
        (self.class_id != NO_CLASS).then_some(self.class_id)
    }

    /// Payload size the header announces, in bytes.
    pub fn payload_bytes(&self) -> Result<usize, BadField> {
        Ok(self.pixel_format()?.frame_bytes(self.width, self.height))
    }

    /// The header of an image derived from this frame (same id, stamp, position and class).
    pub fn derived(&self, attribute: Attribute, format: PixelFormat) -> Self {
        Self {
            attribute: attribute as u32,
            pixel_format: format as u32,
            ..*self
        }
    }

    /// The header of a `width × height` RGB8 camera frame, id 0, nothing else known (the
    /// benches' synthetic frames).
    pub fn rgb_frame(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            pixel_format: PixelFormat::Rgb8 as u32,
            attribute: Attribute::Rgb as u32,
            ..Self::default()
        }
    }

    /// This header over a payload of `len` bytes (a graph, a localization).
    pub fn with_bytes(self, len: usize) -> Self {
        Self {
            width: len as u32,
            height: 1,
            pixel_format: PixelFormat::Bytes as u32,
            ..self
        }
    }

    /// The header of a message of `len` bytes that is not a camera frame (a graph): its id
    /// and capture stamp, no position, no class.
    pub fn bytes(frame_id: u64, stamp_ns: u64, len: usize) -> Self {
        Self {
            frame_id,
            stamp_ns,
            latitude: f64::NAN,
            longitude: f64::NAN,
            odometry_m: f64::NAN,
            class_id: NO_CLASS,
            id_stride: 1,
            ..Self::default()
        }
        .with_bytes(len)
    }

    /// Bytes of [`FrameHeader::to_wire`]: the `#[repr(C)]` layout of docs/protocol.md.
    pub const WIRE_BYTES: usize = std::mem::size_of::<Self>();

    /// The header as bytes for a link between hosts (`gcnloc-bridge`): the shared-memory
    /// layout, fields at their offsets, little-endian whatever the host.
    pub fn to_wire(&self) -> [u8; Self::WIRE_BYTES] {
        let mut b = [0u8; Self::WIRE_BYTES];
        let mut at = 0;
        let mut put = |bytes: &[u8]| {
            b[at..at + bytes.len()].copy_from_slice(bytes);
            at += bytes.len();
        };
        put(&self.frame_id.to_le_bytes());
        put(&self.stamp_ns.to_le_bytes());
        put(&self.dataset_index.to_le_bytes());
        put(&self.latitude.to_le_bytes());
        put(&self.longitude.to_le_bytes());
        put(&self.odometry_m.to_le_bytes());
        for v in [
            self.class_id,
            self.width,
            self.height,
            self.pixel_format,
            self.attribute,
            self.id_stride,
            self.producer_id,
            self.feature,
            self.publisher_pid,
            self.flags,
        ] {
            put(&v.to_le_bytes());
        }
        b
    }

    /// A header read back from [`FrameHeader::to_wire`] bytes (the first
    /// [`FrameHeader::WIRE_BYTES`] of `bytes`), or `None` when there are fewer.
    pub fn from_wire(bytes: &[u8]) -> Option<Self> {
        let b = bytes.get(..Self::WIRE_BYTES)?;
        let u64_at = |i: usize| u64::from_le_bytes(b[i..i + 8].try_into().expect("8 bytes"));
        let f64_at = |i: usize| f64::from_bits(u64_at(i));
        let u32_at = |i: usize| u32::from_le_bytes(b[i..i + 4].try_into().expect("4 bytes"));
        Some(Self {
            frame_id: u64_at(0),
            stamp_ns: u64_at(8),
            dataset_index: u64_at(16),
            latitude: f64_at(24),
            longitude: f64_at(32),
            odometry_m: f64_at(40),
            class_id: u32_at(48),
            width: u32_at(52),
            height: u32_at(56),
            pixel_format: u32_at(60),
            attribute: u32_at(64),
            id_stride: u32_at(68),
            producer_id: u32_at(72),
            feature: u32_at(76),
            publisher_pid: u32_at(80),
            flags: u32_at(84),
        })
    }

    fn bad(&self, field: &'static str, value: u32) -> BadField {
        BadField {
            frame_id: self.frame_id,
            field,
            value,
        }
    }
}

/// Life-cycle state carried in [`StatsMessage::state`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum ServiceState {
    /// Ports created, waiting for or processing input.
    Ready = 1,
    /// A finite input (a replay) is complete; the service is about to exit.
    Finished = 2,
    /// Stopping on request (SIGINT/SIGTERM).
    Stopping = 3,
    /// Up, but held back by a peer that is not there yet or not taking (a bridge out whose
    /// far host has not joined): the services that write to it wait, they are not stalled.
    Waiting = 4,
}

impl ServiceState {
    pub fn name(self) -> &'static str {
        match self {
            ServiceState::Ready => "ready",
            ServiceState::Finished => "finished",
            ServiceState::Stopping => "stopping",
            ServiceState::Waiting => "waiting",
        }
    }

    pub fn from_u32(v: u32) -> Option<Self> {
        match v {
            1 => Some(Self::Ready),
            2 => Some(Self::Finished),
            3 => Some(Self::Stopping),
            4 => Some(Self::Waiting),
            _ => None,
        }
    }
}

/// Bytes of a service name in [`StatsMessage`].
pub const SERVICE_NAME_BYTES: usize = 32;

/// Published by every service on the `stats` topic once a second, and at once when it becomes
/// ready, finishes or stops. Counters are totals since the process started.
///
/// Its iceoryx2 type name is kept from before the split into crates, as [`FrameHeader`]'s.
#[repr(C)]
#[derive(ZeroCopySend, Default, Debug, Clone, Copy)]
#[type_name("gcnloc_shared::messages::StatsMessage")]
pub struct StatsMessage {
    /// Service name, UTF-8, zero padded.
    pub service: [u8; SERVICE_NAME_BYTES],
    /// Instance number of a scaled-out service (0 for a single instance).
    pub instance: u32,
    pub pid: u32,
    /// A [`ServiceState`] as `u32`.
    pub state: u32,
    /// Times a source reopened its camera or stream after losing it (0 for every other
    /// service). It sits where the u64 counters that follow need 4 bytes of alignment.
    pub reopened: u32,
    /// Frames published by this service (its outputs).
    pub published: u64,
    /// Inputs processed.
    pub processed: u64,
    /// Inputs lost before this service could process them (gaps in frame ids).
    pub dropped: u64,
    /// Inputs read but unusable (a corrupt file, a bad header), each also logged.
    pub skipped: u64,
    /// Inputs received but not yet processed when the message was made.
    pub queue_depth: u32,
    pub _pad: u32,
    /// Processing time percentiles over the last reporting window, µs (0 when nothing ran).
    pub window_p50_us: f32,
    pub window_p99_us: f32,
    /// Processing time percentiles since start, µs.
    pub total_p50_us: f32,
    pub total_p99_us: f32,
    /// Frames per second over the last window.
    pub window_rate_hz: f32,
    pub _pad2: u32,
    /// Progress of a finite job (a replay): done and total; total 0 when unknown or infinite.
    pub progress_done: u64,
    pub progress_total: u64,
    /// Id of the last frame processed or published; `u64::MAX` when none yet.
    pub last_frame_id: u64,
    /// When the message was made, ns since the Unix epoch.
    pub stamp_ns: u64,
}

impl StatsMessage {
    /// The service name, or `"?"` if the bytes are not UTF-8.
    pub fn service_name(&self) -> &str {
        let end = self
            .service
            .iter()
            .position(|&b| b == 0)
            .unwrap_or(SERVICE_NAME_BYTES);
        std::str::from_utf8(&self.service[..end]).unwrap_or("?")
    }

    pub fn set_service_name(&mut self, name: &str) {
        self.service = [0; SERVICE_NAME_BYTES];
        let bytes = name.as_bytes();
        let mut n = bytes.len().min(SERVICE_NAME_BYTES);
        while !name.is_char_boundary(n) {
            n -= 1;
        }
        self.service[..n].copy_from_slice(&bytes[..n]);
    }

    pub fn state(&self) -> Option<ServiceState> {
        ServiceState::from_u32(self.state)
    }
}

impl fmt::Display for StatsMessage {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}#{}: {} processed, {} published, {} dropped, {} skipped, {:.1}/s, p50 {:.0} µs, p99 {:.0} µs, queue {}",
            self.service_name(),
            self.instance,
            self.processed,
            self.published,
            self.dropped,
            self.skipped,
            self.window_rate_hz,
            self.window_p50_us,
            self.window_p99_us,
            self.queue_depth
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The wire bytes are the shared-memory layout: each field at its `offset_of!`, in
    /// little-endian, and read back to the same header.
    #[test]
    fn a_header_crosses_the_wire_field_for_field() {
        let h = FrameHeader {
            frame_id: 0x0102_0304_0506_0708,
            stamp_ns: 9,
            dataset_index: 10,
            latitude: 63.5,
            longitude: f64::NAN,
            odometry_m: -1.25,
            class_id: NO_CLASS,
            width: 1080,
            height: 800,
            pixel_format: 1,
            attribute: 3,
            id_stride: 2,
            producer_id: 0xdead_beef,
            feature: 4,
            publisher_pid: 4242,
            flags: 1,
        };
        let w = h.to_wire();
        let at = |o: usize, n: usize| &w[o..o + n];
        use std::mem::offset_of;
        assert_eq!(
            at(offset_of!(FrameHeader, frame_id), 8),
            &h.frame_id.to_le_bytes()
        );
        assert_eq!(
            at(offset_of!(FrameHeader, odometry_m), 8),
            &h.odometry_m.to_le_bytes()
        );
        assert_eq!(
            at(offset_of!(FrameHeader, class_id), 4),
            &h.class_id.to_le_bytes()
        );
        assert_eq!(
            at(offset_of!(FrameHeader, id_stride), 4),
            &h.id_stride.to_le_bytes()
        );
        assert_eq!(
            at(offset_of!(FrameHeader, producer_id), 4),
            &h.producer_id.to_le_bytes()
        );
        assert_eq!(
            at(offset_of!(FrameHeader, flags), 4),
            &h.flags.to_le_bytes()
        );
        let back = FrameHeader::from_wire(&w).unwrap();
        assert!(back.longitude.is_nan());
        assert_eq!(
            FrameHeader {
                longitude: 0.0,
                ..back
            },
            FrameHeader {
                longitude: 0.0,
                ..h
            }
        );
        assert_eq!(FrameHeader::from_wire(&w[..87]), None);
    }

    #[test]
    fn vectors_predict_their_best_class() {
        let rr = [0.25, 1.0, 0.5, f32::NAN];
        assert_eq!(VectorKind::ReciprocalRank.predicted_class(&rr), Some(1));
        assert_eq!(
            VectorKind::Distance.predicted_class(&[3.0, f32::INFINITY, 0.5]),
            Some(2)
        );
        assert_eq!(VectorKind::Rank.predicted_class(&[2.0, 0.0, 1.0]), Some(1));
        assert_eq!(VectorKind::Raw.predicted_class(&rr), None);
        assert_eq!(VectorKind::from_u32(4), Some(VectorKind::ReciprocalRank));
        assert_eq!(VectorKind::from_u32(9), None);
    }

    #[test]
    fn header_layout_is_the_documented_one() {
        // docs/protocol.md documents these sizes; a change breaks every reader in the field.
        assert_eq!(std::mem::size_of::<FrameHeader>(), 88);
        assert_eq!(std::mem::offset_of!(FrameHeader, publisher_pid), 80);
        assert_eq!(std::mem::offset_of!(FrameHeader, flags), 84);
        assert_eq!(std::mem::align_of::<FrameHeader>(), 8);
        assert_eq!(std::mem::offset_of!(FrameHeader, class_id), 48);
        assert_eq!(std::mem::size_of::<StatsMessage>() % 8, 0);
    }

    #[test]
    fn unknown_enum_values_are_errors_not_panics() {
        let h = FrameHeader {
            frame_id: 7,
            pixel_format: 99,
            attribute: 42,
            ..Default::default()
        };
        assert_eq!(h.pixel_format().unwrap_err().field, "pixel_format");
        assert_eq!(h.attribute().unwrap_err().value, 42);
        assert!(h.payload_bytes().is_err());
    }

    #[test]
    fn derived_headers_keep_id_stamp_and_class() {
        let rgb = FrameHeader {
            frame_id: 3,
            stamp_ns: 123,
            class_id: 5,
            width: 64,
            height: 32,
            pixel_format: PixelFormat::Rgb8 as u32,
            attribute: Attribute::Rgb as u32,
            ..Default::default()
        };
        let canny = rgb.derived(Attribute::Canny, PixelFormat::Gray8);
        assert_eq!(
            (canny.frame_id, canny.stamp_ns, canny.class()),
            (3, 123, Some(5))
        );
        assert_eq!(canny.attribute(), Ok(Attribute::Canny));
        assert_eq!(canny.payload_bytes(), Ok(64 * 32));
        assert_eq!(rgb.payload_bytes(), Ok(64 * 32 * 3));
    }

    #[test]
    fn service_names_round_trip_and_truncate_on_char_boundaries() {
        let mut s = StatsMessage::default();
        s.set_service_name("canny");
        assert_eq!(s.service_name(), "canny");
        s.set_service_name(&"é".repeat(20)); // 40 bytes
        assert_eq!(s.service_name(), "é".repeat(16));
    }
}
