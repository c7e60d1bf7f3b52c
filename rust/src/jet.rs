//! A forward-mode dual number with `D` derivative directions stored flat
//! (`re` and `[f64; D]`), for the wide Jacobian kernel (the rollout): no
//! optional derivative and no branch per operation, so that the tangent lanes
//! vectorize. `num-dual`'s `DualVec` (an `Option<SVector>` derivative) remains
//! the independent oracle in the tests.

use std::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub, SubAssign};

/// `re + Σ_i eps[i] ε_i`, `ε_i ε_j = 0`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Jet<const D: usize> {
    pub re: f64,
    pub eps: [f64; D],
}

impl<const D: usize> Jet<D> {
    /// A constant.
    #[inline(always)]
    pub const fn constant(re: f64) -> Self {
        Self { re, eps: [0.0; D] }
    }
    /// The variable `re`, seeded in direction `i`.
    #[inline(always)]
    pub fn variable(re: f64, i: usize) -> Self {
        let mut eps = [0.0; D];
        eps[i] = 1.0;
        Self { re, eps }
    }
}

impl<const D: usize> From<f64> for Jet<D> {
    #[inline(always)]
    fn from(re: f64) -> Self {
        Self::constant(re)
    }
}

impl<const D: usize> Add for Jet<D> {
    type Output = Self;
    #[inline(always)]
    fn add(mut self, o: Self) -> Self {
        self.re += o.re;
        for i in 0..D {
            self.eps[i] += o.eps[i];
        }
        self
    }
}

impl<const D: usize> Sub for Jet<D> {
    type Output = Self;
    #[inline(always)]
    fn sub(mut self, o: Self) -> Self {
        self.re -= o.re;
        for i in 0..D {
            self.eps[i] -= o.eps[i];
        }
        self
    }
}

impl<const D: usize> Mul for Jet<D> {
    type Output = Self;
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        let mut eps = [0.0; D];
        for i in 0..D {
            eps[i] = self.eps[i] * o.re + o.eps[i] * self.re;
        }
        Self {
            re: self.re * o.re,
            eps,
        }
    }
}

impl<const D: usize> Div for Jet<D> {
    type Output = Self;
    #[inline(always)]
    fn div(self, o: Self) -> Self {
        let inv = 1.0 / o.re;
        let re = self.re * inv;
        let mut eps = [0.0; D];
        for i in 0..D {
            eps[i] = (self.eps[i] - re * o.eps[i]) * inv;
        }
        Self { re, eps }
    }
}

impl<const D: usize> Neg for Jet<D> {
    type Output = Self;
    #[inline(always)]
    fn neg(mut self) -> Self {
        self.re = -self.re;
        for i in 0..D {
            self.eps[i] = -self.eps[i];
        }
        self
    }
}

impl<const D: usize> Mul<f64> for Jet<D> {
    type Output = Self;
    #[inline(always)]
    fn mul(mut self, c: f64) -> Self {
        self.re *= c;
        for i in 0..D {
            self.eps[i] *= c;
        }
        self
    }
}

impl<const D: usize> AddAssign for Jet<D> {
    #[inline(always)]
    fn add_assign(&mut self, o: Self) {
        *self = *self + o;
    }
}

impl<const D: usize> SubAssign for Jet<D> {
    #[inline(always)]
    fn sub_assign(&mut self, o: Self) {
        *self = *self - o;
    }
}

impl<const D: usize> MulAssign for Jet<D> {
    #[inline(always)]
    fn mul_assign(&mut self, o: Self) {
        *self = *self * o;
    }
}
