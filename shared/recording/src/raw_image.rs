//! Images in a recording as binary: Foxglove's `foxglove.RawImage` in protobuf, the schema
//! a `FileDescriptorSet` (what MCAP's `protobuf` schema encoding holds), written and read
//! here without a protobuf library — the message has seven scalar fields.
//!
//! The schema is Foxglove's own (foxglove/RawImage.proto of the foxglove SDK, field for
//! field, which tests/python/read_mcap.py checks against the `foxglove-schemas-protobuf`
//! package) plus one field Foxglove does not read and skips: `gcnloc_header` (100), the
//! [`FrameHeader`] in its wire layout ([`FrameHeader::to_wire`], docs/protocol.md), so that
//! `gcnloc replay` publishes every header field back as it was.
//!
//! Why not JSON with base64 pixels (what recordings held until now, and what `gcnloc view`
//! still sends): a third more bytes and an encoding pass per frame; at 1080×800 and 30 Hz the
//! recorder was a third of the pipeline's CPU (docs/performance.md). Why not
//! `foxglove.CompressedImage`: JPEG loses the bit-exact replay, and PNG costs more per frame
//! than the camera's period allows on two cores (docs/performance.md, "Recordings").

use gcnloc_contract::messages::FrameHeader;

/// The schema name (Foxglove matches on it) and MCAP's encodings of schema and messages.
pub const SCHEMA_NAME: &str = "foxglove.RawImage";
pub const SCHEMA_ENCODING: &str = "protobuf";
pub const MESSAGE_ENCODING: &str = "protobuf";

/// The field that carries the gcnloc header (not Foxglove's).
const HEADER_FIELD: u32 = 100;

// Protobuf wire types.
const VARINT: u32 = 0;
const FIXED64: u32 = 1;
const LEN: u32 = 2;
const FIXED32: u32 = 5;

fn varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

fn tag(out: &mut Vec<u8>, field: u32, wire: u32) {
    varint(out, u64::from(field << 3 | wire));
}

fn len_field(out: &mut Vec<u8>, field: u32, bytes: &[u8]) {
    tag(out, field, LEN);
    varint(out, bytes.len() as u64);
    out.extend_from_slice(bytes);
}

fn varint_field(out: &mut Vec<u8>, field: u32, v: u64) {
    tag(out, field, VARINT);
    varint(out, v);
}

fn fixed32_field(out: &mut Vec<u8>, field: u32, v: u32) {
    tag(out, field, FIXED32);
    out.extend_from_slice(&v.to_le_bytes());
}

/// A `google.protobuf.FieldDescriptorProto`: name, number, optional label, type, type name.
fn field_descriptor(name: &str, number: u32, kind: u64, type_name: Option<&str>) -> Vec<u8> {
    const LABEL_OPTIONAL: u64 = 1;
    let mut f = Vec::new();
    len_field(&mut f, 1, name.as_bytes());
    varint_field(&mut f, 3, u64::from(number));
    varint_field(&mut f, 4, LABEL_OPTIONAL);
    varint_field(&mut f, 5, kind);
    if let Some(t) = type_name {
        len_field(&mut f, 6, t.as_bytes());
    }
    f
}

/// A `google.protobuf.FileDescriptorProto` of one message.
fn file_descriptor(
    file: &str,
    package: &str,
    dependency: Option<&str>,
    message: &str,
    fields: &[Vec<u8>],
) -> Vec<u8> {
    let mut m = Vec::new();
    len_field(&mut m, 1, message.as_bytes());
    for f in fields {
        len_field(&mut m, 2, f);
    }
    let mut out = Vec::new();
    len_field(&mut out, 1, file.as_bytes());
    len_field(&mut out, 2, package.as_bytes());
    if let Some(d) = dependency {
        len_field(&mut out, 3, d.as_bytes());
    }
    len_field(&mut out, 4, &m);
    len_field(&mut out, 12, b"proto3");
    out
}

/// The schema: a `FileDescriptorSet` of google/protobuf/timestamp.proto and
/// foxglove/RawImage.proto (with `gcnloc_header`).
pub fn schema() -> Vec<u8> {
    // FieldDescriptorProto.Type values.
    const INT64: u64 = 3;
    const INT32: u64 = 5;
    const FIXED_32: u64 = 7;
    const STRING: u64 = 9;
    const MESSAGE: u64 = 11;
    const BYTES: u64 = 12;
    let timestamp = file_descriptor(
        "google/protobuf/timestamp.proto",
        "google.protobuf",
        None,
        "Timestamp",
        &[
            field_descriptor("seconds", 1, INT64, None),
            field_descriptor("nanos", 2, INT32, None),
        ],
    );
    let raw_image = file_descriptor(
        "foxglove/RawImage.proto",
        "foxglove",
        Some("google/protobuf/timestamp.proto"),
        "RawImage",
        &[
            field_descriptor("timestamp", 1, MESSAGE, Some(".google.protobuf.Timestamp")),
            field_descriptor("frame_id", 7, STRING, None),
            field_descriptor("width", 2, FIXED_32, None),
            field_descriptor("height", 3, FIXED_32, None),
            field_descriptor("encoding", 4, STRING, None),
            field_descriptor("step", 5, FIXED_32, None),
            field_descriptor("data", 6, BYTES, None),
            field_descriptor("gcnloc_header", HEADER_FIELD, BYTES, None),
        ],
    );
    let mut set = Vec::new();
    len_field(&mut set, 1, &timestamp);
    len_field(&mut set, 1, &raw_image);
    set
}

