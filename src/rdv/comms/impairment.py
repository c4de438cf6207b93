"""Network impairment in software, applied in each agent's receive path (no netem here).

Pure and deterministic: no I/O, no clocks, no global random state. Every random draw is a
hash of (seed, receiver id, sender id, the beacon's sequence number, draw index), so a
link's fate for a given beacon does not depend on arrival order or timing, and each link
(ordered pair receiver ← sender) has its own independent stream.

* **Range.** A beacon sent from farther than ``range_m`` from the receiver is not heard.
* **Loss.** Independent loss with probability ``loss``, and, when ``ge`` is set, bursty
  loss from a Gilbert–Elliott two-state chain per link (the chain moves once per beacon,
  then the beacon is lost with the loss probability of the state it is in). A beacon is
  delivered only if both let it through.
* **Delay and jitter.** A delivered beacon is handed to the neighbour table at sim time
  ``t_sent + max(0, delay_s + jitter_s · w)``, w uniform in [−1, 1). With jitter larger
  than half the beacon period, beacons of one link arrive out of order.

All times are sim-time seconds and all distances metres.

The configurations are frozen :class:`msgspec.Struct` types, so that they travel inside
messages (an agent's status, an ``rdv netem`` change) as they are: their checks run when
they are made *and* when they are decoded.
"""

from __future__ import annotations

import heapq
import math
from typing import Any, NamedTuple

import msgspec

from rdv.comms.config import ConfigError, field_float, field_int

__all__ = [
    "DelayLine",
    "GilbertElliott",
    "ImpairmentConfig",
    "ImpairmentUpdate",
    "LinkImpairment",
    "Verdict",
    "link_uniform",
    "stale_time_warning",
]

_M64 = (1 << 64) - 1


def _mix(x: int) -> int:
    """splitmix64 finaliser: a bijective 64-bit mix."""
    x = (x + 0x9E3779B97F4A7C15) & _M64
    x = ((x ^ (x >> 30)) * 0xBF58476D1CE4E5B9) & _M64
    x = ((x ^ (x >> 27)) * 0x94D049BB133111EB) & _M64
    return x ^ (x >> 31)


def _link_key(seed: int, receiver: int, sender: int) -> int:
    return _mix((seed & _M64) ^ _mix((receiver & _M64) ^ _mix(sender & _M64)))


def _draw(link_key: int, seq: int, stream: int) -> float:
    """Uniform in [0, 1) for draw ``stream`` of the beacon ``seq`` on one link."""
    return (_mix(link_key ^ _mix(((seq & _M64) << 2 | stream) & _M64)) >> 11) * 2.0**-53


def link_uniform(seed: int, receiver: int, sender: int, seq: int, stream: int) -> float:
    """The uniform draw the model uses (exposed for tests). stream ∈ {0, 1, 2, 3}."""
    return _draw(_link_key(seed, receiver, sender), seq, stream)


