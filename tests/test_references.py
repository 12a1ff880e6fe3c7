"""References a reader outside the project can follow: every module that cites an equation,
lemma or algorithm names its source once (the seed paper's DOI, or Zhao's IEEE TAC article);
nothing points at the issue tracker ("issue N") or at files outside the repository."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CITES = re.compile(r"\b(?:eqs?\.|Eq\.|Lemma|Algorithm) ?\d")
NAMED = re.compile(r"10\.3390/app14062292|IEEE Transactions on Automatic Control|IEEE TAC")
#: Modules other work is changing at the moment; their reference line is still to be added.
PENDING: set[str] = set()  # modules still to cite the paper (none left)


def _modules() -> list[Path]:
    return [
        p
        for p in sorted((ROOT / "src").glob("*/*/*.py")) + sorted((ROOT / "src").glob("*/*/commands/*.py"))
        if p.name not in ("__init__.py", "setup.py") and "/test/" not in str(p)
    ]


def test_every_module_citing_equations_names_its_reference() -> None:
    missing = [
        str(p.relative_to(ROOT)) for p in _modules() if CITES.search(p.read_text()) and not NAMED.search(p.read_text())
    ]
    assert sorted(set(missing) - PENDING) == []


def test_no_issue_numbers_and_no_paths_outside_the_repository() -> None:
    texts = [*ROOT.glob("src/**/*.py"), *ROOT.glob("tests/**/*.py"), *ROOT.glob("benchmarks/**/*.py")]
    texts += [*ROOT.glob("docs/**/*.md"), ROOT / "README.md"]
    bad = [
        f"{p.relative_to(ROOT)}: {m.group(0)}"
        for p in texts
        if p.is_file() and p.name != "test_references.py"
        for m in re.finditer(r"\bissues? \d+\b|\.\./shared/seeds", p.read_text(), re.IGNORECASE)
    ]
    assert bad == []
