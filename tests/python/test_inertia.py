"""Inertial parameters: layout conversions, physical consistency, and rigid unions checked
against point-mass clouds summed directly."""

from __future__ import annotations

import numpy as np
import pytest

import fimrs
from fimrs import inertia


def cloud(seed: int, n: int = 40) -> tuple[np.ndarray, np.ndarray]:
    """Point masses ``(masses (n,), positions (n, 3))`` in body axes about O."""
    rng = np.random.default_rng(seed)
    return rng.uniform(0.1, 2.0, n), rng.normal(size=(n, 3)) * [0.5, 0.3, 0.2] + [0.2, -0.1, 0.3]


def cloud_tensor(m: np.ndarray, r: np.ndarray, about: np.ndarray) -> np.ndarray:
    """∑ m (|d|² 1 - d dᵀ) with d = r - about."""
    d = r - about
    return np.einsum(
        "i,ijk->jk", m, np.einsum("ij,ij->i", d, d)[:, None, None] * np.eye(3)
    ) - np.einsum("i,ij,ik->jk", m, d, d)


def cloud_theta(m: np.ndarray, r: np.ndarray) -> np.ndarray:
    """The full layout of a point cloud, computed directly."""
    M = m.sum()
    c = (m[:, None] * r).sum(axis=0) / M
    I_C = cloud_tensor(m, r, c)
    return np.concatenate([[M], c, inertia.tensor_entries(I_C)])


def random_theta(seed: int) -> np.ndarray:
    return cloud_theta(*cloud(seed))


def test_exported_from_fimrs() -> None:
    assert fimrs.inertia is inertia
    assert "inertia" in fimrs.__all__
    for name in inertia.__all__:
        assert hasattr(inertia, name)


@pytest.mark.parametrize("seed", range(5))
def test_round_trips(seed: int) -> None:
    th = random_theta(seed)
    assert np.abs(th[7:]).max() > 1e-3 and np.abs(th[1:4]).max() > 1e-2  # generic
    np.testing.assert_allclose(inertia.from_linear(inertia.to_linear(th)), th, rtol=0, atol=1e-12)
    J = inertia.pseudo_inertia(th)
    np.testing.assert_allclose(inertia.from_pseudo_inertia(J), th, rtol=0, atol=1e-12)
    np.testing.assert_allclose(J, J.T, rtol=0, atol=0)


def test_linear_and_pseudo_inertia_match_the_cloud() -> None:
    m, r = cloud(7)
    th = cloud_theta(m, r)
    pi = inertia.to_linear(th)
    I_O = cloud_tensor(m, r, np.zeros(3))
    np.testing.assert_allclose(pi[0], m.sum(), rtol=1e-14)
    np.testing.assert_allclose(pi[1:4], (m[:, None] * r).sum(axis=0), rtol=1e-13)
    np.testing.assert_allclose(pi[4:], inertia.tensor_entries(I_O), rtol=0, atol=1e-12)
    J = inertia.pseudo_inertia(th)
    np.testing.assert_allclose(J[:3, :3], np.einsum("i,ij,ik->jk", m, r, r), atol=1e-12)
    np.testing.assert_allclose(J[3, 3], m.sum())
    np.testing.assert_allclose(inertia.inertia_tensor(th), cloud_tensor(m, r, th[1:4]), atol=1e-12)


def test_known_cases() -> None:
    # a solid box 2 x 1 x 0.5 m of 12 kg, CoM at (1, 0, 0)
    m, a, b, c = 12.0, 2.0, 1.0, 0.5
    Ic = m / 12 * np.array([b * b + c * c, a * a + c * c, a * a + b * b])
    th = np.concatenate([[m, 1.0, 0.0, 0.0], Ic, np.zeros(3)])
    pi = inertia.to_linear(th)
    # parallel axis: the offset along x adds m d² to Iyy and Izz only
    np.testing.assert_allclose(pi[4:7], Ic + m * np.array([0.0, 1.0, 1.0]))
    np.testing.assert_allclose(pi[7:], 0.0)
    assert inertia.is_physical(th)
    # a point mass has a singular pseudo-inertia; a thin rod too
    assert not inertia.is_physical([1.0, 0.5, 0, 0, 0, 0, 0, 0, 0, 0])
    assert not inertia.is_physical([1.0, 0, 0, 0, 0.0, 1.0, 1.0, 0, 0, 0])
    # triangle inequality violated
    assert not inertia.is_physical([1.0, 0, 0, 0, 1.0, 1.0, 3.0, 0, 0, 0])
    np.testing.assert_array_equal(
        inertia.full_from_principal([9.7, 7.0, 7.0, 10.0]), [9.7, 0, 0, 0, 7, 7, 10, 0, 0, 0]
    )
    np.testing.assert_array_equal(
        inertia.inertia_tensor([1, 0, 0, 0, 1, 2, 3, 0.1, 0.2, 0.3]),
        [[1, 0.1, 0.2], [0.1, 2, 0.3], [0.2, 0.3, 3]],
    )


