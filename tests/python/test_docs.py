"""The documentation site builds without a warning (``mkdocs build --strict``), its API
pages cover the package's exports, and user-facing text cites no internal documents."""

from __future__ import annotations

import importlib.util
import re
import subprocess
import sys
from pathlib import Path

import pytest

import fimrs

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "python" / "fimrs"


#: The modules the site needs, and the packages that bring them.
DOCS_PACKAGES = {"mkdocs": "mkdocs", "material": "mkdocs-material",
                 "mkdocstrings_handlers": "mkdocstrings[python]"}  # fmt: skip


def test_the_site_builds_strictly(tmp_path: Path) -> None:
    missing = [pkg for mod, pkg in DOCS_PACKAGES.items() if importlib.util.find_spec(mod) is None]
    if missing:
        pytest.skip(f"{', '.join(missing)} not installed (pip install '.[test]' brings them)")
    run = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-d", str(tmp_path / "site")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stdout + run.stderr
    site = tmp_path / "site"
    assert (site / "index.html").exists() and (site / "scenarios" / "index.html").exists()
    ukf = (site / "api" / "ukf" / "index.html").read_text(encoding="utf-8")
    assert "nis_window" in ukf  # the Rust classes are documented from their stubs
    for page in site.rglob("*.html"):
        text = page.read_text(encoding="utf-8")
        assert not re.search(r":(class|func|meth|mod|attr|data):`", text), page


def test_the_top_level_page_lists_every_export() -> None:
    text = (ROOT / "docs" / "api" / "index.md").read_text(encoding="utf-8")
    for name in fimrs.__all__:
        assert f"[`fimrs.{name}`]" in text, name


def test_every_public_module_has_an_api_page() -> None:
    pages = "\n".join(p.read_text(encoding="utf-8") for p in (ROOT / "docs" / "api").glob("*.md"))
    for module in (
        "nmpc",
        "models",
        "casadi_model",
        "sim",
        "campaign",
        "plots",
        "inertia",
        "plant",
        "faults",
        "gamma",
        "reference",
        "scenario",
        "metrics",
        "events",
    ):
        assert f"::: fimrs.{module}\n" in pages, module
    for name in ("UKF", "ChangeDetector", "RigidBody6", "Planar3", "info_cost"):
        assert f"::: fimrs._core.{name}\n" in pages, name


def test_every_readme_section_of_the_guide_exists() -> None:
    sys.path.insert(0, str(ROOT / "docs" / "_ext"))
    try:
        from mkdocs_hooks import readme_section
    finally:
        sys.path.pop(0)
    for page in (ROOT / "docs").glob("*.md"):
        for name in re.findall(r'^--8<-- "README\.md:([-\w]+)"', page.read_text("utf-8"), re.M):
            assert readme_section(name).strip(), (page.name, name)


#: Citations of the project's internal documents, which mean nothing to a user.
INTERNAL = re.compile(
    r"(?i:\b(issue|ticket)s?\s*#?\d+)"  # "issue 12", "Issue 5's statements", "issues #3"
    r"|\bDESIGN(\.md)?\b"  # the design document, by name
    r"|(?i:\bdesign (section|document|doc)\b)"
)


def _user_facing() -> list[Path]:
    files = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
    files += sorted(PACKAGE.rglob("*.py")) + sorted(PACKAGE.rglob("*.pyi"))
    files += sorted(PACKAGE.rglob("*.toml")) + sorted((ROOT / "examples").rglob("*.*"))
    return [f for f in files if f.suffix in (".md", ".py", ".pyi", ".toml")]


def test_user_facing_text_cites_no_internal_document() -> None:
    hits = []
    for path in _user_facing():
        for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if INTERNAL.search(line):
                hits.append(f"{path.relative_to(ROOT)}:{n}: {line.strip()}")
    assert not hits, "\n".join(hits)


def test_the_citation_check_catches_citations() -> None:
    for text in ("see issue 12", "Issue 5's statements", "DESIGN.md §3", "the DESIGN section"):
        assert INTERNAL.search(text), text
    assert not INTERNAL.search("design a robot; an issue of units")
