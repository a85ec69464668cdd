//! Reading little-endian fields of a byte slice.

/// Little-endian reader over a byte slice (message payloads are data from outside).
pub struct Reader<'a>(pub &'a [u8]);

impl Reader<'_> {
    /// The next N bytes; the caller has checked the length of the whole payload.
    pub fn take<const N: usize>(&mut self) -> [u8; N] {
        let (head, rest) = self.0.split_at(N);
        self.0 = rest;
        head.try_into().expect("N bytes")
    }
    pub fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }
    pub fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.take())
    }
    pub fn f32(&mut self) -> f32 {
        f32::from_le_bytes(self.take())
    }
    pub fn f64(&mut self) -> f64 {
        f64::from_le_bytes(self.take())
    }
}