/// One image as a `foxglove.RawImage` message: `frame_id` the topic, `encoding` rgb8 or
/// mono8 (`bytes_per_pixel` 3 or 1), the pixels as they are.
pub fn encode(
    topic: &str,
    h: &FrameHeader,
    encoding: &str,
    bytes_per_pixel: u32,
    pixels: &[u8],
) -> Vec<u8> {
    let mut out = Vec::with_capacity(pixels.len() + 160);
    let mut stamp = Vec::new();
    varint_field(&mut stamp, 1, h.stamp_ns / 1_000_000_000);
    varint_field(&mut stamp, 2, h.stamp_ns % 1_000_000_000);
    len_field(&mut out, 1, &stamp);
    fixed32_field(&mut out, 2, h.width);
    fixed32_field(&mut out, 3, h.height);
    len_field(&mut out, 4, encoding.as_bytes());
    fixed32_field(&mut out, 5, h.width * bytes_per_pixel);
    len_field(&mut out, 6, pixels);
    len_field(&mut out, 7, topic.as_bytes());
    len_field(&mut out, HEADER_FIELD, &h.to_wire());
    out
}

/// Reads a varint at `*at`, moving past it.
fn read_varint(b: &[u8], at: &mut usize) -> Result<u64, String> {
    let mut v = 0u64;
    for shift in (0..64).step_by(7) {
        let byte = *b.get(*at).ok_or("a varint runs past the message's end")?;
        *at += 1;
        v |= u64::from(byte & 0x7f) << shift;
        if byte < 0x80 {
            return Ok(v);
        }
    }
    Err("a varint longer than 10 bytes".into())
}

/// A recorded `foxglove.RawImage` message back: its gcnloc header and pixels (borrowed from
/// the message), checked to be the size the header says. Fields other than `data` and
/// `gcnloc_header` are skipped.
pub fn decode(b: &[u8]) -> Result<(FrameHeader, &[u8]), String> {
    let (mut header, mut data) = (None, None);
    let mut at = 0;
    while at < b.len() {
        let key = read_varint(b, &mut at)?;
        let (field, wire) = (key >> 3, (key & 7) as u32);
        let skip = match wire {
            VARINT => {
                read_varint(b, &mut at)?;
                0
            }
            FIXED64 => 8,
            FIXED32 => 4,
            LEN => {
                let n = usize::try_from(read_varint(b, &mut at)?).unwrap_or(usize::MAX);
                let body = at
                    .checked_add(n)
                    .and_then(|end| b.get(at..end))
                    .ok_or_else(|| format!("field {field} runs past the message's end"))?;
                match field {
                    6 => data = Some(body),
                    f if f == u64::from(HEADER_FIELD) => header = Some(body),
                    _ => {}
                }
                n
            }
            w => {
                return Err(format!(
                    "field {field} has wire type {w}, not a proto3 scalar"
                ))
            }
        };
        at = at
            .checked_add(skip)
            .filter(|&end| end <= b.len())
            .ok_or_else(|| format!("field {field} runs past the message's end"))?;
    }
    let header = header.ok_or("no gcnloc_header field (not a gcnloc recording's image)")?;
    let h = FrameHeader::from_wire(header).filter(|_| header.len() == FrameHeader::WIRE_BYTES);
    let mut h = h.ok_or_else(|| {
        format!(
            "gcnloc_header is {} bytes, not {}",
            header.len(),
            FrameHeader::WIRE_BYTES
        )
    })?;
    h.id_stride = 1;
    h.publisher_pid = 0;
    let data = data.unwrap_or_default();
    let bpp = h
        .pixel_format()
        .map_err(|e| e.to_string())?
        .bytes_per_pixel();
    let want = h.width as usize * h.height as usize * bpp;
    if data.len() != want {
        return Err(format!(
            "{} bytes of pixels for a {}×{} image of {bpp} bytes per pixel ({want})",
            data.len(),
            h.width,
            h.height
        ));
    }
    Ok((h, data))
}

#[cfg(test)]
mod tests {
    use super::*;
    use gcnloc_contract::messages::PixelFormat;

    fn header() -> FrameHeader {
        FrameHeader {
            frame_id: 7,
            stamp_ns: 1_700_000_000_123_456_789,
            width: 3,
            height: 2,
            pixel_format: PixelFormat::Rgb8 as u32,
            latitude: 63.5,
            longitude: f64::NAN,
            id_stride: 2,
            publisher_pid: 99,
            ..Default::default()
        }
    }

    #[test]
    fn an_image_reads_back_as_written() {
        let pixels: Vec<u8> = (0..18).collect();
        let m = encode("frame/rgb", &header(), "rgb8", 3, &pixels);
        let (h, px) = decode(&m).unwrap();
        assert_eq!(px, pixels);
        assert_eq!(
            (h.frame_id, h.stamp_ns, h.latitude),
            (7, header().stamp_ns, 63.5)
        );
        assert!(h.longitude.is_nan());
        // A replay publishes as one publisher of its own.
        assert_eq!((h.id_stride, h.publisher_pid), (1, 0));
    }

    #[test]
    fn a_cut_or_wrong_message_is_an_error_not_a_panic() {
        let m = encode("frame/rgb", &header(), "rgb8", 3, &[1; 18]);
        for cut in 0..m.len() {
            // Every prefix either reads (the fields before the header are optional) or says why.
            let _ = decode(&m[..cut]);
        }
        assert!(decode(&m[..m.len() - 1])
            .unwrap_err()
            .contains("past the message's end"));
        let short = encode("frame/rgb", &header(), "rgb8", 3, &[1; 17]);
        assert!(decode(&short).unwrap_err().contains("17 bytes of pixels"));
        assert!(decode(&[0x0b]).unwrap_err().contains("wire type 3"));
    }
}
