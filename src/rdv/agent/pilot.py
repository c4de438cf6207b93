"""How the fixed-wing agent flies its vehicle, and when it does not.

:class:`Pilot` takes over a flying ArduPlane, flies the core's commands with only what
ArduPlane honours in GUIDED, and hands it back to whoever changes its mode. It never
arms, never takes off and never switches a vehicle on the ground to GUIDED:

* **waiting**: until the vehicle is armed and airborne
  (:class:`rdv.mavlink.readiness.AirborneWatch`: armed, ArduPlane's own "flying",
  flying speed, no take-off in progress, held 5 s of the vehicle's time). What it waits
  for is said in one line, and again when that changes.
* **taking over**: the first command asks for GUIDED (DO_REPOSITION with the change-mode
  flag, or DO_SET_MODE for the attitude interface), again every 2 s of the vehicle's
  time until the HEARTBEAT shows GUIDED; said once. If the mode changes to anything
  else meanwhile, that is the operator's choice (below).
* **guided**: once a HEARTBEAT shows GUIDED, the cruise airspeed (as EAS) and altitude
  (MAV_CMD_GUIDED_CHANGE_SPEED / _ALTITUDE, which ArduPlane resets on every mode entry),
  then, by the control key ``interface``, the orbit centre as DO_REPOSITION at
  ``reposition_rate_hz`` of the vehicle's time (without the change-mode flag: ArduPlane
  answers FAILED outside GUIDED instead of switching) or the bank η of eqs. 61-64 as
  SET_ATTITUDE_TARGET at the set-point rate.
* **the operator's**: a mode change away from GUIDED (a ground station, an RC switch, a
  failsafe) stops every command at once (the attitude stream too), said so; the pilot
  resumes only when the vehicle is given back in GUIDED, and says so. So does a launch
  the operator broke off by a mode change (:meth:`Pilot.defer`). A vehicle that disarms
  (landed) goes back to waiting for a new flight.

When the agent stops, ArduPlane keeps what it latched: the last reposition's loiter, or,
3 s after the last attitude set-point, its guided loiter.
"""

from __future__ import annotations

import logging
import math

from rdv.comms.messages import VehicleStatus
from rdv.math.geodesy import GeodeticPoint
from rdv.mavlink.readiness import MODE_TAKEOFF, AirborneWatch

__all__ = ["Pilot"]

log = logging.getLogger("rdv.agent.fixed_wing")

_GUIDED_RETRY_S = 2.0   # vehicle seconds between requests for GUIDED while taking over


