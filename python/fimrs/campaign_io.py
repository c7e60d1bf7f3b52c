"""A campaign's files, written from its runs' records (the lines of ``runs.jsonl``).

* ``runs.csv`` (always) and ``runs.parquet`` (when pyarrow is installed): one row per run,
  sorted by cell and run: ``cell`` and the grid's keys (a sweep only), ``run``, ``seed``,
  then every flattened metric. Floats are written exactly (the shortest text that reads
  back to the same double); a missing value (NaN) is an empty CSV field.
* ``montecarlo.json`` (a campaign's summary) or ``sweep.json`` (a sweep's cells, each with
  its grid values and summary).
* ``distributions.png``: the main metrics' distributions, one per cell on shared axes
  (:func:`fimrs.campaign_plots.plot_distributions`).

A record is ``{"run": i, "seed": s, "metrics": {name: float}}``, with ``"cell": c`` and
``"params": {key: value}`` in a sweep.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

__all__ = [
    "WALL_CLOCK",
    "read_runs",
    "runs_table",
    "value_text",
    "write_csv",
    "write_parquet",
    "write_outputs",
]

#: Metric prefixes that measure wall-clock time: they differ between two runs of the same
#: seed, every other column is reproducible bit for bit.
WALL_CLOCK = ("planner_solve_time_",)


def value_text(value: Any) -> str:
    """A grid value as text: a string as itself, anything else as JSON (``0.5``, ``true``,
    ``[1, 2]``)."""
    return value if isinstance(value, str) else json.dumps(value)


def read_runs(path: str | Path) -> list[dict[str, Any]]:
    """The records of a ``runs.jsonl`` log (``null`` metrics read as NaN).

    A last line cut short (a process killed while writing it) is skipped.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    list of dict
        The records in the order they were written (the order the runs finished).
    """
    lines = Path(path).read_text(encoding="utf-8").splitlines()
    records = []
    for n, line in enumerate(lines):
        try:
            record = json.loads(line)
        except json.JSONDecodeError:
            if n == len(lines) - 1:
                break
            raise ValueError(f"{path}: line {n + 1} is not a JSON record") from None
        metrics = record["metrics"]
        record["metrics"] = {k: (math.nan if v is None else float(v)) for k, v in metrics.items()}
        records.append(record)
    return records


def _sorted(records: Sequence[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    return sorted(records, key=lambda r: (r.get("cell", 0), r["run"]))


def runs_table(records: Sequence[Mapping[str, Any]]) -> dict[str, list[Any]]:
    """The per-run table as columns, rows sorted by cell and run.

    Parameters
    ----------
    records : sequence of dict
        As :func:`read_runs` returns them (or as a campaign's ``on_run`` receives them).

    Returns
    -------
    dict of str to list
        ``cell`` and one column per grid key (a sweep only), ``run``, ``seed``, and one
        float column per metric (NaN where a run lacks it), in a fixed order.
    """
    recs = _sorted(records)
    table: dict[str, list[Any]] = {}
    if any("cell" in r for r in recs):
        table["cell"] = [int(r["cell"]) for r in recs]
        for key in dict.fromkeys(k for r in recs for k in r.get("params", {})):
            table[key] = [r.get("params", {}).get(key) for r in recs]
    table["run"] = [int(r["run"]) for r in recs]
    table["seed"] = [int(r["seed"]) for r in recs]
    for key in dict.fromkeys(k for r in recs for k in r["metrics"]):
        table[key] = [_number(r["metrics"].get(key)) for r in recs]
    return table


def _number(v: Any) -> float:
    return math.nan if v is None else float(v)


def _cell_text(v: Any) -> str:
    """A CSV field: exact floats, an empty field for NaN or None."""
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return ""
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, int) and not isinstance(v, bool):
        return str(v)
    return value_text(v)


def write_csv(path: str | Path, table: Mapping[str, Sequence[Any]]) -> Path:
    """Write the table as CSV (atomically); returns the path."""
    from fimrs._resultio import write_text_atomic

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(list(table))
    columns = list(table.values())
    for i in range(len(columns[0]) if columns else 0):
        w.writerow([_cell_text(col[i]) for col in columns])
    write_text_atomic(Path(path), buf.getvalue())
    return Path(path)


def write_parquet(path: str | Path, table: Mapping[str, Sequence[Any]]) -> Path | None:
    """Write the table as Parquet (atomically) if pyarrow is installed; returns the path, or
    None without pyarrow. A grid column whose values have no common Arrow type is written
    as text."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return None
    from fimrs._resultio import write_bytes_atomic

    arrays = {}
    for name, values in table.items():
        try:
            arrays[name] = pa.array(values)
        except (pa.ArrowInvalid, pa.ArrowTypeError, TypeError):
            arrays[name] = pa.array([None if v is None else value_text(v) for v in values])
    sink = pa.BufferOutputStream()
    pq.write_table(pa.table(arrays), sink)
    write_bytes_atomic(Path(path), sink.getvalue().to_pybytes())
    return Path(path)


def write_outputs(
    directory: str | Path,
    records: Sequence[Mapping[str, Any]],
    *,
    summary: Mapping[str, Any] | None = None,
    cells: Sequence[Mapping[str, Any]] | None = None,
    figure: bool = True,
    fmt: str = "png",
    dpi: float | None = 150,
) -> list[Path]:
    """Write a campaign's table, summary and figure into ``directory``.

    Parameters
    ----------
    directory : str or Path
        An existing directory.
    records : sequence of dict
        The runs' records.
    summary : dict, optional
        A campaign's summary (:func:`fimrs.montecarlo`'s return value): ``montecarlo.json``.
    cells : sequence of dict, optional
        A sweep's cells (:func:`fimrs.sweep`'s return value): ``sweep.json``.
    figure : bool
        Also write the distribution figure, ``distributions.<fmt>``.
    fmt : {"png", "pdf", "svg"}
        Its file format.
    dpi : float, optional
        Its resolution (PNG; the raster parts of PDF and SVG).

    Returns
    -------
    list of Path
        The files written.
    """
    from fimrs._plotstyle import check_dpi, check_format
    from fimrs._resultio import write_bytes_atomic, write_text_atomic

    fmt, dpi = check_format(fmt), check_dpi(dpi)
    d = Path(directory)
    table = runs_table(records)
    written = [write_csv(d / "runs.csv", table)]
    parquet = write_parquet(d / "runs.parquet", table)
    written += [parquet] if parquet is not None else []
    for name, data in (("montecarlo.json", summary), ("sweep.json", cells)):
        if data is not None:
            write_text_atomic(d / name, json.dumps(data, indent=2) + "\n")
            written.append(d / name)
    if figure and records:
        from fimrs.campaign_plots import plot_distributions

        buf = io.BytesIO()
        plot_distributions(records).savefig(buf, format=fmt, dpi=dpi or "figure")
        write_bytes_atomic(d / f"distributions.{fmt}", buf.getvalue())
        written.append(d / f"distributions.{fmt}")
    return written
