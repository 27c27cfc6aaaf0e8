//! Sizes, identifiers and the little-endian field reader and writer (fri.md sections 1, 5).

/// Measurement datagram (KRC to remote) size, bytes.
pub const MSR_SIZE: usize = 916;
/// Command datagram (remote to KRC) size, bytes.
pub const CMD_SIZE: usize = 376;
/// Measurement datagram identifier.
pub const MSR_ID: u16 = 0x2006;
/// Command datagram identifier.
pub const CMD_ID: u16 = 0x1005;
/// Number of joints.
pub const JOINTS: usize = 7;
/// Number of KRL REAL / INT / BOOL exchange values.
pub const KRL_SIZE: usize = 16;

/// Reads consecutive little-endian fields; the caller has checked the length.
pub(crate) struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    pub(crate) fn new(buf: &'a [u8]) -> Self {
        Self { buf, pos: 0 }
    }

    pub(crate) fn position(&self) -> usize {
        self.pos
    }

    fn take<const N: usize>(&mut self) -> [u8; N] {
        let mut out = [0u8; N];
        out.copy_from_slice(&self.buf[self.pos..self.pos + N]);
        self.pos += N;
        out
    }

    pub(crate) fn u16(&mut self) -> u16 {
        u16::from_le_bytes(self.take())
    }

    pub(crate) fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }

    pub(crate) fn i32(&mut self) -> i32 {
        i32::from_le_bytes(self.take())
    }

    pub(crate) fn f32(&mut self) -> f32 {
        f32::from_le_bytes(self.take())
    }

    pub(crate) fn f32s<const N: usize>(&mut self) -> [f32; N] {
        let mut out = [0f32; N];
        for v in &mut out {
            *v = self.f32();
        }
        out
    }

    pub(crate) fn i32s<const N: usize>(&mut self) -> [i32; N] {
        let mut out = [0i32; N];
        for v in &mut out {
            *v = self.i32();
        }
        out
    }
}

/// Writes consecutive little-endian fields into a caller's buffer of the right size.
pub(crate) struct Writer<'a> {
    buf: &'a mut [u8],
    pos: usize,
}

impl<'a> Writer<'a> {
    pub(crate) fn new(buf: &'a mut [u8]) -> Self {
        Self { buf, pos: 0 }
    }

    pub(crate) fn position(&self) -> usize {
        self.pos
    }

    fn put(&mut self, bytes: &[u8]) {
        self.buf[self.pos..self.pos + bytes.len()].copy_from_slice(bytes);
        self.pos += bytes.len();
    }

    pub(crate) fn u16(&mut self, v: u16) {
        self.put(&v.to_le_bytes());
    }

    pub(crate) fn u32(&mut self, v: u32) {
        self.put(&v.to_le_bytes());
    }

    pub(crate) fn f32(&mut self, v: f32) {
        self.put(&v.to_le_bytes());
    }

    pub(crate) fn f32s(&mut self, v: &[f32]) {
        for x in v {
            self.f32(*x);
        }
    }

    pub(crate) fn i32s(&mut self, v: &[i32]) {
        for x in v {
            self.put(&x.to_le_bytes());
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn byte_order_self_test() {
        // fri.md 5.2: the 32-bit pattern 0x40490FDB is the bytes DB 0F 49 40 and about pi.
        let bytes = 0x4049_0FDBu32.to_le_bytes();
        assert_eq!(bytes, [0xDB, 0x0F, 0x49, 0x40]);
        let f = f32::from_le_bytes(bytes);
        assert!((f - std::f32::consts::PI).abs() < 1e-6);
    }
}
