"""The launch step: take a fixed wing off, as ArduPilot's own tests do, when asked to.

A companion never takes off on its own (:mod:`rdv.agent.fixed_wing`). When the operator
asks for it (``rdv agent --launch``, or ``launch = true`` in the scenario's fixed-wing
control table), :class:`Launch` does what ArduPilot's autotest does in
``Tools/autotest/arduplane.py: takeoff_in_TAKEOFF`` (4.6.2), with ArduPlane's TAKEOFF
mode (``ArduPlane/mode_takeoff.cpp``): mode TAKEOFF, TKOFF_ALT, wait until ready to arm
(``vehicle_test_suite.py: wait_ready_to_arm``: the EKF, the GPS, home, the pre-arm bit),
arm, wait until at TKOFF_ALT. Step by step, each said once in one line:

0. On a link whose streams nobody set (a ground station's), ask for what the launch
   reads (:data:`LAUNCH_STREAMS`); the agent's link has them already.
1. **Anything to launch?** Once the vehicle's state is known (HEARTBEAT, VFR_HUD, and its
   landed state where it sends EXTENDED_SYS_STATE), a vehicle already armed and flying
   (:class:`~rdv.mavlink.readiness.AirborneWatch`, without its hold) has nothing to
   launch: the step ends at once (today's emulator starts armed in the air).
2. **A position**: ModeTakeoff sets up its climb only with a position and a home
   (``ModeTakeoff::update``), so the step waits for
   :func:`~rdv.mavlink.readiness.position_waits` (fix, EKF, origin).
3. **TKOFF_ALT** = the launch altitude (m above home; PARAM_SET until PARAM_VALUE echoes
   it); on the agent's link, SYS_STATUS at 1 Hz while it waits to arm.
4. **Mode TAKEOFF** (MAV_CMD_DO_SET_MODE), until the HEARTBEAT shows it.
5. **Ready to arm**: SYS_STATUS's MAV_SYS_STATUS_PREARM_CHECK healthy (the autotest's
   ``wait_prearm_sys_status_healthy``), where the vehicle reports that bit; ArduPilot's
   "PreArm:" texts are relayed once each.
6. **Arm** (MAV_CMD_COMPONENT_ARM_DISARM), again every few seconds until the HEARTBEAT
   says armed. ARMING_CHECK is the vehicle's business (a SITL's parameter file may turn
   the checks off; this step never does). In TAKEOFF mode ArduPlane then runs its own
   take-off: full throttle, level wings, pitch TKOFF_LVL_PITCH, towards a loiter point
   TKOFF_DIST ahead.
7. **Airborne at altitude**: armed, flying, and at least TKOFF_ALT − 2 m above home (the
   end of ArduPlane's climb stage). The step is done; the agent's usual take-over follows.

If the mode is changed away from TAKEOFF by someone else, or the vehicle disarms, after
step 4, the launch is abandoned (said so): the operator decides. Pure MAVLink sequencing
through :class:`~rdv.mavlink.link.VehicleLink` (no swarm, no Zenoh), non-blocking:
:meth:`Launch.step` after each poll of the link, or :func:`launch` to run it through.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable

from rdv.mavlink.io import mavlink as mv
from rdv.mavlink.link import CommandTimeout, VehicleLink
from rdv.mavlink.protocol import MODES
from rdv.mavlink.readiness import TAKEOFF_DONE_MARGIN_M, AirborneWatch, position_waits

__all__ = ["DEFAULT_LAUNCH_ALT_M", "LAUNCH_STREAMS", "Launch", "launch"]

log = logging.getLogger("rdv.mavlink.launch")

DEFAULT_LAUNCH_ALT_M = 50.0       # TKOFF_ALT's own default (mode_takeoff.cpp: var_info)
_RETRY_WALL_S = 2.0               # between two requests for TAKEOFF
_ARM_RETRY_WALL_S = 5.0           # between two arm commands
MODE_TAKEOFF = MODES["TAKEOFF"]
# What the launch reads (Hz), asked for on a link whose streams nobody set.
LAUNCH_STREAMS = {"GLOBAL_POSITION_INT": 2.0, "VFR_HUD": 2.0, "SYS_STATUS": 1.0,
                  "EXTENDED_SYS_STATE": 1.0, "GPS_RAW_INT": 1.0, "EKF_STATUS_REPORT": 1.0,
                  "HOME_POSITION": 0.2}


class Launch:
    """One launch of one vehicle (see the module docstring). ``say`` gets each progress
    line. ``ask_streams``: first ask the link for the messages the launch reads
    (:data:`LAUNCH_STREAMS`; nothing is turned off), and learn from the answers whether
    the vehicle streams EKF_STATUS_REPORT and EXTENDED_SYS_STATE. Without it (a caller
    that set the link's streams itself, as the agent does: :class:`rdv.mavlink.intervals.
    Streams`)
    ``ekf_reported`` and ``extended_state`` say so, and SYS_STATUS is asked for only while
    the launch needs it. ``quiet_position``: the caller says what the position waits for
    (the agent does), so the launch does not say it again."""

    def __init__(self, link: VehicleLink, alt_m: float = DEFAULT_LAUNCH_ALT_M, *,
                 say: Callable[[str], None] = log.info, ask_streams: bool = True,
                 quiet_position: bool = False, ekf_reported: bool = True,
                 extended_state: bool = True,
                 wall: Callable[[], float] = time.monotonic) -> None:
        if not 5.0 <= alt_m <= 1000.0:
            raise ValueError(f"launch altitude must be in [5, 1000] m, got {alt_m!r}")
        self.link, self.alt_m, self.say = link, float(alt_m), say
        self.ask_streams = ask_streams
        self.quiet_position = quiet_position
        self.ekf_reported = ekf_reported
        self.watch = AirborneWatch(hold_s=0.0, extended_state=extended_state)
        self._wall = wall
        self.state = "check"
        self.outcome: str | None = None    # "launched", "nothing to launch", "abandoned: …"
        self._said: str | None = None
        self._next_try = -float("inf")
        self._texts_seen = link.statustexts_total
        self._texts_said: set[str] = set()
        self._own_streams = not ask_streams    # the caller's link: SYS_STATUS on and off

    @property
    def done(self) -> bool:
        return self.outcome is not None

    def _wait(self, what: str) -> None:
        if what != self._said:
            self._said = what
            self.say(f"launch: waiting for {what}")

    def _finish(self, outcome: str) -> str:
        self.outcome, self.state = outcome, "done"
        self.say(f"launch: {outcome}")
        return outcome

    def step(self) -> str | None:
        """Advance on the link's latest telemetry; the outcome once done, else None."""
        if self.outcome is not None:
            return self.outcome
        t = self.link.telemetry
        self._relay_prearm_texts()
        if self.state not in ("check", "position", "setup", "mode") and t.mode != MODE_TAKEOFF:
            return self._finish(f"abandoned: the mode was changed to {t.mode_name} "
                                "(the operator decides)")
        handler = getattr(self, f"_{self.state}")
        handler(t)
        return self.outcome

    # ------------------------------------------------------------------ states

    def _check(self, t) -> None:
        if self.ask_streams:
            self.ask_streams = False
            results = {m: self._ask(m, hz) for m, hz in LAUNCH_STREAMS.items()}
            self.ekf_reported = results["EKF_STATUS_REPORT"] == mv.MAV_RESULT_ACCEPTED
            self.watch.extended_state = (results["EXTENDED_SYS_STATE"]
                                         == mv.MAV_RESULT_ACCEPTED)
        known = (t.mode is not None and t.airspeed_mps is not None
                 and (t.landed_state is not None or not self.watch.extended_state))
        if not known:
            self._wait("the vehicle's state (HEARTBEAT, VFR_HUD, EXTENDED_SYS_STATE)")
            return
        if not self.watch.waits(t):
            self._finish(f"nothing to launch: already armed and flying (mode {t.mode_name})")
            return
        self.state = "position"

    def _position(self, t) -> None:
        waits = position_waits(t, ekf_reported=self.ekf_reported)
        if waits:
            self._wait("the vehicle's position" if self.quiet_position else "; ".join(waits))
            return
        self.state = "setup"

    def _setup(self, t) -> None:
        if not self.link.set_param("TKOFF_ALT", self.alt_m):
            self._wait("the vehicle to take TKOFF_ALT (no PARAM_VALUE echoed it)")
            return
        if self._own_streams:
            self._ask("SYS_STATUS", 1.0)
        self.say(f"launch: TKOFF_ALT {self.alt_m:g} m; asking for mode TAKEOFF")
        self.state = "mode"

    def _mode(self, t) -> None:
        if t.mode == MODE_TAKEOFF:
            self.state = "prearm"
            return
        now = self._wall()
        if now >= self._next_try:
            self._next_try = now + _RETRY_WALL_S
            self.link.set_mode("TAKEOFF", wait=False)
        self._wait(f"mode TAKEOFF (mode {t.mode_name})")

    def _prearm(self, t) -> None:
        bit = mv.MAV_SYS_STATUS_PREARM_CHECK
        if t.armed:
            self.state = "climb"
            return
        if t.sensors_present is None:
            self._wait("SYS_STATUS (the pre-arm check)")
            return
        if t.sensors_present & bit and not (t.sensors_health or 0) & bit:
            self._wait("the vehicle's pre-arm checks (SYS_STATUS)")
            return
        self.state = "arm"

    def _arm(self, t) -> None:
        if t.armed:
            self.say("launch: armed; ArduPlane takes off in mode TAKEOFF")
            self.state = "climb"
            return
        now = self._wall()
        if now >= self._next_try:
            self._next_try = now + _ARM_RETRY_WALL_S
            self.link.send_command(mv.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
        self._wait("the vehicle to arm")

    def _climb(self, t) -> None:
        if not t.armed:
            self._finish("abandoned: the vehicle disarmed")
            return
        top = self.alt_m - TAKEOFF_DONE_MARGIN_M
        alt = t.relative_alt_m
        if alt is not None and alt >= top and not self.watch.waits(t):
            if self._own_streams:
                self._ask("SYS_STATUS", 0.0)
            self._finish(f"launched: flying at {alt:.0f} m above home")
            return
        self._wait(f"the climb to {self.alt_m:g} m above home")

    def _ask(self, message: str, hz: float) -> int | None:
        try:
            return self.link.set_message_interval(message, hz)
        except CommandTimeout:
            return None

    def _relay_prearm_texts(self) -> None:
        link = self.link
        new = min(link.statustexts_total - self._texts_seen, len(link.statustexts))
        self._texts_seen = link.statustexts_total
        for _, text in list(link.statustexts)[len(link.statustexts) - new:]:
            if text.startswith(("PreArm:", "Arm:")) and text not in self._texts_said:
                self._texts_said.add(text)
                self.say(f"launch: the vehicle says {text!r}")


def launch(link: VehicleLink, alt_m: float = DEFAULT_LAUNCH_ALT_M, *, timeout_s: float,
           say: Callable[[str], None] = log.info) -> str:
    """Run a :class:`Launch` through on a link whose streams nobody set (a ground
    station's, ``rdv up``'s), polling it and keeping its heartbeat going, until it is
    done (its outcome) or ``timeout_s`` of wall time pass (TimeoutError)."""
    step = Launch(link, alt_m, say=say)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        link.poll(0.02)
        link.tick()
        outcome = step.step()
        if outcome is not None:
            return outcome
    raise TimeoutError(f"launch not done in {timeout_s:g} s (state {step.state})")
