"""The JSBSim flight model. The ONLY module that imports ``jsbsim`` or knows its units.

JSBSim speaks feet, knots, degrees, slugs and property names; this module converts all of
it at the boundary, so :class:`JSBSimBackend` takes and returns SI dataclasses
(:class:`rdv.uav_bridge.state.AircraftState`, :class:`rdv.uav_bridge.state.FlightTarget`).

Start-up: the aircraft is placed in the air from ``ic/*`` properties (position, altitude,
true heading, true airspeed, level flight), the engine is started with
``propulsion/set-running = -1``, and JSBSim's full trim (``simulation/do_simple_trim = 1``)
finds the throttle, elevator trim, aileron and rudder for steady wings-level flight. Those
trimmed positions seed the inner loops (:class:`rdv.uav_bridge.inner_loops.Trim`).

JSBSim runs at 120 Hz and is not paced here (the bridge's clock paces it). Its console
banner and the c172x's CSV output file are switched off, and its log records go to
Python's ``logging`` instead of stdout.
"""

from __future__ import annotations

import collections
import logging
import math
import os
from pathlib import Path
from typing import Any

import jsbsim

from rdv.uav_bridge.inner_loops import (
    J3CUB_ENVELOPE,
    Envelope,
    SurfaceGains,
    SurfaceLoopState,
    Trim,
    surface_autopilot_step,
)
from rdv.uav_bridge.state import AircraftState, BackendError, FlightTarget, InitialCondition

__all__ = ["AIRFRAMES", "BackendError", "JSBSimBackend", "available_aircraft"]

FT_M = 0.3048
SLUG_FT3_TO_KG_M3 = 515.378818
DT_S = 1.0 / 120.0
_log = logging.getLogger("rdv.jsbsim")

# Airframes whose inner-loop gains and envelope were tuned and tested. Other JSBSim models
# load, but would fly on gains made for another aircraft, so they are refused.
#
# J3Cub (its envelope: rdv.uav_bridge.inner_loops.J3CUB_ENVELOPE): a stiffer pitch loop
# (it is light in pitch) and a roll integrator over ±3.4° (it sags in a turn); tested in
# tests/integration/uav_bridge/test_jsbsim_backend.py.
J3CUB_GAINS = SurfaceGains(pitch_kp=6.0, pitch_ki=2.4, gamma_kp=1.0, roll_ki=5.0,
                           roll_i_band_rad=0.06)
AIRFRAMES: dict[str, tuple[Envelope, SurfaceGains]] = {
    "c172x": (Envelope(), SurfaceGains()),
    "c172p": (Envelope(), SurfaceGains()),
    "J3Cub": (J3CUB_ENVELOPE, J3CUB_GAINS),
}


class _JSBSimLog(jsbsim.FGLogger):
    """JSBSim's log records, kept (the last few) instead of printed to stdout.

    JSBSim's default logger prints every record, including the trim report, to stdout;
    the bridge's output must stay quiet, so records go to Python's ``logging``
    (``rdv.jsbsim``, at DEBUG) and the last ones are kept: a failure (such as a trim
    that cannot converge) is reported with JSBSim's own explanation."""

    def __init__(self) -> None:
        super().__init__()
        self._level = jsbsim.LogLevel.INFO
        self._parts: list[str] = []
        self.records: collections.deque[tuple[int, str]] = collections.deque(maxlen=20)

    def set_level(self, level: Any) -> None:
        self._level, self._parts = level, []

    def file_location(self, filename: str, line: int) -> None:
        pass

    def message(self, message: str) -> None:
        self._parts.append(message)

    def format(self, format: Any) -> None:
        pass

    def flush(self) -> None:
        text = "".join(self._parts).strip()
        self._parts = []
        if not text:
            return
        self.records.append((int(self._level), text))
        _log.debug("%s", text)

    def last_error(self) -> str | None:
        for level, text in reversed(self.records):
            if level >= int(jsbsim.LogLevel.ERROR):
                return text
        return None


def _root_dir() -> Path:
    return Path(jsbsim.get_default_root_dir())


def available_aircraft() -> list[str]:
    """Aircraft models shipped with the installed JSBSim (directory names)."""
    base = _root_dir() / "aircraft"
    return sorted(p.name for p in base.iterdir() if (p / f"{p.name}.xml").is_file())


