"""What a scenario's agents may not carry, said in one line each (the warnings of a loaded
scenario), the checks of bodies with a size (drawn apart, and not in contact at the
start) and of a fixed-wing agent against what its bridge can fly."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from rdv.comms.config import ConfigError
from rdv.comms.impairment import stale_time_warning
from rdv.kinds import KINDS, InitialPose
from rdv.kinds.fixed_wing import VehicleSpec
from rdv.math.geodesy import GeodeticPoint
from rdv.scenario.agent import AgentParams
from rdv.scenario.format import _Ctx

if TYPE_CHECKING:             # the loader imports these checks: no cycle at run time
    from rdv.scenario.loader import AgentSpec, Convergence

__all__: list[str] = []


def _stale_warnings(agents: list[AgentSpec], source: str) -> tuple[str, ...]:
    """One line per distinct way the agents' stale times cannot carry the impairment."""
    by_text: dict[str, list[int]] = {}
    for a in agents:
        p = a.params
        text = stale_time_warning(p.stale_s, p.beacon_period_s, p.impairment)
        if text is not None:
            by_text.setdefault(text, []).append(a.agent_id)
    return tuple(f"{source}: agents {_id_ranges(ids)}: {text}" for text, ids in by_text.items())


def _L_warnings(agents: list[AgentSpec], source: str) -> tuple[str, ...]:
    """Agents whose L ≥ N: each then follows all N − 1 others (eq. 2, all-to-all)."""
    n = len(agents)
    many = [a.agent_id for a in agents if a.params.L >= n]
    if not many:
        return ()
    return (f"{source}: agents {_id_ranges(many)}: L ≥ N = {n}: each follows all the "
            f"{n - 1} others (the conventional all-to-all protocol); L is in effect {n - 1}",)


def _gather_warnings(agents: list[AgentSpec], keep_m: float | None, conv: Convergence,
                     source: str) -> tuple[str, ...]:
    """Agents that keep a separation with a priority zone too small to hold the gathered
    swarm (ε < 2·R_g): clumps of them may follow each other and jam."""
    if keep_m is None:
        return ()
    from rdv.math.metrics import gathering_radius_m

    r_g = conv.gather_radius_m or gathering_radius_m(len(agents), keep_m)
    small = [a.agent_id for a in agents if a.params.eps_m < 2.0 * r_g]
    if not small:
        return ()
    return (f"{source}: agents {_id_ranges(small)}: ε below 2·R_g = {2.0 * r_g:.3g} m: bodies "
            "that keep a separation may jam in clumps before they gather",)


def _id_ranges(ids: list[int]) -> str:
    ids = sorted(ids)
    return ",".join(map(str, ids)) if len(ids) <= 6 else f"{ids[0]}..{ids[-1]} ({len(ids)})"


def _spread(rng: np.random.Generator, count: int, dim: int, box: tuple[float, float],
            apart_m: float, placed: list[np.ndarray], ctx: _Ctx) -> np.ndarray | None:
    """``count`` uniform positions in the box, each drawn again until it is at least
    ``apart_m`` from every position before it (deterministic for the seed)."""
    out: list[np.ndarray] = []
    others = [p for p in placed if len(p) == dim]
    for k in range(count):
        for _ in range(10_000):
            p = rng.uniform(box[0], box[1], size=dim)
            if all(float(np.linalg.norm(p - q)) >= apart_m for q in (*others, *out)):
                out.append(p)
                break
        else:
            ctx.error("box", f"cannot place agent {k} of {count} at least {apart_m:g} m "
                      "from the others (the bodies' size and gap): enlarge the box")
            return None
    return np.asarray(out).reshape(count, dim)


def _check_sized(agents: list[AgentSpec], dim: int, source: str) -> None:
    """Bodies with a size live in the plane and must not start in contact."""
    if dim > 2:
        raise ConfigError("dim", f"bodies with a size are judged in the plane: dim must be "
                          f"≤ 2, got {dim}", source)
    from rdv.math.metrics import contacts

    X = np.array([a.pose.position for a in agents], dtype=np.float64)
    c = contacts(X, np.array([a.radius_m for a in agents]))
    if c.pairs:
        i, j = c.pairs[0]
        raise ConfigError("agents", f"agents {agents[i].agent_id} and {agents[j].agent_id} "
                          f"start in contact (gap {c.gaps[0]:.3g} m)", source)


def _vehicle_spec(where: str, params: AgentParams, pose: InitialPose, dim: int,
                  origin: GeodeticPoint | None, fields_: dict[str, Any], source: str
                  ) -> VehicleSpec:
    """Check a fixed-wing agent against what its bridge can fly; its VehicleSpec."""
    if dim != 3:
        raise ConfigError("dim", f"{where} is fixed_wing: the scenario needs dim = 3 "
                          f"(x east, y north, z up), got {dim}", source)
    if origin is None:
        raise ConfigError("geodetic_origin", f"required: {where} is fixed_wing and the "
                          "swarm's local frame needs one geodetic origin", source)
    if not 1 <= params.agent_id <= 254:
        raise ConfigError(f"{where}.id", "a fixed_wing agent's id is its vehicle's MAVLink "
                          f"system id, 1..254; got {params.agent_id}", source)
    alt = origin.alt_m + pose.position[2]
    if not 30.0 <= alt <= 4000.0:
        raise ConfigError(f"{where}.position", f"altitude {alt:g} m MSL (origin + z) must be "
                          "in [30, 4000] m", source)
    cruise = KINDS[params.kind].control_params(dict(params.control)).cruise_mps
    try:
        return VehicleSpec(**{"airspeed_mps": cruise, **fields_})
    except ConfigError as err:
        raise ConfigError(f"{where}.{err.field}", str(err).split(": ", 1)[-1], source) from None
