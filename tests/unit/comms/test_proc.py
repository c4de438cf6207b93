"""Process plumbing shared by every rdv process (rdv/comms/proc.py)."""

from __future__ import annotations

import logging
import os
import queue
import signal

import pytest

from rdv.comms.proc import (
    PARENT_ENV,
    CountLog,
    SourceLog,
    install_stop_signals,
    parent_alive,
    parent_pid_from_env,
)

pytestmark = pytest.mark.unit


def test_source_log_logs_once_per_source_and_counts_all(caplog):
    log = SourceLog(logging.getLogger("t.source"), "bad beacon")
    with caplog.at_level(logging.WARNING):
        for src in ("a", "a", "b", "a"):
            log(src, "detail")
    assert log.counts == {"a": 3, "b": 1} and log.total == 4
    assert len(caplog.records) == 2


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


def test_stop_signals_become_inbox_items():
    inbox: queue.SimpleQueue = queue.SimpleQueue()
    old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        install_stop_signals(inbox, 99)
        os.kill(os.getpid(), signal.SIGTERM)
        assert inbox.get(timeout=5.0) == (99, "SIGTERM", b"")
    finally:
        for s, h in old.items():
            signal.signal(s, h)
