"""The truth channel: the emulator's ground truth, not a radio.

Each vehicle (only when its scenario has a proximity sensor, ``[sensors]
proximity_range_m`` > 0) publishes its TRUE position on ``swarm/<name>/vehicle/<sysid>/truth``
at the bus rate (<= 10 Hz), a :class:`~swarm_sitl.bus.payload.NeighbourState` whose
``position_m`` is the plant's state, not the estimate. The same credentials and ACL as its
state key protect it (only vehicle N may put under ``vehicle/N/**``). The link model
(:mod:`swarm_sitl.bus.link_layer`) never touches it: it stands for what a camera or LIDAR
sees of a nearby vehicle (thesis Ch. 1), and the proximity sensor model (``sim/proximity``)
decides what of it a vehicle perceives (range, noise). Nothing else may use it to plan.

Bounded: one wildcard ring of ``TRUTH_RING`` samples drained every poll, a table of at
most the roster (or ``MAX_SOURCES``) sysids, each sample checked by the intake (reasons
as for states, under the key ``.../truth``).
"""
from __future__ import annotations

from .intake import Intake
from .payload import NeighbourState

TRUTH_RING = 256     # truth samples buffered between two drains, all senders together


class TruthTable:
    """The newest true position of each other vehicle, from the truth channel."""

    def __init__(self, intake: Intake, fresh_s: float) -> None:
        self._intake = intake
        self._fresh_s = float(fresh_s)
        self._latest: dict[int, tuple[NeighbourState, float]] = {}

    def take(self, key: str, payload: bytes, now: float) -> None:
        state = self._intake.truth(key, payload, now)
        if state is None:
            return
        previous = self._latest.get(state.sysid)
        if previous is not None and state.time_s <= previous[0].time_s:
            return
        if previous is None and not self._intake.room_for(
                self._latest, state.sysid, now, self._fresh_s, lambda e: e[1], key):
            return
        self._latest[state.sysid] = (state, now)

    def positions(self, now: float) -> dict[int, tuple[float, float, float, float]]:
        """sysid -> (x, y, z, time_s), ENU m and swarm s, of the fresh entries."""
        return {sid: (*state.position_m, state.time_s) for sid, (state, at) in self._latest.items()
                if now - at <= self._fresh_s}


def truth_payload(sysid: int, time_s: float, position_m) -> bytes:
    """The truth sample of vehicle ``sysid`` at swarm time ``time_s`` (ENU m)."""
    return NeighbourState(sysid, time_s, tuple(float(v) for v in position_m)).encode()
