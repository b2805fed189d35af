//! Second-order forward-mode automatic differentiation for the rod's per-vertex energies.
//!
//! A [`Dual2`] carries a value `f`, its gradient `∇f` and its Hessian `∇²f` over `N` local
//! variables. Each elementary operation applies the chain rule
//! `∇φ(a) = φ′∇a`, `∇²φ(a) = φ′∇²a + φ″∇a∇aᵀ` (and the two-argument form for `·`, `atan2`),
//! so the Hessian is exact (to round-off) and exactly symmetric. Energies are written once,
//! generic over [`Scalar`], and evaluated in `f64` (potential) or `Dual2` (force, stiffness).

use std::ops::{Add, Mul, Neg, Sub};

/// The numbers a rod energy is written in.
pub trait Scalar: Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Neg<Output = Self> {
    fn cst(x: f64) -> Self;
    fn value(&self) -> f64;
    fn recip(self) -> Self;
    fn sqrt(self) -> Self;
    fn sin(self) -> Self;
    fn cos(self) -> Self;
    /// `atan2(self, x)`, the angle of `(x, self)`.
    fn atan2(self, x: Self) -> Self;
    fn scale(self, s: f64) -> Self {
        self * Self::cst(s)
    }
    fn div(self, d: Self) -> Self {
        self * d.recip()
    }
}

impl Scalar for f64 {
    fn cst(x: f64) -> f64 {
        x
    }
    fn value(&self) -> f64 {
        *self
    }
    fn recip(self) -> f64 {
        1.0 / self
    }
    fn sqrt(self) -> f64 {
        f64::sqrt(self)
    }
    fn sin(self) -> f64 {
        f64::sin(self)
    }
    fn cos(self) -> f64 {
        f64::cos(self)
    }
    fn atan2(self, x: f64) -> f64 {
        f64::atan2(self, x)
    }
    fn scale(self, s: f64) -> f64 {
        self * s
    }
}

/// Value, gradient and Hessian over `N` variables.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dual2<const N: usize> {
    pub v: f64,
    pub g: [f64; N],
    pub h: [[f64; N]; N],
}

impl<const N: usize> Dual2<N> {
    /// The independent variable `k` with value `v`.
    pub fn var(v: f64, k: usize) -> Self {
        let mut d = Self::cst(v);
        d.g[k] = 1.0;
        d
    }

    /// `φ(self)` given `φ, φ′, φ″` at the value.
    fn chain(self, f: f64, d1: f64, d2: f64) -> Self {
        let mut out = Self { v: f, g: [0.0; N], h: [[0.0; N]; N] };
        for r in 0..N {
            out.g[r] = d1 * self.g[r];
            for c in 0..N {
                out.h[r][c] = d1 * self.h[r][c] + d2 * self.g[r] * self.g[c];
            }
        }
        out
    }
}

impl<const N: usize> Add for Dual2<N> {
    type Output = Self;
    fn add(mut self, b: Self) -> Self {
        self.v += b.v;
        for r in 0..N {
            self.g[r] += b.g[r];
            for c in 0..N {
                self.h[r][c] += b.h[r][c];
            }
        }
        self
    }
}

impl<const N: usize> Sub for Dual2<N> {
    type Output = Self;
    fn sub(mut self, b: Self) -> Self {
        self.v -= b.v;
        for r in 0..N {
            self.g[r] -= b.g[r];
            for c in 0..N {
                self.h[r][c] -= b.h[r][c];
            }
        }
        self
    }
}

impl<const N: usize> Neg for Dual2<N> {
    type Output = Self;
    fn neg(self) -> Self {
        self.chain(-self.v, -1.0, 0.0)
    }
}

impl<const N: usize> Mul for Dual2<N> {
    type Output = Self;
    fn mul(self, b: Self) -> Self {
        let mut out = Self { v: self.v * b.v, g: [0.0; N], h: [[0.0; N]; N] };
        for r in 0..N {
            out.g[r] = self.v * b.g[r] + b.v * self.g[r];
            for c in 0..N {
                out.h[r][c] = self.v * b.h[r][c] + b.v * self.h[r][c] + (self.g[r] * b.g[c] + b.g[r] * self.g[c]);
            }
        }
        out
    }
}

