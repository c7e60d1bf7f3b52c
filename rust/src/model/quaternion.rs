//! Hamilton quaternions, scalar last `(x, y, z, w)` as in
//! `scipy.spatial.transform.Rotation`, generic over the scalar type.

use super::Scalar;

/// Hamilton product `p ⊗ q`.
#[inline(always)]
pub fn mul<T: Scalar>(p: &[T; 4], q: &[T; 4]) -> [T; 4] {
    let [px, py, pz, pw] = *p;
    let [qx, qy, qz, qw] = *q;
    [
        pw * qx + px * qw + py * qz - pz * qy,
        pw * qy - px * qz + py * qw + pz * qx,
        pw * qz + px * qy - py * qx + pz * qw,
        pw * qw - px * qx - py * qy - pz * qz,
    ]
}

/// Conjugate `q*`.
#[inline(always)]
pub fn conj<T: Scalar>(q: &[T; 4]) -> [T; 4] {
    [-q[0], -q[1], -q[2], q[3]]
}

/// Pure quaternion `(v, 0)`.
#[inline(always)]
pub fn pure<T: Scalar>(v: &[T]) -> [T; 4] {
    [v[0], v[1], v[2], T::zero()]
}

/// Copy four entries of a slice into an array.
#[inline(always)]
pub fn load<T: Scalar>(s: &[T]) -> [T; 4] {
    [s[0], s[1], s[2], s[3]]
}

/// Rotate `v` by `q`: the vector part of `q ⊗ (v, 0) ⊗ q*` (equals `R(q) v`
/// for unit `q`; scales by `|q|²` otherwise, which keeps the map polynomial).
#[inline(always)]
pub fn rotate<T: Scalar>(q: &[T; 4], v: &[T]) -> [T; 3] {
    let r = mul(&mul(q, &pure(v)), &conj(q));
    [r[0], r[1], r[2]]
}

/// Gradients of `λ · rotate(q, v)`: `(∂/∂q, ∂/∂v) = (−2 λ̃ ⊗ q ⊗ ṽ, rotate(q*, λ))`
/// (for any `q`, unit or not, like [`rotate`]).
#[inline(always)]
pub fn rotate_vjp<T: Scalar>(q: &[T; 4], v: &[T; 3], lambda: &[T; 3]) -> ([T; 4], [T; 3]) {
    let g = mul(&mul(&pure(lambda), q), &pure(v));
    let gq = [g[0] * -2.0, g[1] * -2.0, g[2] * -2.0, g[3] * -2.0];
    (gq, rotate(&conj(q), lambda))
}

/// Euclidean norm of a 4-vector.
#[inline(always)]
pub fn norm(q: &[f64]) -> f64 {
    q.iter().map(|a| a * a).sum::<f64>().sqrt()
}
