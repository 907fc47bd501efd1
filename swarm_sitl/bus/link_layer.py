"""The receiver side of the radio: every bus sample a vehicle takes passes the link model.

The thesis assumes perfect, instant information (every agent knows every other's position
at every step, Ch. 3-4). A vehicle of ``swarm-sitl up`` instead hands each state and fault
sample it accepted from the bus (:mod:`swarm_sitl.bus.intake`) to
:meth:`LinkLayer.offer`, which asks :meth:`swarm_sitl.sim.radio.LinkModel.deliver` whether,
and after what delay, it arrives. In this order (the first that fails drops the sample,
counted in ``stats`` under that reason):

- ``partition``: no link from the sender now (a partition, a radio off; scheduled or live);
- ``rate``: the pair's ``rate_hz`` (states only, by send time: :class:`RateLimiter`);
- ``out-of-range`` / ``lost``: the model's draw fails, farther than ``range_m`` or not;
- ``queue-overflow``: a delayed sample waits in the sender's queue (at most ``QUEUE_CAP``,
  the oldest dropped beyond) and reaches the owner at its delivery time, send time + delay
  on the swarm clock (:meth:`release`); with jitter later samples may overtake earlier ones
  and the owner keeps only the newest.

Distance: from the receiver's TRUE position (``own_position()``, the emulator's truth of
this process) to the sender's REPORTED position (the sample's ``position_m``; a fault
report uses the sender's last reported state). The receiver has no truth of the sender:
truth of other vehicles travels only on the truth channel, which the proximity sensor
uses and the radio never sees (docs/architecture.md, "Truth channel").

Liveliness follows the model: a sender whose last delivered sample is older than
``lease_s`` swarm seconds (scenario key ``[network] lease_s``, default
``scenario.model.LEASE_S`` = the bus's freshness, 2 s) is :meth:`silent`, which the bus reports as lost, so K(t) (eq. 5.1)
drops it for this vehicle; it rejoins with its next delivered sample.

With a perfect model (the default; the thesis's network) :attr:`bypass` is True and the
owner skips this layer entirely: not one call per sample. Determinism: the model's draws
are a pure function of (seed, sender, receiver, send time); the seed is the run's
``--seed``, so ``up --seed K`` and ``bench --seed K`` lose the same samples.
"""
from __future__ import annotations

import math
from typing import Any, Callable, Sequence

from swarm_sitl.sim.radio import LinkModel, LinkParams, RateLimiter

QUEUE_CAP = 64         # delayed samples waiting per sender; beyond: the oldest dropped
REASONS = ("partition", "rate", "out-of-range", "lost", "queue-overflow")


class LinkLayer:
    """The link model applied by receiver ``me`` (one instance per vehicle process)."""

    def __init__(self, model: LinkModel, me: int, own_position: Callable[[], Sequence[float]],
                 *, lease_s: float, queue_cap: int = QUEUE_CAP) -> None:
        self.model = model
        self.me = int(me)
        self.lease_s = float(lease_s)
        self.queue_cap = int(queue_cap)
        self._own = own_position
        self._rate = RateLimiter()
        self._queues: dict[int, list[tuple[float, int, Any]]] = {}
        self._seq = 0
        self._reported: dict[int, tuple[float, float, float]] = {}
        self.offered_at: dict[int, float] = {}  # sender -> newest state time_s offered (swarm s)
        self.version = 0                      # of the live control state applied (0: scenario's)
        self.stats: dict[str, int] = {"offered": 0, "delivered": 0, "queued": 0,
                                      **{r: 0 for r in REASONS}}
        self.bypass = model.perfect

    def refresh(self) -> None:
        """Re-read whether the model is perfect (after a live change)."""
        self.bypass = self.model.perfect

    def _distance(self, sender: int) -> float:
        reported = self._reported.get(sender)
        if reported is None:
            return 0.0
        own = self._own()
        return math.dist((float(own[0]), float(own[1]), float(own[2])), reported)

    def offer(self, item: Any, now: float) -> Any | None:
        """``item`` (a NeighbourState or FaultReport, with ``sysid`` and ``time_s``) if it
        arrives now; None when it was dropped (counted) or waits in the queue."""
        sender, t_s = item.sysid, item.time_s
        self.stats["offered"] += 1
        position = getattr(item, "position_m", None)
        if position is not None:                  # a state (fault reports carry no position)
            self._reported[sender] = position
            self.offered_at[sender] = max(t_s, self.offered_at.get(sender, t_s))
        params: LinkParams | None = self.model.params_for(sender, self.me, t_s)
        if params is None:
            return self._drop("partition")
        if position is not None and not self._rate.admit(sender, t_s, params.rate_hz):
            return self._drop("rate")
        distance = self._distance(sender)
        delay = self.model.deliver(sender, self.me, t_s, distance)
        if delay is None:
            return self._drop("out-of-range" if distance > params.range_m else "lost")
        due = t_s + delay
        if delay <= 0.0 or due <= now:       # (a sender's clock may be a little ahead)
            return self._deliver(item)
        queue = self._queues.setdefault(sender, [])
        if len(queue) >= self.queue_cap:
            queue.pop(0)
            self._drop("queue-overflow")
        self._seq += 1
        queue.append((due, self._seq, item))
        self.stats["queued"] += 1
        return None

    def release(self, now: float) -> list[Any]:
        """The queued samples due by swarm time ``now``, in delivery order."""
        out = []
        for sender, queue in self._queues.items():
            if queue and min(q[0] for q in queue) <= now:
                due = [q for q in queue if q[0] <= now]
                queue[:] = [q for q in queue if q[0] > now]
                out.extend(due)
        out.sort()
        return [self._deliver(item) for _, _, item in out]

    def silent(self, heard_at: dict[int, float], now: float) -> set[int]:
        """Of the senders last heard at ``heard_at`` (sysid -> swarm s, the owner's table of
        delivered samples), those silent for over ``lease_s``: lost to K(t). None while the
        model is perfect (a stale neighbour then keeps its place, as without a radio)."""
        if self.bypass:
            return set()
        return {s for s, t in heard_at.items() if now - t > self.lease_s}

    def pending(self) -> int:
        return sum(len(q) for q in self._queues.values())

    def _deliver(self, item: Any) -> Any:
        self.stats["delivered"] += 1
        return item

    def _drop(self, reason: str) -> None:
        self.stats[reason] += 1
        return None
