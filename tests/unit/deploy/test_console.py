"""What rdv up shows (rdv.deploy.up._Console): its children's logs (stderr) always, their
stdout only with -v but for the warnings a library logs there, the progress line, the
"waiting for metrics" notice once, and the summary on stdout (stderr with --json -)."""

from __future__ import annotations

import io
import queue

import pytest

from rdv.deploy.up import _Console

pytestmark = pytest.mark.unit


def _console(verbose: bool, progress: bool = True) -> tuple[_Console, queue.SimpleQueue,
                                                              io.StringIO, io.StringIO]:
    q: queue.SimpleQueue = queue.SimpleQueue()
    err, out = io.StringIO(), io.StringIO()
    return _Console(q, verbose=verbose, progress=progress, err=err, out=out), q, err, out


def test_quiet_by_default_children_stdout_only_with_v_but_its_warnings():
    con, q, err, _ = _console(verbose=False)
    q.put((False, "[agent 3] WARNING rdv.agent: isolated"))
    q.put((True, "[router] router ready on tls/127.0.0.1:1"))
    q.put((True, "[router] 2026-12-17T10:00:00Z  WARN zenoh_link_tls::unicast: refused"))
    said = con.forward()
    assert said == ["[router] router ready on tls/127.0.0.1:1",
                    "[router] 2026-12-17T10:00:00Z  WARN zenoh_link_tls::unicast: refused"]
    assert err.getvalue().splitlines() == ["[agent 3] WARNING rdv.agent: isolated",
                                           "[router] 2026-12-17T10:00:00Z  WARN "
                                           "zenoh_link_tls::unicast: refused"]
    con, q, err, _ = _console(verbose=True)
    q.put((True, "[router] router ready on tls/127.0.0.1:1"))
    con.forward()
    assert "router ready" in err.getvalue()


def test_waiting_for_metrics_is_said_once_and_q_turns_progress_off():
    con, _, err, _ = _console(verbose=False)
    for _ in range(5):
        con.progress(None)
    con.progress("  t = 1.00 s")
    assert err.getvalue().count("waiting for the world's first metrics") == 1
    assert err.getvalue().endswith("  t = 1.00 s\n")
    con, _, err, _ = _console(verbose=False, progress=False)
    con.progress(None)
    con.progress("  t = 1.00 s")
    assert err.getvalue() == ""


def test_the_summary_goes_to_stdout_or_to_stderr_when_stdout_carries_the_json():
    con, _, err, out = _console(verbose=False)
    con.result("rdv up: CONVERGED")
    assert out.getvalue() == "rdv up: CONVERGED\n" and err.getvalue() == ""
    con, _, err, out = _console(verbose=False)
    con.result("rdv up: CONVERGED", stdout=False)
    assert out.getvalue() == "" and err.getvalue() == "rdv up: CONVERGED\n"
