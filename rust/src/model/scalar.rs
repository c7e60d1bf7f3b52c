//! The scalar types the models run on, and the elementary functions on them.
//!
//! `f64`, `num-dual` numbers (forward-mode derivatives, the tests' oracle),
//! [`Jet`] (the rollout's wide tangents), [`Lanes`] (batched reverse sweeps) and
//! [`Hyper`] (second-order mixed derivatives). Field arithmetic comes from the
//! operator traits; every smooth elementary function is one [`Scalar::map`] of
//! its value and first two derivatives at the real part, so each scalar type
//! applies the chain rule once, to the order it carries. Piecewise functions
//! (`abs`, `min`, `max`, `sign`, `floor`) branch on the real part; their
//! derivative is the one of the branch taken.

use crate::hyper::Hyper;
use crate::jet::Jet;
use crate::lanes::Lanes;
use num_dual::DualNum;
use std::f64::consts::{FRAC_PI_2, PI};
use std::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub, SubAssign};

/// A number the models can be evaluated on.
pub trait Scalar:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
    + Mul<f64, Output = Self>
    + From<f64>
    + 'static
{
    /// `g(self)` for a scalar function given, at a real point `r`, as
    /// `[g(r), g'(r), g''(r)]` (applied at each lane's real part).
    fn map(self, g: impl Fn(f64) -> [f64; 3]) -> Self;

    /// `if_true` where `pred(re self, re other)`, else `if_false` (lane-wise for
    /// lane types): the branch of a piecewise function.
    fn select(
        self,
        other: Self,
        pred: impl Fn(f64, f64) -> bool,
        if_true: Self,
        if_false: Self,
    ) -> Self;

    #[inline(always)]
    fn zero() -> Self {
        Self::from(0.0)
    }
    #[inline(always)]
    fn recip(self) -> Self {
        Self::from(1.0) / self
    }
    #[inline(always)]
    fn sq(self) -> Self {
        self * self
    }
    fn sin(self) -> Self {
        self.map(|x| {
            let (s, c) = x.sin_cos();
            [s, c, -s]
        })
    }
    fn cos(self) -> Self {
        self.map(|x| {
            let (s, c) = x.sin_cos();
            [c, -s, -c]
        })
    }
    fn tan(self) -> Self {
        self.map(|x| {
            let t = x.tan();
            let d = 1.0 + t * t;
            [t, d, 2.0 * t * d]
        })
    }
    fn exp(self) -> Self {
        self.map(|x| {
            let e = x.exp();
            [e, e, e]
        })
    }
    fn ln(self) -> Self {
        self.map(|x| [x.ln(), 1.0 / x, -1.0 / (x * x)])
    }
    fn log1p(self) -> Self {
        self.map(|x| [x.ln_1p(), 1.0 / (1.0 + x), -1.0 / ((1.0 + x) * (1.0 + x))])
    }
    fn expm1(self) -> Self {
        self.map(|x| [x.exp_m1(), x.exp(), x.exp()])
    }
    fn sqrt(self) -> Self {
        self.map(|x| {
            let s = x.sqrt();
            [s, 0.5 / s, -0.25 / (s * x)]
        })
    }
    fn sinh(self) -> Self {
        self.map(|x| [x.sinh(), x.cosh(), x.sinh()])
    }
    fn cosh(self) -> Self {
        self.map(|x| [x.cosh(), x.sinh(), x.cosh()])
    }
    fn tanh(self) -> Self {
        self.map(|x| {
            let t = x.tanh();
            let d = 1.0 - t * t;
            [t, d, -2.0 * t * d]
        })
    }
    fn asin(self) -> Self {
        self.map(|x| {
            let d = 1.0 - x * x;
            [x.asin(), 1.0 / d.sqrt(), x / (d * d.sqrt())]
        })
    }
    fn acos(self) -> Self {
        self.map(|x| {
            let d = 1.0 - x * x;
            [x.acos(), -1.0 / d.sqrt(), -x / (d * d.sqrt())]
        })
    }
    fn atan(self) -> Self {
        self.map(|x| {
            let d = 1.0 + x * x;
            [x.atan(), 1.0 / d, -2.0 * x / (d * d)]
        })
    }
    fn asinh(self) -> Self {
        self.map(|x| {
            let d = 1.0 + x * x;
            [x.asinh(), 1.0 / d.sqrt(), -x / (d * d.sqrt())]
        })
    }
    fn acosh(self) -> Self {
        self.map(|x| {
            let d = x * x - 1.0;
            [x.acosh(), 1.0 / d.sqrt(), -x / (d * d.sqrt())]
        })
    }
    fn atanh(self) -> Self {
        self.map(|x| {
            let d = 1.0 - x * x;
            [x.atanh(), 1.0 / d, 2.0 * x / (d * d)]
        })
    }
    /// `self^c` for a constant exponent (any sign of `self` for integer `c`).
    fn powf(self, c: f64) -> Self {
        self.map(|x| {
            [
                x.powf(c),
                c * x.powf(c - 1.0),
                c * (c - 1.0) * x.powf(c - 2.0),
            ]
        })
    }
    /// `self^y` with both varying: `exp(y ln self)` (`self > 0`).
    fn pow(self, y: Self) -> Self {
        (y * self.ln()).exp()
    }
    fn abs(self) -> Self {
        self.map(|x| [x.abs(), if x < 0.0 { -1.0 } else { 1.0 }, 0.0])
    }
    /// `-1, 0, 1` (a constant: zero derivative).
    fn sign(self) -> Self {
        self.map(|x| {
            [
                if x > 0.0 {
                    1.0
                } else if x < 0.0 {
                    -1.0
                } else {
                    0.0
                },
                0.0,
                0.0,
            ]
        })
    }
    fn floor(self) -> Self {
        self.map(|x| [x.floor(), 0.0, 0.0])
    }
    fn ceil(self) -> Self {
        self.map(|x| [x.ceil(), 0.0, 0.0])
    }
    fn min(self, o: Self) -> Self {
        self.select(o, |a, b| a <= b, self, o)
    }
    fn max(self, o: Self) -> Self {
        self.select(o, |a, b| a >= b, self, o)
    }
    /// `atan2(self, x)`: `atan(y / x)` (shifted by ±π when `x < 0`) where
    /// `|x| ≥ |y|`, else `±π/2 − atan(x / y)`: each branch is a smooth function
    /// whose ratio stays bounded.
    fn atan2(self, x: Self) -> Self {
        let y = self;
        let by_x = (y / x).atan();
        let shifted = by_x.select(
            y,
            |_, yv| yv >= 0.0,
            by_x + Self::from(PI),
            by_x - Self::from(PI),
        );
        let by_x = x.select(Self::zero(), |xv, _| xv >= 0.0, by_x, shifted);
        let by_y = Self::zero() - (x / y).atan();
        let by_y = y.select(
            Self::zero(),
            |yv, _| yv >= 0.0,
            by_y + Self::from(FRAC_PI_2),
            by_y - Self::from(FRAC_PI_2),
        );
        x.abs().select(y.abs(), |a, b| a >= b, by_x, by_y)
    }
}