class GilbertElliott(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """Two-state bursty loss: good → bad with p_gb, bad → good with p_bg per beacon.

    loss_good and loss_bad are the loss probabilities in each state. The stationary
    probability of the bad state is p_gb / (p_gb + p_bg); mean burst length 1 / p_bg.
    """

    p_gb: float
    p_bg: float
    loss_good: float = 0.0
    loss_bad: float = 1.0

    def __post_init__(self) -> None:
        for name in ("p_gb", "p_bg", "loss_good", "loss_bad"):
            field_float(getattr(self, name), name, min_value=0.0, max_value=1.0)
        if self.p_gb + self.p_bg <= 0.0:
            raise ConfigError("p_bg", "p_gb + p_bg must be > 0 (the chain must move)")

    @property
    def mean_loss(self) -> float:
        pi_bad = self.p_gb / (self.p_gb + self.p_bg)
        return pi_bad * self.loss_bad + (1.0 - pi_bad) * self.loss_good

    def as_tuple(self) -> tuple[float, float, float, float]:
        return (self.p_gb, self.p_bg, self.loss_good, self.loss_bad)


class ImpairmentConfig(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """One receiver's impairment. Defaults: a perfect channel."""

    loss: float = 0.0
    ge: GilbertElliott | None = None
    delay_s: float = 0.0
    jitter_s: float = 0.0
    range_m: float = math.inf
    seed: int = 0

    def __post_init__(self) -> None:
        field_float(self.loss, "loss", min_value=0.0, max_value=1.0)
        if self.ge is not None and not isinstance(self.ge, GilbertElliott):
            raise ConfigError("gilbert_elliott", f"must be a GilbertElliott, got {self.ge!r}")
        field_float(self.delay_s, "delay", min_value=0.0, max_value=1e6)
        field_float(self.jitter_s, "jitter", min_value=0.0, max_value=1e6)
        if not (isinstance(self.range_m, int | float) and not isinstance(self.range_m, bool)
                and self.range_m > 0.0 and not math.isnan(self.range_m)):
            raise ConfigError("range", f"must be > 0 (inf: unlimited), got {self.range_m!r}")
        field_int(self.seed, "seed", min_value=0, max_value=_M64)

    @property
    def lossy(self) -> bool:
        return self.loss > 0.0 or self.ge is not None

    @property
    def delayed(self) -> bool:
        return self.delay_s > 0.0 or self.jitter_s > 0.0

    @property
    def mean_loss(self) -> float:
        """Expected fraction of in-range beacons lost."""
        ge = self.ge.mean_loss if self.ge is not None else 0.0
        return 1.0 - (1.0 - self.loss) * (1.0 - ge)

    def describe(self) -> str:
        parts = [f"loss {self.loss:g}", f"delay {self.delay_s:g} s", f"jitter {self.jitter_s:g} s",
                 "range ∞" if math.isinf(self.range_m) else f"range {self.range_m:g} m"]
        if self.ge is not None:
            g = self.ge
            parts.append(f"GE(p_gb {g.p_gb:g}, p_bg {g.p_bg:g}, loss {g.loss_good:g}/"
                         f"{g.loss_bad:g})")
        return ", ".join(parts)


class ImpairmentUpdate(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """A run-time change (``rdv netem``): None leaves a field unchanged.

    ``ge_off`` removes bursty loss, ``range_off`` removes the range limit.
    """

    loss: float | None = None
    ge: GilbertElliott | None = None
    ge_off: bool = False
    delay_s: float | None = None
    jitter_s: float | None = None
    range_m: float | None = None
    range_off: bool = False

    def __post_init__(self) -> None:
        if self.ge is not None and self.ge_off:
            raise ConfigError("ge_off", "cannot both set and remove Gilbert–Elliott loss")
        if self.range_m is not None and self.range_off:
            raise ConfigError("range_off", "cannot both set and remove the range limit")
        # Validate the values by applying them to a perfect channel.
        self.apply(ImpairmentConfig())

    @property
    def empty(self) -> bool:
        return self == ImpairmentUpdate()

    def apply(self, cfg: ImpairmentConfig) -> ImpairmentConfig:
        changes: dict[str, Any] = {}
        if self.loss is not None:
            changes["loss"] = self.loss
        if self.ge is not None:
            changes["ge"] = self.ge
        if self.ge_off:
            changes["ge"] = None
        if self.delay_s is not None:
            changes["delay_s"] = self.delay_s
        if self.jitter_s is not None:
            changes["jitter_s"] = self.jitter_s
        if self.range_m is not None:
            changes["range_m"] = self.range_m
        if self.range_off:
            changes["range_m"] = math.inf
        return msgspec.structs.replace(cfg, **changes) if changes else cfg

    def then(self, later: ImpairmentUpdate) -> ImpairmentUpdate:
        """The single update equivalent to applying ``self`` and then ``later``."""
        ge, ge_off = self.ge, self.ge_off
        if later.ge is not None:
            ge, ge_off = later.ge, False
        elif later.ge_off:
            ge, ge_off = None, True
        range_m, range_off = self.range_m, self.range_off
        if later.range_m is not None:
            range_m, range_off = later.range_m, False
        elif later.range_off:
            range_m, range_off = None, True
        pick = lambda a, b: b if b is not None else a  # noqa: E731
        return ImpairmentUpdate(loss=pick(self.loss, later.loss), ge=ge, ge_off=ge_off,
                                delay_s=pick(self.delay_s, later.delay_s),
                                jitter_s=pick(self.jitter_s, later.jitter_s),
                                range_m=range_m, range_off=range_off)


class Verdict(NamedTuple):
    """Fate of one beacon on one link: delivered or not, when, and why not."""

    delivered: bool
    deliver_t: float
    reason: str        # "ok", "range", "loss" (independent) or "burst" (Gilbert–Elliott)


class LinkImpairment:
    """The impairment of every link into one receiver (per-sender Gilbert–Elliott state).

    Changing the config keeps each link's chain state, so a run-time change does not
    reset bursts in progress.
    """

    def __init__(self, receiver_id: int, config: ImpairmentConfig) -> None:
        self.receiver_id = receiver_id
        self.config = config
        self._keys: dict[int, int] = {}
        self._bad: dict[int, bool] = {}

    def set_config(self, config: ImpairmentConfig) -> None:
        if config.seed != self.config.seed:
            self._keys.clear()
        self.config = config

    def forget(self, sender_id: int) -> None:
        self._keys.pop(sender_id, None)
        self._bad.pop(sender_id, None)

    def judge(self, sender_id: int, seq: int, t_sent: float, distance_m: float) -> Verdict:
        """Decide one beacon's fate. ``distance_m`` is receiver ↔ sender at reception."""
        cfg = self.config
        if distance_m > cfg.range_m:
            return Verdict(False, t_sent, "range")
        if not (cfg.lossy or cfg.delayed):
            return Verdict(True, t_sent, "ok")
        key = self._keys.get(sender_id)
        if key is None:
            key = self._keys[sender_id] = _link_key(cfg.seed, self.receiver_id, sender_id)
        ge = cfg.ge
        if ge is not None:  # the chain moves once for every beacon in range
            bad = self._bad.get(sender_id, False)
            u = _draw(key, seq, 1)
            bad = (u < ge.p_gb) if not bad else not (u < ge.p_bg)
            self._bad[sender_id] = bad
            if _draw(key, seq, 2) < (ge.loss_bad if bad else ge.loss_good):
                return Verdict(False, t_sent, "burst")
        if cfg.loss > 0.0 and _draw(key, seq, 0) < cfg.loss:
            return Verdict(False, t_sent, "loss")
        delay = cfg.delay_s
        if cfg.jitter_s > 0.0:
            delay += cfg.jitter_s * (2.0 * _draw(key, seq, 3) - 1.0)
        return Verdict(True, t_sent + max(0.0, delay), "ok")


class DelayLine:
    """Items waiting for their delivery sim time; pop in delivery order (ties FIFO)."""

    def __init__(self) -> None:
        self._heap: list[tuple[float, int, int, Any]] = []
        self._count = 0

    def __len__(self) -> int:
        return len(self._heap)

    def push(self, deliver_t: float, source: int, item: Any) -> None:
        heapq.heappush(self._heap, (deliver_t, self._count, source, item))
        self._count += 1

    def pop_due(self, now_t: float) -> list[Any]:
        out = []
        heap = self._heap
        while heap and heap[0][0] <= now_t:
            out.append(heapq.heappop(heap)[3])
        return out

    def purge(self, source: int) -> int:
        """Drop everything pending from ``source``; return how many."""
        keep = [e for e in self._heap if e[2] != source]
        dropped = len(self._heap) - len(keep)
        if dropped:
            heapq.heapify(keep)
            self._heap = keep
        return dropped


def stale_time_warning(stale_s: float, beacon_period_s: float, config: ImpairmentConfig,
                       delay_growth_s: float = 0.0) -> str | None:
    """Why a neighbour table with stale time ``stale_s`` cannot carry ``config`` (one
    line), or None if it can.

    Staleness counts from a beacon's arrival (:mod:`rdv.agent.neighbours`), so a delay
    as such never expires a neighbour: what the stale time must carry is the longest gap
    between two arrivals from one sender. Without loss that is a beacon period T, plus
    twice the jitter J (a reordered beacon does not refresh the entry), plus the growth
    of the delay when it is raised while the swarm runs (the beacons then on their way
    arrive, the next ones that much later): stale_s > T + 2·J + ΔD. Loss p stretches the
    gap by whole periods; with k = ⌊(stale_s − 2·J − ΔD) / T⌋ periods of slack, a
    neighbour is dropped by loss alone with probability p^k per period, which is kept
    below 1 %.
    """
    steady = beacon_period_s + 2.0 * config.jitter_s
    growth = max(0.0, delay_growth_s)
    what = (f"delay {config.delay_s:g} s" + (f" (up {growth:g} s)" if growth > 0 else "")
            + f", jitter {config.jitter_s:g} s")
    if stale_s <= steady:
        return (f"{what}: a neighbour's beacons arrive up to {steady:g} s apart, more than "
                f"the stale time {stale_s:g} s, so neighbours are dropped between arrivals "
                f"(a stale time above {steady:g} s carries it)")
    if stale_s <= steady + growth:
        return (f"{what}: the beacons already on their way arrive, the next ones {growth:g} s "
                f"later: a gap of {steady + growth:g} s, more than the stale time "
                f"{stale_s:g} s, so every neighbour is dropped once, until the delayed "
                f"beacons arrive (a stale time above {steady + growth:g} s carries it)")
    slack = math.floor((stale_s - 2.0 * config.jitter_s) / beacon_period_s)
    p = config.mean_loss
    if p > 0.0 and p ** slack > 0.01:
        return (f"{what}, loss {p:g}: with {slack} beacon periods in the stale time "
                f"{stale_s:g} s, loss alone drops a neighbour in {100 * p ** slack:.0f} % "
                "of the periods")
    return None
