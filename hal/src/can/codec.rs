//! One DBC signal's bit layout and scaling, precomputed so that decoding and encoding a classic
//! (8-byte) frame is a shift, a mask and a multiply-add: no allocation, no panic, on the RT thread.

use can_dbc::{ByteOrder, ValueType};

/// A signal's place in a frame and its scaling: `physical = raw * factor + offset` (DBC units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SignalCodec {
    /// Right shift of the signal's LSB in the frame read as one u64 (little-endian u64 for Intel,
    /// big-endian u64 for Motorola).
    shift: u32,
    /// Width in bits, 1..=64.
    size: u32,
    big_endian: bool,
    signed: bool,
    factor: f64,
    offset: f64,
    /// Smallest and largest raw values the width allows.
    raw_min: i64,
    raw_max: i64,
}

impl SignalCodec {
    /// The codec of a signal at DBC `start_bit` (Intel: the LSB; Motorola: the MSB in the DBC's
    /// sawtooth numbering), `size` bits wide, in a frame of `dlc` bytes (1..=8).
    ///
    /// Errors say what does not fit, for the caller to prefix with the signal's name.
    pub fn new(
        start_bit: u64,
        size: u64,
        order: ByteOrder,
        value_type: ValueType,
        factor: f64,
        offset: f64,
        dlc: u64,
    ) -> Result<SignalCodec, String> {
        if !(1..=8).contains(&dlc) {
            return Err(format!(
                "its message is {dlc} bytes long; only classic CAN frames of 1 to 8 bytes are supported (CAN FD is not)"
            ));
        }
        if !(1..=64).contains(&size) {
            return Err(format!("size {size} bits: must be 1 to 64"));
        }
        if !(factor.is_finite() && factor != 0.0 && offset.is_finite()) {
            return Err(format!(
                "scaling ({factor},{offset}): the factor must be finite and non-zero, the offset finite"
            ));
        }
        let bits = dlc * 8;
        let big_endian = order == ByteOrder::BigEndian;
        let shift = if big_endian {
            // Motorola: start bit s is bit s % 8 of byte s / 8, the signal's MSB. In the frame read as a
            // big-endian u64, that bit sits at position p from the top; the signal runs down from it.
            let p = (start_bit / 8) * 8 + (7 - start_bit % 8);
            if p + size > bits {
                return Err(format!(
                    "Motorola start bit {start_bit} with {size} bits runs past the end of the {dlc}-byte frame"
                ));
            }
            (64 - p - size) as u32
        } else {
            if start_bit + size > bits {
                return Err(format!(
                    "Intel start bit {start_bit} with {size} bits runs past the end of the {dlc}-byte frame"
                ));
            }
            start_bit as u32
        };
        let signed = value_type == ValueType::Signed;
        let size = size as u32;
        let (raw_min, raw_max) = match (signed, size) {
            (true, 64) => (i64::MIN, i64::MAX),
            (true, n) => (-(1i64 << (n - 1)), (1i64 << (n - 1)) - 1),
            // Unsigned 64-bit raw values above i64::MAX are not representable here; no rig signal needs them.
            (false, 64) => (0, i64::MAX),
            (false, n) => (0, (1i64 << n) - 1),
        };
        Ok(SignalCodec { shift, size, big_endian, signed, factor, offset, raw_min, raw_max })
    }

    fn mask(&self) -> u64 {
        if self.size == 64 {
            u64::MAX
        } else {
            (1u64 << self.size) - 1
        }
    }

    fn word(&self, data: &[u8; 8]) -> u64 {
        if self.big_endian {
            u64::from_be_bytes(*data)
        } else {
            u64::from_le_bytes(*data)
        }
    }

    /// The raw value in `data` (sign-extended for signed signals).
    #[inline]
    pub fn raw(&self, data: &[u8; 8]) -> i64 {
        let u = (self.word(data) >> self.shift) & self.mask();
        if self.signed && self.size < 64 {
            // Move the sign bit to bit 63, then shift back arithmetically.
            let up = 64 - self.size;
            ((u << up) as i64) >> up
        } else {
            u as i64
        }
    }

