"""Process plumbing shared by every rdv process (rdv/comms/proc.py). The inbox, its stop
signals and the refusal counts are tested with comms.inbox and comms.receive."""

from __future__ import annotations

import logging
import os

import pytest

from rdv.comms.proc import PARENT_ENV, CountLog, ParentWatch, parent_alive, parent_pid_from_env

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


def test_a_launcher_is_alive_while_it_is_an_ancestor(tmp_path):
    """A grandchild (started through a shell) counts its launcher, this test's process,
    alive; once the chain between them is broken (the shell gone, the grandchild
    re-parented), it does not."""
    import subprocess
    import sys
    import textwrap

    go = tmp_path / "go"
    probe = tmp_path / "probe.py"
    probe.write_text(textwrap.dedent(f"""
        import os, sys, time
        sys.path[:0] = {sys.path!r}
        from rdv.comms.proc import parent_alive
        print(parent_alive({os.getpid()}), flush=True)
        deadline = time.monotonic() + 30
        while not os.path.exists({str(go)!r}) and time.monotonic() < deadline:
            time.sleep(0.01)              # until the test says the shell is gone
        print(parent_alive({os.getpid()}), flush=True)
    """))
    # sh starts the probe in the background, then waits for a line from us.
    shell = subprocess.Popen(["sh", "-c", f"{sys.executable} {probe} & read line"],
                             stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert shell.stdout.readline().strip() == "True"      # a grandchild of ours
        shell.stdin.write("\n")
        shell.stdin.close()
        shell.wait(timeout=30)                                 # the chain is broken
        go.touch()
        assert shell.stdout.readline().strip() == "False"     # re-parented: not ours
    finally:
        shell.kill()


def test_parent_watch_checks_at_its_cadence():
    w = ParentWatch(os.getpid() + 1_000_000, every_wall_s=3600.0)
    assert not w.alive() and not w.alive()
    assert ParentWatch(None).alive() and ParentWatch(os.getppid()).alive()
