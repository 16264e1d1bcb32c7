//! Exact, order-independent sums of f64 values, reduced over ranks.
//!
//! Floating-point addition is not associative, so a sum over grains held by N ranks, added in an
//! order that depends on how the grains are split, differs in its last bits from the sum on one
//! rank; in a chaotic granular system those bits grow until trajectories part. An [`ExactSum`]
//! holds the sum as a fixed-point integer spread over 40-bit limbs covering the whole f64 range
//! (a "superaccumulator", after Kulisch and the reproducible-summation literature, e.g. Demmel
//! and Nguyen 2015). Adding a value is exact, so the total does not depend on the order of the
//! values nor on how they are split over ranks; the final rounding to f64 is a fixed function of
//! the exact total. This is what makes 1 rank and N ranks give bit-identical results.
//!
//! Cost: a few integer operations per value and 56 i64 per summed quantity in the reduction.

/// Bits per limb. Each limb holds a signed value; 40-bit parts leave 23 bits of headroom, so up to
/// 2^22 values may be added between normalisations (done automatically).
const LIMB_BITS: u32 = 40;
/// Exponent (power of two) of the least significant bit of limb 0: below the smallest subnormal.
const E_MIN: i32 = -1100;
/// Limbs: enough to reach past the largest finite f64 (2^1024) from E_MIN, with one for carries.
pub const LIMBS: usize = 56;
const RENORM_EVERY: u32 = 1 << 22;

/// An exact sum of f64 values.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ExactSum {
    limbs: [i64; LIMBS],
    pending: u32,
    /// Set when a non-finite value was added: the result is then NaN.
    non_finite: bool,
}

impl Default for ExactSum {
    fn default() -> Self {
        Self { limbs: [0; LIMBS], pending: 0, non_finite: false }
    }
}

impl ExactSum {
    /// Exactly rounded sum of `xs`, independent of their order.
    pub fn sum_of(xs: impl IntoIterator<Item = f64>) -> f64 {
        let mut s = Self::new();
        for x in xs {
            s.add(x);
        }
        s.value()
    }

    pub fn new() -> Self {
        Self::default()
    }

    /// Adds `x` exactly.
    #[inline]
    pub fn add(&mut self, x: f64) {
        if x == 0.0 {
            return;
        }
        if !x.is_finite() {
            self.non_finite = true;
            return;
        }
        let bits = x.to_bits();
        let neg = bits >> 63 == 1;
        let exp_field = ((bits >> 52) & 0x7ff) as i32;
        let frac = bits & ((1u64 << 52) - 1);
        // x = mant * 2^e with an integer mantissa of at most 53 bits.
        let (mant, e) = if exp_field == 0 { (frac, -1074) } else { (frac | (1u64 << 52), exp_field - 1075) };
        let shift = (e - E_MIN) as u32; // >= 26 by the choice of E_MIN
        let limb = (shift / LIMB_BITS) as usize;
        let off = shift % LIMB_BITS;
        // Spread mant << off (at most 92 bits) over three limbs.
        let wide = (mant as u128) << off;
        let mask = (1u128 << LIMB_BITS) - 1;
        let parts = [(wide & mask) as i64, ((wide >> LIMB_BITS) & mask) as i64, (wide >> (2 * LIMB_BITS)) as i64];
        for (k, p) in parts.iter().enumerate() {
            if *p != 0 {
                if neg {
                    self.limbs[limb + k] -= p;
                } else {
                    self.limbs[limb + k] += p;
                }
            }
        }
        self.pending += 1;
        if self.pending >= RENORM_EVERY {
            self.normalize();
        }
    }

    /// Adds another exact sum.
    pub fn merge(&mut self, other: &ExactSum) {
        self.normalize();
        let mut o = other.clone();
        o.normalize();
        for k in 0..LIMBS {
            self.limbs[k] += o.limbs[k];
        }
        self.non_finite |= o.non_finite;
        self.normalize();
    }

    /// Brings every limb but the last into [0, 2^40), carrying into the next; the canonical form of
    /// the exact value (same value, same limbs).
    pub fn normalize(&mut self) {
        let base = 1i64 << LIMB_BITS;
        for k in 0..LIMBS - 1 {
            let carry = self.limbs[k].div_euclid(base);
            self.limbs[k] = self.limbs[k].rem_euclid(base);
            self.limbs[k + 1] += carry;
        }
        self.pending = 0;
    }

    /// The limbs in canonical form, for a reduction over ranks (sum them element-wise, then
    /// [`ExactSum::from_limbs`]). The last entry carries the non-finite flag.
    pub fn to_limbs(&self) -> [i64; LIMBS + 1] {
        let mut s = self.clone();
        s.normalize();
        let mut out = [0i64; LIMBS + 1];
        out[..LIMBS].copy_from_slice(&s.limbs);
        out[LIMBS] = s.non_finite as i64;
        out
    }