/// A factor of a product with a [`Scalar`] `T`: `T` itself, or a [`Fixed`]
/// plain number. A product with a `Fixed` is one multiplication per derivative
/// part, where one with a `T` whose derivative parts are all zero costs two and
/// reads them from memory: the rollout's sweeps that seed no parameter run the
/// model with its parameters fixed.
pub trait Factor<T>: Copy {
    /// `self · t`.
    fn times(self, t: T) -> T;
}

impl<T: Scalar> Factor<T> for T {
    #[inline(always)]
    fn times(self, t: T) -> T {
        self * t
    }
}

/// A plain number as a [`Factor`] of any scalar: constant in every derivative
/// direction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fixed(pub f64);

impl<T: Scalar> Factor<T> for Fixed {
    #[inline(always)]
    fn times(self, t: T) -> T {
        t * self.0
    }
}

impl<T: DualNum<f64> + Copy> Scalar for T {
    /// The second-order Taylor form about the real part: exact for every
    /// `num-dual` type up to second derivatives (the tests' oracles).
    #[inline]
    fn map(self, g: impl Fn(f64) -> [f64; 3]) -> Self {
        let r = self.re();
        let [g0, g1, g2] = g(r);
        let d = self - T::from(r);
        T::from(g0) + d * T::from(g1) + d * d * T::from(0.5 * g2)
    }
    #[inline]
    fn select(self, other: Self, pred: impl Fn(f64, f64) -> bool, t: Self, f: Self) -> Self {
        if pred(self.re(), other.re()) {
            t
        } else {
            f
        }
    }
}

