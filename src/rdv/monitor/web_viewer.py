"""Rerun's web viewer as a process of the monitor's own (``rdv monitor --serve``): the
viewer's HTTP server and the gRPC proxy it reads, bound to one address, stopped with the
monitor (and when the monitor dies). No Rerun import: it runs the viewer's executable."""

from __future__ import annotations

import os
import queue
import re
import subprocess
import sys
import threading
import time
import urllib.parse
from pathlib import Path

__all__ = ["WebViewer"]


# Run before the viewer (which it becomes): SIGTERM when the parent dies (prctl
# PR_SET_PDEATHSIG, kept across exec), unless the parent died already.
_DIE_WITH_PARENT = (
    "import ctypes, os, signal, sys\n"
    "ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)\n"
    "if os.getppid() != int(sys.argv[1]): sys.exit(1)\n"
    "os.execv(sys.argv[2], sys.argv[2:])\n")


class WebViewer:
    """Rerun's web viewer, served over HTTP, with the gRPC proxy it reads from: the
    ``rerun --serve-web`` of the installed package, as a child process, both servers bound
    to ``bind`` (loopback by default).

    ``url`` is the page to open (it names the proxy: ``?url=rerun+http://.../proxy``);
    ``grpc_url`` the proxy, where a recording streams to (and where a native viewer can
    connect: ``rerun <grpc_url>``). The page keeps what it received after the server
    stops.
    """

    READY_S = 30.0

    def __init__(self, bind: str = "127.0.0.1", web_port: int = 0, grpc_port: int = 0,
                 recording: Path | None = None) -> None:
        self.bind = bind
        argv = [*_viewer_binary(), "--serve-web", "--bind", bind, "--web-viewer-port",
                str(web_port), "--port", str(grpc_port)]
        if recording is not None:            # serve that file (not a proxy for streams)
            argv.append(str(recording))
        if sys.platform == "linux":
            argv = [sys.executable, "-c", _DIE_WITH_PARENT, str(os.getpid()), *argv]
        # A session of its own: a signal to this process's group (rdv up stops the monitor
        # so) leaves it serving until the recording is closed, then :meth:`close` stops it;
        # on Linux it also gets SIGTERM if this process dies first.
        self.proc = subprocess.Popen(
            argv, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            text=True, errors="replace", start_new_session=True,
            env={**os.environ, "NO_COLOR": "1", "RUST_LOG": "info"})
        web, grpc, said = self._ports()
        # A wildcard bind is reached on loopback from here; a browser elsewhere uses the
        # host's address in place of 127.0.0.1.
        host = "127.0.0.1" if bind in ("0.0.0.0", "::", "") else bind
        host = f"[{host}]" if ":" in host else host
        if web is None or grpc is None:
            self.close()
            why = said[-1] if said else f"no word from it within {self.READY_S:g} s"
            raise ConnectionError(f"Rerun's web viewer did not start on {bind}: {why}")
        self.grpc_url = f"rerun+http://{host}:{grpc}/proxy"
        self.url = f"http://{host}:{web}/?url={urllib.parse.quote(self.grpc_url, safe='')}"
        self._drain = threading.Thread(target=self._discard, daemon=True)
        self._drain.start()

    def _ports(self) -> tuple[int | None, int | None, list[str]]:
        """The ports it says it listens on (its log lines), waiting READY_S at most."""
        web = grpc = None
        said: list[str] = []
        lines: queue.SimpleQueue = queue.SimpleQueue()
        stream = self.proc.stdout
        assert stream is not None
        threading.Thread(target=lambda: [lines.put(x) for x in stream] + [lines.put(None)],
                         daemon=True).start()
        self._lines = lines
        deadline = time.monotonic() + self.READY_S
        while (web is None or grpc is None) and time.monotonic() < deadline:
            try:
                line = lines.get(timeout=max(0.01, deadline - time.monotonic()))
            except queue.Empty:
                break
            if line is None:
                break
            said.append(line.strip())
            if m := re.search(r"Listening for gRPC connections on \S*:(\d+)", line):
                grpc = int(m.group(1))
            if m := re.search(r"Hosting a web-viewer at https?://\S*:(\d+)", line):
                web = int(m.group(1))
        return web, grpc, said

    def _discard(self) -> None:
        while self._lines.get() is not None:
            pass

    def close(self, timeout_s: float = 5.0) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=timeout_s)


def _viewer_binary() -> list[str]:
    """The viewer's own executable (the ``rerun`` script runs it as a child of its own,
    which a signal to the script would leave behind), else the script."""
    from rdv.comms.output import rerun_program

    try:
        import rerun_cli

        exe = Path(rerun_cli.__file__).with_name("rerun")
    except ImportError:
        return rerun_program()
    return [str(exe)] if exe.is_file() and os.access(exe, os.X_OK) else rerun_program()
