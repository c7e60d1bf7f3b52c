"""The extension's type stubs match the runtime signatures (mypy.stubtest)."""

from __future__ import annotations

import subprocess
import sys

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
