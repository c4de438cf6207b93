"""Import boundaries of uav_bridge: one pymavlink adapter, one JSBSim module, pure cores."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

pytestmark = pytest.mark.unit

SRC = Path(__file__).resolve().parents[2] / "src" / "rdv"
PKGS = (SRC / "uav_bridge", SRC / "mavlink")


def imported_roots(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    roots: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            roots |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            roots.add(node.module.split(".")[0])
    return roots


def modules() -> dict[str, set[str]]:
    return {p.stem: imported_roots(p) for pkg in PKGS for p in pkg.glob("*.py")}


def test_only_the_adapter_imports_pymavlink() -> None:
    users = {name for name, roots in modules().items() if "pymavlink" in roots}
    assert users == {"io"}


def test_only_the_jsbsim_backend_imports_jsbsim() -> None:
    users = {name for name, roots in modules().items() if "jsbsim" in roots}
    assert users == {"jsbsim_backend"}


@pytest.mark.parametrize("name", ["wire", "inner_loops", "state", "clock",
                                  "pointmass_backend"])
def test_pure_modules_have_no_middleware(name: str) -> None:
    roots = modules()[name]
    assert not roots & {"pymavlink", "jsbsim", "zenoh", "rerun", "socket"}


def test_no_protocol_knowledge_in_the_bridge() -> None:
    """The bridge is a vehicle: it never imports the agent's guidance or control."""
    for name, roots in modules().items():
        assert "agent" not in roots, name
