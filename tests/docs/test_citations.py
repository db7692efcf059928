"""Every decision and equation the source cites is in docs/, and nothing points outside the repository."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SOURCES = [p for p in (ROOT / "src" / "arfic").rglob("*") if p.suffix in (".py", ".toml")]
DECISIONS = (ROOT / "docs" / "decisions.md").read_text(encoding="utf-8")
EQUATIONS = (ROOT / "docs" / "equations.md").read_text(encoding="utf-8")


def _equations_cited(text: str) -> set[int]:
    out = set()
    for m in re.finditer(r"\bEqs?\.? (\d+(?:\s*[–-]\s*\d+|\s*,\s*\d+)*)", text):
        for part in re.split(r"\s*,\s*", m.group(1)):
            ends = [int(x) for x in re.split(r"\s*[–-]\s*", part)]
            out.update(range(ends[0], ends[-1] + 1))
    return out


def _indexed() -> set[int]:
    out = set()
    for m in re.finditer(r"^\| Eq (\d+)(?:[–-](\d+))? \|", EQUATIONS, re.M):
        out.update(range(int(m.group(1)), int(m.group(2) or m.group(1)) + 1))
    return out


def test_every_cited_decision_exists():
    ids = set(re.findall(r"^#+ (D\d+) ", DECISIONS, re.M))
    missing = {}
    for p in SOURCES:
        for d in re.findall(r"\[(D\d+)\]", p.read_text(encoding="utf-8")):
            if d not in ids:
                missing.setdefault(d, p.name)
    assert ids and not missing, f"decisions cited but not in docs/decisions.md: {missing}"


def test_every_cited_equation_is_indexed():
    idx = _indexed()
    missing = {}
    for p in SOURCES:
        for n in _equations_cited(p.read_text(encoding="utf-8")):
            if n not in idx:
                missing.setdefault(n, p.name)
    assert idx and not missing, f"equations cited but not in docs/equations.md: {missing}"


def test_nothing_points_outside_the_repository():
    banned = ("NOTES" + " #", "NOTES" + ".md", "../" + "shared", "/work/" + "shared")
    hits = []
    files = SOURCES + list((ROOT / "docs").glob("*.md")) + [ROOT / "README.md"] + list((ROOT / "tests").rglob("*.py"))
    for p in files:
        text = p.read_text(encoding="utf-8")
        hits.extend(f"{p.relative_to(ROOT)}: {b}" for b in banned if b in text)
    assert not hits, hits
