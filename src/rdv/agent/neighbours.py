"""The neighbour table: the latest beacon heard from each other agent, with staleness.

Pure (no I/O). Times are sim seconds, from the beacons' own stamps and the owner's
clock (its latest odometry).

* ``offer`` keeps, per sender, the newest beacon by (sim time, sequence number); an
  older one that arrives late (reordered by jitter) is refused as ``"outdated"``.
* ``expire(now)`` drops entries whose beacon is older than ``stale_s``.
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

    def offer(self, beacon: Beacon) -> str:
        """Insert ``beacon`` if it is newer than what is held.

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
        self._cache = None
        return "new" if held is None else "updated"

    def expire(self, now_t: float) -> list[int]:
        """Drop entries older than stale_s at sim time ``now_t``; return their ids."""
        limit = now_t - self.stale_s
        old = [i for i, b in self._entries.items() if b.t < limit]
        for i in old:
            del self._entries[i]
        if old:
            self._cache = None
        return old

    def depart(self, agent_id: int, now_t: float) -> bool:
        """The sender's liveliness token went away at ``now_t``: forget it."""
        held = self._entries.pop(agent_id, None)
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
