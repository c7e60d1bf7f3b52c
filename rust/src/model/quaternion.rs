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

/// The matrix of `v ↦ rotate(q, v)`, rows first: `|q|² R(q/|q|)`, quadratic in `q`
/// (`R(q)ᵀ` is the matrix of `rotate(q*, ·)`).
#[inline(always)]
pub fn matrix<T: Scalar>(q: &[T; 4]) -> [[T; 3]; 3] {
    let [x, y, z, w] = *q;
    let (xx, yy, zz, ww) = (x * x, y * y, z * z, w * w);
    let (xy, xz, yz, wx, wy, wz) = (x * y, x * z, y * z, w * x, w * y, w * z);
    [
        [ww + xx - yy - zz, (xy - wz) * 2.0, (xz + wy) * 2.0],
        [(xy + wz) * 2.0, ww - xx + yy - zz, (yz - wx) * 2.0],
        [(xz - wy) * 2.0, (yz + wx) * 2.0, ww - xx - yy + zz],
    ]
}

/// `ṽ ⊗ q` for a pure quaternion `ṽ = (v, 0)` (the product without its zero terms).
#[inline(always)]
pub fn pure_mul<T: Scalar>(v: &[T; 3], q: &[T; 4]) -> [T; 4] {
    let [qx, qy, qz, qw] = *q;
    [
        v[0] * qw + v[1] * qz - v[2] * qy,
        -v[0] * qz + v[1] * qw + v[2] * qx,
        v[0] * qy - v[1] * qx + v[2] * qw,
        -(v[0] * qx + v[1] * qy + v[2] * qz),
    ]
}

/// `q ⊗ ṽ` for a pure quaternion `ṽ = (v, 0)` (the product without its zero terms).
#[inline(always)]
pub fn mul_pure<T: Scalar>(q: &[T; 4], v: &[T; 3]) -> [T; 4] {
    let [qx, qy, qz, qw] = *q;
    [
        qw * v[0] + qy * v[2] - qz * v[1],
        qw * v[1] - qx * v[2] + qz * v[0],
        qw * v[2] + qx * v[1] - qy * v[0],
        -(qx * v[0] + qy * v[1] + qz * v[2]),
    ]
}

/// `∂/∂q [λ · rotate(q, v)] = −2 λ̃ ⊗ q ⊗ ṽ` (for any `q`, like [`rotate`]).
#[inline(always)]
pub fn rotate_grad_q<T: Scalar>(q: &[T; 4], v: &[T; 3], lambda: &[T; 3]) -> [T; 4] {
    let g = mul_pure(&pure_mul(lambda, q), v);
    [g[0] * -2.0, g[1] * -2.0, g[2] * -2.0, g[3] * -2.0]
}

/// Euclidean norm of a 4-vector.
#[inline(always)]
pub fn norm(q: &[f64]) -> f64 {
    q.iter().map(|a| a * a).sum::<f64>().sqrt()
}
