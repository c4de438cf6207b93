"""``rdv monitor --serve`` in a real browser: headless Chromium opens the URL the monitor
prints, during a real multi-process run, and a screenshot shows the agents; the servers
listen on loopback only; the map is drawn north up (ENU as on a map).

Needs Debian's ``chromium`` (skipped with the reason when it is not installed). The
viewer renders WebGL in software (SwiftShader), which takes tens of seconds on a loaded
machine: each test polls screenshots until what it looks for is there, with a deadline.
"""

from __future__ import annotations

import re
import secrets
import signal
import time
from pathlib import Path

import numpy as np
import psutil
import pytest
from browser_support import CHROMIUM, Chromium, colour_mask, colour_pixels
from swarm_support import TEN, Procs, descendants, scenario_text

from rdv.comms.messages import Beacon
from rdv.comms.session import free_tcp_port, loopback_endpoint
from rdv.monitor.swarm_view import kind_color

pytestmark = [pytest.mark.integration, pytest.mark.slow,
              pytest.mark.skipif(CHROMIUM is None, reason="needs chromium (Debian's "
                                 "chromium package: apt-get install chromium)")]

W, H = 1600, 1000
BLUE = kind_color("single_integrator")
MAP = (0, 60, int(0.55 * W), H - 60)     # the map panel (left 3/5, without the bars)


def wait_for_log(procs: Procs, name: str, pattern: str, timeout_s: float) -> re.Match:
    deadline = time.monotonic() + timeout_s
    while (m := re.search(pattern, procs.log(name))) is None:
        if time.monotonic() > deadline:
            raise AssertionError(f"no {pattern!r} from {name} in {timeout_s} s\n{procs.tail()}")
        procs.check_running()
        time.sleep(0.05)   # polling a log file, bounded by the deadline
    return m


def wait_for_screen(browser: Chromium, ok, timeout_s: float, what: str) -> bytes:
    """Screenshots until ``ok(png)`` holds; the last one."""
    deadline = time.monotonic() + timeout_s
    while True:
        png = browser.screenshot()
        if ok(png):
            return png
        if time.monotonic() > deadline:
            Path("/tmp/rdv-web-viewer-failed.png").write_bytes(png)
            raise AssertionError(f"no {what} on the page within {timeout_s:g} s (the last "
                                 "screenshot: /tmp/rdv-web-viewer-failed.png)")
        time.sleep(1.0)   # the viewer draws meanwhile; bounded by the deadline


def listening(pid: int) -> set[tuple[str, int]]:
    """The TCP addresses ``pid`` and its descendants listen on."""
    out = set()
    for p in [psutil.Process(pid), *descendants(pid)]:
        try:
            out |= {(c.laddr.ip, c.laddr.port) for c in p.net_connections("tcp")
                    if c.status == psutil.CONN_LISTEN}
        except psutil.NoSuchProcess:
            pass
    return out


@pytest.mark.timeout(420)
def test_serve_shows_a_running_swarm_in_a_browser_on_loopback(tmp_path):
    scn = tmp_path / "six.toml"
    scn.write_text(scenario_text(TEN[:6]))
    swarm = f"web-{secrets.token_hex(4)}"
    port = free_tcp_port()
    procs = Procs(tmp_path)
    try:
        mon = procs.start("monitor", ["monitor", "--swarm", swarm, "--scenario", str(scn),
                                      "--serve", "--listen", loopback_endpoint(port),
                                      "--no-multicast", "--insecure", "--duration", "400"])
        url = wait_for_log(procs, "monitor", r"web viewer at (http://\S+)", 60).group(1)
        wait_for_log(procs, "monitor", "watching swarm", 60)
        assert url.startswith("http://127.0.0.1:") and "rerun%2Bhttp%3A%2F%2F127.0.0.1" in url
        addrs = listening(mon.pid)
        assert len(addrs) >= 2 and {ip for ip, _ in addrs} == {"127.0.0.1"}, addrs
        servers = descendants(mon.pid)             # the web viewer, stopped with it
        assert servers
        up = procs.start("up", ["up", str(scn), "--swarm", swarm, "--connect",
                                loopback_endpoint(port), "--no-multicast", "--insecure",
                                "--no-monitor"])
        with Chromium(W, H) as browser:
            browser.open(url)
            png = wait_for_screen(browser, lambda p: colour_pixels(p, BLUE, box=MAP) >= 150,
                                  300, "agents (their colour on the map)")
        (tmp_path / "served.png").write_bytes(png)
        up.wait(timeout=200)
        procs.expected_dead.add("up")
        assert up.returncode == 0, procs.tail()
        procs.sup.signal("monitor", signal.SIGTERM)
        mon.wait(timeout=30)
        procs.expected_dead.add("monitor")
        assert mon.returncode == 0, procs.tail()
        assert "rdv monitor: stopped (SIGTERM)" in procs.log("monitor")
        _, running = psutil.wait_procs(servers, timeout=10)
        assert not running, running
    finally:
        procs.stop_all()
        procs.assert_none_left()


@pytest.mark.timeout(300)
def test_the_map_is_drawn_north_up(tmp_path):
    """Three agents of three colours at known ENU positions, served to the browser: the one
    at (2, 3) is drawn below and left of the one at (20, 20), level with the one at
    (20, 3)."""
    from rdv.monitor import rerun_log as rl
    from rdv.monitor.swarm_view import SwarmState

    rec, web = rl.open_recording(rl.SinkSpec(serve=True), air=False)
    assert web is not None
    try:
        out = rl.MonitorLog(rec, air=False)
        st = SwarmState(default_eps_m=1.0)
        where = {"single_integrator": (2.0, 3.0), "car": (20.0, 20.0),
                 "double_integrator": (20.0, 3.0)}
        for k in range(3):
            for i, (kind, p) in enumerate(where.items()):
                st.on_beacon(Beacon(src=i, seq=k, t=0.1 * k, kind=kind, position=p,
                                    velocity=(0.0, 0.0), heading=0.0, wall_ns=1))
            st.on_clock(0.1 * k)
            out.frame(st.frame())
        rec.flush()
        with Chromium(W, H) as browser:
            browser.open(web.url)
            png = wait_for_screen(
                browser, lambda p: all(colour_pixels(p, kind_color(k), box=MAP) >= 5
                                       for k in where), 240, "the three agents")
        out.close()
    finally:
        web.close()
    (tmp_path / "north_up.png").write_bytes(png)
    c = {k: centroid(png, kind_color(k), MAP) for k in where}
    si, car, di = c["single_integrator"], c["car"], c["double_integrator"]
    assert si[0] < car[0] and si[1] > car[1], c          # (2, 3): left of and below (20, 20)
    assert abs(si[1] - di[1]) < 10 and si[0] < di[0], c  # level with (20, 3), left of it
    assert abs(car[0] - di[0]) < 10 and car[1] < di[1], c


def centroid(png: bytes, rgb: tuple[int, int, int], box) -> tuple[float, float]:
    """The mean (x, y) screen position, y down, of the pixels of colour ``rgb``."""
    ys, xs = np.nonzero(colour_mask(png, rgb, box=box))
    return float(xs.mean()), float(ys.mean())
