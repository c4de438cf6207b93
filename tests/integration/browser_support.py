"""Headless Chromium for the tests, driven over the DevTools protocol on a pipe.

:class:`Chromium` starts Debian's ``chromium`` (``CHROMIUM`` is its path, None when it is
not installed) with ``--remote-debugging-pipe``: DevTools messages are JSON objects, each
ended by a NUL byte, written to the browser's fd 3 and read from its fd 4, so no port, no
websocket and no client library are needed. It opens one page, loads a URL and takes
screenshots (PNG bytes). The flags are the ones that work on this machine's closed network
(no background connections, a fresh profile) with WebGL in software (SwiftShader), which
Rerun's web viewer needs.

:func:`colour_mask` and :func:`colour_pixels` read a screenshot's pixels (Pillow, which
Rerun's SDK installs).
"""

from __future__ import annotations

import contextlib
import fcntl
import io
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["CHROMIUM", "Chromium", "colour_mask", "colour_pixels"]

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")

FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist",
         "--hide-scrollbars", "--mute-audio")


class Chromium:
    """One headless browser and one page (``with Chromium(...) as b: b.open(url)``)."""

    def __init__(self, width: int = 1600, height: int = 1000,
                 executable: str | None = CHROMIUM) -> None:
        if executable is None:
            raise FileNotFoundError("chromium is not installed (apt-get install chromium)")
        self.profile = Path(tempfile.mkdtemp(prefix="rdv-chromium-"))
        to_browser_r, self._to_browser = os.pipe()
        self._from_browser, from_browser_w = os.pipe()
        # the browser's fd 3 reads commands, its fd 4 writes replies and events: the pipe's
        # ends go there in a trampoline (this interpreter), which then becomes the browser
        r = fcntl.fcntl(to_browser_r, fcntl.F_DUPFD, 10)
        w = fcntl.fcntl(from_browser_w, fcntl.F_DUPFD, 10)
        for fd in (to_browser_r, from_browser_w):
            os.close(fd)
        argv = [executable, *FLAGS, f"--user-data-dir={self.profile}",
                f"--window-size={width},{height}", "--remote-debugging-pipe", "about:blank"]
        self.proc = subprocess.Popen(
            [sys.executable, "-c", "import os, sys; os.dup2(int(sys.argv[1]), 3); "
             "os.dup2(int(sys.argv[2]), 4); os.execv(sys.argv[3], sys.argv[3:])",
             str(r), str(w), *argv],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            pass_fds=(r, w), start_new_session=True)
        to_browser_r, from_browser_w = r, w
        os.close(to_browser_r)
        os.close(from_browser_w)
        self._next_id = 0
        self._replies: dict[int, dict] = {}
        self._cond = threading.Condition()
        self._closed = False
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        self.width, self.height = width, height
        self.session: str | None = None

    # ------------------------------------------------------------------ protocol
    def _read(self) -> None:
        buf = b""
        with os.fdopen(self._from_browser, "rb", buffering=0) as f:
            while True:
                chunk = f.read(1 << 16)
                if not chunk:
                    break
                buf += chunk
                *msgs, buf = buf.split(b"\0")
                for raw in msgs:
                    msg = json.loads(raw)
                    if "id" in msg:
                        with self._cond:
                            self._replies[msg["id"]] = msg
                            self._cond.notify_all()
        with self._cond:
            self._closed = True
            self._cond.notify_all()

    def call(self, method: str, timeout_s: float = 60.0, **params: Any) -> dict:
        """One DevTools command (to the page once :meth:`open` attached it); its result."""
        with self._cond:
            self._next_id += 1
            mid = self._next_id
        msg: dict[str, Any] = {"id": mid, "method": method, "params": params}
        if self.session is not None and not method.startswith("Target."):
            msg["sessionId"] = self.session
        os.write(self._to_browser, json.dumps(msg).encode() + b"\0")
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while mid not in self._replies:
                left = deadline - time.monotonic()
                if self._closed or left <= 0:
                    raise TimeoutError(f"chromium did not answer {method} within "
                                       f"{timeout_s:g} s (exit {self.proc.poll()})")
                self._cond.wait(left)
            reply = self._replies.pop(mid)
        if "error" in reply:
            raise RuntimeError(f"{method}: {reply['error']}")
        return reply.get("result", {})

    # ------------------------------------------------------------------ page
    def open(self, url: str) -> None:
        """A new page at ``url``, the size of the window."""
        target = self.call("Target.createTarget", url=url)["targetId"]
        self.session = self.call("Target.attachToTarget", targetId=target,
                                 flatten=True)["sessionId"]
        self.call("Emulation.setDeviceMetricsOverride", width=self.width, height=self.height,
                  deviceScaleFactor=1, mobile=False)

    def click(self, x: float, y: float) -> None:
        """A left click at (x, y) CSS pixels of the page."""
        for kind in ("mousePressed", "mouseReleased"):
            self.call("Input.dispatchMouseEvent", type=kind, x=x, y=y, button="left",
                      clickCount=1)

    def screenshot(self, timeout_s: float = 180.0) -> bytes:
        """The page as PNG bytes (while the page is still being committed, it has none to
        give: asked again until ``timeout_s``)."""
        import base64

        deadline = time.monotonic() + timeout_s
        while True:
            try:
                reply = self.call("Page.captureScreenshot", timeout_s=timeout_s, format="png")
                return base64.b64decode(reply["data"])
            except RuntimeError as err:
                if "Not attached to an active page" not in str(err) or \
                        time.monotonic() > deadline:
                    raise
            time.sleep(0.2)   # the page is being committed; bounded by the deadline

    def close(self) -> None:
        """Stop the browser and every process it started (its own process group)."""
        for sig in (signal.SIGTERM, signal.SIGKILL):
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.proc.pid, sig)
            try:
                self.proc.wait(timeout=10)
                break
            except subprocess.TimeoutExpired:
                continue
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.proc.pid, signal.SIGKILL)      # its helpers, if any outlived it
        os.close(self._to_browser)
        self._reader.join(timeout=5)
        shutil.rmtree(self.profile, ignore_errors=True)

    def __enter__(self) -> Chromium:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def colour_mask(png: bytes, rgb: tuple[int, int, int], tol: int = 12,
                box: tuple[int, int, int, int] | None = None) -> np.ndarray:
    """Which pixels of the screenshot (within ``box`` = left, top, right, bottom, if given;
    the mask's coordinates are then the box's) are within ``tol`` of ``rgb`` on every
    channel."""
    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.int16)
    if box is not None:
        x0, y0, x1, y1 = box
        img = img[y0:y1, x0:x1]
    return (np.abs(img - np.asarray(rgb, dtype=np.int16)) <= tol).all(axis=-1)


def colour_pixels(png: bytes, rgb: tuple[int, int, int], tol: int = 12,
                  box: tuple[int, int, int, int] | None = None) -> int:
    """How many pixels :func:`colour_mask` finds."""
    return int(colour_mask(png, rgb, tol, box).sum())