    /// Rebuilds a sum from (possibly element-wise summed) limbs.
    pub fn from_limbs(l: &[i64]) -> Self {
        let mut s = Self::default();
        s.limbs.copy_from_slice(&l[..LIMBS]);
        s.non_finite = l[LIMBS] != 0;
        s.normalize();
        s
    }

    /// The sum rounded to f64: a deterministic function of the exact value, accurate to a few ulps
    /// (the top three limbs, 120 bits, are combined in exact integer arithmetic first).
    pub fn value(&self) -> f64 {
        if self.non_finite {
            return f64::NAN;
        }
        let mut s = self.clone();
        s.normalize();
        let neg = s.limbs[LIMBS - 1] < 0;
        if neg {
            // Negate the canonical form: value = -(|value|).
            for l in s.limbs.iter_mut() {
                *l = -*l;
            }
            s.normalize();
        }
        let Some(top) = (0..LIMBS).rev().find(|&k| s.limbs[k] != 0) else { return 0.0 };
        // Combine the top three limbs into one integer (at most 3 x 40 bits plus carry headroom).
        let lo = top.saturating_sub(2);
        let mut acc: i128 = 0;
        for k in (lo..=top).rev() {
            acc = (acc << LIMB_BITS) + s.limbs[k] as i128;
        }
        // acc has at least 81 significant bits, so i128 -> f64 (round to nearest even) rounds at a bit
        // far above its lowest; a sticky 1 there for anything in the lower limbs breaks exact ties
        // the right way, which makes the result the correctly rounded exact sum.
        if (0..lo).any(|k| s.limbs[k] != 0) {
            acc |= 1;
        }
        let v = acc as f64;
        let e = E_MIN + (lo as i32) * LIMB_BITS as i32;
        let r = v * 2f64.powi(e.clamp(-1022, 1023)) * 2f64.powi(e - e.clamp(-1022, 1023));
        if neg {
            -r
        } else {
            r
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn sums_are_exact_and_order_independent() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let xs: Vec<f64> = (0..10_000).map(|_| (rng.gen::<f64>() - 0.5) * 10f64.powi(rng.gen_range(-20..20))).collect();
        let mut a = ExactSum::new();
        xs.iter().for_each(|&x| a.add(x));
        let mut b = ExactSum::new();
        xs.iter().rev().for_each(|&x| b.add(x));
        // Split in two "ranks" and merge.
        let (mut c1, mut c2) = (ExactSum::new(), ExactSum::new());
        for (k, &x) in xs.iter().enumerate() {
            if k % 3 == 0 {
                c1.add(x)
            } else {
                c2.add(x)
            }
        }
        c1.merge(&c2);
        assert_eq!(a.value().to_bits(), b.value().to_bits());
        assert_eq!(a.value().to_bits(), c1.value().to_bits());
        assert_eq!(a.to_limbs(), c1.to_limbs());
    }

    #[test]
    fn cancellation_is_exact() {
        let mut s = ExactSum::new();
        for x in [1e300, 1.0, -1e300, 1e-300, 3.0] {
            s.add(x);
        }
        // Naive summation gives 3.0 (or 4.0 depending on order); the exact sum is 4 + 1e-300.
        assert_eq!(s.value(), 4.0);
        let mut t = ExactSum::new();
        t.add(0.1);
        t.add(0.2);
        assert_eq!(t.value(), 0.1 + 0.2, "two terms: correctly rounded like a single addition");
        let mut n = ExactSum::new();
        n.add(-2.5);
        n.add(0.5);
        assert_eq!(n.value(), -2.0);
        assert_eq!(ExactSum::new().value(), 0.0);
    }

    #[test]
    fn limbs_reduce_by_elementwise_sum() {
        let (mut a, mut b) = (ExactSum::new(), ExactSum::new());
        a.add(1.5e-7);
        a.add(-3.25);
        b.add(2.0e5);
        let la = a.to_limbs();
        let lb = b.to_limbs();
        let summed: Vec<i64> = la.iter().zip(lb.iter()).map(|(x, y)| x + y).collect();
        let mut direct = ExactSum::new();
        for x in [1.5e-7, -3.25, 2.0e5] {
            direct.add(x);
        }
        assert_eq!(ExactSum::from_limbs(&summed).value().to_bits(), direct.value().to_bits());
    }

    #[test]
    fn subnormals_and_non_finite() {
        let mut s = ExactSum::new();
        s.add(f64::from_bits(1));
        s.add(f64::from_bits(1));
        assert_eq!(s.value(), f64::from_bits(2));
        s.add(f64::NAN);
        assert!(s.value().is_nan());
    }
}
