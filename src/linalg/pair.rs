//! Numbers for the elimination kernels of the direct solvers: `f64` for one dependency chain,
//! [`Pair`] for two independent chains (top-down and bottom-up) in the two lanes of one SSE2
//! register. A factorisation is one long chain of dependent pivots, so two chains side by side
//! cost about as much as one.

/// A number the kernels run on: `f64` for one chain, [`Pair`] for two chains in the two lanes
/// of one SIMD register.
pub(crate) trait Lane:
    Copy + std::ops::Mul<Output = Self> + std::ops::Sub<Output = Self> + std::ops::Add<Output = Self>
{
    const ZERO: Self;
    fn recip(self) -> Self;
    /// The first lane whose value is not a valid pivot (positive and finite), with that value.
    fn bad_pivot(self) -> Option<(usize, f64)>;
}

impl Lane for f64 {
    const ZERO: f64 = 0.0;
    #[inline(always)]
    fn recip(self) -> f64 {
        1.0 / self
    }
    #[inline(always)]
    fn bad_pivot(self) -> Option<(usize, f64)> {
        (!(self > 0.0 && self.is_finite())).then_some((0, self))
    }
}

/// Two chains' numbers side by side: lane 0 the top chain, lane 1 the bottom chain. Plain
/// element-wise arithmetic, which the compiler maps to packed SSE2 instructions.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[repr(C, align(16))]
pub(crate) struct Pair(pub [f64; 2]);

impl std::ops::Mul for Pair {
    type Output = Pair;
    #[inline(always)]
    fn mul(self, o: Pair) -> Pair {
        Pair([self.0[0] * o.0[0], self.0[1] * o.0[1]])
    }
}
impl std::ops::Sub for Pair {
    type Output = Pair;
    #[inline(always)]
    fn sub(self, o: Pair) -> Pair {
        Pair([self.0[0] - o.0[0], self.0[1] - o.0[1]])
    }
}
impl std::ops::Add for Pair {
    type Output = Pair;
    #[inline(always)]
    fn add(self, o: Pair) -> Pair {
        Pair([self.0[0] + o.0[0], self.0[1] + o.0[1]])
    }
}
impl Lane for Pair {
    const ZERO: Pair = Pair([0.0; 2]);
    #[inline(always)]
    fn recip(self) -> Pair {
        Pair([1.0 / self.0[0], 1.0 / self.0[1]])
    }
    #[inline(always)]
    fn bad_pivot(self) -> Option<(usize, f64)> {
        let ok = |d: f64| d > 0.0 && d.is_finite();
        if ok(self.0[0]) & ok(self.0[1]) {
            None
        } else if !ok(self.0[0]) {
            Some((0, self.0[0]))
        } else {
            Some((1, self.0[1]))
        }
    }
}

/// `[f(0), …, f(N − 1)]` by a plain loop. `std::array::from_fn` calls its closure through an
/// iterator adaptor that the optimiser does not always inline into these kernels: measured on
/// chain-1000, the block-tridiagonal factorisation went 15 → 20 µs and its solve 5 → 17 µs when
/// an unrelated change moved it to another codegen unit.
#[inline(always)]
pub(crate) fn build<T: Lane, const N: usize>(mut f: impl FnMut(usize) -> T) -> [T; N] {
    let mut out = [T::ZERO; N];
    for (i, o) in out.iter_mut().enumerate() {
        *o = f(i);
    }
    out
}
