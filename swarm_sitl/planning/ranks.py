"""Slot ranks of a fixed-order circle after a reconfiguration (issues 13/14).

What the thesis does: the ranks are fixed. The active vehicle of rank k takes slot k of
Ad (Ch. 4), and when K(t) drops an agent (eq. 5.1) the circle is rebuilt over the active
agents, still in rank (sysid) order (Ch. 5.2; its examples lose one agent and the others
happen to arrive in that order).

Why that fails after a change: the vehicles then stand wherever the old formation, a
partition or a re-merge left them, possibly on the circle in another cyclic order than
the rank order. Reaching the rank slots then needs two of them to pass each other on the
circle, which the safety constraint (c, eqs. 3.14/3.15) forbids: the fleet freezes in a
local minimum of eq. 5.1 (six-agents losing vehicle 5 at 0.5 s: cost ~128, vehicles 4
and 6 in each other's place; a 3 + 3 partition that heals: the hexagon never re-forms).

What we do: the first membership K(t) a vehicle plans with, and any membership that only
grew from it (vehicles heard for the first time at start-up), keeps the thesis's rank
order, so the initial formations are exactly the thesis's (Table 4.5, a vehicle faulty
before the start as in Ch. 5.2.1). From the first change that drops a member on, the
ranks are the cyclic order of the active vehicles' angles around Pd at every step
(formation.cyclic_ranks: counter-clockwise from the lowest sysid, ties to 1e-9 rad in
sysid order). The circle's Ad depends only on the cyclic distance of two ranks, so the
target is always the regular polygon in the order the vehicles already stand in: none
has to pass another. Vehicles whose views differ slightly (old or noisy states) agree on
the ranks as long as they agree on the order around Pd, with no message and no leader.

Why every step and not once at the change: decided once from the positions at the
change, the ranks are right when the vehicles are on the circle (a partition, a
re-merge), but a loss during the approach decides them from far away, where the order in
which the vehicles will arrive on the circle is not yet known: in-process, six-agents
losing vehicle 3 at 0.5 s then froze (ranks 2, 4, 1, 6, 5 against an arrival order
4, 2, 1, 5, 6), and a minimum-sum matching decided at the change kept vehicle 5's loss
frozen. The order around Pd only changes while vehicles are far from the circle, where
Ad's terms matter little next to the rendezvous term.

An explicit Ad (``distances``) and the anonymous assignment are left alone (None): the
former has no cyclic order, the latter re-assigns every period anyway.
"""
from __future__ import annotations

import numpy as np

from .formation import FormationGeometry, cyclic_ranks


class Ranks:
    """One vehicle's (or one shared-truth fleet's) record of whether K(t) has lost a
    member yet, and the ranks that follow from it.

    ``slots(geometry, positions, active)`` each planning step: None while the thesis's
    rank order applies (pass it on as ``local_problem(..., slots=None)``), else the slots
    (n,) of the cyclic order around Pd (see the module docstring)."""

    def __init__(self) -> None:
        self.reconfigured_at: int | None = None   # planning step of the first loss
        self._members: frozenset[int] | None = None
        self._n: int | None = None
        self._steps = 0

    def slots(self, geometry: FormationGeometry, positions, active) -> np.ndarray | None:
        act = np.asarray(active, dtype=bool)
        self._steps += 1
        if self._n != act.shape[0]:             # a formation of another size: start again
            self._n, self._members, self.reconfigured_at = act.shape[0], None, None
        members = frozenset(int(j) for j in np.flatnonzero(act))
        if self._members is not None and not self._members <= members \
                and self.reconfigured_at is None:
            self.reconfigured_at = self._steps
        self._members = members
        if (self.reconfigured_at is None or geometry.distances is not None
                or geometry.assignment != "fixed"):
            return None
        return cyclic_ranks(positions, act, geometry.rendezvous)
