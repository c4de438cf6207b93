"""One probe sequence, run over one MAVLink link against a vehicle: the real firmware (SITL)
or the emulator (``rdv uav-bridge``), giving a normalised table of its answers.

The table is what a companion computer or a ground station sees of the vehicle's
protocol, with what depends on the airframe, the build or the clock left out:

* a command's COMMAND_ACK result (by name), the STATUSTEXTs it caused (numbers replaced by
  ``#``) and the replies it was asked for, with their key fields;
* the set of messages a link gets by default and their rates in *vehicle* time (each
  message's ``time_boot_ms`` clock), rounded to 0.5 Hz ("sporadic" below 0.75 Hz);
* each parameter's existence and MAVLink type (never its value, which is the airframe's).

:class:`ProbeLink` is the link (pymavlink's own ``mavutil``, as a ground station has);
:class:`Probe` runs a sequence: a list of :class:`Step`, each a name and a function of the
link returning one answer (a JSON-able dict). A vehicle's sequence is a function of its
options returning its steps: ``parity.plane.arduplane_sequence``; ArduCopter and
ArduRover add theirs beside it and reuse the link, the steps' helpers and :func:`compare`.

Every sequence first brings the vehicle to the same state, as ArduPilot's autotest does:
for ArduPlane (:mod:`parity.plane`), on the ground with a 3D fix and home, then
``ARMING_CHECK 0``, mode TAKEOFF with ``TKOFF_ALT``, arm, and climb until it is within 5 m
of ``TKOFF_ALT``. The probe then asks its questions in the air. All waits are in vehicle
time with a wall deadline.

Run as a script it regenerates the recording (``--sitl DIR --out FILE``) or probes a
running vehicle (``--url URL``); see :func:`main`.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
import time
from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil

mav = mavutil.mavlink
__all__ = ["Probe", "ProbeLink", "Step", "ack_answer", "cmd_step", "compare", "load", "main",
           "mission_answer", "param_answer", "rate_of", "streams", "text_of"]

GCS_SYSID, GCS_COMPID = 255, 190
RESULTS = {getattr(mav, n): n.removeprefix("MAV_RESULT_") for n in dir(mav)
    if n.startswith("MAV_RESULT_") and n != "MAV_RESULT_ENUM_END"}
MISSION_RESULTS = {getattr(mav, n): n.removeprefix("MAV_MISSION_") for n in dir(mav)
                   if n.startswith("MAV_MISSION_") and n[12:13].isupper()
                   and "TYPE" not in n and n != "MAV_MISSION_RESULT_ENUM_END"}
PARAM_TYPES = {getattr(mav, n): n.removeprefix("MAV_PARAM_TYPE_") for n in dir(mav)
               if n.startswith("MAV_PARAM_TYPE_") and n != "MAV_PARAM_TYPE_ENUM_END"}
_NUMBER = re.compile(r"-?\d+(\.\d+)?")


def text_of(msg: Any) -> str:
    """A STATUSTEXT with its numbers as ``#`` (altitudes, headings, ids vary by airframe)."""
    return _NUMBER.sub("#", str(msg.text).rstrip("\x00"))


def rate_class(hz: float) -> float | str:
    """A rate rounded to 0.5 Hz below 2 Hz and to 2.5 Hz above (over a few seconds of
    vehicle time a faster stream's count jitters by a message or two), or "sporadic"
    below 0.75 Hz."""
    if hz < 0.75:
        return "sporadic"
    return round(hz * 2.0) / 2.0 if hz < 2.0 else round(hz / 2.5) * 2.5


# ============================================================================ the link