    /// The physical value (DBC units) in `data`.
    #[inline]
    pub fn decode(&self, data: &[u8; 8]) -> f64 {
        self.physical(self.raw(data))
    }

    /// `raw * factor + offset`.
    #[inline]
    pub fn physical(&self, raw: i64) -> f64 {
        raw as f64 * self.factor + self.offset
    }

    /// The raw value nearest to physical `value`, saturated to what the width holds (NaN gives 0).
    #[inline]
    pub fn to_raw(&self, value: f64) -> i64 {
        let r = ((value - self.offset) / self.factor).round();
        if r.is_nan() {
            0
        } else if r <= self.raw_min as f64 {
            self.raw_min
        } else if r >= self.raw_max as f64 {
            self.raw_max
        } else {
            r as i64
        }
    }

    /// Write raw value `raw` (saturated to the width) into `data`, leaving the other bits alone.
    #[inline]
    pub fn put_raw(&self, raw: i64, data: &mut [u8; 8]) {
        let raw = raw.clamp(self.raw_min, self.raw_max);
        let field = (raw as u64 & self.mask()) << self.shift;
        let keep = !(self.mask() << self.shift);
        let w = (self.word(data) & keep) | field;
        *data = if self.big_endian { w.to_be_bytes() } else { w.to_le_bytes() };
    }

    /// Encode physical `value` into `data`; returns the raw value written.
    #[inline]
    pub fn encode(&self, value: f64, data: &mut [u8; 8]) -> i64 {
        let raw = self.to_raw(value);
        self.put_raw(raw, data);
        raw
    }

    /// True when `raw` is at either end of what the width holds (a saturated sensor or encoder).
    #[inline]
    pub fn at_rail(&self, raw: i64) -> bool {
        raw == self.raw_min || raw == self.raw_max
    }

    /// One raw step in physical units (DBC units): the signal's resolution.
    pub fn resolution(&self) -> f64 {
        self.factor.abs()
    }

    /// The physical range the width covers, (low, high).
    pub fn range(&self) -> (f64, f64) {
        let (a, b) = (self.physical(self.raw_min), self.physical(self.raw_max));
        (a.min(b), a.max(b))
    }

