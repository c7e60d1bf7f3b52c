"""The file pair of a saved :class:`fimrs.sim.SimResult`: naming, atomic writes, checks.

A result is two files, ``<name>.npz`` (arrays) and ``<name>.json`` (scenario, options,
statuses, metrics). The JSON records a format version, a random ``result_id`` (also
stored in the npz) and the SHA-256 of the npz bytes, so that :func:`read_pair` can tell a
complete pair from a mixed or half-written one. Both files are written to temporary files
in the target directory, flushed to disk and then renamed into place.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import tempfile
import uuid
import warnings
import zipfile
import zlib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from fimrs.errors import fail

__all__ = [
    "FORMAT",
    "result_paths",
    "write_pair",
    "read_pair",
    "check_shapes",
    "write_text_atomic",
    "write_bytes_atomic",
]

#: Version of the file pair written by :func:`write_pair`.
FORMAT = 2
#: Name of the 0-d string array in the npz that holds the result id.
ID_KEY = "_result_id"
SUFFIXES = (".npz", ".json")

_UMASK = os.umask(0)
os.umask(_UMASK)


def result_paths(path: str | os.PathLike[str]) -> tuple[Path, Path]:
    """``(<name>.npz, <name>.json)`` for a stem or either file of a pair.

    Only a literal trailing ``.npz`` or ``.json`` is removed: ``"d/seed.1"`` names
    ``d/seed.1.npz`` and ``d/seed.1.json``.
    """
    p = Path(path)
    name = p.name
    for suffix in SUFFIXES:
        if name.endswith(suffix) and len(name) > len(suffix):
            name = name[: -len(suffix)]
            break
    if not name or name in (".", ".."):
        raise fail("result path", "a file name (without or with .npz/.json)", repr(str(path)))
    return p.with_name(name + ".npz"), p.with_name(name + ".json")


def _legacy_paths(path: str | os.PathLike[str]) -> tuple[Path, Path]:
    """The pair an older fimrs wrote for ``path`` (its name cut at the last dot)."""
    base = Path(path)
    if base.suffix in SUFFIXES:
        base = base.with_suffix("")
    return base.with_suffix(".npz"), base.with_suffix(".json")


# --------------------------------------------------------------------------- writing


def _npz_bytes(arrays: Mapping[str, np.ndarray], result_id: str) -> bytes:
    buf = io.BytesIO()
    np.savez_compressed(buf, **{**arrays, ID_KEY: np.array(result_id)})
    return buf.getvalue()


def _write_temp(final: Path, data: bytes) -> Path:
    """``data`` in a new temporary file next to ``final``, flushed to disk."""
    fd, name = tempfile.mkstemp(dir=final.parent, prefix=f".{final.name}.", suffix=".tmp")
    tmp = Path(name)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_UMASK)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return tmp


def write_text_atomic(path: Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` through a temporary file renamed into place."""
    write_bytes_atomic(path, text.encode("utf-8"))