impl<const D: usize> Scalar for Jet<D> {
    #[inline(always)]
    fn map(self, g: impl Fn(f64) -> [f64; 3]) -> Self {
        let [g0, g1, _] = g(self.re);
        let mut out = Jet::constant(g0);
        for i in 0..D {
            out.eps[i] = g1 * self.eps[i];
        }
        out
    }
    #[inline(always)]
    fn select(self, other: Self, pred: impl Fn(f64, f64) -> bool, t: Self, f: Self) -> Self {
        if pred(self.re, other.re) {
            t
        } else {
            f
        }
    }
}

impl<const P: usize> Scalar for Lanes<P> {
    #[inline(always)]
    fn map(self, g: impl Fn(f64) -> [f64; 3]) -> Self {
        let mut out = Lanes::splat(0.0);
        for i in 0..P {
            let [g0, g1, _] = g(self.re[i]);
            out.re[i] = g0;
            out.eps[i] = g1 * self.eps[i];
        }
        out
    }
    #[inline(always)]
    fn select(self, other: Self, pred: impl Fn(f64, f64) -> bool, t: Self, f: Self) -> Self {
        let mut out = f;
        for i in 0..P {
            if pred(self.re[i], other.re[i]) {
                out.re[i] = t.re[i];
                out.eps[i] = t.eps[i];
            }
        }
        out
    }
}

