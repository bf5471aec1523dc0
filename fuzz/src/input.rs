//! Reading structured values out of fuzz bytes. Every read succeeds: past the end it gives
//! zeros, so any byte string is a complete input and libFuzzer's mutations stay meaningful.

use refgov_core::INPUT_LIMIT;

/// A cursor over the fuzz input.
pub struct Input<'a> {
    data: &'a [u8],
    at: usize,
}

/// Values that sit on the edges of the input checks (kept exact: they are the interesting ones).
fn special(i: u8, scale: f64) -> f64 {
    const TABLE: [f64; 20] = [
        0.0,
        -0.0,
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
        INPUT_LIMIT,
        -INPUT_LIMIT,
        f64::MAX,
        -f64::MAX,
        f64::MIN_POSITIVE,
        5e-324,
        -5e-324,
        1e-300,
        1.0,
        -1.0,
        1e100,
        -1e100,
        1e10,
        -1e10,
        0.5,
    ];
    match i % 28 {
        k @ 0..=19 => TABLE[usize::from(k)],
        // The next double above the input limit (must be refused) and a negative one.
        20 => f64::from_bits(INPUT_LIMIT.to_bits() + 1),
        21 => -f64::from_bits(INPUT_LIMIT.to_bits() + 1),
        // NaNs with payloads and a signalling NaN.
        22 => f64::from_bits(0x7ff8_0000_0000_0001),
        23 => f64::from_bits(0xfff8_dead_beef_0000),
        24 => f64::from_bits(0x7ff0_0000_0000_0001),
        25 => scale,
        26 => -scale,
        _ => 1e6 * scale,
    }
}

impl<'a> Input<'a> {
    /// A cursor at the start of `data`.
    pub fn new(data: &'a [u8]) -> Self {
        Self { data, at: 0 }
    }

    /// Whether every byte has been read.
    pub fn is_empty(&self) -> bool {
        self.at >= self.data.len()
    }

    /// The bytes not read yet.
    pub fn rest(&self) -> &'a [u8] {
        self.data.get(self.at..).unwrap_or(&[])
    }

    /// One byte (0 past the end).
    pub fn u8(&mut self) -> u8 {
        let b = self.data.get(self.at).copied().unwrap_or(0);
        self.at = self.at.saturating_add(1);
        b
    }

    /// A little-endian u16.
    pub fn u16(&mut self) -> u16 {
        u16::from_le_bytes([self.u8(), self.u8()])
    }

    /// A little-endian u32.
    pub fn u32(&mut self) -> u32 {
        u32::from_le_bytes([self.u8(), self.u8(), self.u8(), self.u8()])
    }

    /// A little-endian u64.
    pub fn u64(&mut self) -> u64 {
        (u64::from(self.u32())) | (u64::from(self.u32()) << 32)
    }

    /// A real for a quantity whose natural size is `scale`: mostly values on the physical
    /// scale (a 16-bit fraction of `scale` times 2^-8..2^8), else any bit pattern, else an
    /// edge value (NaN payloads, infinities, the input limit and the next double above it,
    /// subnormals, -0).
    pub fn real(&mut self, scale: f64) -> f64 {
        let sel = self.u8();
        match sel {
            0..=143 => {
                let frac = f64::from(self.u16() as i16) / 32768.0;
                let e = i32::from(sel % 17) - 8;
                frac * scale * 2f64.powi(e)
            }
            144..=191 => f64::from_bits(self.u64()),
            _ => special(self.u8(), scale),
        }
    }
}