impl<const N: usize> Scalar for Dual2<N> {
    fn cst(x: f64) -> Self {
        Self { v: x, g: [0.0; N], h: [[0.0; N]; N] }
    }
    fn value(&self) -> f64 {
        self.v
    }
    fn scale(self, s: f64) -> Self {
        self.chain(s * self.v, s, 0.0)
    }
    fn recip(self) -> Self {
        let r = 1.0 / self.v;
        self.chain(r, -r * r, 2.0 * r * r * r)
    }
    fn sqrt(self) -> Self {
        let s = self.v.sqrt();
        self.chain(s, 0.5 / s, -0.25 / (s * self.v))
    }
    fn sin(self) -> Self {
        let (s, c) = self.v.sin_cos();
        self.chain(s, c, -s)
    }
    fn cos(self) -> Self {
        let (s, c) = self.v.sin_cos();
        self.chain(c, -s, -c)
    }
    fn atan2(self, x: Self) -> Self {
        // φ(y, x) = atan2(y, x): φ_y = x/r², φ_x = −y/r², φ_yy = −2xy/r⁴ = −φ_xx, φ_xy = (y² − x²)/r⁴.
        let (yv, xv) = (self.v, x.v);
        let r2 = xv * xv + yv * yv;
        let r4 = r2 * r2;
        let (fy, fx) = (xv / r2, -yv / r2);
        let (fyy, fxx, fxy) = (-2.0 * xv * yv / r4, 2.0 * xv * yv / r4, (yv * yv - xv * xv) / r4);
        let mut out = Self { v: yv.atan2(xv), g: [0.0; N], h: [[0.0; N]; N] };
        for r in 0..N {
            out.g[r] = fy * self.g[r] + fx * x.g[r];
            for c in 0..N {
                out.h[r][c] = fy * self.h[r][c]
                    + fx * x.h[r][c]
                    + fyy * self.g[r] * self.g[c]
                    + fxx * x.g[r] * x.g[c]
                    + fxy * (self.g[r] * x.g[c] + x.g[r] * self.g[c]);
            }
        }
        out
    }
}

/// A 3-vector of scalars (just what the rod geometry needs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct V3<T>(pub [T; 3]);

impl<T: Scalar> V3<T> {
    pub fn cst(a: [f64; 3]) -> Self {
        V3([T::cst(a[0]), T::cst(a[1]), T::cst(a[2])])
    }
    pub fn dot(&self, b: &Self) -> T {
        self.0[0] * b.0[0] + self.0[1] * b.0[1] + self.0[2] * b.0[2]
    }
    pub fn cross(&self, b: &Self) -> Self {
        let (a, b) = (&self.0, &b.0);
        V3([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])
    }
    pub fn mul(&self, s: T) -> Self {
        V3([self.0[0] * s, self.0[1] * s, self.0[2] * s])
    }
    pub fn add(&self, b: &Self) -> Self {
        V3([self.0[0] + b.0[0], self.0[1] + b.0[1], self.0[2] + b.0[2]])
    }
    pub fn sub(&self, b: &Self) -> Self {
        V3([self.0[0] - b.0[0], self.0[1] - b.0[1], self.0[2] - b.0[2]])
    }
    pub fn norm(&self) -> T {
        self.dot(self).sqrt()
    }
    pub fn unit(&self) -> Self {
        self.mul(self.norm().recip())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn second_derivatives_of_a_composite_match_the_closed_form() {
        // f(x, y) = sin(x·y) + atan2(y, x)·√x at (0.7, −0.4).
        let (x0, y0) = (0.7, -0.4);
        let f = |x: Dual2<2>, y: Dual2<2>| (x * y).sin() + y.atan2(x) * x.sqrt();
        let d = f(Dual2::var(x0, 0), Dual2::var(y0, 1));
        let fe = |x: f64, y: f64| (x * y).sin() + y.atan2(x) * x.sqrt();
        let e = 1e-4;
        let fxx = (fe(x0 + e, y0) - 2.0 * fe(x0, y0) + fe(x0 - e, y0)) / (e * e);
        let fxy = (fe(x0 + e, y0 + e) - fe(x0 + e, y0 - e) - fe(x0 - e, y0 + e) + fe(x0 - e, y0 - e)) / (4.0 * e * e);
        let fy = (fe(x0, y0 + e) - fe(x0, y0 - e)) / (2.0 * e);
        assert!((d.v - fe(x0, y0)).abs() < 1e-15);
        assert!((d.g[1] - fy).abs() < 1e-7, "{} {fy}", d.g[1]);
        assert!((d.h[0][0] - fxx).abs() < 1e-5, "{} {fxx}", d.h[0][0]);
        assert!((d.h[0][1] - fxy).abs() < 1e-5 && d.h[0][1] == d.h[1][0]);
    }
}
