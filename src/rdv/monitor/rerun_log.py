"""The only module that imports Rerun: recordings, the blueprint, and how a frame is drawn.

Entity layout (timeline ``sim_time``, a duration in sim seconds):

==============================  ==========================================================
``map/agents``                  Points2D, the ground agents (M ≤ 2), coloured by kind,
                                labelled by id (one batch per frame)
``map/trails``                  LineStrips2D, where each ground agent has been
``map/links``                   LineStrips2D, agent → each neighbour it used (this period)
``map/eps``                     LineStrips2D, each agent's ε circle (toggle it in the view)
``map/guidance``, ``map/command``  Arrows2D, guidance Uc and the command vector
``world3d/agents``              Points3D, every agent (ground ones at z = 0)
``world3d/links``, ``world3d/trails``  LineStrips3D
``world3d/aircraft/<id>``       Transform3D (position, attitude) of each aircraft, with a
                                static box and nose arrow as its body (x fwd, y left, z up)
``metrics/d_xm``, ``metrics/diameter``, ``metrics/alive``   Scalars (the world's metrics)
``metrics/gap``, ``metrics/contacts``   Scalars, for bodies with a size: the smallest gap
                                between two bodies (m) and the contact episodes so far
``monitor/alive_tokens``        Scalars, agents whose liveliness token the monitor sees
``impairment/<setting>``        Scalars (min, max over agents) of loss, delay, jitter, range
                                in force (what ``rdv netem`` set), drawn as steps (the
                                plot shows loss and delay; jitter and range are recorded)
``beacon_loss/swarm``           Scalars, the fraction of beacons dropped (loss and range)
                                over the swarm since the previous point
``beacon_loss/agent/<id>``      Scalars, the same for each agent
``neighbours/agent/<id>``       Scalars, the size of each agent's neighbour table
``neighbours/isolated``         Scalars, how many alive agents hear no one
``agents/<id>/beacons``         Scalars (received, dropped), each agent's counters
``map/aircraft``, ``map/orbit_centres``  Points2D, aircraft scenarios: each aircraft's
                                horizontal position and its orbit centre; ``map/orbit`` the
                                circle of radius R about their mean centre
``aircraft/spread_m``, ``aircraft/<id>/distance_m``  Scalars: the orbit centres' spread
                                and each aircraft's distance to the common centre
``aircraft/<id>/vehicle``       Scalars (command rate Hz, failsafe entries, lag s)
``agents/<id>/log``             TextLog, that agent's warnings (stale neighbours, failsafe,
                                contact with another body...)
``monitor/log``                 TextLog, the monitor's own (bad messages, once per source)
==============================  ==========================================================

Per-frame data is logged in batches (one call per entity per frame), never one call per
agent per frame: a per-agent ``log`` costs ~0.2 ms, a 200-agent batch ~0.4 ms.
"""

from __future__ import annotations

import contextlib
import math
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from rdv.comms.output import atomic_file
from rdv.monitor.swarm_view import Frame, Trails, kind_color
from rdv.monitor.web_viewer import WebViewer

__all__ = ["APP_ID", "TIMELINE", "MonitorLog", "SinkSpec", "WebViewer", "blueprint",
           "close_recording",
           "log_sim_run", "open_recording", "read_recording", "save_sim_rrd"]

APP_ID = "rdv"
TIMELINE = "sim_time"
# The file of each open recording that has one: a temporary beside the recording's name,
# renamed to it by close_recording (rdv.comms.output.atomic_file), so no reader ever sees
# half a recording and nothing is written through a symlink at that name.
_FILES: dict[int, contextlib.ExitStack] = {}
_CIRCLE = 24          # segments of an ε circle


@dataclass(frozen=True)
class SinkSpec:
    """Where a recording goes: any of a file, a spawned viewer, a viewer at a URL, or a
    web viewer of our own (``serve``: Rerun's web viewer and the gRPC proxy it reads,
    both bound to ``bind``, ports ``web_port`` and ``grpc_port``, 0 for free ones)."""

    rrd: Path | None = None
    spawn: bool = False
    connect: str | None = None
    serve: bool = False
    bind: str = "127.0.0.1"
    web_port: int = 0
    grpc_port: int = 0

    @property
    def empty(self) -> bool:
        return self.rrd is None and not self.spawn and self.connect is None and not self.serve