class JSBSimBackend:
    """One JSBSim aircraft with the surface autopilot in front of it.

    ``step(target)`` runs the inner loops on the latest state, writes the surface and
    throttle commands, advances JSBSim by :attr:`dt_s`, and returns the new state.
    """

    dt_s: float = DT_S

    def __init__(self, aircraft: str, ic: InitialCondition) -> None:
        if aircraft not in AIRFRAMES:
            raise BackendError(f"aircraft {aircraft!r} has no tuned inner loops; "
                               f"supported: {', '.join(sorted(AIRFRAMES))}")
        if aircraft not in available_aircraft():
            raise BackendError(f"JSBSim has no aircraft {aircraft!r}")
        self.envelope, self.gains = AIRFRAMES[aircraft]
        self._log = _JSBSimLog()
        jsbsim.set_logger(self._log)              # JSBSim's records → logging, not stdout
        jsbsim.FGJSBBase().debug_lvl = 0          # no start-up banner on stdout
        fdm = jsbsim.FGFDMExec(str(_root_dir()))
        fdm.set_debug_level(0)
        if not fdm.load_model(aircraft):
            raise BackendError(f"JSBSim could not load {aircraft!r}")
        # The c172x declares a CSV <output>; send it nowhere and switch it off.
        for i in range(8):
            try:
                fdm.set_output_filename(i, os.devnull)
            except Exception:  # index past the last output
                break
        fdm.disable_output()
        fdm.set_dt(DT_S)
        fdm["ic/lat-geod-deg"] = math.degrees(ic.lat_rad)
        fdm["ic/long-gc-deg"] = math.degrees(ic.lon_rad)
        fdm["ic/h-sl-ft"] = ic.alt_m / FT_M
        fdm["ic/psi-true-deg"] = math.degrees(ic.heading_rad)
        fdm["ic/vt-fps"] = ic.airspeed_mps / FT_M
        fdm["ic/gamma-deg"] = 0.0
        fdm["ic/phi-deg"] = 0.0
        if not fdm.run_ic():
            raise BackendError("JSBSim rejected the initial conditions")
        fdm["propulsion/set-running"] = -1
        fdm["fcs/mixture-cmd-norm"] = 1.0
        fdm["fcs/throttle-cmd-norm"] = 0.7
        try:
            fdm["simulation/do_simple_trim"] = 1      # full trim, wings level
        except Exception as err:  # jsbsim.TrimFailureError
            why = self._log.last_error() or str(err)
            raise BackendError(
                f"JSBSim could not trim {aircraft} at {ic.airspeed_mps:.1f} m/s TAS, "
                f"{ic.alt_m:.0f} m ({why}); try an airspeed nearer cruise",
                field="--airspeed-mps") from err
        self._fdm = fdm
        self.trim = Trim(aileron=fdm["fcs/aileron-cmd-norm"],
                         elevator=fdm["fcs/elevator-cmd-norm"],
                         rudder=fdm["fcs/rudder-cmd-norm"],
                         throttle=fdm["fcs/throttle-cmd-norm"])
        self._loop = SurfaceLoopState()
        self._t0 = fdm["simulation/sim-time-sec"]
        self.state = self._read_state()
        if not self.engine_running:
            raise BackendError("engine did not start")

    @property
    def engine_running(self) -> bool:
        return bool(self._fdm["propulsion/engine/set-running"] >= 1.0)

    def _read_state(self) -> AircraftState:
        f = self._fdm
        psi = f["attitude/psi-rad"]
        if psi > math.pi:
            psi -= 2.0 * math.pi
        return AircraftState(
            time_s=f["simulation/sim-time-sec"] - self._t0,
            lat_rad=f["position/lat-geod-rad"],
            lon_rad=f["position/long-gc-rad"],
            alt_m=f["position/geod-alt-ft"] * FT_M,
            v_north_mps=f["velocities/v-north-fps"] * FT_M,
            v_east_mps=f["velocities/v-east-fps"] * FT_M,
            v_down_mps=f["velocities/v-down-fps"] * FT_M,
            roll_rad=f["attitude/phi-rad"],
            pitch_rad=f["attitude/theta-rad"],
            yaw_rad=psi,
            roll_rate_rps=f["velocities/p-rad_sec"],
            pitch_rate_rps=f["velocities/q-rad_sec"],
            yaw_rate_rps=f["velocities/r-rad_sec"],
            airspeed_mps=f["velocities/vtrue-fps"] * FT_M,
            eas_mps=f["velocities/ve-fps"] * FT_M,
            alpha_rad=f["aero/alpha-rad"],
            beta_rad=f["aero/beta-rad"],
            throttle=f["fcs/throttle-pos-norm"],
            air_density_kgpm3=f["atmosphere/rho-slugs_ft3"] * SLUG_FT3_TO_KG_M3,
        )

    def step(self, target: FlightTarget) -> AircraftState:
        """Inner loops on the current state, then one JSBSim step of :attr:`dt_s`."""
        self._loop, cmd = surface_autopilot_step(self.gains, self.envelope, self.trim,
                                                 self._loop, self.state, target, DT_S)
        f = self._fdm
        f["fcs/aileron-cmd-norm"] = cmd.aileron
        f["fcs/elevator-cmd-norm"] = cmd.elevator
        f["fcs/rudder-cmd-norm"] = cmd.rudder
        f["fcs/throttle-cmd-norm"] = cmd.throttle
        if not f.run():
            raise BackendError("JSBSim stopped")
        self.state = self._read_state()
        return self.state

    def close(self) -> None:
        self._fdm = None  # type: ignore[assignment]
