//! A reader and a writer of CDR (XCDR1, the encoding ROS 2 messages travel and are stored
//! in: DDS, rmw_zenoh and rosbag2 alike): the 4-byte encapsulation header, then each value
//! aligned to its size, counted from the end of the header.

/// A reader of CDR (XCDR1, the encoding rosbag2 stores ROS 2 messages in): the 4-byte
/// encapsulation header, then each value aligned to its size from the end of the header.
pub struct Cdr<'a> {
    data: &'a [u8],
    at: usize,
    little: bool,
}

impl<'a> Cdr<'a> {
    pub fn new(bytes: &'a [u8]) -> Result<Self, String> {
        let little = match bytes.get(..2) {
            Some([0, 1]) | Some([0, 3]) => true,
            Some([0, 0]) | Some([0, 2]) => false,
            _ => {
                return Err(format!(
                    "not CDR: the encapsulation header is {:02x?}",
                    &bytes[..bytes.len().min(4)]
                ))
            }
        };
        let data = bytes.get(4..).ok_or("shorter than its CDR header")?;
        Ok(Self {
            data,
            at: 0,
            little,
        })
    }

    fn take(&mut self, n: usize, align: usize) -> Result<&'a [u8], String> {
        let start = self.at.next_multiple_of(align);
        let end = start.checked_add(n).filter(|&e| e <= self.data.len());
        let Some(end) = end else {
            return Err(format!(
                "it ends at byte {} where {n} more were due (truncated or of another type)",
                self.data.len()
            ));
        };
        self.at = end;
        Ok(&self.data[start..end])
    }

    fn array<const N: usize>(&mut self) -> Result<[u8; N], String> {
        let mut b: [u8; N] = self.take(N, N)?.try_into().map_err(|_| "length")?;
        if !self.little {
            b.reverse();
        }
        Ok(b)
    }

    pub fn u8(&mut self) -> Result<u8, String> {
        Ok(self.take(1, 1)?[0])
    }

    pub fn u16(&mut self) -> Result<u16, String> {
        self.array().map(u16::from_le_bytes)
    }

    pub fn u32(&mut self) -> Result<u32, String> {
        self.array().map(u32::from_le_bytes)
    }

    pub fn i32(&mut self) -> Result<i32, String> {
        self.array().map(i32::from_le_bytes)
    }

    pub fn f64(&mut self) -> Result<f64, String> {
        self.array().map(f64::from_le_bytes)
    }

    /// A `string`: its length with the NUL, the bytes, the NUL.
    pub fn string(&mut self) -> Result<String, String> {
        let n = self.u32()? as usize;
        let bytes = self.take(n, 1)?;
        let text = bytes.strip_suffix(&[0]).unwrap_or(bytes);
        String::from_utf8(text.to_vec()).map_err(|_| "a string that is not UTF-8".to_string())
    }

    /// A `uint8[]`: its length, then the bytes (not copied).
    pub fn bytes(&mut self) -> Result<&'a [u8], String> {
        let n = self.u32()? as usize;
        self.take(n, 1)
    }

    /// A `std_msgs/msg/Header`: its stamp in ns since the epoch (`builtin_interfaces/Time`),
    /// and its frame id.
    pub fn header(&mut self) -> Result<(u64, String), String> {
        let sec = self.i32()?;
        let nanosec = self.u32()?;
        let frame_id = self.string()?;
        if sec < 0 || nanosec >= 1_000_000_000 {
            return Err(format!("a stamp of {sec} s {nanosec} ns"));
        }
        Ok((sec as u64 * 1_000_000_000 + u64::from(nanosec), frame_id))
    }
}

/// A writer of little-endian CDR (encapsulation `CDR_LE`, `00 01 00 00`), the way ROS 2's
/// rmw implementations write a message.
pub struct CdrWriter {
    data: Vec<u8>,
}

impl Default for CdrWriter {
    fn default() -> Self {
        Self::new()
    }
}

impl CdrWriter {
    pub fn new() -> Self {
        Self::with_capacity(64)
    }

    pub fn with_capacity(bytes: usize) -> Self {
        let mut data = Vec::with_capacity(bytes + 4);
        data.extend_from_slice(&[0, 1, 0, 0]);
        Self { data }
    }

    fn align(&mut self, n: usize) {
        while !(self.data.len() - 4).is_multiple_of(n) {
            self.data.push(0);
        }
    }

    pub fn u8(&mut self, v: u8) -> &mut Self {
        self.data.push(v);
        self
    }

    pub fn u16(&mut self, v: u16) -> &mut Self {
        self.align(2);
        self.data.extend_from_slice(&v.to_le_bytes());
        self
    }

    pub fn u32(&mut self, v: u32) -> &mut Self {
        self.align(4);
        self.data.extend_from_slice(&v.to_le_bytes());
        self
    }

    pub fn i32(&mut self, v: i32) -> &mut Self {
        self.u32(v as u32)
    }

    pub fn f64(&mut self, v: f64) -> &mut Self {
        self.align(8);
        self.data.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// A `string`: its length with the NUL, the bytes, the NUL.
    pub fn string(&mut self, s: &str) -> &mut Self {
        self.u32(s.len() as u32 + 1);
        self.data.extend_from_slice(s.as_bytes());
        self.data.push(0);
        self
    }

    /// A `uint8[]`: its length, then the bytes.
    pub fn bytes(&mut self, b: &[u8]) -> &mut Self {
        self.u32(b.len() as u32);
        self.data.extend_from_slice(b);
        self
    }

    /// A sequence's length (its elements follow).
    pub fn len(&mut self, n: usize) -> &mut Self {
        self.u32(n as u32)
    }

    /// A `std_msgs/msg/Header`: the stamp (`builtin_interfaces/Time` of `stamp_ns`, ns since
    /// the epoch) and the frame id.
    pub fn header(&mut self, stamp_ns: u64, frame_id: &str) -> &mut Self {
        let sec = (stamp_ns / 1_000_000_000).min(i32::MAX as u64) as i32;
        self.i32(sec)
            .u32((stamp_ns % 1_000_000_000) as u32)
            .string(frame_id)
    }

    pub fn finish(self) -> Vec<u8> {
        self.data
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn what_is_written_reads_back_with_each_value_aligned_from_the_header() {
        let mut w = CdrWriter::new();
        w.header(12_000_000_034, "map")
            .u8(7)
            .f64(1.5)
            .u16(3)
            .bytes(&[1, 2]);
        let b = w.finish();
        // sec, nanosec, "map\0" (len 4), u8 at 12, f64 aligned to 16, u16 at 24.
        assert_eq!(&b[..4], &[0, 1, 0, 0]);
        assert_eq!(&b[4..8], &12u32.to_le_bytes());
        assert_eq!(&b[12..20], &[4, 0, 0, 0, b'm', b'a', b'p', 0]);
        assert_eq!(b[20], 7);
        assert_eq!(&b[28..36], &1.5f64.to_le_bytes());
        let mut r = Cdr::new(&b).unwrap();
        assert_eq!(r.header().unwrap(), (12_000_000_034, "map".to_string()));
        assert_eq!(r.u8().unwrap(), 7);
        assert_eq!(r.f64().unwrap(), 1.5);
        assert_eq!(r.u16().unwrap(), 3);
        assert_eq!(r.bytes().unwrap(), &[1, 2]);
        assert!(r.u8().is_err(), "nothing more");
    }
}