class ProbeLink:
    """One MAVLink link to the vehicle under probe, as a ground station (system 255).

    It keeps the vehicle's clock (the newest ``time_boot_ms`` it has seen: vehicle time,
    whatever the speed-up), sends a GCS HEARTBEAT every second of it, and keeps every
    message it read with the vehicle time it arrived at, so a step can look at what came
    after its request.
    """

    def __init__(self, url: str, *, wall_timeout_s: float = 60.0,
                 alive: Callable[[], bool] | None = None) -> None:
        self.conn = mavutil.mavlink_connection(url, source_system=GCS_SYSID,
                                               source_component=GCS_COMPID,
                                               dialect="ardupilotmega", autoreconnect=False)
        self.mav = self.conn.mav
        self.wall_timeout_s = wall_timeout_s
        self.alive = alive or (lambda: True)
        self.vt_s = 0.0                     # vehicle time, s
        self.log: list[tuple[float, Any]] = []
        self.sysid = 0
        self.heartbeats = True
        self._hb_due_s = -math.inf
        self._wall_hb = 0.0

    def close(self) -> None:
        self.conn.close()

    # ------------------------------------------------------------------ reading

    def _heartbeat(self) -> None:
        now = time.monotonic()
        if self.heartbeats and (self.vt_s >= self._hb_due_s or now - self._wall_hb > 1.0):
            self.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            self._hb_due_s, self._wall_hb = self.vt_s + 1.0, now

    def pump(self, timeout_s: float = 0.05) -> Any | None:
        """Read one message (or None), keep it, advance the vehicle clock."""
        self._heartbeat()
        m = self.conn.recv_match(blocking=True, timeout=timeout_s)
        if m is None or m.get_type() == "BAD_DATA":
            return None
        if self.sysid and m.get_srcSystem() != self.sysid:
            return None
        t = getattr(m, "time_boot_ms", None)
        if isinstance(t, int) and m.get_type() != "TIMESYNC":
            self.vt_s = max(self.vt_s, t / 1000.0)
        self.log.append((self.vt_s, m))
        return m

    def mark(self) -> int:
        return len(self.log)

    def since(self, mark: int, kinds: str | Iterable[str] | None = None) -> list[Any]:
        want = {kinds} if isinstance(kinds, str) else None if kinds is None else set(kinds)
        return [m for _, m in self.log[mark:] if want is None or m.get_type() in want]

    def wait(self, pred: Callable[[Any], bool], vehicle_s: float, *,
             wall_s: float | None = None) -> Any | None:
        """The first message read from now on for which ``pred`` holds, within
        ``vehicle_s`` of vehicle time (and a wall deadline); None if none came."""
        end_vt = self.vt_s + vehicle_s
        deadline = time.monotonic() + (wall_s or self.wall_timeout_s)
        while self.vt_s <= end_vt and time.monotonic() < deadline:
            if not self.alive():
                raise RuntimeError("the vehicle is gone")
            m = self.pump()
            if m is not None and pred(m):
                return m
        return None

    def wait_type(self, kind: str, vehicle_s: float, cond: Callable[[Any], bool] | None = None
                  ) -> Any | None:
        return self.wait(lambda m: m.get_type() == kind and (cond is None or cond(m)),
                         vehicle_s)

    def run_for(self, vehicle_s: float) -> None:
        """Read for ``vehicle_s`` of vehicle time."""
        self.wait(lambda m: False, vehicle_s)

    def connect(self, timeout_s: float = 120.0) -> Any:
        """Wait for the vehicle's HEARTBEAT (autopilot component 1) and take its system id."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            m = self.pump(0.2)
            if (m is not None and m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1
                    and m.type != mav.MAV_TYPE_GCS):
                self.sysid = m.get_srcSystem()
                return m
        raise TimeoutError(f"no HEARTBEAT in {timeout_s} s")

    # ------------------------------------------------------------------ asking

    def command(self, cmd: int, *params: float, frame: int | None = None,
                x: float = 0.0, y: float = 0.0, z: float = 0.0, vehicle_s: float = 3.0
                ) -> tuple[str | None, int]:
        """Send a command (COMMAND_INT when ``frame`` is given, else COMMAND_LONG with
        ``params`` 1-7), again if no ACK came; (the ACK's result name or None, the log
        mark before sending)."""
        p = list(params) + [0.0] * (7 - len(params))
        mark = self.mark()
        ack = None
        for _ in range(2):                  # once more if no ACK came (a lost datagram)
            if frame is None:
                self.mav.command_long_send(self.sysid, 1, cmd, 0, *p)
            else:
                self.mav.command_int_send(self.sysid, 1, frame, cmd, 0, 0, *p[:4],
                                          int(x), int(y), z)
            ack = self.wait_type("COMMAND_ACK", vehicle_s, lambda a: a.command == cmd)
            if ack is not None:
                break
        return (None if ack is None else RESULTS.get(ack.result, str(ack.result))), mark

    def texts(self, mark: int) -> list[str]:
        return [text_of(m) for m in self.since(mark, "STATUSTEXT")]

    def param(self, name: str, vehicle_s: float = 3.0) -> Any | None:
        self.mav.param_request_read_send(self.sysid, 1, name.encode(), -1)
        return self.wait_type("PARAM_VALUE", vehicle_s,
                              lambda m: str(m.param_id).rstrip("\x00") == name)

    def set_param(self, name: str, value: float, kind: int = mav.MAV_PARAM_TYPE_REAL32,
                  vehicle_s: float = 3.0) -> Any | None:
        self.mav.param_set_send(self.sysid, 1, name.encode(), value, kind)
        return self.wait_type("PARAM_VALUE", vehicle_s,
                              lambda m: str(m.param_id).rstrip("\x00") == name)

    def set_mode(self, number: int) -> tuple[str | None, int]:
        return self.command(mav.MAV_CMD_DO_SET_MODE, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                            number)

    def mode(self, vehicle_s: float = 2.0) -> int | None:
        hb = self.wait_type("HEARTBEAT", vehicle_s, lambda m: m.get_srcComponent() == 1)
        return None if hb is None else int(hb.custom_mode)

    def position(self, vehicle_s: float = 3.0) -> Any | None:
        return self.wait_type("GLOBAL_POSITION_INT", vehicle_s)

    def interval(self, msg_id: int, interval_us: float) -> str | None:
        return self.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval_us)[0]


# ============================================================================ the probe


@dataclass(frozen=True)
class Step:
    """One question: its name (the table's key) and what asks it."""

    name: str
    ask: Callable[[ProbeLink], dict[str, Any]]


@dataclass
class Probe:
    """A sequence of steps run in order over one link (see the module docstring)."""

    steps: list[Step]
    progress: Callable[[str], None] | None = None
    answers: dict[str, Any] = field(default_factory=dict)

    def run(self, link: ProbeLink) -> dict[str, Any]:
        for step in self.steps:
            if self.progress is not None:
                self.progress(step.name)
            try:
                self.answers[step.name] = step.ask(link)
            except Exception as err:  # one failed question must not hide the others
                self.answers[step.name] = {"error": f"{type(err).__name__}: {err}"}
        return self.answers


def compare(expected: dict[str, Any], got: dict[str, Any]) -> list[str]:
    """One line per answer that differs (or is missing on either side)."""
    out = []
    for name in list(expected) + [n for n in got if n not in expected]:
        a, b = expected.get(name), got.get(name)
        if a != b:
            out.append(f"{name}: expected {json.dumps(a, sort_keys=True)}, "
                       f"got {json.dumps(b, sort_keys=True)}")
    return out


def load(path: Path) -> dict[str, Any]:
    return json.loads(path.read_text())["answers"]


# ---------------------------------------------------------------- answers common to vehicles


def ack_answer(link: ProbeLink, result: str | None, mark: int, *, settle_s: float = 1.0,
               follow: Iterable[str] = ()) -> dict[str, Any]:
    """The ACK, the STATUSTEXTs within ``settle_s`` of vehicle time, and which of the
    ``follow`` message types came."""
    link.run_for(settle_s)
    out: dict[str, Any] = {"ack": result, "text": link.texts(mark)}
    follow = list(follow)
    if follow:
        got = {m.get_type() for m in link.since(mark, follow)}
        out["follow"] = sorted(got)
    return out


def cmd_step(name: str, cmd: int, *params: float, frame: int | None = None, x: float = 0,
             y: float = 0, z: float = 0, follow: Iterable[str] = (), settle_s: float = 1.0,
             then: Callable[[ProbeLink, dict[str, Any]], None] | None = None) -> Step:
    """A command and its answer (:func:`ack_answer`); ``then`` may add to the answer."""

    def ask(link: ProbeLink) -> dict[str, Any]:
        result, mark = link.command(cmd, *params, frame=frame, x=x, y=y, z=z)
        out = ack_answer(link, result, mark, settle_s=settle_s, follow=follow)
        if then is not None:
            then(link, out)
        return out

    return Step(name, ask)


def streams(link: ProbeLink, vehicle_s: float = 20.0) -> dict[str, Any]:
    """The message types the link gets in ``vehicle_s`` and their rates (vehicle time)."""
    mark = link.mark()
    t0 = link.vt_s
    link.run_for(vehicle_s)
    span = max(link.vt_s - t0, 1e-3)
    counts = Counter(m.get_type() for m in link.since(mark)
                     if m.get_srcComponent() == 1)
    for reply in ("STATUSTEXT", "COMMAND_ACK", "PARAM_VALUE"):
        counts.pop(reply, None)
    return {k: rate_class(n / span) for k, n in sorted(counts.items())}


def rate_of(link: ProbeLink, kind: str, vehicle_s: float = 6.0) -> float | str:
    mark = link.mark()
    t0 = link.vt_s
    link.run_for(vehicle_s)
    n = len(link.since(mark, kind))
    return rate_class(n / max(link.vt_s - t0, 1e-3))


def param_answer(pv: Any | None, *, value: bool = False) -> dict[str, Any] | None:
    """A PARAM_VALUE: its type, whether the reply's index is −1, and (``value``) its value
    (only for parameters that are not the airframe's)."""
    if pv is None:
        return None
    out: dict[str, Any] = {"type": PARAM_TYPES.get(pv.param_type, str(pv.param_type)),
                           "index_none": pv.param_index == 65535}
    if value:
        out["value"] = pv.param_value
    return out


def mission_answer(m: Any | None) -> Any:
    if m is None:
        return None
    t = m.get_type()
    if t == "MISSION_ACK":
        return {"MISSION_ACK": MISSION_RESULTS.get(m.type, str(m.type))}
    if t == "MISSION_COUNT":
        return {"MISSION_COUNT": m.count}
    if t in ("MISSION_REQUEST", "MISSION_REQUEST_INT"):
        return {t: m.seq}
    if t in ("MISSION_ITEM", "MISSION_ITEM_INT"):
        return {t: {"seq": m.seq, "command": m.command, "frame": m.frame}}
    return {t: True}


# ============================================================================ the script


def probe_url(url: str, steps: list[Step], *, progress: bool = True,
              alive: Callable[[], bool] | None = None) -> dict[str, Any]:
    link = ProbeLink(url, alive=alive)
    try:
        link.connect()
        say = (lambda s: print(f"probe: {s}", file=sys.stderr, flush=True)) if progress \
            else None
        return Probe(steps, progress=say).run(link)
    finally:
        link.close()


def write_table(answers: dict[str, Any], path: Path, about: dict[str, Any]) -> None:
    doc = {"about": about, "answers": answers}
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(doc, indent=1, sort_keys=False) + "\n")
    tmp.replace(path)


