"""The output directory of a ``fimrs`` command: check it, claim it, write into it.

A directory that already holds files is refused unless ``force`` is given; then fimrs's
previous outputs (:data:`OUTPUT_PATTERNS`, nothing else) are removed just before the first
file is written. Text files are written atomically, figures with a headless backend, and
an ``OSError`` becomes a one-line :class:`CliError`.
"""

from __future__ import annotations

import contextlib
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

__all__ = ["CliError", "OUTPUT_PATTERNS"]


class CliError(Exception):
    """A failure the command line reports in one line.

    Parameters
    ----------
    message : str
        The text after ``fimrs: error:``.
    code : int
        The exit status (2: bad input, 1: other failures).
    """

    def __init__(self, message: str, code: int = 1) -> None:
        super().__init__(message)
        self.code = code

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (str(self), self.code))


#: What fimrs writes into an output directory (``--force`` removes exactly these).
OUTPUT_PATTERNS = (
    "result.npz",
    "result.json",
    "metrics.json",
    "report.md",
    "montecarlo.json",
    "sweep.json",
    "runs.jsonl",
    "runs.csv",
    "runs.parquet",
    "distributions.png",
    *(
        f"{stem}.{ext}"
        for stem in (
            "parameters",
            "information",
            "tracking",
            "pose",
            "trajectory",
            "gamma",
            "inputs",
            "inputs-*",
            "t1-*",
            "t2-*",
            "change-*",
        )
        for ext in ("png", "pdf", "svg")  # fimrs.plots.FORMATS
    ),
    ".*.tmp",
    "runs/*.npz",
    "runs/*.json",
    "runs/.*.tmp",
)


def _remove_outputs(directory: Path) -> int:
    """Remove fimrs's outputs from ``directory`` (and an emptied ``runs/``); returns how many."""
    removed = 0
    for pattern in OUTPUT_PATTERNS:
        for f in directory.glob(pattern):
            if f.is_file() or f.is_symlink():
                f.unlink()
                removed += 1
    runs = directory / "runs"
    if runs.is_dir() and not any(runs.iterdir()):
        runs.rmdir()
    return removed


class _Output:
    """A command's output directory: checked before the work, claimed before the first write.

    ``check`` refuses a directory that already holds files (unless ``force``) and proves
    that the directory can be created and written; ``claim`` then removes the previous
    outputs (with ``force``) just before the first file is written; ``writing`` turns an
    ``OSError`` into a one-line :class:`CliError`.
    """

    def __init__(self, path: str | Path, force: bool) -> None:
        self.path = Path(path)
        self.force = force
        self._claimed = False

    def _cannot(self, exc: OSError) -> CliError:
        reason = exc.strerror or str(exc)
        if exc.filename and str(exc.filename) not in reason:
            reason = f"{reason}: {exc.filename}"
        return CliError(f"cannot write results to {self.path}: {reason}", 1)

    def check(self) -> None:
        """Refuse an occupied directory (without ``force``); create it and test writing."""
        p = self.path
        if p.exists() and not p.is_dir():
            raise CliError(f"cannot write results to {p}: it exists and is not a directory", 2)
        entries = sorted(e.name for e in p.iterdir()) if p.is_dir() else []
        if entries and not self.force:
            shown = ", ".join(entries[:3]) + (", ..." if len(entries) > 3 else "")
            raise CliError(
                f"{p} already holds files ({shown}); pass --force to replace the previous "
                "results, or choose another --out",
                2,
            )
        try:
            p.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryFile(dir=p):
                pass
        except OSError as exc:
            raise self._cannot(exc) from None

    def claim(self) -> None:
        """Remove the previous outputs (once, with ``force``) and say so."""
        if self._claimed:
            return
        self._claimed = True
        if not self.force or not self.path.is_dir():
            return
        with self.writing():
            removed = _remove_outputs(self.path)
        if removed:
            print(f"fimrs: replacing previous results in {self.path}", file=sys.stderr)
        kept = list(self.path.iterdir())
        if kept:
            print(
                f"fimrs: kept {len(kept)} entr{'y' if len(kept) == 1 else 'ies'} in "
                f"{self.path} that fimrs did not write",
                file=sys.stderr,
            )

    @contextlib.contextmanager
    def writing(self) -> Iterator[Path]:
        """Claim the directory, then report any ``OSError`` as ``cannot write results``."""
        try:
            self.claim()
            yield self.path
        except OSError as exc:
            raise self._cannot(exc) from None


def _write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (a reader never sees a partial file)."""
    from fimrs._resultio import write_text_atomic

    write_text_atomic(path, text)


def _plots() -> Any:
    """:mod:`fimrs.plots`, with matplotlib's headless ``Agg`` backend selected first."""
    import matplotlib

    matplotlib.use("Agg")
    from fimrs import plots

    return plots


def _wall_time_line(walls: dict[str, float]) -> str:
    """A report's line of wall times per run."""
    return "Wall time per run: " + ", ".join(f"{k} {v:.1f} s" for k, v in walls.items()) + "."


def _figures_section(figs: list[str], captions: dict[str, str] | None = None) -> list[str]:
    """A report's "Figures" section (none: no section): each file as an image (PNG, SVG)
    or a link (PDF, which markdown viewers do not show inline), after its caption (by
    file stem) if there is one."""
    if not figs:
        return []
    lines = ["## Figures", ""]
    for f in figs:
        stem = Path(f).stem
        if captions and stem in captions:
            lines += [f"{captions[stem][0].upper()}{captions[stem][1:]}:", ""]
        lines += [f"[{stem}]({f})" if f.endswith(".pdf") else f"![{stem}]({f})", ""]
    return lines
