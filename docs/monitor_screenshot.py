"""Make docs/monitor.png: the Rerun web viewer, in headless Chromium, on a real recording.

A manual script (not part of the test suite). By default it first records a real run,
``rdv up mixed --timeout 12 --rrd <tmp>/mixed.rrd`` (stopped at 12 s of sim time, while
the swarm is still closing, so the graph and the trails show), then serves the file
with ``rerun --serve-web`` on loopback and takes the screenshot in headless Chromium
(software WebGL) driven by playwright-core, which waits for the viewer to load and draw.
Needs Debian's ``chromium`` and ``npm install playwright-core`` in ``--node-modules``'s
parent directory (e.g. ``cd /tmp/pw && npm install playwright-core``).

    .venv/bin/python docs/monitor_screenshot.py --node-modules /tmp/pw/node_modules
        [--rrd FILE.rrd] [--out docs/monitor.png] [--wait-ms 25000] [--size 1600,1000]
        [--at 0.3]
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import urllib.parse
import urllib.request
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
VENV_BIN = REPO / ".venv" / "bin"


_JS = r"""
const { chromium } = require('playwright-core');
const [exe, url, out, w, h, waitMs, at] = process.argv.slice(2);
(async () => {
  const browser = await chromium.launch({ executablePath: exe, headless: true,
    args: ['--use-angle=swiftshader', '--enable-unsafe-swiftshader', '--ignore-gpu-blocklist',
           '--no-sandbox'] });
  const page = await browser.newPage({ viewport: { width: +w, height: +h } });
  await page.goto(url);
  await page.waitForSelector('canvas', { timeout: 120000 });
  await page.waitForTimeout(+waitMs);
  if (+at >= 0) {
    // the collapsed time panel's strip: from x ≈ 294 px to w − 209 px, 14 px above the
    // bottom (the viewer's layout at 1600 × 1000); a click there moves the time cursor
    const x0 = 294, x1 = +w - 209;
    await page.mouse.click(x0 + (+at) * (x1 - x0), +h - 14);
    await page.waitForTimeout(3000);
  }
  await page.screenshot({ path: out });
  await browser.close();
})().catch((e) => { console.error(e); process.exit(1); });
"""


def free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def record(tmp: Path) -> Path:
    rrd = tmp / "mixed.rrd"
    subprocess.run([str(VENV_BIN / "rdv"), "up", "mixed", "--no-multicast", "--timeout", "12",
                    "--rrd", str(rrd)], cwd=tmp, check=False, timeout=600)
    if not rrd.exists():
        sys.exit("no recording was made")
    return rrd


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rrd", type=Path, default=None, help="an existing recording")
    ap.add_argument("--out", type=Path, default=REPO / "docs" / "monitor.png")
    ap.add_argument("--wait-ms", type=int, default=25000,
                    help="wall ms to let the viewer load and draw before the shot")
    ap.add_argument("--node-modules", type=Path, required=True,
                    help="a node_modules directory holding playwright-core")
    ap.add_argument("--size", default="1600,1000")
    ap.add_argument("--at", type=float, default=-1.0, metavar="FRACTION",
                    help="move the time cursor to this fraction of the timeline (default: "
                         "stay at the end)")
    args = ap.parse_args()
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        sys.exit("needs chromium (apt-get install chromium)")
    with tempfile.TemporaryDirectory() as tmpdir:
        tmp = Path(tmpdir)
        rrd = args.rrd or record(tmp)
        web, grpc = free_port(), free_port()
        server = subprocess.Popen([str(VENV_BIN / "rerun"), "--serve-web", "--bind", "127.0.0.1",
                                   "--web-viewer-port", str(web), "--port", str(grpc), str(rrd)],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                  start_new_session=True)
        try:
            deadline = time.monotonic() + 30
            while True:
                try:
                    urllib.request.urlopen(f"http://127.0.0.1:{web}/", timeout=1).read()
                    break
                except OSError:
                    if time.monotonic() > deadline:
                        sys.exit("the web viewer did not come up")
                    time.sleep(0.2)   # polling for the server, bounded by the deadline
            src = urllib.parse.quote(f"rerun+http://127.0.0.1:{grpc}/proxy", safe="")
            url = f"http://127.0.0.1:{web}/?url={src}"
            args.out.parent.mkdir(parents=True, exist_ok=True)
            w, h = (int(v) for v in args.size.split(","))
            js = tmp / "shot.cjs"
            js.write_text(_JS)
            env = dict(os.environ, NODE_PATH=str(args.node_modules.resolve()))
            subprocess.run(["node", str(js), chromium, url, str(args.out.resolve()), str(w),
                            str(h), str(args.wait_ms), str(args.at)], check=True, timeout=300,
                           env=env)
        finally:
            os.killpg(server.pid, signal.SIGTERM)
            server.wait(timeout=10)
    print(f"screenshot: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