def blueprint(air: bool = True) -> rrb.Blueprint:
    """The layout at launch: map (and 3-D view) left; right, what an operator asks of a
    run: is the swarm closing (d_xm, diameter, alive), who is losing beacons (the swarm's
    fraction dropped, thick, over each agent's), who is isolated (each agent's neighbour
    count, and how many hear no one, thick), and what impairment is set, against the loss
    measured; then the logs. The per-agent plots hide their legends (one entry per agent
    would cover the plot): hovering a line names its agent."""
    # The map's entities are in ENU metres (x east, y north); a 2-D view draws +y down,
    # as in an image, and ignores ViewCoordinates (Rerun issue 1387). So the view's origin
    # is the root, and ``map`` carries a mirror in y (:func:`map_north_up`), which a 2-D
    # view applies to its descendants: north is up, east right.
    left: list = [rrb.Spatial2DView(origin="/", contents=["+ /map/**"],
                                    name="Map (ground agents, north up)")]
    if air:
        left.append(rrb.Spatial3DView(origin="/world3d", name="3-D (aircraft, attitude)"))
    hidden = rrb.PlotLegend(visible=False)
    right = [
        rrb.TimeSeriesView(origin="/metrics", name="Closing? d_xm, diameter (m), alive",
                           contents=["+ /metrics/**", "+ /monitor/alive_tokens"]),
        rrb.TimeSeriesView(origin="/beacon_loss", name="Beacons dropped: swarm (thick), "
                           "each agent (hover: its id)", plot_legend=hidden,
                           axis_y=rrb.ScalarAxis(range=(-0.05, 1.05))),
        rrb.TimeSeriesView(origin="/neighbours", name="Neighbours per agent; isolated "
                           "agents (thick, red)", plot_legend=hidden),
        rrb.TimeSeriesView(origin="/", name="Impairment set (rdv netem) vs dropped",
                           contents=["+ /impairment/loss", "+ /impairment/delay_s",
                                     "+ /beacon_loss/swarm"]),
        rrb.TextLogView(origin="/", name="Logs", contents=["+ /agents/**", "+ /monitor/log"]),
    ]
    return rrb.Blueprint(
        rrb.Horizontal(rrb.Vertical(*left, row_shares=[3, 2] if air else None),
                       rrb.Vertical(*right, row_shares=[2, 2, 2, 2, 1]),
                       column_shares=[3, 2]),
        rrb.TimePanel(state="collapsed"),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
    )


def map_north_up(rec: rr.RecordingStream) -> None:
    """The map (and 3-D) view's axes: ``map`` mirrored in y for the 2-D view (see
    :func:`blueprint`), ``world3d`` right-handed with z up (ENU)."""
    rec.log("map", rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)
    rec.log("world3d", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)


def open_recording(spec: SinkSpec, *, air: bool = True, recording_id: str | None = None,
                   name: str | None = None) -> tuple[rr.RecordingStream, WebViewer | None]:
    """A recording stream writing to every sink of ``spec``; returns it and its web
    viewer (``serve``: stop it after :func:`close_recording`), else None."""
    rec = rr.RecordingStream(APP_ID, recording_id=recording_id)
    bp = blueprint(air)
    web = None
    sinks: list = []
    if spec.serve:
        web = WebViewer(spec.bind, spec.web_port, spec.grpc_port)
        sinks.append(rr.GrpcSink(web.grpc_url))
    if spec.spawn:
        exe = Path(sys.executable).with_name("rerun")     # the venv's viewer, if PATH lacks it
        rr.spawn(connect=False, executable_path=str(exe) if exe.exists() else None)
        sinks.append(rr.GrpcSink())
    if spec.connect is not None:
        sinks.append(rr.GrpcSink(spec.connect))
    file = contextlib.ExitStack()
    if spec.rrd is not None:      # written beside it, renamed over it at close_recording
        spec.rrd.parent.mkdir(parents=True, exist_ok=True)
        sinks.append(rr.FileSink(str(file.enter_context(atomic_file(spec.rrd)))))
        _FILES[id(rec)] = file
    rec.set_sinks(*sinks, default_blueprint=bp)
    map_north_up(rec)
    if name:
        rec.send_recording_name(name)
    return rec, web