impl<const P: usize, const C: usize> Scalar for Hyper<P, C> {
    #[inline(always)]
    fn map(self, g: impl Fn(f64) -> [f64; 3]) -> Self {
        let [g0, g1, g2] = g(self.re);
        self.chain(g0, g1, g2)
    }
    #[inline(always)]
    fn select(self, other: Self, pred: impl Fn(f64, f64) -> bool, t: Self, f: Self) -> Self {
        if pred(self.re, other.re) {
            t
        } else {
            f
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use num_dual::{Dual64, HyperDual64};

    type Case = (
        &'static str,
        fn(f64) -> bool,
        fn(Dual64) -> Dual64,
        fn(HyperDual64) -> HyperDual64,
    );

    /// Each function on `num-dual`'s own implementation (the oracle), and its domain.
    fn cases() -> Vec<Case> {
        vec![
            ("sin", |_| true, |x| x.sin(), |x| x.sin()),
            ("cos", |_| true, |x| x.cos(), |x| x.cos()),
            ("tan", |x| x.abs() < 1.4, |x| x.tan(), |x| x.tan()),
            ("exp", |_| true, |x| x.exp(), |x| x.exp()),
            ("ln", |x| x > 0.0, |x| x.ln(), |x| x.ln()),
            ("log1p", |x| x > -1.0, |x| x.ln_1p(), |x| x.ln_1p()),
            ("expm1", |_| true, |x| x.exp_m1(), |x| x.exp_m1()),
            ("sqrt", |x| x > 0.0, |x| x.sqrt(), |x| x.sqrt()),
            ("sinh", |_| true, |x| x.sinh(), |x| x.sinh()),
            ("cosh", |_| true, |x| x.cosh(), |x| x.cosh()),
            ("tanh", |_| true, |x| x.tanh(), |x| x.tanh()),
            ("asin", |x| x.abs() < 0.9, |x| x.asin(), |x| x.asin()),
            ("acos", |x| x.abs() < 0.9, |x| x.acos(), |x| x.acos()),
            ("atan", |_| true, |x| x.atan(), |x| x.atan()),
            ("asinh", |_| true, |x| x.asinh(), |x| x.asinh()),
            ("acosh", |x| x > 1.1, |x| x.acosh(), |x| x.acosh()),
            ("atanh", |x| x.abs() < 0.9, |x| x.atanh(), |x| x.atanh()),
            ("powf", |x| x > 0.0, |x| x.powf(2.7), |x| x.powf(2.7)),
        ]
    }

    fn ours<T: Scalar>(name: &str, x: T) -> T {
        match name {
            "sin" => x.sin(),
            "cos" => x.cos(),
            "tan" => x.tan(),
            "exp" => x.exp(),
            "ln" => x.ln(),
            "log1p" => x.log1p(),
            "expm1" => x.expm1(),
            "sqrt" => x.sqrt(),
            "sinh" => x.sinh(),
            "cosh" => x.cosh(),
            "tanh" => x.tanh(),
            "asin" => x.asin(),
            "acos" => x.acos(),
            "atan" => x.atan(),
            "asinh" => x.asinh(),
            "acosh" => x.acosh(),
            "atanh" => x.atanh(),
            "powf" => x.powf(2.7),
            _ => unreachable!(),
        }
    }

    fn close(a: f64, b: f64, what: &str) {
        assert!(
            (a - b).abs() <= 1e-13 * (1.0 + b.abs()),
            "{what}: {a} vs {b}"
        );
    }

    #[test]
    fn elementary_functions_match_num_dual_to_second_order_on_every_scalar_type() {
        for (name, domain, d1, d2) in cases() {
            for &r in &[-1.3, -0.4, 0.3, 0.8, 1.2, 2.5] {
                if !domain(r) {
                    continue;
                }
                let want1 = d1(Dual64::new(r, 1.0));
                let want2 = d2(HyperDual64::new(r, 1.0, 1.0, 0.0));
                let tag = format!("{name}({r})");
                // Jet: value and first derivative
                let j = ours(name, Jet::<2>::variable(r, 1));
                close(j.re, want1.re, &tag);
                close(j.eps[1], want1.eps, &tag);
                assert_eq!(j.eps[0], 0.0);
                // Hyper: the mixed second derivative
                let mut h = Hyper::<1, 1>::constant(r);
                h.a[0] = 1.0;
                h.b[0] = 1.0;
                let h = ours(name, h);
                close(h.ab[0][0], want2.eps1eps2, &tag);
                close(h.a[0], want2.eps1, &tag);
                // Lanes: each lane its own point
                let mut l = Lanes::<2>::splat(r);
                l.eps = [1.0, 2.0];
                let l = ours(name, l);
                close(l.eps[1], 2.0 * want1.eps, &tag);
                // num-dual through the Taylor form, and plain f64
                let t = ours(name, HyperDual64::new(r, 1.0, 1.0, 0.0));
                close(t.eps1eps2, want2.eps1eps2, &tag);
                close(ours(name, r), want1.re, &tag);
            }
        }
    }

    #[test]
    fn atan2_is_right_in_every_quadrant_with_its_gradient() {
        for &(y, x) in &[
            (0.3, 2.0),
            (2.0, 0.3),
            (2.0, -0.3),
            (0.3, -2.0),
            (-0.3, -2.0),
            (-2.0, -0.3),
            (-2.0, 0.3),
            (-0.3, 2.0),
            (1.0, 0.0),
            (-1.0, 0.0),
        ] {
            let v = Jet::<2>::variable(y, 0).atan2(Jet::<2>::variable(x, 1));
            let r2 = x * x + y * y;
            close(v.re, f64::atan2(y, x), "atan2");
            close(v.eps[0], x / r2, "d/dy");
            close(v.eps[1], -y / r2, "d/dx");
        }
    }

    #[test]
    fn piecewise_functions_take_the_branch_of_the_real_part() {
        let a = Jet::<1>::variable(-2.0, 0);
        let b = Jet::<1>::constant(1.0);
        assert_eq!(a.abs().re, 2.0);
        assert_eq!(a.abs().eps[0], -1.0);
        assert_eq!(a.min(b).eps[0], 1.0);
        assert_eq!(a.max(b).eps[0], 0.0);
        assert_eq!(a.sign().re, -1.0);
        assert_eq!(a.sign().eps[0], 0.0);
        let mut l = Lanes::<2>::splat(0.0);
        l.re = [-1.0, 3.0];
        l.eps = [1.0, 1.0];
        let m = l.max(Lanes::splat(1.0));
        assert_eq!((m.re, m.eps), ([1.0, 3.0], [0.0, 1.0]));
    }
}
