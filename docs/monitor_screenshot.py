"""Make docs/monitor.png: Rerun's web viewer, in headless Chromium, on a real recording.

A manual script (not part of the test suite; tests/integration/monitor/test_web_viewer.py
checks the same path in a real browser). By default it first records a real run,
``rdv up mixed --timeout 12 --rrd <tmp>/mixed.rrd`` (stopped at 12 s of sim time, while
the swarm is still closing, so the graph and the trails show) with ``rdv netem --loss 0.3``
applied while it runs, then serves the file with
Rerun's web viewer on loopback (:class:`rdv.monitor.rerun_log.WebViewer`) and takes the
screenshot in headless Chromium with software WebGL, driven over the DevTools pipe by
``tests/integration/browser_support.py``. It needs only Debian's ``chromium``
(``apt-get install chromium``) and the project's venv: no Node.js, no Playwright.

    .venv/bin/python docs/monitor_screenshot.py [--rrd FILE.rrd] [--out docs/monitor.png]
        [--wait-s 20] [--size 1600,1000] [--at 0.3]
"""

from __future__ import annotations

import argparse
import secrets
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "integration"))

from browser_support import CHROMIUM, Chromium, colour_pixels  # noqa: E402

from rdv.monitor.rerun_log import WebViewer  # noqa: E402
from rdv.monitor.swarm_view import KIND_COLORS  # noqa: E402


def record(tmp: Path) -> Path:
    """A real run of ``mixed``, with ``rdv netem --loss 0.3`` applied while it runs (so the
    impairment and loss plots have something to show)."""
    rrd = tmp / "mixed.rrd"
    swarm = f"docshot-{secrets.token_hex(3)}"
    rdv = [sys.executable, "-m", "rdv"]
    up = subprocess.Popen([*rdv, "up", "mixed", "--swarm", swarm, "--no-multicast",
                           "--timeout", "12", "--rrd", str(rrd)], cwd=tmp,
                          stderr=subprocess.PIPE, text=True)
    running = threading.Event()

    def forward() -> None:            # its progress lines; the first says the run is on
        assert up.stderr is not None
        for line in up.stderr:
            sys.stderr.write(line)
            if line.lstrip().startswith("t = "):
                running.set()

    threading.Thread(target=forward, daemon=True).start()
    try:
        if running.wait(timeout=300):
            subprocess.run([*rdv, "netem", "--swarm", swarm, "--loss", "0.3", "--wait",
                            "60"], cwd=tmp, check=False, timeout=120)
        up.wait(timeout=600)
    finally:
        if up.poll() is None:
            up.terminate()
            up.wait(timeout=60)
    if not rrd.exists():
        sys.exit("no recording was made")
    return rrd


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rrd", type=Path, default=None, help="an existing recording")
    ap.add_argument("--out", type=Path, default=REPO / "docs" / "monitor.png")
    ap.add_argument("--wait-s", type=float, default=20.0,
                    help="wall seconds to let the viewer draw once the agents show")
    ap.add_argument("--size", default="1600,1000")
    ap.add_argument("--at", type=float, default=-1.0, metavar="FRACTION",
                    help="move the time cursor to this fraction of the timeline (default: "
                         "stay at the end)")
    args = ap.parse_args()
    if CHROMIUM is None:
        sys.exit("needs chromium (apt-get install chromium)")
    w, h = (int(v) for v in args.size.split(","))
    with tempfile.TemporaryDirectory() as tmpdir:
        rrd = args.rrd or record(Path(tmpdir))
        web = WebViewer(recording=rrd.resolve())
        try:
            with Chromium(w, h) as browser:
                browser.open(web.url)
                deadline = time.monotonic() + 300
                # the viewer has loaded and drawn once any agent's colour is on the map
                while not any(colour_pixels(browser.screenshot(), c, box=(0, 60, w // 2, h))
                              for c in KIND_COLORS.values()):
                    if time.monotonic() > deadline:
                        sys.exit("the viewer drew no agent within 300 s")
                    time.sleep(1.0)   # the viewer loads meanwhile; bounded by the deadline
                if args.at >= 0:
                    # the collapsed time panel's strip, 14 px above the bottom, from x ≈ 294
                    # to w − 209 px (the viewer's layout at 1600 × 1000); a click there
                    # moves the time cursor
                    x0, x1 = 294, w - 209
                    browser.click(x0 + args.at * (x1 - x0), h - 14)
                time.sleep(args.wait_s)   # let it finish drawing (a picture, not a test)
                args.out.parent.mkdir(parents=True, exist_ok=True)
                args.out.write_bytes(browser.screenshot())
        finally:
            web.close()
    print(f"screenshot: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
