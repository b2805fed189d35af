//! The numbers of `W` strands side by side: `Lanes<W>` is `W` independent `f64`s, one per strand
//! of a bundle, with lane-by-lane arithmetic, so one pass of the Super-Helix frames
//! (`physics::super_helix::analytic::Frames`) computes `W` strands at once in the processor's
//! vector registers.
//!
//! Each lane runs exactly the operations of a single strand in the same order (`+ − × ÷` and
//! `√` are correctly rounded in any vector width, the trigonometric functions are the scalar
//! ones lane by lane), so a strand in a bundle gets the same bits as alone (`Lanes<1>`, tested).
//! [`BUNDLE`] strands fill one bundle; [`with_wide_registers`] runs a pass with the 256-bit
//! registers (AVX) when the processor has them.

use std::ops::{Add, AddAssign, Mul, MulAssign, Neg, Sub, SubAssign};

/// Strands per bundle: one 256-bit register holds four `f64`.
pub const BUNDLE: usize = 4;

/// `W` numbers, one per lane (strand).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lanes<const W: usize>(pub [f64; W]);

impl<const W: usize> Default for Lanes<W> {
    #[inline(always)]
    fn default() -> Self {
        Lanes([0.0; W])
    }
}

impl<const W: usize> Lanes<W> {
    pub const ZERO: Self = Lanes([0.0; W]);

    /// The same `x` in every lane.
    #[inline(always)]
    pub fn splat(x: f64) -> Self {
        Lanes([x; W])
    }

    /// `f` lane by lane.
    #[inline(always)]
    pub fn map(self, f: impl Fn(f64) -> f64) -> Self {
        let mut o = self;
        for x in o.0.iter_mut() {
            *x = f(*x);
        }
        o
    }

    #[inline(always)]
    pub fn sqrt(self) -> Self {
        self.map(f64::sqrt)
    }
}

macro_rules! lane_op {
    ($tr:ident, $f:ident, $atr:ident, $af:ident, $op:tt) => {
        impl<const W: usize> $tr for Lanes<W> {
            type Output = Self;
            #[inline(always)]
            fn $f(self, r: Self) -> Self {
                let mut o = self;
                for i in 0..W {
                    o.0[i] = self.0[i] $op r.0[i];
                }
                o
            }
        }
        impl<const W: usize> $tr<f64> for Lanes<W> {
            type Output = Self;
            #[inline(always)]
            fn $f(self, r: f64) -> Self {
                let mut o = self;
                for i in 0..W {
                    o.0[i] = self.0[i] $op r;
                }
                o
            }
        }
        impl<const W: usize> $tr<Lanes<W>> for f64 {
            type Output = Lanes<W>;
            #[inline(always)]
            fn $f(self, r: Lanes<W>) -> Lanes<W> {
                let mut o = r;
                for i in 0..W {
                    o.0[i] = self $op r.0[i];
                }
                o
            }
        }
        impl<const W: usize> $atr for Lanes<W> {
            #[inline(always)]
            fn $af(&mut self, r: Self) {
                for i in 0..W {
                    self.0[i] = self.0[i] $op r.0[i];
                }
            }
        }
        impl<const W: usize> $atr<f64> for Lanes<W> {
            #[inline(always)]
            fn $af(&mut self, r: f64) {
                for i in 0..W {
                    self.0[i] = self.0[i] $op r;
                }
            }
        }
    };
}
lane_op!(Add, add, AddAssign, add_assign, +);
lane_op!(Sub, sub, SubAssign, sub_assign, -);
lane_op!(Mul, mul, MulAssign, mul_assign, *);

impl<const W: usize> Neg for Lanes<W> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        self.map(|x| -x)
    }
}

/// Run `f` compiled for the processor's 256-bit vector registers (AVX) when it has them, else as
/// built (the baseline: 128-bit SSE2 on x86-64). Both give the same bits (see the module docs);
/// only the speed differs. `f` and what it calls must be inlined into it to profit
/// (`#[inline(always)]` on the passes).
#[inline(always)]
pub fn with_wide_registers<R>(f: impl FnOnce() -> R) -> R {
    #[cfg(target_arch = "x86_64")]
    if wide_registers() {
        // SAFETY: the processor has AVX (checked just above), all that `wide` enables.
        return unsafe { wide(f) };
    }
    f()
}

/// Whether the processor has the 256-bit registers (AVX) that [`with_wide_registers`] and block
/// LU's update (`solvers::block_lu`) use.
#[inline(always)]
pub fn wide_registers() -> bool {
    #[cfg(target_arch = "x86_64")]
    return std::arch::is_x86_feature_detected!("avx");
    #[cfg(not(target_arch = "x86_64"))]
    false
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
unsafe fn wide<R>(f: impl FnOnce() -> R) -> R {
    f()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lanes_add_subtract_and_multiply_lane_by_lane() {
        let (a, b) = (Lanes([1.0, 2.0, 3.0, 4.0]), Lanes([0.5, -1.0, 2.0, 8.0]));
        assert_eq!(a + b, Lanes([1.5, 1.0, 5.0, 12.0]));
        assert_eq!(a - b, Lanes([0.5, 3.0, 1.0, -4.0]));
        assert_eq!(a * b, Lanes([0.5, -2.0, 6.0, 32.0]));
        assert_eq!(2.0 * a - a * 0.5, Lanes([1.5, 3.0, 4.5, 6.0]));
        assert_eq!(-Lanes([4.0, 9.0, 0.25, 1.0]).sqrt(), Lanes([-2.0, -3.0, -0.5, -1.0]));
        let mut c = a;
        c += b;
        c -= 1.0;
        c *= Lanes::splat(2.0);
        assert_eq!(c, Lanes([1.0, 0.0, 8.0, 22.0]));
        assert_eq!(with_wide_registers(|| a * b), a * b);
    }
}
