"""Saved results: names are never truncated, saves are atomic, and a pair is checked on load."""

from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path

import numpy as np
import pytest

import fimrs
from fimrs import _resultio
from fimrs.sim import SimResult, simulate


@pytest.fixture(scope="module")
def result() -> SimResult:
    sc = fimrs.load_scenario("paper-3dof").updated({"t_final": 3.0, "planner": {"horizon": 5}})
    return simulate(sc, seed=1, info=False)


@pytest.fixture(scope="module")
def other(result: SimResult) -> SimResult:
    return simulate(result.scenario, seed=2, info=False)


def _same(a: SimResult, b: SimResult) -> None:
    for k in SimResult._ARRAYS:
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k), err_msg=k)
    assert a.status == b.status and a.metrics == b.metrics and a.options == b.options


def test_dotted_names_do_not_overwrite_each_other(
    result: SimResult, other: SimResult, tmp_path: Path
) -> None:
    npz1, js1 = result.save(tmp_path / "seed.1")
    npz2, js2 = other.save(tmp_path / "seed.2")
    assert (npz1.name, js1.name, npz2.name, js2.name) == (
        "seed.1.npz",
        "seed.1.json",
        "seed.2.npz",
        "seed.2.json",
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "seed.1.json",
        "seed.1.npz",
        "seed.2.json",
        "seed.2.npz",
    ]
    _same(SimResult.load(tmp_path / "seed.1"), result)
    _same(SimResult.load(tmp_path / "seed.2"), other)


@pytest.mark.parametrize("name", ["run", "run.npz", "run.json", "run.v2.npz"])
def test_load_accepts_stem_or_either_file(result: SimResult, tmp_path: Path, name: str) -> None:
    npz, js = result.save(tmp_path / name)
    stem = name.removesuffix(".npz").removesuffix(".json")
    assert (npz.name, js.name) == (f"{stem}.npz", f"{stem}.json")
    for given in (stem, f"{stem}.npz", f"{stem}.json"):
        _same(SimResult.load(tmp_path / given), result)


def test_json_records_format_id_and_hash(result: SimResult, tmp_path: Path) -> None:
    npz, js = result.save(tmp_path / "run")
    meta = json.loads(js.read_text())
    assert meta["format"] == _resultio.FORMAT
    assert len(meta["result_id"]) == 32
    import hashlib

    assert meta["npz_sha256"] == hashlib.sha256(npz.read_bytes()).hexdigest()
    with np.load(npz) as z:
        assert str(z[_resultio.ID_KEY][()]) == meta["result_id"]


def test_missing_file_is_named(result: SimResult, tmp_path: Path) -> None:
    npz, js = result.save(tmp_path / "run")
    npz.unlink()
    with pytest.raises(fimrs.FimrsError, match=r"run\.npz: expected an existing file"):
        SimResult.load(js)
    result.save(tmp_path / "run")
    js.unlink()
    with pytest.raises(fimrs.FimrsError, match=r"run\.json: expected an existing file"):
        SimResult.load(npz)


def test_mixed_pair_is_refused(result: SimResult, other: SimResult, tmp_path: Path) -> None:
    result.save(tmp_path / "a")
    other.save(tmp_path / "b")
    os.replace(tmp_path / "b.npz", tmp_path / "a.npz")
    with pytest.raises(fimrs.FimrsError, match="does not belong|result ids differ"):
        SimResult.load(tmp_path / "a")


def test_modified_npz_is_refused(result: SimResult, tmp_path: Path) -> None:
    npz, _ = result.save(tmp_path / "run")
    with np.load(npz) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["cost"] = arrays["cost"] + 1.0
    np.savez_compressed(npz, **arrays)  # same id, other bytes
    with pytest.raises(fimrs.FimrsError, match="SHA-256"):
        SimResult.load(tmp_path / "run")