def main(argv: list[str] | None = None) -> int:
    """``probe.py --sitl DIR --out FILE``: start ArduPlane SITL from DIR (laid out as
    ../shared/sitl), probe it and write the table; ``--url URL``: probe a running vehicle
    and print the table (or compare it with ``--compare FILE``)."""
    ap = argparse.ArgumentParser(description=main.__doc__)
    ap.add_argument("--sitl", type=Path, help="ArduPilot SITL directory (bin/, params/)")
    ap.add_argument("--url", help="probe a running vehicle at this pymavlink URL")
    ap.add_argument("--out", type=Path, help="write the table here")
    ap.add_argument("--compare", type=Path, help="compare with this recorded table")
    ap.add_argument("--speedup", type=float, default=5.0)
    args = ap.parse_args(argv)
    from parity.plane import arduplane_sequence  # the vehicles' sequences use this module

    steps = arduplane_sequence()
    if args.sitl is not None:
        os.environ["RDV_ARDUPILOT_SITL"] = str(args.sitl.resolve())
        import tempfile

        import sitl_support  # reads RDV_ARDUPILOT_SITL when imported
        with tempfile.TemporaryDirectory() as d, \
                sitl_support.Sitl(Path(d), speedup=args.speedup) as s:
            answers = probe_url(s.url(0), steps, alive=lambda: s.proc.poll() is None)
        commit = (args.sitl / "COMMIT").read_text().split()[0] if (
            args.sitl / "COMMIT").is_file() else "?"
        about = {"vehicle": "ArduPlane 4.6.2 SITL", "commit": commit,
                 "made_by": "tests/integration/parity/probe.py --sitl DIR --out FILE"}
    elif args.url:
        answers = probe_url(args.url, steps)
        about = {"vehicle": args.url}
    else:
        ap.error("give --sitl DIR or --url URL")
    if args.out is not None:
        write_table(answers, args.out, about)
    if args.compare is not None:
        diff = compare(load(args.compare), answers)
        print("\n".join(diff) or "no differences")
        return 1 if diff else 0
    if args.out is None:
        print(json.dumps(answers, indent=1))
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    sys.exit(main())
