"""A long set-up shows progress: until a run's first step is done, rdv sim's progress says
on stderr that it is setting up, after 1 s and every 5 s after that (a million agents
printed nothing for 25 s), and stops once the steps begin."""

from __future__ import annotations

import threading
import time

import pytest

from rdv.api import _progress
from rdv.sim.core import StepInfo

pytestmark = pytest.mark.unit


def _announcer() -> threading.Thread | None:
    return next((t for t in threading.enumerate() if t.name == "rdv-sim-setup"), None)


def test_the_set_up_is_announced_until_the_first_step(capsys):
    on_step, close = _progress(True, total=3, n_agents=1_000_000)
    try:
        deadline = time.monotonic() + 30
        err = ""
        while "setting up 1,000,000 agents" not in err:     # the first line, after ~1 s
            assert time.monotonic() < deadline, err
            time.sleep(0.05)          # polling captured stderr, bounded by the deadline
            err += capsys.readouterr().err
        assert "s so far" in err
        announcer = _announcer()
        assert announcer is not None
        on_step(StepInfo(step=1, time_s=0.02, diameter_m=1.0, dxm_m=1.0))
        announcer.join(timeout=10)    # the first step ends it
        assert not announcer.is_alive()
    finally:
        close()
    assert "setting up" not in capsys.readouterr().err


def test_without_a_bar_there_is_no_announcer():
    on_step, close = _progress(None, total=3)
    assert on_step is None and _announcer() is None
    close()