def close_recording(rec: rr.RecordingStream, timeout_s: float = 30.0) -> None:
    """Flush and close every sink (a file gets its footer: ``rerun rrd verify`` wants it);
    a file sink's recording then takes its name, whole (a symlink there is replaced)."""
    try:
        rec.flush(timeout_sec=timeout_s)
    finally:
        rec.disconnect()
        file = _FILES.pop(id(rec), None)
        if file is not None:
            file.close()


def _rgb(kinds: Sequence[str]) -> np.ndarray:
    return np.asarray([kind_color(k) for k in kinds], dtype=np.uint8).reshape(-1, 3)


def circles(centres: np.ndarray, radii: np.ndarray, segments: int = _CIRCLE) -> np.ndarray:
    """(N, segments + 1, 2) closed polylines of circles."""
    a = np.linspace(0.0, 2.0 * math.pi, segments + 1)
    ring = np.stack([np.cos(a), np.sin(a)], axis=-1)                 # (S+1, 2)
    return centres[:, None, :2] + radii[:, None, None] * ring[None, :, :]


class MonitorLog:
    """Draws frames and series into one recording (the monitor's side of Rerun)."""

    def __init__(self, rec: rr.RecordingStream, agent_radius_m: float = 0.15,
                 air: bool = True, trail_frames: int = 5,
                 body_radii_m: dict[int, float] | None = None) -> None:
        self.rec = rec
        self.body_radii = body_radii_m or {}      # ground bodies with a size: drawn to scale
        self.trail_frames = max(1, trail_frames)    # trails drawn every this many frames
        self._frames = 0
        self.air = air                # also draw the 3-D view (world3d/...)
        self.radius = agent_radius_m
        self._aircraft: set[int] = set()
        self._series: set[int] = set()
        self._vehicle_series: set[int] = set()
        self._static_done = False

    def _static(self) -> None:
        if self._static_done:
            return
        r = self.rec
        r.log("map/links", rr.LineStrips2D.from_fields(colors=[(120, 120, 120, 140)],
                                                       radii=0.02), static=True)
        r.log("map/eps", rr.LineStrips2D.from_fields(colors=[(90, 90, 90, 80)], radii=0.01),
              static=True)
        r.log("map/guidance", rr.Arrows2D.from_fields(colors=[(255, 200, 0)]), static=True)
        r.log("map/command", rr.Arrows2D.from_fields(colors=[(255, 80, 255)]), static=True)
        r.log("world3d/links", rr.LineStrips3D.from_fields(colors=[(120, 120, 120, 140)]),
              static=True)
        for name, color in (("d_xm", (230, 57, 70)), ("diameter", (66, 135, 245)),
                            ("alive", (46, 184, 92)), ("gap", (120, 60, 200)),
                            ("contacts", (200, 30, 30))):
            r.log(f"metrics/{name}", rr.SeriesLines(colors=[color], names=[name]), static=True)
        step = rr.components.InterpolationMode.StepAfter   # logged on a change: it holds
        r.log("monitor/alive_tokens", rr.SeriesLines(colors=[(150, 150, 150)],
                                                     names=["alive tokens"],
                                                     interpolation_mode=step), static=True)
        for name, color in (("loss", (245, 154, 35)), ("delay_s", (66, 135, 245)),
                            ("jitter_s", (168, 85, 247)), ("range_m", (150, 150, 150))):
            r.log(f"impairment/{name}", rr.SeriesLines(
                names=[f"{name} set (min)", f"{name} set (max)"], colors=[color, color],
                interpolation_mode=step), static=True)
        r.log("beacon_loss/swarm", rr.SeriesLines(names=["dropped (swarm)"], widths=[3.0],
                                                  colors=[(230, 230, 230)]), static=True)
        r.log("neighbours/isolated", rr.SeriesLines(names=["isolated agents"], widths=[3.0],
                                                    colors=[(230, 57, 70)],
                                                    interpolation_mode=step), static=True)
        self._static_done = True

    def time(self, t: float) -> None:
        self.rec.set_time(TIMELINE, duration=float(t))

    def frame(self, f: Frame, trails: Trails | None = None) -> None:
        """Everything positional at ``f.t``: one batch per entity."""
        self._static()
        r = self.rec
        self.time(f.t)
        labels = [str(i) for i in f.ids.tolist()]
        rgb = _rgb(f.kinds)
        g = f.ground
        gi = np.flatnonzero(g)
        p2 = f.positions[gi, :2]
        radii = [self.body_radii.get(int(f.ids[k]), 0.0) or self.radius for k in gi]
        r.log("map/agents", rr.Points2D(p2, colors=rgb[gi], radii=radii,
                                        labels=[labels[k] for k in gi], show_labels=True))
        r.log("map/eps", rr.LineStrips2D(circles(p2, f.eps[gi])))
        e = f.edges
        if e.size:
            eg = e[g[e[:, 0]] & g[e[:, 1]]]
            strips = np.stack([f.positions[eg[:, 0], :2], f.positions[eg[:, 1], :2]], axis=1)
        else:
            strips = np.zeros((0, 2, 2))
        r.log("map/links", rr.LineStrips2D(strips))
        for ent, vec in (("map/guidance", f.guidance), ("map/command", f.command)):
            ok = gi[np.isfinite(vec[gi]).all(axis=1)]
            r.log(ent, rr.Arrows2D(origins=f.positions[ok, :2], vectors=vec[ok, :2]))
        self._frames += 1
        if trails is not None:
            trails.update(f)
        draw_trails = trails is not None and self._frames % self.trail_frames == 1 % \
            self.trail_frames
        if draw_trails:
            tr = trails.strips(f.ids.tolist())
            r.log("map/trails", rr.LineStrips2D([tr[k][:, :2] for k in gi], colors=rgb[gi],
                                                radii=0.03))
        if not (self.air or f.air.any()):
            return
        # 3-D: every agent, all edges, and each aircraft's pose
        r.log("world3d/agents", rr.Points3D(f.positions, colors=rgb, radii=self.radius,
                                            labels=labels, show_labels=bool(f.air.any())))
        s3 = np.stack([f.positions[e[:, 0]], f.positions[e[:, 1]]], axis=1) if e.size else \
            np.zeros((0, 2, 3))
        r.log("world3d/links", rr.LineStrips3D(s3))
        if draw_trails:
            ai = np.flatnonzero(f.air)
            if ai.size:
                r.log("world3d/trails", rr.LineStrips3D([tr[k] for k in ai], colors=rgb[ai]))
        ai = np.flatnonzero(f.air)
        if ai.size:
            q = f.quaternions()
            for k in ai:
                i = int(f.ids[k])
                path = f"world3d/aircraft/{i}"
                if i not in self._aircraft:
                    self._aircraft.add(i)
                    span = max(1.0, 20.0 * self.radius)
                    r.log(f"{path}/body", rr.Boxes3D(half_sizes=[[span, span * 0.8, span * 0.1]],
                                                     colors=[rgb[k]]), static=True)
                    r.log(f"{path}/nose", rr.Arrows3D(vectors=[[2.0 * span, 0.0, 0.0]],
                                                      colors=[rgb[k]]), static=True)
                r.log(path, rr.Transform3D(translation=f.positions[k], quaternion=q[k]))

    def metrics(self, t: Sequence[float], dxm: Sequence[float], diameter: Sequence[float],
                alive: Sequence[float]) -> None:
        """Every metrics row since the last frame, in one column batch per series."""
        self._static()
        if not len(t):
            return
        tc = rr.TimeColumn(TIMELINE, duration=np.asarray(t, dtype=np.float64))
        for name, v in (("d_xm", dxm), ("diameter", diameter), ("alive", alive)):
            self.rec.send_columns(f"metrics/{name}", indexes=[tc], columns=rr.Scalars.columns(
                scalars=np.asarray(v, dtype=np.float64)))

    def aircraft(self, f: Frame, radius_m: float, vehicles: Mapping[int, Any], t: float
                 ) -> None:
        """Aircraft scenarios: on the map each aircraft's horizontal position, its orbit
        centre (:func:`rdv.math.control.orbit_centres`) and the R circle about the common
        centre; as plots the spread, each one's distance to that centre, and what its
        VehicleStatus says (command rate, failsafe entries) with its lag behind ``t``."""
        from rdv.math.control import orbit_centres
        from rdv.math.metrics import orbit_convergence

        ai = np.flatnonzero(np.array([k == "fixed_wing" for k in f.kinds], dtype=bool))
        if not ai.size:
            return
        self.time(f.t)
        r = self.rec
        rgb = _rgb(f.kinds)
        labels = [str(int(f.ids[k])) for k in ai]
        pos = f.positions[ai]
        centres = orbit_centres(pos, f.velocities[ai], radius_m)
        check = orbit_convergence(pos, radius_m, 0.0)
        r.log("map/aircraft", rr.Points2D(pos[:, :2], colors=rgb[ai], radii=radius_m / 40,
                                          labels=labels, show_labels=True))
        r.log("map/orbit_centres", rr.Points2D(centres[:, :2], colors=rgb[ai],
                                               radii=radius_m / 80))
        centre = np.asarray(check.centre_m, dtype=np.float64)[:2]
        r.log("map/orbit", rr.LineStrips2D(circles(centre[None, :], np.array([radius_m]))))
        r.log("aircraft/spread_m", rr.Scalars(float(check.spread_m)))
        for k, d in zip(ai, check.distances_m, strict=True):
            i = int(f.ids[k])
            r.log(f"aircraft/{i}/distance_m", rr.Scalars(float(d)))
            v = vehicles.get(i)
            if v is not None:
                if i not in self._vehicle_series:
                    self._vehicle_series.add(i)
                    r.log(f"aircraft/{i}/vehicle", rr.SeriesLines(names=[
                        f"{i} command rate Hz", f"{i} failsafe entries", f"{i} lag s"]),
                        static=True)
                r.log(f"aircraft/{i}/vehicle", rr.Scalars([
                    float(v.command_rate_hz), float(v.failsafe_entries), max(0.0, t - v.t)]))

    def contacts(self, t: Sequence[float], gap: Sequence[float], contacts: Sequence[float]
                 ) -> None:
        """The smallest gap (m) and the contact episodes so far, one column batch each."""
        self._static()
        if not len(t):
            return
        tc = rr.TimeColumn(TIMELINE, duration=np.asarray(t, dtype=np.float64))
        for name, v in (("gap", gap), ("contacts", contacts)):
            self.rec.send_columns(f"metrics/{name}", indexes=[tc], columns=rr.Scalars.columns(
                scalars=np.asarray(v, dtype=np.float64)))

    def alive_tokens(self, t: float, n: int) -> None:
        self._static()
        self.time(t)
        self.rec.log("monitor/alive_tokens", rr.Scalars(float(n)))

    def impairment(self, t: float, ranges: dict[str, tuple[float, float]]) -> None:
        self._static()
        self.time(t)
        for name, (lo, hi) in ranges.items():
            self.rec.log(f"impairment/{name}", rr.Scalars([lo, hi]))

    def beacons(self, t: float, agent_id: int, received: int, dropped: int,
                loss: float | None = None, neighbours: int | None = None) -> None:
        """One agent's counters; the fraction it dropped since its previous point, and the
        size of its neighbour table, when given."""
        self._static()
        self.time(t)
        path = f"agents/{agent_id}/beacons"
        if agent_id not in self._series:
            self._series.add(agent_id)
            self.rec.log(path, rr.SeriesLines(names=[f"{agent_id} received",
                                                     f"{agent_id} dropped"]), static=True)
            for series in ("beacon_loss", "neighbours"):
                self.rec.log(f"{series}/agent/{agent_id}",
                             rr.SeriesLines(names=[f"agent {agent_id}"], widths=[1.0]),
                             static=True)
        self.rec.log(path, rr.Scalars([float(received), float(dropped)]))
        if loss is not None:
            self.rec.log(f"beacon_loss/agent/{agent_id}", rr.Scalars(float(loss)))
        if neighbours is not None:
            self.rec.log(f"neighbours/agent/{agent_id}", rr.Scalars(float(neighbours)))

    def swarm_loss(self, t: float, loss: float) -> None:
        self._static()
        self.time(t)
        self.rec.log("beacon_loss/swarm", rr.Scalars(float(loss)))

    def isolated(self, t: float, n: int) -> None:
        self._static()
        self.time(t)
        self.rec.log("neighbours/isolated", rr.Scalars(float(n)))

    def agent_text(self, t: float, agent_id: int, level: str, text: str) -> None:
        self.time(t)
        self.rec.log(f"agents/{agent_id}/log", rr.TextLog(text, level=level))

    def monitor_text(self, t: float, level: str, text: str) -> None:
        self.time(t)
        self.rec.log("monitor/log", rr.TextLog(text, level=level))

    def flush(self) -> None:
        self.rec.flush()

    def close(self) -> None:
        close_recording(self.rec)


