"""Observer-side helpers of :class:`~swarm_sitl.launch.watch.SwarmWatch`: when formation
flight began, and the swarm's states grouped by lock-step window.

Pure models over :class:`~swarm_sitl.bus.NeighbourState` samples (swarm seconds, ENU m).
"""
from __future__ import annotations

from dataclasses import dataclass, field

from swarm_sitl.common.lockstep import window_of

FORMATION_MODE = "formation"      # swarm_sitl.common.vehicle_api.FlightMode.FORMATION.value
MAX_OPEN_WINDOWS = 64             # windows buffered while waiting for their last state


@dataclass
class FormationStart:
    """Swarm time at which the last of ``sysids`` entered formation flight (after its
    take-off): the start of the issue-14 convergence figure. A vehicle's entry is the
    ``time_s`` of its first published state in mode "formation"."""

    sysids: list[int]
    entered_s: dict[int, float] = field(default_factory=dict)

    def update(self, state) -> None:
        if getattr(state, "mode", None) == FORMATION_MODE and state.sysid in self.sysids:
            self.entered_s.setdefault(state.sysid, state.time_s)

    @property
    def at_s(self) -> float | None:
        if any(s not in self.entered_s for s in self.sysids):
            return None
        return max(self.entered_s[s] for s in self.sysids)


class WindowedStates:
    """Samples grouped by lock-step window (``window`` swarm s): :meth:`add` each sample,
    then :meth:`complete` hands out, oldest first, every window for which each expected
    vehicle has published (or a window two later has begun: a sample lost on the way must
    not stall the watch), as (time_s, positions, active) with the states carried over from
    earlier windows. Deterministic for a given sequence of samples, whatever the observer's
    polling: the lock-step convergence figure does not depend on when the launcher looks."""

    def __init__(self, sysids: list[int], window: float) -> None:
        self.sysids = list(sysids)
        self.window = window
        self._open: dict[int, dict[int, object]] = {}
        self._latest: dict[int, object] = {}
        self._next = 0                   # the oldest window not handed out

    def add(self, state) -> None:
        k = window_of(state.time_s, self.window)
        if k < self._next:
            return                       # late for a window already handed out
        self._open.setdefault(k, {})[state.sysid] = state
        while len(self._open) > MAX_OPEN_WINDOWS:
            self._open.pop(min(self._open))

    def complete(self, lost: set[int] = frozenset()) -> list[tuple[float, dict, dict]]:
        out = []
        expected = [s for s in self.sysids if s not in lost]
        while self._open:
            k = min(self._open)
            states = self._open[k]
            newest = max(self._open)
            if any(s not in states for s in expected) and newest < k + 2:
                break
            del self._open[k]
            self._latest.update(states)
            self._next = k + 1
            positions = {s: st.position_m for s, st in self._latest.items()}
            active = {s: st.active and s not in lost for s, st in self._latest.items()}
            out.append((max(st.time_s for st in states.values()), positions, active))
        return out
