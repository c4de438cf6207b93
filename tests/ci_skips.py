"""The suite's skip rule: under ``CI=true`` a skipped test is a failure.

A test skips, with its reason, where a part it needs is missing (Debian's chromium, root
for network namespaces, ArduPilot's SITL). On a user's machine that is right, and the run
passes. In CI, where ``.ci/run`` installs or finds every such part, a skip would let the
run go green without the tests that back the README's strongest claims, so the run fails
and names each skipped test and its reason. Loaded by ``tests/conftest.py``; a plugin of
its own so that its test (``tests/unit/test_ci_skip_rule.py``) can load it into another
pytest run.
"""

from __future__ import annotations

import os

import pytest


def in_ci() -> bool:
    """Whether this run is CI's: ``CI`` set to true (as .ci/run, GitHub and GitLab set it)."""
    return os.environ.get("CI", "").strip().lower() in ("true", "1", "yes")


class SkipRule:
    """Collects every skip (of a test, or of a whole module at collection) with its
    reason; under CI fails the session and lists them."""

    def __init__(self) -> None:
        self.skipped: list[tuple[str, str]] = []

    def _record(self, report: pytest.TestReport | pytest.CollectReport) -> None:
        if not report.skipped or hasattr(report, "wasxfail"):
            return
        longrepr = report.longrepr
        reason = (str(longrepr[2]) if isinstance(longrepr, tuple) and len(longrepr) == 3
                  else str(longrepr))
        self.skipped.append((report.nodeid, reason.removeprefix("Skipped: ")))

    def pytest_runtest_logreport(self, report: pytest.TestReport) -> None:
        self._record(report)

    def pytest_collectreport(self, report: pytest.CollectReport) -> None:
        self._record(report)

    def pytest_sessionfinish(self, session: pytest.Session, exitstatus: int) -> None:
        if in_ci() and self.skipped and exitstatus == pytest.ExitCode.OK:
            session.exitstatus = pytest.ExitCode.TESTS_FAILED

    def pytest_terminal_summary(self, terminalreporter) -> None:
        if not (in_ci() and self.skipped):
            return
        terminalreporter.section(f"CI=true: {len(self.skipped)} skipped test(s), each a "
                                 "failure", red=True, bold=True)
        for nodeid, reason in self.skipped:
            terminalreporter.line(f"SKIPPED IN CI {nodeid}: {reason}", red=True)


def pytest_configure(config: pytest.Config) -> None:
    config.pluginmanager.register(SkipRule(), "rdv-ci-skip-rule")