@pytest.mark.parametrize("seed", range(3))
def test_combine_is_the_union_of_point_clouds(seed: int) -> None:
    mb, rb = cloud(10 + seed)
    mp, rp = cloud(20 + seed, n=15)
    rp = 0.3 * (rp - rp.mean(axis=0)) + [0.8, 0.4, -0.5]
    body, payload = cloud_theta(mb, rb), cloud_theta(mp, rp)
    union = inertia.combine(body, payload[0], payload[1:4], inertia.inertia_tensor(payload))
    direct = cloud_theta(np.concatenate([mb, mp]), np.vstack([rb, rp]))
    np.testing.assert_allclose(union, direct, rtol=0, atol=1e-12)
    # six entries are accepted as well as the tensor
    again = inertia.combine(body, payload[0], payload[1:4], payload[4:])
    np.testing.assert_array_equal(again, union)
    assert inertia.is_physical(union)


def test_combine_principal_on_the_axis() -> None:
    body = inertia.full_from_principal([9.7, 7.0, 7.0, 10.0])
    out = inertia.combine(body, 0.3, np.zeros(3), np.diag([0.01, 0.02, 0.03]))
    np.testing.assert_allclose(out, [10.0, 0, 0, 0, 7.01, 7.02, 10.03, 0, 0, 0], atol=1e-15)


def test_check_physical_messages() -> None:
    with pytest.raises(ValueError, match=r"theta: expected the parameters of a physical rigid"):
        inertia.check_physical([1.0, 0, 0, 0, 1.0, 1.0, 3.0, 0, 0, 0])
    np.testing.assert_array_equal(inertia.check_physical(random_theta(1)), random_theta(1))


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: inertia.to_linear([1.0, 2.0]), r"theta: expected shape \(10,\), got shape \(2,\)"),
        (lambda: inertia.to_linear([np.nan] + [1.0] * 9), r"theta: expected finite values"),
        (lambda: inertia.to_linear([0.0] + [1.0] * 9), r"mass\): expected a positive mass"),
        (lambda: inertia.from_linear([-1.0] + [1.0] * 9), r"pi\[0\] \(mass\): expected a pos"),
        (lambda: inertia.full_from_principal([1.0, 2.0]), r"expected shape \(4,\)"),
        (lambda: inertia.pseudo_inertia("abc"), r"theta: expected"),
        (
            lambda: inertia.combine(random_theta(0), -1.0, np.zeros(3), np.eye(3)),
            r"payload_mass: expected a positive mass, got -1.0",
        ),
        (
            lambda: inertia.combine(random_theta(0), 1.0, np.zeros(2), np.eye(3)),
            r"payload_com: expected shape \(3,\)",
        ),
        (
            lambda: inertia.combine(
                random_theta(0), 1.0, np.zeros(3), [[1, 2, 0], [0, 1, 0], [0, 0, 1]]
            ),
            r"payload_inertia: expected a symmetric 3x3 tensor",
        ),
        (
            lambda: inertia.combine(random_theta(0), 1.0, np.zeros(3), np.eye(2)),
            r"payload_inertia: expected shape \(3, 3\)",
        ),
        (
            lambda: inertia.from_pseudo_inertia(np.arange(16.0).reshape(4, 4)),
            r"J: expected a symmetric 4x4",
        ),
    ],
)
def test_validation(call, message: str) -> None:
    with pytest.raises(fimrs.FimrsError, match=message):
        call()
