"""Honest references: every link of every Markdown file, and every path of the project
(``src/…``, ``tests/…``, ``bench/…``, ``docs/…``, ``rdv/…``) or document (``*.md``) that
a Markdown file, a docstring or a comment cites, resolves to a file or directory that
exists. Placeholders (``<package>``, ``*``, ``{…}``) and what a command writes (``out/``,
``report.md``) are not paths of the project."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

pytestmark = pytest.mark.unit

ROOT = Path(__file__).resolve().parents[2]
SKIP_DIRS = {".venv", "out", "build", ".git", "__pycache__", ".pytest_cache",
             ".ruff_cache", ".import_linter_cache"}
# rdv/… is a path only with a file's suffix (rdv/<swarm>/… is a Zenoh key).
PROJECT_PATH = re.compile(r"(?<![\w/.$-])((?:src|tests|bench|docs|\.ci)/[\w./-]*[\w/]"
                          r"|rdv/[\w/-]+\.(?:py|md|toml|json))")
DOCUMENT = re.compile(r"(?<![\w/.-])([A-Za-z][\w-]*\.md)\b")
MD_LINK = re.compile(r"\]\(([^)\s]+)\)")
PLACEHOLDER = re.compile(r"[<>*{}]")
OUTPUTS = {"report.md"}                       # rdv paper's report, in its --out


def project_files(*suffixes: str) -> list[Path]:
    return sorted(p for p in ROOT.rglob("*") if p.suffix in suffixes and p.is_file()
                  and not SKIP_DIRS & set(p.relative_to(ROOT).parts))


def resolves(ref: str, where: Path) -> bool:
    ref = ref.rstrip(".").split("#")[0]
    if not ref:
        return True
    roots = [ROOT, where.parent, ROOT / "src", ROOT / "src" / "rdv" / "scenario"]
    return any((base / ref).exists() for base in roots)


def cited(path: Path) -> list[tuple[int, str]]:
    """(line number, reference) of every project path and document cited in ``path``."""
    out: list[tuple[int, str]] = []
    for n, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
        refs = PROJECT_PATH.findall(line) + DOCUMENT.findall(line)
        if path.suffix == ".md":
            refs += [r for r in MD_LINK.findall(line)
                     if not re.match(r"[a-z][a-z0-9+.-]*:", r) and not r.startswith("#")]
        out += [(n, r) for r in dict.fromkeys(refs) if not PLACEHOLDER.search(r)
                and not r.startswith(("http", "out/")) and r not in OUTPUTS]
    return out


def test_every_cited_path_and_document_exists():
    broken = [f"{p.relative_to(ROOT)}:{n}: {ref}"
              for p in project_files(".md", ".py", ".toml") if p != Path(__file__)
              for n, ref in cited(p) if not resolves(ref, p)]
    assert not broken, "references to nothing:\n" + "\n".join(broken)


def test_the_check_finds_a_dangling_reference(tmp_path):
    doc = tmp_path / "doc.md"
    doc.write_text("See [the design](DESIGN_NOWHERE.md) and `src/rdv/nowhere.py`; "
                   "[the README](README.md) and `src/rdv/math/guidance.py` exist.\n")
    refs = [r for _, r in cited(doc)]
    assert {"DESIGN_NOWHERE.md", "src/rdv/nowhere.py"} <= set(refs)
    assert sorted(r for r in refs if not resolves(r, doc)) == ["DESIGN_NOWHERE.md",
                                                              "src/rdv/nowhere.py"]