    /// Width in bits.
    pub fn size(&self) -> u32 {
        self.size
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn intel(start: u64, size: u64, signed: bool) -> SignalCodec {
        let vt = if signed { ValueType::Signed } else { ValueType::Unsigned };
        SignalCodec::new(start, size, ByteOrder::LittleEndian, vt, 1.0, 0.0, 8).unwrap()
    }

    fn motorola(start: u64, size: u64, signed: bool) -> SignalCodec {
        let vt = if signed { ValueType::Signed } else { ValueType::Unsigned };
        SignalCodec::new(start, size, ByteOrder::BigEndian, vt, 1.0, 0.0, 8).unwrap()
    }

    #[test]
    fn intel_layout_matches_the_dbc_convention() {
        // 16 bits from bit 8: byte 1 is the low byte, byte 2 the high byte.
        let c = intel(8, 16, false);
        let d = [0, 0x34, 0x12, 0, 0, 0, 0, 0];
        assert_eq!(c.raw(&d), 0x1234);
        // 4 bits from bit 4: the high nibble of byte 0.
        assert_eq!(intel(4, 4, false).raw(&[0xA5, 0, 0, 0, 0, 0, 0, 0]), 0xA);
        // 12 bits from bit 4 straddle bytes 0 and 1.
        assert_eq!(intel(4, 12, false).raw(&[0xA5, 0xBC, 0, 0, 0, 0, 0, 0]), 0xBCA);
    }

    #[test]
    fn motorola_layout_matches_the_dbc_convention() {
        // Motorola 16 bits with start bit 7 (MSB of byte 0): byte 0 is the high byte.
        let c = motorola(7, 16, false);
        assert_eq!(c.raw(&[0x12, 0x34, 0, 0, 0, 0, 0, 0]), 0x1234);
        // Start bit 3, 8 bits: the low nibble of byte 0 then the high nibble of byte 1.
        assert_eq!(motorola(3, 8, false).raw(&[0xA5, 0xBC, 0, 0, 0, 0, 0, 0]), 0x5B);
        // 24 bits from start bit 39 (MSB of byte 4): bytes 4, 5, 6 big-endian.
        let c = motorola(39, 24, false);
        assert_eq!(c.raw(&[0, 0, 0, 0, 0x01, 0x02, 0x03, 0]), 0x010203);
        // The last byte's LSB: start bit 56 (bit 0 of byte 7), 1 bit.
        assert_eq!(motorola(56, 1, false).raw(&[0, 0, 0, 0, 0, 0, 0, 1]), 1);
        assert!(SignalCodec::new(56, 2, ByteOrder::BigEndian, ValueType::Unsigned, 1.0, 0.0, 8).is_err());
    }

    #[test]
    fn signed_values_sign_extend_and_round_trip() {
        for c in [intel(3, 13, true), motorola(12, 13, true), intel(0, 64, true), intel(8, 1, true)] {
            let mut d = [0xFFu8; 8];
            for v in [-4096i64, -1, 0, 1, 4095, -1, 0] {
                let v = v.clamp(c.raw_min, c.raw_max);
                c.put_raw(v, &mut d);
                assert_eq!(c.raw(&d), v, "{c:?}");
            }
        }
        let c = intel(0, 8, true);
        assert_eq!(c.raw(&[0x80, 0, 0, 0, 0, 0, 0, 0]), -128);
        assert_eq!(c.raw(&[0xFF, 0, 0, 0, 0, 0, 0, 0]), -1);
    }

    #[test]
    fn put_raw_leaves_neighbours_alone() {
        let a = intel(0, 12, false);
        let b = motorola(15, 4, false); // high nibble of byte 1 in Motorola terms
        let mut d = [0u8; 8];
        a.put_raw(0xFFF, &mut d);
        b.put_raw(0x3, &mut d);
        assert_eq!(a.raw(&d), 0xFFF);
        assert_eq!(b.raw(&d), 0x3);
        assert_eq!(d[..2], [0xFF, 0x3F]);
    }

    #[test]
    fn scaling_offset_rounding_and_saturation() {
        let c = SignalCodec::new(0, 16, ByteOrder::LittleEndian, ValueType::Signed, 0.005, -1.0, 8).unwrap();
        let mut d = [0u8; 8];
        let raw = c.encode(1.2345, &mut d);
        assert_eq!(raw, 447); // (1.2345 + 1) / 0.005 = 446.9 -> 447
        assert!((c.decode(&d) - 1.235).abs() < 1e-12);
        assert!((c.decode(&d) - 1.2345).abs() <= c.resolution() / 2.0);
        assert_eq!(c.encode(1e9, &mut d), 32767);
        assert!(c.at_rail(c.raw(&d)));
        assert_eq!(c.encode(-1e9, &mut d), -32768);
        assert_eq!(c.encode(f64::NAN, &mut d), 0);
        let (lo, hi) = c.range();
        assert!((lo - (-32768.0 * 0.005 - 1.0)).abs() < 1e-9 && (hi - (32767.0 * 0.005 - 1.0)).abs() < 1e-9);
        let u = SignalCodec::new(0, 8, ByteOrder::LittleEndian, ValueType::Unsigned, 1.0, 0.0, 1).unwrap();
        assert_eq!(u.encode(-5.0, &mut d), 0);
        assert_eq!(u.encode(300.0, &mut d), 255);
    }

    #[test]
    fn rejects_what_does_not_fit() {
        let e = SignalCodec::new(60, 8, ByteOrder::LittleEndian, ValueType::Unsigned, 1.0, 0.0, 8).unwrap_err();
        assert!(e.contains("runs past the end"), "{e}");
        let e = SignalCodec::new(0, 8, ByteOrder::LittleEndian, ValueType::Unsigned, 1.0, 0.0, 64).unwrap_err();
        assert!(e.contains("CAN FD is not"), "{e}");
        let e = SignalCodec::new(0, 8, ByteOrder::LittleEndian, ValueType::Unsigned, 0.0, 0.0, 8).unwrap_err();
        assert!(e.contains("non-zero"), "{e}");
    }
}
