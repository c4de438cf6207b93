"""Process plumbing shared by every rdv process (rdv/comms/proc.py). The inbox, its stop
signals and the refusal counts are tested with comms.inbox and comms.receive."""

from __future__ import annotations

import logging
import os

import pytest

from rdv.comms.proc import PARENT_ENV, CountLog, parent_alive, parent_pid_from_env

pytestmark = pytest.mark.unit


def test_count_log_logs_at_powers_of_ten(caplog):
    log = CountLog(logging.getLogger("t.count"), "agent %d: failed (%d so far): %s", 7)
    with caplog.at_level(logging.WARNING):
        for k in range(1000):
            log(f"e{k}")
    assert log.count == 1000
    assert [r.getMessage() for r in caplog.records] == [
        "agent 7: failed (1 so far): e0", "agent 7: failed (10 so far): e9",
        "agent 7: failed (100 so far): e99", "agent 7: failed (1000 so far): e999"]


def test_two_count_logs_keep_their_own_counts():
    a, b = CountLog(logging.getLogger("t.a"), "%d %s"), CountLog(logging.getLogger("t.b"), "%d %s")
    a("x")
    a("x")
    b("y")
    assert (a.count, b.count) == (2, 1)


def test_parent_from_the_environment(monkeypatch):
    monkeypatch.setenv(PARENT_ENV, str(os.getppid()))
    assert parent_pid_from_env() == os.getppid() and parent_alive(parent_pid_from_env())
    monkeypatch.setenv(PARENT_ENV, "not a pid")
    assert parent_pid_from_env() is None and parent_alive(None)
    assert not parent_alive(os.getppid() + 1_000_000)
