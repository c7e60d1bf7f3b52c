//! A nested ("hyper-dual") forward-mode number: `P` inner directions (the
//! parameters `θ`, which carry the sensitivities `φ`), `C` outer directions
//! (states and inputs), and the mixed second derivatives between them.
//!
//! Evaluating the RK4 step on it with `x = x_k + φ_k ε` (inner) and unit seeds on
//! `(x_k, u_k)` (outer) gives in one pass `x_{k+1}` (`re`), `φ_{k+1}` (`a`),
//! `A_k`, `B_k` (`b`) and the Jacobian of the augmented map
//! `φ_{k+1} = A_k φ_k + Θ_k` with respect to `(x_k, u_k)` (`ab`). Products
//! `ε_p ε_q` and `δ_c δ_d` are dropped: only first order in each group is kept.

use std::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub, SubAssign};

/// `re + Σ_p a[p] ε_p + Σ_c b[c] δ_c + Σ_{c,p} ab[c][p] δ_c ε_p`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hyper<const P: usize, const C: usize> {
    pub re: f64,
    pub a: [f64; P],
    pub b: [f64; C],
    pub ab: [[f64; P]; C],
}

impl<const P: usize, const C: usize> Hyper<P, C> {
    /// A constant.
    #[inline(always)]
    pub const fn constant(re: f64) -> Self {
        Self {
            re,
            a: [0.0; P],
            b: [0.0; C],
            ab: [[0.0; P]; C],
        }
    }

    /// `g(self)` for a scalar function with value `g0`, first and second
    /// derivatives `g1`, `g2` at `self.re`.
    #[inline(always)]
    pub fn chain(self, g0: f64, g1: f64, g2: f64) -> Self {
        let mut out = Self::constant(g0);
        for p in 0..P {
            out.a[p] = g1 * self.a[p];
        }
        for c in 0..C {
            out.b[c] = g1 * self.b[c];
            let gb = g2 * self.b[c];
            for p in 0..P {
                out.ab[c][p] = g1 * self.ab[c][p] + gb * self.a[p];
            }
        }
        out
    }
}

impl<const P: usize, const C: usize> From<f64> for Hyper<P, C> {
    #[inline(always)]
    fn from(re: f64) -> Self {
        Self::constant(re)
    }
}

impl<const P: usize, const C: usize> Add for Hyper<P, C> {
    type Output = Self;
    #[inline(always)]
    fn add(mut self, o: Self) -> Self {
        self.re += o.re;
        for p in 0..P {
            self.a[p] += o.a[p];
        }
        for c in 0..C {
            self.b[c] += o.b[c];
            for p in 0..P {
                self.ab[c][p] += o.ab[c][p];
            }
        }
        self
    }
}

impl<const P: usize, const C: usize> Sub for Hyper<P, C> {
    type Output = Self;
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        self + (-o)
    }
}

impl<const P: usize, const C: usize> Mul for Hyper<P, C> {
    type Output = Self;
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        let mut out = Self::constant(self.re * o.re);
        for p in 0..P {
            out.a[p] = self.a[p] * o.re + self.re * o.a[p];
        }
        for c in 0..C {
            out.b[c] = self.b[c] * o.re + self.re * o.b[c];
            let (sb, ob) = (self.b[c], o.b[c]);
            for p in 0..P {
                out.ab[c][p] =
                    self.ab[c][p] * o.re + self.re * o.ab[c][p] + self.a[p] * ob + sb * o.a[p];
            }
        }
        out
    }
}

impl<const P: usize, const C: usize> Div for Hyper<P, C> {
    type Output = Self;
    #[inline(always)]
    fn div(self, o: Self) -> Self {
        let inv = 1.0 / o.re;
        self * o.chain(inv, -inv * inv, 2.0 * inv * inv * inv)
    }
}

impl<const P: usize, const C: usize> Neg for Hyper<P, C> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        self * -1.0
    }
}

impl<const P: usize, const C: usize> Mul<f64> for Hyper<P, C> {
    type Output = Self;
    #[inline(always)]
    fn mul(mut self, s: f64) -> Self {
        self.re *= s;
        for p in 0..P {
            self.a[p] *= s;
        }
        for c in 0..C {
            self.b[c] *= s;
            for p in 0..P {
                self.ab[c][p] *= s;
            }
        }
        self
    }
}

impl<const P: usize, const C: usize> AddAssign for Hyper<P, C> {
    #[inline(always)]
    fn add_assign(&mut self, o: Self) {
        *self = *self + o;
    }
}

impl<const P: usize, const C: usize> SubAssign for Hyper<P, C> {
    #[inline(always)]
    fn sub_assign(&mut self, o: Self) {
        *self = *self - o;
    }
}

impl<const P: usize, const C: usize> MulAssign for Hyper<P, C> {
    #[inline(always)]
    fn mul_assign(&mut self, o: Self) {
        *self = *self * o;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `g(x, y) = x y / (x + y) − x` with `x` inner and `y` outer: value, both
    /// first derivatives and the mixed second derivative against the closed form.
    #[test]
    fn mixed_second_derivative_matches_closed_form() {
        let (x0, y0) = (0.7, -1.3);
        let mut x = Hyper::<1, 1>::constant(x0);
        x.a[0] = 1.0;
        let mut y = Hyper::<1, 1>::constant(y0);
        y.b[0] = 1.0;
        let g = x * y / (x + y) - x;
        let s = x0 + y0;
        assert!((g.re - (x0 * y0 / s - x0)).abs() < 1e-14);
        assert!((g.a[0] - (y0 * y0 / (s * s) - 1.0)).abs() < 1e-14);
        assert!((g.b[0] - x0 * x0 / (s * s)).abs() < 1e-14);
        assert!((g.ab[0][0] - 2.0 * x0 * y0 / (s * s * s)).abs() < 1e-13);
    }
}
