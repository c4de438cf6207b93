"""The import rules of the layout, as import-linter contracts (pyproject.toml,
[tool.importlinter]): every import points down the layers, and zenoh, pymavlink, jsbsim
and rerun each have one module that imports them. One test per contract, and one that
shows the check can fail."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

pytestmark = pytest.mark.unit

ROOT = Path(__file__).resolve().parents[2]
LINT = Path(sys.executable).with_name("lint-imports")
CONTRACTS = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"][
    "contracts"]


def _lint(cwd: Path, env: dict[str, str] | None = None) -> str:
    res = subprocess.run([str(LINT), "--no-cache"], cwd=cwd, capture_output=True, text=True,
                         timeout=120, env=env)
    assert "Contracts:" in res.stdout, res.stdout[-2000:] + res.stderr[-2000:]
    return res.stdout


@pytest.fixture(scope="module")
def report() -> str:
    return _lint(ROOT)


def _verdict(report: str, name: str) -> str:
    flat = re.sub(r"\s+", " ", report)
    m = re.search(re.escape(name) + r" (KEPT|BROKEN)", flat)
    assert m, f"contract {name!r} not in the report"
    return m.group(1)


@pytest.mark.parametrize("contract", CONTRACTS, ids=[c["id"] for c in CONTRACTS])
def test_contract_is_kept(report: str, contract: dict) -> None:
    assert _verdict(report, contract["name"]) == "KEPT", report


def test_an_upward_import_breaks_the_layers(tmp_path: Path) -> None:
    """The same contracts on a copy of the tree in which the math imports a tool."""
    shutil.copytree(ROOT / "src" / "rdv", tmp_path / "src" / "rdv",
                    ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    with (tmp_path / "src" / "rdv" / "math" / "metrics.py").open("a") as f:
        f.write("\nimport rdv.deploy.status  # noqa: E402, F401\n")
    env = dict(os.environ, PYTHONPATH=str(tmp_path / "src"))
    out = _lint(tmp_path, env)
    layers = next(c for c in CONTRACTS if c["id"] == "layers")
    assert _verdict(out, layers["name"]) == "BROKEN"
    assert "rdv.math.metrics -> rdv.deploy.status" in out


def test_the_rdv_command_imports_every_subcommand_visibly() -> None:
    """``rdv.cli`` loads each subcommand lazily, but by an import statement of its own,
    so the import graph (what lint-imports checks) holds an edge to each."""
    import grimp

    from rdv.cli import COMMANDS

    graph = grimp.build_graph("rdv")
    seen = graph.find_modules_directly_imported_by("rdv.cli")
    for name, (load, _) in COMMANDS.items():
        module = load().__name__
        assert module in seen, f"rdv {name}: {module} is not imported by rdv.cli"