def log_sim_run(rec: rr.RecordingStream, times_s: np.ndarray, positions_m: np.ndarray,
                kinds: Sequence[str], eps_m: np.ndarray, *, guidance: np.ndarray | None = None,
                metric_times_s: np.ndarray | None = None,
                metrics: dict[str, np.ndarray] | None = None,
                trail_points: int = 200, agent_radius_m: float = 0.15) -> None:
    """A whole-swarm run in column batches (``send_columns``): a handful of calls in all.

    times_s (T,), positions_m (T, N, M) with M ≤ 3, kinds (N,), eps_m (N,), guidance
    (T, N, M) or None; metrics: name → (T',) series at ``metric_times_s`` (T',).
    Colours, labels and radii are static (they do not change during a run).
    """
    T, N, M = positions_m.shape
    ids = [str(i) for i in range(N)]
    rgb = _rgb(kinds)
    tcol = rr.TimeColumn(TIMELINE, duration=np.asarray(times_s, dtype=np.float64))
    air = M == 3
    if not air:
        p2 = positions_m if M == 2 else np.concatenate([positions_m, np.zeros((T, N, 1))], 2)
        rec.log("map/agents", rr.Points2D.from_fields(colors=rgb, labels=ids,
                                                      radii=agent_radius_m,
                                                      show_labels=N <= 60), static=True)
        rec.send_columns("map/agents", indexes=[tcol], columns=rr.Points2D.columns(
            positions=p2.reshape(T * N, 2)).partition([N] * T))
        eps = np.broadcast_to(np.asarray(eps_m, dtype=np.float64), (N,))
        if N * T <= 200_000:            # ε circles cost 25 points each: small runs only
            ring = np.linspace(0.0, 2.0 * math.pi, _CIRCLE + 1)
            ring = np.stack([np.cos(ring), np.sin(ring)], -1)
            pts = p2[:, :, None, :] + eps[None, :, None, None] * ring[None, None]  # T,N,S,2
            rec.log("map/eps", rr.LineStrips2D.from_fields(colors=[(90, 90, 90, 80)],
                                                           radii=0.01), static=True)
            rec.send_columns("map/eps", indexes=[tcol], columns=rr.LineStrips2D.columns(
                strips=list(pts.reshape(T * N, _CIRCLE + 1, 2))).partition([N] * T))
        if guidance is not None:
            g2 = guidance[..., :2] if M == 2 else np.concatenate(
                [guidance, np.zeros((T, N, 1))], 2)
            rec.log("map/guidance", rr.Arrows2D.from_fields(colors=[(255, 200, 0)]),
                    static=True)
            rec.send_columns("map/guidance", indexes=[tcol], columns=rr.Arrows2D.columns(
                origins=p2.reshape(T * N, 2), vectors=g2.reshape(T * N, 2)).partition([N] * T))
        if trail_points > 1 and T > 1:
            # Trails: each agent's whole path (at most ``trail_points`` samples), static,
            # so the moving points run along them (one call, not one per step).
            k = np.unique(np.round(np.linspace(0, T - 1, min(T, trail_points))).astype(int))
            rec.log("map/trails", rr.LineStrips2D(list(np.swapaxes(p2[k], 0, 1)), colors=rgb,
                                                  radii=0.03), static=True)
    else:
        rec.log("world3d/agents", rr.Points3D.from_fields(colors=rgb, labels=ids,
                                                          radii=agent_radius_m), static=True)
        rec.send_columns("world3d/agents", indexes=[tcol], columns=rr.Points3D.columns(
            positions=positions_m.reshape(T * N, 3)).partition([N] * T))
    if metrics:
        mt = rr.TimeColumn(TIMELINE, duration=np.asarray(metric_times_s, dtype=np.float64))
        for name, series in metrics.items():
            rec.log(f"metrics/{name}", rr.SeriesLines(names=[name]), static=True)
            rec.send_columns(f"metrics/{name}", indexes=[mt],
                             columns=rr.Scalars.columns(scalars=np.asarray(series, np.float64)))


