"""The skip rule (tests/ci_skips.py): under CI=true a skipped test fails the run and is
named with its reason; without CI the same run passes. Each case is a real pytest run of
a small test directory, in a subprocess, with the rule loaded as the suite loads it."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.unit

TESTS = Path(__file__).resolve().parents[1]

SUITE = {
    "test_parts.py": (
        "import pytest\n"
        "def test_runs():\n    assert 1 + 1 == 2\n"
        "def test_needs_a_part():\n    pytest.skip('needs a part this machine lacks')\n"
        "@pytest.mark.xfail(reason='known')\ndef test_known_failure():\n    assert False\n"),
    "test_module_skip.py": (
        "import pytest\n"
        "pytest.importorskip('no_such_module_rdv', reason='no_such_module_rdv is absent')\n"
        "def test_never_collected():\n    pass\n"),
}


def run_suite(tmp_path: Path, ci: str | None) -> subprocess.CompletedProcess[str]:
    for name, text in SUITE.items():
        (tmp_path / name).write_text(text)
    env = {k: v for k, v in os.environ.items() if k != "CI"}
    if ci is not None:
        env["CI"] = ci
    env["PYTHONPATH"] = str(TESTS)
    return subprocess.run(
        [sys.executable, "-m", "pytest", "-p", "ci_skips", "-p", "no:cacheprovider",
         "-q", "--rootdir", str(tmp_path), "-c", os.devnull, str(tmp_path)],
        capture_output=True, text=True, timeout=120, env=env, cwd=tmp_path)


def test_a_skip_under_ci_fails_the_run_and_names_the_test_and_its_reason(tmp_path):
    r = run_suite(tmp_path, "true")
    assert r.returncode == pytest.ExitCode.TESTS_FAILED, r.stdout + r.stderr
    out = r.stdout
    assert "2 skipped test(s), each a failure" in out
    assert "SKIPPED IN CI test_parts.py::test_needs_a_part: needs a part this machine " \
           "lacks" in out
    assert "SKIPPED IN CI test_module_skip.py: no_such_module_rdv is absent" in out
    assert "test_known_failure" not in out.split("each a failure")[1]   # xfail is no skip


def test_without_ci_the_same_run_passes(tmp_path):
    for ci in (None, "false"):
        r = run_suite(tmp_path, ci)
        assert r.returncode == pytest.ExitCode.OK, r.stdout + r.stderr
        assert "SKIPPED IN CI" not in r.stdout
        assert "2 skipped" in r.stdout


def test_a_failure_under_ci_keeps_its_own_exit_status(tmp_path):
    (tmp_path / "test_fails.py").write_text("def test_fails():\n    assert False\n")
    r = run_suite(tmp_path, "true")
    assert r.returncode == pytest.ExitCode.TESTS_FAILED
    assert "1 failed" in r.stdout