def test_truncated_npz_is_refused(result: SimResult, tmp_path: Path) -> None:
    npz, _ = result.save(tmp_path / "run")
    data = npz.read_bytes()
    npz.write_bytes(data[: len(data) // 2])
    with pytest.raises(fimrs.FimrsError, match="expected a complete .npz file"):
        SimResult.load(tmp_path / "run")


def test_bad_json_is_refused(result: SimResult, tmp_path: Path) -> None:
    _, js = result.save(tmp_path / "run")
    js.write_text(js.read_text()[:50])
    with pytest.raises(fimrs.FimrsError, match="unreadable JSON"):
        SimResult.load(tmp_path / "run")


def _write_legacy(r: SimResult, base: Path, *, drop: str | None = None, **changes) -> None:
    arrays = {k: getattr(r, k) for k in SimResult._ARRAYS if k != drop}
    arrays.update(changes)
    np.savez_compressed(base.with_suffix(".npz"), **arrays)
    meta = {
        "scenario": r.scenario.to_dict(),
        "options": r.options,
        "status": r.status,
        "metrics": r.metrics,
    }
    base.with_suffix(".json").write_text(json.dumps(meta))


def test_old_format_loads_with_a_warning(result: SimResult, tmp_path: Path) -> None:
    _write_legacy(result, tmp_path / "old")
    with pytest.warns(UserWarning, match="older fimrs"):
        back = SimResult.load(tmp_path / "old.json")
    _same(back, result)


def test_missing_array_is_refused(result: SimResult, tmp_path: Path) -> None:
    _write_legacy(result, tmp_path / "old", drop="nis")
    with pytest.raises(fimrs.FimrsError, match=r"missing \['nis'\]"):
        SimResult.load(tmp_path / "old")


def test_inconsistent_shapes_are_refused(result: SimResult, tmp_path: Path) -> None:
    _write_legacy(result, tmp_path / "old", u=result.u[:-1])
    with pytest.warns(UserWarning), pytest.raises(fimrs.FimrsError, match="array 'u'"):
        SimResult.load(tmp_path / "old")


def test_old_truncated_name_gets_a_hint(result: SimResult, tmp_path: Path) -> None:
    _write_legacy(result, tmp_path / "seed")  # what an older fimrs wrote for "seed.1"
    with pytest.raises(fimrs.FimrsError, match=r"older fimrs saved this name as .*seed\.npz"):
        SimResult.load(tmp_path / "seed.1")


def test_failed_save_keeps_previous_pair(
    result: SimResult, other: SimResult, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    result.save(tmp_path / "run")
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}

    def broken(final: Path, data: bytes) -> Path:
        if final.suffix == ".json":
            raise OSError(28, "No space left on device")
        return real(final, data)

    real = _resultio._write_temp
    monkeypatch.setattr(_resultio, "_write_temp", broken)
    with pytest.raises(OSError, match="No space left"):
        other.save(tmp_path / "run")
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before  # no temporaries
    _same(SimResult.load(tmp_path / "run"), result)


def test_failed_second_rename_is_reported_and_refused(
    result: SimResult, other: SimResult, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    result.save(tmp_path / "run")
    real = os.replace

    def replace(src, dst) -> None:
        if str(dst).endswith(".json"):
            raise OSError(5, "Input/output error")
        real(src, dst)

    monkeypatch.setattr(_resultio.os, "replace", replace)
    with pytest.raises(OSError, match=r"could not replace .*run\.json.*incomplete"):
        other.save(tmp_path / "run")
    monkeypatch.undo()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.json", "run.npz"]
    with pytest.raises(fimrs.FimrsError, match="result ids differ"):
        SimResult.load(tmp_path / "run")


def test_saved_files_are_not_private(result: SimResult, tmp_path: Path) -> None:
    npz, js = result.save(tmp_path / "run")
    assert zipfile.is_zipfile(npz)
    for f in (npz, js):
        assert f.stat().st_mode & 0o044 == 0o644 & ~_resultio._UMASK & 0o044
