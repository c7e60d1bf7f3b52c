"""The README's quick-start code runs as written (keeps the README true)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

README = Path(__file__).resolve().parents[2] / "README.md"


def test_quick_start_runs():
    text = README.read_text(encoding="utf-8")
    section = text.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", section, re.S)
    assert len(blocks) >= 2
    env: dict = {}
    exec(compile("\n".join(blocks), str(README), "exec"), env)  # noqa: S102
    # the hand-written loop learns the parameters (the README states the result)
    truth = np.array([9.7, 7.0, 7.0, 10.0])
    ukf = env["ukf"]
    assert np.all(np.abs(ukf.theta - truth) <= 3.0 * ukf.theta_std)  # consistent
    assert np.all(ukf.theta_std <= 0.03 * truth)  # and learned: σ within 3%
    assert env["result"].metrics["settle_time"] is not None
