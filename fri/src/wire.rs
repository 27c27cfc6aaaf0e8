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
    use super::*;

    #[test]
    fn writer_and_reader_follow_the_specs_byte_pattern() {
        // fri.md 5.2: the 32-bit pattern 0x40490FDB, about pi, travels as DB 0F 49 40. The
        // expected bytes are written out by hand from the spec, not computed.
        let mut buf = [0u8; 2 + 4 + 4 + 8 + 8];
        let mut w = Writer::new(&mut buf);
        w.u16(MSR_ID);
        w.u32(0x0102_0304);
        w.f32(std::f32::consts::PI);
        w.f32s(&[1.0, -2.0]);
        w.i32s(&[-1, 0x7fff_fffe]);
        assert_eq!(w.position(), buf.len());
        assert_eq!(
            buf,
            [
                0x06, 0x20, // 0x2006
                0x04, 0x03, 0x02, 0x01, // 0x01020304
                0xDB, 0x0F, 0x49, 0x40, // pi
                0x00, 0x00, 0x80, 0x3F, // 1.0
                0x00, 0x00, 0x00, 0xC0, // -2.0
                0xFF, 0xFF, 0xFF, 0xFF, // -1
                0xFE, 0xFF, 0xFF, 0x7F, // 0x7ffffffe
            ]
        );
        let mut r = Reader::new(&buf);
        assert_eq!(r.u16(), 0x2006);
        assert_eq!(r.u32(), 0x0102_0304);
        assert_eq!(r.f32().to_bits(), 0x4049_0FDB);
        assert_eq!(r.f32s::<2>(), [1.0, -2.0]);
        assert_eq!(r.position(), 18);
        assert_eq!(r.i32s::<2>(), [-1, 0x7fff_fffe]);
        assert_eq!(r.position(), buf.len());
    }
}