def read_recording(path: Path | str) -> dict[str, dict[str, list]]:
    """A recording's contents by entity, through Rerun's own reader (``rerun.chunk``).

    Returns ``{entity path: {"sim_time": [s, ...], "<Archetype:component>": [row, ...],
    "static:<Archetype:component>": [row, ...]}}``; rows are Python lists (one per logged
    row, in file order). For tests and tools; it loads the whole file.
    """
    from rerun.chunk import RrdReader

    out: dict[str, dict[str, list]] = {}
    for chunk in RrdReader(str(path)).stream():
        rb = chunk.to_record_batch()
        ent = out.setdefault(chunk.entity_path, {})
        names = rb.schema.names
        for name in names:
            if name.startswith("rerun.controls") or name == "log_time":
                continue
            col = rb.column(name)
            if name == TIMELINE:
                values = [v / 1e9 for v in col.cast("int64").to_pylist()]
            else:
                values = col.to_pylist()
            key = f"static:{name}" if chunk.is_static and name != TIMELINE else name
            ent.setdefault(key, []).extend(values)
    return out


def save_sim_rrd(result, path: Path, name: str | None = None) -> Path:
    """Write a whole-swarm run (:class:`rdv.sim.core.SimResult` with a recorded trajectory) to
    ``path`` in column batches; returns the path."""
    cfg = result.config
    P = np.asarray(result.trajectory_m, dtype=np.float64)
    if P.ndim != 3 or P.shape[0] == 0:
        raise ValueError("the run kept no trajectory (record_every = 0)")
    _, N, M = P.shape
    rec, _ = open_recording(SinkSpec(rrd=Path(path)), air=M == 3,
                            name=name or f"rdv sim: {N} agents, ε = {cfg.eps_m:g}, L = {cfg.L}")
    kind = cfg.dynamics
    dt = float(cfg.dt_s)
    steps = np.arange(np.asarray(result.diameter_m).size)
    log_sim_run(rec, np.asarray(result.trajectory_steps, dtype=np.float64) * dt, P,
                [kind] * N, np.full(N, float(cfg.eps_m)),
                guidance=result.guidance_trajectory, metric_times_s=steps * dt,
                metrics={"diameter": np.asarray(result.diameter_m),
                         "d_xm": np.asarray(result.dxm_m)})
    close_recording(rec)
    return Path(path)
