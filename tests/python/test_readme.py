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
    assert env["result"].metrics["settle_time_s"] is not None


def test_the_readme_loop_runs_through_a_nan_and_a_gross_outlier():
    """The hand-written loop, as written, with its sensor returning NaN once and a 1000σ
    glitch on every channel once: it keeps running and still learns the parameters."""
    text = README.read_text(encoding="utf-8")
    section = text.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", section, re.S)
    loop = next(b for b in blocks if "def measure(x):" in b)
    calls = {"n": 0}

    def faulty(x):
        calls["n"] += 1
        y = env["_sensor"](x)
        if calls["n"] == 57:
            return np.full_like(y, np.nan)
        if calls["n"] == 123:
            return y + 1000 * 0.005
        return y

    env: dict = {"measure": faulty}
    setup = blocks[0].split("scenario = fimrs.load_scenario", 1)[0]
    code = setup + "\n" + loop.replace("def measure(x):", "def _sensor(x):")
    exec(compile(code, str(README), "exec"), env)  # noqa: S102
    assert calls["n"] == 300
    ukf = env["ukf"]
    assert ukf.n_gated == 1
    truth = np.array([9.7, 7.0, 7.0, 10.0])
    assert np.all(np.abs(ukf.theta - truth) <= 3.0 * ukf.theta_std)
    assert np.all(ukf.theta_std <= 0.03 * truth)
