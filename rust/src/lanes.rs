//! `P` independent first-order dual numbers stored lane-wise (structure of
//! arrays), so that `P` reverse sweeps run as one and vectorize.
//!
//! The information gradient needs, for each parameter `j`, a reverse sweep
//! differentiated forward in `θ_j` (see [`crate::fisher`]). The sweeps differ in
//! their real parts (each adjoint has its own seed), so a `DualVec` cannot carry
//! them; `Lanes<P>` is lane `j` = the dual number `re[j] + eps[j] ε_j`.

use std::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub, SubAssign};

/// Lane `j` is the dual number `re[j] + eps[j] ε`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lanes<const P: usize> {
    pub re: [f64; P],
    pub eps: [f64; P],
}

impl<const P: usize> Lanes<P> {
    /// The same constant in every lane.
    #[inline(always)]
    pub const fn splat(v: f64) -> Self {
        Self {
            re: [v; P],
            eps: [0.0; P],
        }
    }
}

impl<const P: usize> From<f64> for Lanes<P> {
    #[inline(always)]
    fn from(v: f64) -> Self {
        Self::splat(v)
    }
}

macro_rules! lanewise {
    ($a:ident, $b:ident, |$i:ident| $re:expr, $eps:expr) => {{
        let mut out = Lanes::<P>::splat(0.0);
        for $i in 0..P {
            out.re[$i] = $re;
            out.eps[$i] = $eps;
        }
        out
    }};
}

impl<const P: usize> Add for Lanes<P> {
    type Output = Self;
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        lanewise!(self, o, |i| self.re[i] + o.re[i], self.eps[i] + o.eps[i])
    }
}

impl<const P: usize> Sub for Lanes<P> {
    type Output = Self;
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        lanewise!(self, o, |i| self.re[i] - o.re[i], self.eps[i] - o.eps[i])
    }
}

impl<const P: usize> Mul for Lanes<P> {
    type Output = Self;
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        lanewise!(
            self,
            o,
            |i| self.re[i] * o.re[i],
            self.eps[i] * o.re[i] + self.re[i] * o.eps[i]
        )
    }
}

impl<const P: usize> Div for Lanes<P> {
    type Output = Self;
    #[inline(always)]
    fn div(self, o: Self) -> Self {
        let mut out = Lanes::<P>::splat(0.0);
        for i in 0..P {
            let inv = 1.0 / o.re[i];
            let q = self.re[i] * inv;
            out.re[i] = q;
            out.eps[i] = (self.eps[i] - q * o.eps[i]) * inv;
        }
        out
    }
}

impl<const P: usize> Neg for Lanes<P> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        lanewise!(self, self, |i| -self.re[i], -self.eps[i])
    }
}

impl<const P: usize> Mul<f64> for Lanes<P> {
    type Output = Self;
    #[inline(always)]
    fn mul(self, c: f64) -> Self {
        lanewise!(self, self, |i| self.re[i] * c, self.eps[i] * c)
    }
}

impl<const P: usize> AddAssign for Lanes<P> {
    #[inline(always)]
    fn add_assign(&mut self, o: Self) {
        *self = *self + o;
    }
}

impl<const P: usize> SubAssign for Lanes<P> {
    #[inline(always)]
    fn sub_assign(&mut self, o: Self) {
        *self = *self - o;
    }
}

impl<const P: usize> MulAssign for Lanes<P> {
    #[inline(always)]
    fn mul_assign(&mut self, o: Self) {
        *self = *self * o;
    }
}
