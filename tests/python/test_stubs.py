"""The extension's type stubs match the runtime signatures (mypy.stubtest)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest


def test_stubs_match_the_extension():
    pytest.importorskip("mypy")
    run = subprocess.run(
        [sys.executable, "-m", "mypy.stubtest", "fimrs._core"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stdout + run.stderr


SNIPPET = """
from typing import assert_type

import numpy as np
from numpy.typing import NDArray

from fimrs._core import Planar3, info_cost

m = Planar3()
x0, U, th, S = np.zeros(6), np.zeros((5, 3)), np.ones(2), np.eye(3)
value, grad = info_cost(m, x0, U, th, 1.0, S)
assert_type(value, float)
assert_type(grad, NDArray[np.float64])
_, none = info_cost(m, x0, U, th, 1.0, S, gradient=False)
assert_type(none, None)
flag: bool = bool(len(U))
_, maybe = info_cost(m, x0, U, th, 1.0, S, gradient=flag)
assert_type(maybe, NDArray[np.float64] | None)
"""


def test_info_cost_return_type_follows_gradient(tmp_path) -> None:
    """``gradient=True`` (the default) types the gradient as an array, not Optional."""
    pytest.importorskip("mypy")
    if sys.version_info < (3, 11):
        pytest.skip("typing.assert_type needs Python 3.11")
    src = tmp_path / "snippet.py"
    src.write_text(SNIPPET, encoding="utf-8")
    python_dir = Path(__file__).resolve().parents[2] / "python"
    run = subprocess.run(
        [sys.executable, "-m", "mypy", "--follow-imports=silent", "--no-incremental",
         "--cache-dir", str(tmp_path / "cache"), str(src)],
        capture_output=True,
        text=True,
        timeout=600,
        env={**os.environ, "MYPYPATH": str(python_dir)},
    )  # fmt: skip
    assert run.returncode == 0, run.stdout + run.stderr
