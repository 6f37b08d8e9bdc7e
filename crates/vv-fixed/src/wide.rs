//! A minimal 256-bit two's-complement integer. It exists only for the rare
//! exact intermediates that do not fit i128 (operands of very different
//! `frac_bits`, or 64-bit unsigned products); the common case never touches
//! it. All operations wrap, so nothing here can panic.

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct I256 {
    pub hi: i128,
    pub lo: u128,
}

impl I256 {
    pub const ZERO: I256 = I256 { hi: 0, lo: 0 };

    #[inline]
    pub fn from_i128(v: i128) -> Self {
        I256 {
            hi: v >> 127,
            lo: v as u128,
        }
    }

    #[inline]
    pub fn from_sign_mag(neg: bool, mag: u128) -> Self {
        let x = I256 { hi: 0, lo: mag };
        if neg {
            x.neg()
        } else {
            x
        }
    }

    #[inline]
    pub fn is_neg(self) -> bool {
        self.hi < 0
    }

    #[inline]
    pub fn is_zero(self) -> bool {
        self.hi == 0 && self.lo == 0
    }

    #[inline]
    pub fn neg(self) -> Self {
        let lo = (!self.lo).wrapping_add(1);
        let hi = (!self.hi).wrapping_add((lo == 0) as i128);
        I256 { hi, lo }
    }

    #[inline]
    pub fn add(self, o: Self) -> Self {
        let (lo, c) = self.lo.overflowing_add(o.lo);
        let hi = self.hi.wrapping_add(o.hi).wrapping_add(c as i128);
        I256 { hi, lo }
    }

    #[inline]
    pub fn to_i128(self) -> Option<i128> {
        let v = self.lo as i128;
        if (v >> 127) == self.hi {
            Some(v)
        } else {
            None
        }
    }

    /// Wrapping left shift.
    #[inline]
    pub fn shl(self, n: u32) -> Self {
        match n {
            0 => self,
            1..=127 => I256 {
                hi: (self.hi << n) | (self.lo >> (128 - n)) as i128,
                lo: self.lo << n,
            },
            128..=255 => I256 {
                hi: (self.lo << (n - 128)) as i128,
                lo: 0,
            },
            _ => I256::ZERO,
        }
    }

    /// Arithmetic (floor) right shift.
    #[inline]
    pub fn sar(self, n: u32) -> Self {
        match n {
            0 => self,
            1..=127 => I256 {
                hi: self.hi >> n,
                lo: (self.lo >> n) | ((self.hi as u128) << (128 - n)),
            },
            128..=255 => I256 {
                hi: self.hi >> 127,
                lo: (self.hi >> (n - 128)) as u128,
            },
            _ => I256 {
                hi: self.hi >> 127,
                lo: (self.hi >> 127) as u128,
            },
        }
    }

    /// `self mod 2^n` (non-negative), for `n <= 255`.
    #[inline]
    pub fn low_bits(self, n: u32) -> Self {
        match n {
            0 => I256::ZERO,
            1..=127 => I256 {
                hi: 0,
                lo: self.lo & ((1u128 << n) - 1),
            },
            128 => I256 { hi: 0, lo: self.lo },
            _ => I256 {
                hi: ((self.hi as u128) & ((1u128 << (n - 128)) - 1)) as i128,
                lo: self.lo,
            },
        }
    }

    /// Unsigned comparison of two non-negative values.
    #[inline]
    pub fn cmp_nonneg(self, o: Self) -> core::cmp::Ordering {
        (self.hi as u128, self.lo).cmp(&(o.hi as u128, o.lo))
    }

    /// Signed comparison.
    #[inline]
    pub fn cmp(self, o: Self) -> core::cmp::Ordering {
        (self.hi, self.lo).cmp(&(o.hi, o.lo))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roundtrip_and_shifts() {
        for v in [0i128, 1, -1, i128::MAX, i128::MIN, 12345, -98765] {
            let w = I256::from_i128(v);
            assert_eq!(w.to_i128(), Some(v));
            assert_eq!(w.neg().neg(), w);
            for n in [0u32, 1, 5, 64, 127, 128] {
                assert_eq!(w.shl(n).sar(n), w, "v={v} n={n}");
            }
            assert_eq!(w.sar(300), I256::from_i128(if v < 0 { -1 } else { 0 }));
        }
        let big = I256::from_i128(i128::MAX).add(I256::from_i128(1));
        assert_eq!(big.to_i128(), None);
        assert_eq!(big.sar(1).to_i128(), Some(1i128 << 126));
        assert_eq!(
            I256::from_i128(-5).low_bits(2).to_i128(),
            Some(3),
            "-5 = -2*4 + 3"
        );
    }
}
