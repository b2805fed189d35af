//! First-order forward-mode dual numbers over any scalar, `Dual<S, K> = a + Σₖ aₖ·εₖ`
//! (`εₖ·εₗ = 0`), so that nesting gives higher derivatives: `Dual<Dual<f64, 1>, 1>` seeded with
//! the same direction `v` at both levels carries `f`, `D_v f` and `D_v² f` (the ε₁ε₂ part).
//! Each operation applies the chain rule `φ(a + Σaₖεₖ) = φ(a) + φ′(a)·Σaₖεₖ`.

use crate::linalg::dual::Scalar;
use std::ops::{Add, Mul, Neg, Sub};

/// Value and `K` first partials, each itself a scalar `S`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dual<S, const K: usize> {
    pub v: S,
    pub d: [S; K],
}

impl<S: Scalar, const K: usize> Dual<S, K> {
    /// The variable `k` with value `v` (unit partial `k`).
    pub fn var(v: S, k: usize) -> Self {
        let mut d = [S::cst(0.0); K];
        d[k] = S::cst(1.0);
        Dual { v, d }
    }
    /// A value with given partials.
    pub fn new(v: S, d: [S; K]) -> Self {
        Dual { v, d }
    }
    /// A constant (zero partials) of scalar value `v`.
    pub fn lift(v: S) -> Self {
        Dual { v, d: [S::cst(0.0); K] }
    }
    /// `φ(self)` from `φ(v)` and `φ′(v)`.
    fn chain(self, f: S, d1: S) -> Self {
        Dual { v: f, d: self.d.map(|x| d1 * x) }
    }
}

impl<S: Scalar, const K: usize> Add for Dual<S, K> {
    type Output = Self;
    fn add(self, b: Self) -> Self {
        let mut d = self.d;
        for (x, y) in d.iter_mut().zip(b.d) {
            *x = *x + y;
        }
        Dual { v: self.v + b.v, d }
    }
}

impl<S: Scalar, const K: usize> Sub for Dual<S, K> {
    type Output = Self;
    fn sub(self, b: Self) -> Self {
        let mut d = self.d;
        for (x, y) in d.iter_mut().zip(b.d) {
            *x = *x - y;
        }
        Dual { v: self.v - b.v, d }
    }
}

impl<S: Scalar, const K: usize> Neg for Dual<S, K> {
    type Output = Self;
    fn neg(self) -> Self {
        Dual { v: -self.v, d: self.d.map(|x| -x) }
    }
}

impl<S: Scalar, const K: usize> Mul for Dual<S, K> {
    type Output = Self;
    fn mul(self, b: Self) -> Self {
        let mut d = self.d;
        for (x, y) in d.iter_mut().zip(b.d) {
            *x = *x * b.v + self.v * y;
        }
        Dual { v: self.v * b.v, d }
    }
}

impl<S: Scalar, const K: usize> Scalar for Dual<S, K> {
    fn cst(x: f64) -> Self {
        Dual::lift(S::cst(x))
    }
    fn value(&self) -> f64 {
        self.v.value()
    }
    fn scale(self, s: f64) -> Self {
        Dual { v: self.v.scale(s), d: self.d.map(|x| x.scale(s)) }
    }
    fn recip(self) -> Self {
        let r = self.v.recip();
        self.chain(r, -(r * r))
    }
    fn sqrt(self) -> Self {
        let s = self.v.sqrt();
        self.chain(s, s.recip().scale(0.5))
    }
    fn sin(self) -> Self {
        self.chain(self.v.sin(), self.v.cos())
    }
    fn cos(self) -> Self {
        self.chain(self.v.cos(), -self.v.sin())
    }
    fn atan2(self, x: Self) -> Self {
        let r2 = (x.v * x.v + self.v * self.v).recip();
        let mut d = self.d;
        for (k, dk) in d.iter_mut().enumerate() {
            *dk = (x.v * self.d[k] - self.v * x.d[k]) * r2;
        }
        Dual { v: self.v.atan2(x.v), d }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nested_duals_give_the_second_directional_derivative() {
        // f(x) = sin(x)·√x: f′ = cos x·√x + sin x/(2√x), f″ = −sin x·√x + cos x/√x − sin x/(4x^{3/2}).
        let (x, v) = (0.7f64, 1.3f64);
        let inner = Dual::<f64, 1>::new(x, [v]);
        let a = Dual::<Dual<f64, 1>, 1>::new(inner, [Dual::new(v, [0.0])]);
        let f = a.sin() * a.sqrt();
        let d1 = x.cos() * x.sqrt() + x.sin() / (2.0 * x.sqrt());
        let d2 = -x.sin() * x.sqrt() + x.cos() / x.sqrt() - x.sin() / (4.0 * x.powf(1.5));
        assert!((f.v.v - x.sin() * x.sqrt()).abs() < 1e-15);
        assert!((f.d[0].v - v * d1).abs() < 1e-14 && (f.v.d[0] - v * d1).abs() < 1e-14);
        assert!((f.d[0].d[0] - v * v * d2).abs() < 1e-13, "{} {}", f.d[0].d[0], v * v * d2);
        let q = Dual::<f64, 2>::var(0.3, 0).atan2(Dual::var(-0.8, 1));
        let r2 = 0.3f64 * 0.3 + 0.8 * 0.8;
        assert!((q.d[0] - (-0.8) / r2).abs() < 1e-15 && (q.d[1] + 0.3 / r2).abs() < 1e-15);
    }
}
