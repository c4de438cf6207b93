"""The README's Python API example runs as printed (extracted from README.md)."""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import pytest

from rdv.comms.config import SettingsWarning

pytestmark = pytest.mark.unit

README = Path(__file__).resolve().parents[2] / "README.md"


def _api_example() -> str:
    section = README.read_text().split("## Python API", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    assert len(blocks) == 1, "the Python API section holds one python block"
    return blocks[0]


def test_the_readme_api_example_runs(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)                 # it writes ten.npz where it runs
    code = _api_example()
    with warnings.catch_warnings(record=True) as said:
        warnings.simplefilter("always")
        exec(compile(code, str(README), "exec"), {"__name__": "readme"})
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("True ") and out[1].endswith(" True")
    assert out[2].startswith("L = 20 ≥ N = 10: every agent follows")
    assert out[3] == "lossy 10 0.3"
    assert any(issubclass(w.category, SettingsWarning) and "L = 20" in str(w.message)
               for w in said)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ten.npz"]
