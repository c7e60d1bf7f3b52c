//! Small 3-vector and symmetric 3×3 operations, generic over the scalar type.
//!
//! A symmetric matrix is stored by its six entries `[xx, yy, zz, xy, xz, yz]`
//! (the order of the inertia parameters of [`super::RigidBody6Full`]).

use super::scalar::Factor;
use super::Scalar;

/// Copy three entries of a slice into an array.
#[inline(always)]
pub fn load3<T: Scalar>(s: &[T]) -> [T; 3] {
    [s[0], s[1], s[2]]
}

/// Cross product `a × b`.
#[inline(always)]
pub fn cross<T: Scalar>(a: &[T; 3], b: &[T; 3]) -> [T; 3] {
    factor_cross(a, b)
}

/// `a × b` with the factors `a` on the left (see [`Factor`]).
#[inline(always)]
pub fn factor_cross<T: Scalar, P: Factor<T>>(a: &[P; 3], b: &[T; 3]) -> [T; 3] {
    [
        a[1].times(b[2]) - a[2].times(b[1]),
        a[2].times(b[0]) - a[0].times(b[2]),
        a[0].times(b[1]) - a[1].times(b[0]),
    ]
}

/// `a × b` with the factors `b` on the right.
#[inline(always)]
pub fn cross_factor<T: Scalar, P: Factor<T>>(a: &[T; 3], b: &[P; 3]) -> [T; 3] {
    [
        b[2].times(a[1]) - b[1].times(a[2]),
        b[0].times(a[2]) - b[2].times(a[0]),
        b[1].times(a[0]) - b[0].times(a[1]),
    ]
}

/// `a + b`.
#[inline(always)]
pub fn add<T: Scalar>(a: &[T; 3], b: &[T; 3]) -> [T; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// `a − b`.
#[inline(always)]
pub fn sub<T: Scalar>(a: &[T; 3], b: &[T; 3]) -> [T; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// `−a`.
#[inline(always)]
pub fn neg<T: Scalar>(a: &[T; 3]) -> [T; 3] {
    [-a[0], -a[1], -a[2]]
}

/// `a · b`.
#[inline(always)]
pub fn dot<T: Scalar>(a: &[T; 3], b: &[T; 3]) -> T {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// `S w` for a symmetric `S = [xx, yy, zz, xy, xz, yz]`.
#[inline(always)]
pub fn sym_mul<T: Scalar>(s: &[T; 6], w: &[T; 3]) -> [T; 3] {
    factor_sym_mul(s, w)
}

/// [`sym_mul`] with the entries of `S` factors (see [`Factor`]).
#[inline(always)]
pub fn factor_sym_mul<T: Scalar, P: Factor<T>>(s: &[P; 6], w: &[T; 3]) -> [T; 3] {
    let [xx, yy, zz, xy, xz, yz] = *s;
    [
        xx.times(w[0]) + xy.times(w[1]) + xz.times(w[2]),
        xy.times(w[0]) + yy.times(w[1]) + yz.times(w[2]),
        xz.times(w[0]) + yz.times(w[1]) + zz.times(w[2]),
    ]
}

/// The adjugate of a symmetric `S` (same layout) and the reciprocal of its
/// determinant: no branches, so every scalar type differentiates the same
/// expression.
#[inline(always)]
fn sym_adjugate<T: Scalar>(s: &[T; 6]) -> ([T; 6], T) {
    let [xx, yy, zz, xy, xz, yz] = *s;
    let a00 = yy * zz - yz * yz;
    let a01 = xz * yz - xy * zz;
    let a02 = xy * yz - xz * yy;
    let adj = [
        a00,
        xx * zz - xz * xz,
        xx * yy - xy * xy,
        a01,
        a02,
        xy * xz - xx * yz,
    ];
    (adj, (xx * a00 + xy * a01 + xz * a02).recip())
}

/// `S⁻¹ b` for a symmetric `S` (adjugate over determinant).
#[inline(always)]
pub fn sym_solve<T: Scalar>(s: &[T; 6], b: &[T; 3]) -> [T; 3] {
    let (adj, inv_det) = sym_adjugate(s);
    sym_mul(&adj, b).map(|v| v * inv_det)
}

/// `S⁻¹` of a symmetric `S`, in the same layout (adjugate over determinant).
#[inline(always)]
pub fn sym_inverse<T: Scalar>(s: &[T; 6]) -> [T; 6] {
    let (adj, inv_det) = sym_adjugate(s);
    adj.map(|v| v * inv_det)
}

/// Gradient of `aᵀ S b` in the six entries of a symmetric `S`: the matrix
/// gradient `a bᵀ` with each off-diagonal entry collecting both of its
/// positions, `(i, j)` and `(j, i)`.
#[inline(always)]
pub fn sym_outer<T: Scalar>(a: &[T; 3], b: &[T; 3]) -> [T; 6] {
    [
        a[0] * b[0],
        a[1] * b[1],
        a[2] * b[2],
        a[0] * b[1] + a[1] * b[0],
        a[0] * b[2] + a[2] * b[0],
        a[1] * b[2] + a[2] * b[1],
    ]
}

/// `R v` for a 3×3 matrix given by rows.
#[inline(always)]
pub fn mat_mul<T: Scalar>(r: &[[T; 3]; 3], v: &[T; 3]) -> [T; 3] {
    [dot(&r[0], v), dot(&r[1], v), dot(&r[2], v)]
}

/// `Rᵀ v` for a 3×3 matrix given by rows.
#[inline(always)]
pub fn mat_t_mul<T: Scalar>(r: &[[T; 3]; 3], v: &[T; 3]) -> [T; 3] {
    [
        r[0][0] * v[0] + r[1][0] * v[1] + r[2][0] * v[2],
        r[0][1] * v[0] + r[1][1] * v[1] + r[2][1] * v[2],
        r[0][2] * v[0] + r[1][2] * v[1] + r[2][2] * v[2],
    ]
}
