"""The neighbour table: the latest beacon heard from each other agent, with staleness.

Pure (no I/O). Times are sim seconds: the beacons' own stamps, and the owner's clock.

* ``offer(beacon, arrived_t)`` keeps, per sender, the newest beacon by (sim time,
  sequence number), with the owner's sim time when it arrived; an older one that
  arrives late (reordered by jitter) is refused as ``"outdated"``.
* ``expire(now)`` drops entries whose beacon *arrived* more than ``stale_s`` ago.
  Staleness counts from the arrival, not from the beacon's stamp: a beacon delayed by
  the network is old news, but news all the same, and the guidance uses the delayed
  position as the paper's delayed dynamics do (figs. 26-27). What the stale time must
  carry is the gap between two arrivals from one sender: a beacon period, plus twice the
  jitter (a reordered beacon does not refresh the entry), plus any growth of the delay
  set while the swarm runs (the beacons already on their way arrive, the next ones come
  that much later).
* ``depart(id, now)`` drops an entry when its sender's liveliness token goes away, and
  refuses that sender's beacons stamped up to then (stragglers still in flight); a
  restarted agent stamps later beacons and is accepted again.
"""

from __future__ import annotations

import numpy as np

from rdv.comms.messages import Beacon

__all__ = ["NeighbourTable"]


class NeighbourTable:
    """Latest beacon per sender id, for the agent ``own_id``."""

    def __init__(self, own_id: int, stale_s: float) -> None:
        if not stale_s > 0.0:
            raise ValueError(f"stale_s must be > 0; got {stale_s!r}")
        self.own_id = own_id
        self.stale_s = float(stale_s)
        self._entries: dict[int, Beacon] = {}
        self._arrived: dict[int, float] = {}
        self._departed: dict[int, float] = {}
        self._cache: tuple[np.ndarray, np.ndarray] | None = None
        self.dim_unchecked = True   # the owner clears it once it has checked dimensions

    def __len__(self) -> int:
        return len(self._entries)

    def __contains__(self, agent_id: int) -> bool:
        return agent_id in self._entries

    def get(self, agent_id: int) -> Beacon | None:
        return self._entries.get(agent_id)

    def ids(self) -> tuple[int, ...]:
        return tuple(sorted(self._entries))

    def arrived(self, agent_id: int) -> float | None:
        """The owner's sim time when the held beacon of ``agent_id`` arrived."""
        return self._arrived.get(agent_id)

    def offer(self, beacon: Beacon, arrived_t: float | None = None) -> str:
        """Insert ``beacon`` (arrived at the owner's sim time ``arrived_t``; default its
        own stamp) if it is newer than what is held.

        Returns "new", "updated", "outdated" (older or equal to the held one), "self"
        (the owner's own beacon) or "departed" (stamped before its sender left).
        """
        src = beacon.src
        if src == self.own_id:
            return "self"
        gone = self._departed.get(src)
        if gone is not None:
            if beacon.t <= gone:
                return "departed"
            del self._departed[src]
        held = self._entries.get(src)
        if held is not None and (beacon.t, beacon.seq) <= (held.t, held.seq):
            return "outdated"
        self._entries[src] = beacon
        self._arrived[src] = beacon.t if arrived_t is None else arrived_t
        self._cache = None
        return "new" if held is None else "updated"

    def expire(self, now_t: float) -> list[int]:
        """Drop entries that arrived more than stale_s before sim time ``now_t``; return
        their ids."""
        limit = now_t - self.stale_s
        old = [i for i, t in self._arrived.items() if t < limit]
        for i in old:
            del self._entries[i]
            del self._arrived[i]
        if old:
            self._cache = None
        return old

    def cap_arrivals(self, now_t: float) -> None:
        """No entry arrived later than ``now_t`` (beacons that came before the owner had a
        clock carry their own stamps as arrival times)."""
        for i, t in self._arrived.items():
            if t > now_t:
                self._arrived[i] = now_t

    def drop(self, agent_id: int) -> None:
        """Forget the entry of ``agent_id`` (a refused beacon): its next one is welcome."""
        if self._entries.pop(agent_id, None) is not None:
            self._arrived.pop(agent_id, None)
            self._cache = None

    def depart(self, agent_id: int, now_t: float) -> bool:
        """The sender's liveliness token went away at ``now_t``: forget it."""
        held = self._entries.pop(agent_id, None)
        self._arrived.pop(agent_id, None)
        self._departed[agent_id] = max(now_t, held.t if held is not None else now_t)
        if held is not None:
            self._cache = None
        return held is not None

    def snapshot(self, dim: int) -> tuple[np.ndarray, np.ndarray]:
        """(ids (K,) int, positions (K, M) float) of every entry, ids ascending."""
        if self._cache is None:
            ids = sorted(self._entries)
            pos = np.array([self._entries[i].position for i in ids], dtype=np.float64)
            self._cache = (np.array(ids, dtype=np.int64), pos.reshape(len(ids), dim))
        return self._cache