def write_bytes_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file renamed into place."""
    tmp = _write_temp(path, data)
    try:
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def _fsync_dir(directory: Path) -> None:
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:  # not supported (e.g. Windows): the renames are still atomic
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def write_pair(
    npz: Path, js: Path, arrays: Mapping[str, np.ndarray], meta: Mapping[str, Any]
) -> str:
    """Write the pair atomically; returns the new ``result_id``.

    Both files are complete in temporary files before either is renamed into place. If
    the second rename fails, the error says that the npz was replaced and the JSON was
    not (:func:`read_pair` then refuses the mixed pair).
    """
    result_id = uuid.uuid4().hex
    data = _npz_bytes(arrays, result_id)
    header = {"format": FORMAT, "result_id": result_id}
    header["npz_sha256"] = hashlib.sha256(data).hexdigest()
    text = json.dumps({**header, **meta}, indent=2) + "\n"
    npz.parent.mkdir(parents=True, exist_ok=True)
    temps: list[Path] = []
    try:
        temps.append(_write_temp(npz, data))
        temps.append(_write_temp(js, text.encode("utf-8")))
        os.replace(temps[0], npz)
        try:
            os.replace(temps[1], js)
        except OSError as exc:
            raise OSError(
                exc.errno,
                f"wrote {npz} but could not replace {js} ({exc.strerror}); the pair is "
                "incomplete and will not load",
            ) from exc
    finally:
        for tmp in temps:
            tmp.unlink(missing_ok=True)
    _fsync_dir(npz.parent)
    return result_id


# --------------------------------------------------------------------------- reading


def _read_meta(js: Path) -> dict[str, Any]:
    try:
        meta = json.loads(js.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise fail(str(js), "a result's JSON file", f"unreadable JSON ({exc})") from None
    missing = [k for k in ("scenario", "options", "status", "metrics") if k not in meta]
    if not isinstance(meta, dict) or missing:
        got = f"missing keys {missing}" if isinstance(meta, dict) else type(meta).__name__
        raise fail(str(js), "a result's JSON with scenario, options, status and metrics", got)
    return meta


def _read_npz(
    npz: Path, names: Sequence[str], optional: Sequence[str] = ()
) -> tuple[dict[str, np.ndarray], str | None, str]:
    """``(arrays, stored result id or None, sha256 of the file)``; the ``optional`` arrays
    are included when the file has them."""
    data = npz.read_bytes()
    digest = hashlib.sha256(data).hexdigest()
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            arrays = {k: z[k] for k in (*names, *optional) if k in z.files}
            rid = str(z[ID_KEY][()]) if ID_KEY in z.files else None
    except (zipfile.BadZipFile, zlib.error, EOFError, OSError, ValueError) as exc:
        raise fail(str(npz), "a complete .npz file", f"an unreadable one ({exc})") from None
    missing = [k for k in names if k not in arrays]
    if missing:
        raise fail(str(npz), "every array of a result", f"missing {missing}")
    return arrays, rid, digest


def _check_pairing(npz: Path, js: Path, meta: Mapping[str, Any], rid: str | None, digest: str):
    if "result_id" not in meta:
        warnings.warn(
            f"{js} was saved by an older fimrs without a pairing check; loading it as is",
            UserWarning,
            stacklevel=4,
        )
        return
    if rid != meta["result_id"]:
        raise fail(
            str(npz),
            f"the arrays of {js}",
            "another result's (result ids differ): the pair was mixed or half-written",
        )
    if digest != meta.get("npz_sha256"):
        raise fail(
            str(npz),
            f"the content recorded in {js} (SHA-256)",
            "different bytes: the file was modified or is incomplete",
        )


def read_pair(
    path: str | os.PathLike[str], names: Sequence[str], optional: Sequence[str] = ()
) -> tuple[dict, dict]:
    """``(meta, arrays)`` of the pair named by ``path``, checked to belong together: every
    array in ``names``, and those in ``optional`` that the file has.

    Raises
    ------
    fimrs.FimrsError
        A file is missing or unreadable, an array is missing, or the two files are not
        one pair (different result ids or npz hash).
    OSError
        A file exists but cannot be read.
    """
    npz, js = result_paths(path)
    for f in (js, npz):
        if not f.exists():
            raise fail(str(f), "an existing file of a saved result", f"no such file{_hint(path)}")
    meta = _read_meta(js)
    arrays, rid, digest = _read_npz(npz, names, optional)
    _check_pairing(npz, js, meta, rid, digest)
    return meta, arrays


def _hint(path: str | os.PathLike[str]) -> str:
    old_npz, old_js = _legacy_paths(path)
    if (old_npz, old_js) != result_paths(path) and old_npz.exists() and old_js.exists():
        return f" (an older fimrs saved this name as {old_npz}: load {old_npz.with_suffix('')})"
    return ""


def check_shapes(
    arrays: Mapping[str, np.ndarray], n_status: int, dims: Mapping[str, int], where: str
) -> None:
    """Consistent series lengths and widths (see :class:`fimrs.sim.SimResult`).

    ``dims`` holds ``nx``, ``nu``, ``nm`` (measured states) and ``ntheta``.
    """
    T1 = len(arrays["t"])
    K = len(arrays["t_plan"])
    expected = {
        "t": (T1,),
        "x": (T1, dims["nx"]),
        "u": (T1 - 1, dims["nu"]),
        "y": (T1 - 1, dims["nm"]),
        "theta_hat": (T1, dims["ntheta"]),
        "theta_std": (T1, dims["ntheta"]),
        "nis": (T1 - 1,),
        "t_plan": (K,),
        "u_plan": (K, dims["nu"]),
        "theta_planner": (K, dims["ntheta"]),
        "gated": (T1 - 1,),
        "dropped": (T1 - 1,),
        "consistent": (K,),
        "u_applied": (T1 - 1, dims["nu"]),
        "theta_truth": (T1, dims["ntheta"]),
        "x_goal": (T1, dims["nx"]),
        "theta_cov": (T1, dims["ntheta"], dims["ntheta"]),
    }
    for k in ("glr", "glr_threshold", "nis_sum", "nis_threshold"):
        expected[k] = (T1 - 1,)
    for k in ("gamma", "cost", "tracking_cost", "info_cost", "solve_time", "iterations"):
        expected[k] = (K,)
    if arrays.get("information", np.zeros(0)).size:  # empty: not recorded
        expected["information"] = (K,)
    for k, shape in expected.items():
        if k in arrays and arrays[k].shape != shape:
            raise fail(f"{where}: array {k!r}", f"shape {shape}", f"shape {arrays[k].shape}")
    _check_horizons(arrays, K, dims, where)
    if n_status != K:
        raise fail(f"{where}: status", f"{K} entries (one per planning step)", n_status)


def _check_horizons(arrays: Mapping[str, np.ndarray], K: int, dims: Mapping[str, int], where: str):
    """The planned horizons, when recorded: ``horizon_u (K, N, nu)``, ``horizon_x (K, N+1,
    nx)`` (both empty when they were not kept)."""
    u, x = arrays.get("horizon_u"), arrays.get("horizon_x")
    if (u is None or u.size == 0) and (x is None or x.size == 0):
        return
    if u is None or x is None:
        raise fail(f"{where}: planned horizons", "both horizon_u and horizon_x", "only one")
    N = u.shape[1] if u.ndim == 3 else -1
    for k, arr, shape in (
        ("horizon_u", u, (K, N, dims["nu"])),
        ("horizon_x", x, (K, N + 1, dims["nx"])),
    ):
        if arr.shape != shape:
            raise fail(f"{where}: array {k!r}", f"shape {shape}", f"shape {arr.shape}")