class Pilot:
    """Flies the core's commands through the ArduPlane GUIDED interface of ``ctl`` (see
    the module docstring); counts what it sent and what the vehicle refused."""

    def __init__(self, link, ctl, origin: GeodeticPoint, agent_id: int,
                 airborne: AirborneWatch | None = None) -> None:
        from rdv.mavlink.protocol import MODES

        self.link, self.ctl, self.origin, self.id = link, ctl, origin, agent_id
        self.airborne = airborne or AirborneWatch()
        self.guided_mode = MODES["GUIDED"]
        self.reposition = ctl.interface == "reposition"
        self.command_name = "repositions" if self.reposition else "attitude set-points"
        self.state = "waiting"           # waiting, taking over, guided, operator
        self.targets_sent = False        # speed and altitude since the last GUIDED entry
        self.next_try_t = -math.inf
        self.next_send_t = -math.inf
        self.guided_span_s = 0.0
        self.failsafe_entries = 0
        self.hand_backs = 0              # GUIDED taken away by someone else
        self.takeovers = 0               # flights taken over
        self._failsafe = False
        self._reposition_sent = 0
        self._status_seq = 0
        self._said: tuple[str, ...] | None = None
        self._takeover_mode: int | None = None
        self._next_param_t = -math.inf

    @property
    def commands_sent(self) -> int:
        return self._reposition_sent if self.reposition else self.link.setpoints_sent

    @property
    def commanding(self) -> bool:
        """Whether the pilot sends commands now (taking over or in GUIDED)."""
        return self.state in ("taking over", "guided")

    def refused(self) -> int:
        """COMMAND_ACKs of the flying commands that were not ACCEPTED."""
        return self.link.refused()

    def status(self, t_s: float, silences: int, final: bool = False,
               vehicle_t_s: float | None = None) -> VehicleStatus:
        span, sent = self.guided_span_s, self.commands_sent
        self._status_seq += 1
        mode = self.link.telemetry.mode_name or "unknown"
        return VehicleStatus(
            src=self.id, seq=self._status_seq - 1, t=float(t_s), interface=self.ctl.interface,
            mode=mode.lower() if mode.isidentifier() else "unknown", commands_sent=sent,
            command_rate_hz=sent / span if span > 1.0 else 0.0,
            expected_rate_hz=(self.ctl.reposition_rate_hz if self.reposition
                              else self.link.setpoint_rate_hz),
            refused=self.refused(), failsafe_entries=self.failsafe_entries,
            silences=silences, final=final,
            vehicle_t=vehicle_t_s if vehicle_t_s is not None and vehicle_t_s >= 0 else None)

    def reset(self) -> None:
        """A reconnected (maybe restarted) vehicle: wait for it to fly again."""
        self._stop("waiting")
        self._said = None
        self.next_try_t = -math.inf

    def flown(self, dt_s: float) -> None:
        if self.state == "guided" and self.link.telemetry.mode == self.guided_mode:
            self.guided_span_s += dt_s

    def _stop(self, state: str) -> None:
        self.link.stop_setpoints()
        self.state, self.targets_sent = state, False

    # ------------------------------------------------------------------ the vehicle's state

    def watch(self, t_s: float) -> None:
        """Follow the vehicle's state (after each poll; ``t_s`` its time): failsafes, the
        airborne gate, the operator's mode changes."""
        tel = self.link.telemetry
        if tel.failsafe and not self._failsafe:
            self.failsafe_entries += 1
            log.warning("agent %d: the vehicle is in failsafe (%d so far)", self.id,
                        self.failsafe_entries)
        self._failsafe = bool(tel.failsafe)
        if self.state != "waiting" and not tel.armed:
            log.warning("agent %d: the vehicle disarmed; not commanding until it flies "
                        "again", self.id)
            self._stop("waiting")
        if self.state == "waiting":
            self._wait_airborne(tel, t_s)
        elif self.state == "taking over":
            if tel.mode != self.guided_mode and tel.mode != self._takeover_mode:
                self._operator_took(tel)
        elif self.state == "guided":
            if tel.mode != self.guided_mode:
                self._operator_took(tel)
        elif self.state == "operator" and tel.mode == self.guided_mode:
            log.info("agent %d: the vehicle was given back in GUIDED; resuming", self.id)
            self.state = "guided"

    def _wait_airborne(self, tel, t_s: float) -> None:
        if (tel.mode == MODE_TAKEOFF and "TKOFF_ALT" not in tel.params
                and t_s >= self._next_param_t):
            self._next_param_t = t_s + _GUIDED_RETRY_S      # when its take-off ends
            self.link.request_param("TKOFF_ALT")
        waits = self.airborne.update(tel, t_s)
        if waits:
            if waits != self._said:
                self._said = waits
                log.info("agent %d: waiting for the vehicle to be armed and airborne "
                         "(mode %s): %s", self.id, tel.mode_name, "; ".join(waits))
            return
        self._said = None
        self._takeover_mode = tel.mode
        self.state = "taking over"
        self.takeovers += 1
        self.next_try_t = -math.inf
        log.info("agent %d: the vehicle is armed and airborne (mode %s): taking over in "
                 "GUIDED", self.id, tel.mode_name)

    def defer(self, why: str) -> None:
        """The operator decided (e.g. changed the mode during the launch): no take-over
        until the vehicle is given to GUIDED."""
        log.warning("agent %d: %s: not taking over until the vehicle is put in GUIDED",
                    self.id, why)
        self._stop("operator")

    def _operator_took(self, tel) -> None:
        self.hand_backs += 1
        log.warning("agent %d: the vehicle left GUIDED for %s (not the agent's choice): no "
                    "commands until it is given back in GUIDED", self.id, tel.mode_name)
        self._stop("operator")

    # ------------------------------------------------------------------ commanding

    def fly(self, u, t_s: float) -> None:
        """Fly command ``u`` of the core at the vehicle's time ``t_s`` (if commanding)."""
        if not self.commanding or not self._in_guided(u, t_s):
            return
        if self.reposition:
            if t_s >= self.next_send_t:
                self._send_reposition(u, t_s, change_mode=False)
        else:
            eta = float(u[3])
            self.link.set_attitude(-eta)     # ENU η > 0 banks left; ArduPlane's roll: right

    def _in_guided(self, u, t_s: float) -> bool:
        """Without blocking the agent's loop: while taking over, ask for GUIDED (again
        every _GUIDED_RETRY_S); once a HEARTBEAT shows it, send the cruise airspeed (as
        EAS) and the altitude, which ArduPlane reset on entry (their COMMAND_ACKs are
        counted as they come). True once in GUIDED with its targets sent."""
        tel = self.link.telemetry
        if tel.mode == self.guided_mode:
            if not self.targets_sent:
                ratio = 1.0
                if tel.airspeed_mps and tel.groundspeed_mps and tel.groundspeed_mps > 10.0:
                    ratio = tel.airspeed_mps / tel.groundspeed_mps    # EAS/TAS in still air
                self.link.guided_change_speed(round(self.ctl.cruise_mps * ratio, 1),
                                              wait=False)
                self.link.guided_change_altitude(self.origin.alt_m + self._alt_up(u),
                                                 wait=False)
                self.targets_sent = True
                if self.state == "taking over":
                    self.state = "guided"
                    log.info("agent %d: GUIDED, %s", self.id,
                             f"repositioning at {self.ctl.reposition_rate_hz:g} Hz"
                             if self.reposition else "streaming attitude set-points")
            return True
        if self.state == "taking over" and t_s >= self.next_try_t:
            if math.isfinite(self.next_try_t):
                log.warning("agent %d: the vehicle is not in GUIDED yet (mode %s); asking "
                            "again", self.id, tel.mode_name)
            self.next_try_t = t_s + _GUIDED_RETRY_S
            if self.reposition:
                self._send_reposition(u, t_s, change_mode=True)
            else:
                self.link.set_mode("GUIDED", wait=False)
        return False

    def _alt_up(self, u) -> float:
        if self.reposition:
            return float(u[2])
        if self.ctl.altitude_m is not None:
            return self.ctl.altitude_m
        return (self.link.telemetry.position_enu_m or (0.0, 0.0, 0.0))[2]

    def _send_reposition(self, u, t_s: float, *, change_mode: bool) -> None:
        from rdv.math.geodesy import enu_to_geodetic

        c_x, c_y, alt_up, radius = (float(x) for x in u[:4])
        lat, lon, _ = enu_to_geodetic(c_x, c_y, 0.0, self.origin)
        self.link.reposition(lat, lon, self.origin.alt_m + alt_up, radius_m=radius, ccw=True,
                             change_mode=change_mode)
        self._reposition_sent += 1
        self.next_send_t = t_s + 1.0 / self.ctl.reposition_rate_hz
