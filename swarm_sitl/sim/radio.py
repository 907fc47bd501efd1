"""The radio between vehicles: a seeded, per-directed-pair link model of the neighbour bus.

The thesis assumes perfect, instant information: every agent knows every other's position
at every planning step (Ch. 3-4), and leaves "data loss, delays and location errors" to its
Perspective. This module is the channel that takes that assumption away. It is pure: it
decides, for one sample sent by ``sender`` at swarm time ``t_s`` to ``receiver`` at distance
``distance_m``, whether it arrives and after what delay. The networked swarm
(``swarm-sitl up``, applied by the receiving vehicle to each bus sample) and the in-process
bench (``swarm-sitl bench``) call the same :meth:`LinkModel.deliver`, so the same scenario
and seed give the same losses in both.

Per directed pair (sender -> receiver), with :class:`LinkParams` in force at ``t_s``:

- **partitions** and **radio-off** (scheduled :class:`NetworkFault` or set live): a pair
  split by a partition, or with either end's radio off, delivers nothing;
- **range**: nothing arrives from farther than ``range_m``. Inside it, with
  ``shadowing_db`` > 0, delivery follows log-distance path loss with log-normal shadowing,
  the link budget set so the mean received power meets the receiver's sensitivity at
  ``range_m``: P(deliver | d) = Phi(10 n log10(range_m / d) / shadowing_db), n the
  ``path_loss_exponent`` (so 50 % just inside ``range_m``, near 1 close by). With
  ``shadowing_db`` = 0 delivery inside the range is certain (a disc model);
- **loss**: independent of distance, a sample is lost with probability ``loss``;
- **latency**: a delivered sample arrives ``max(0, latency_s + jitter_s * N(0, 1))``
  seconds after it was sent. Each sample draws its own delay, so with jitter samples can
  overtake each other, as on a real radio; the receiver keeps only the newest state;
- **rate limit**: a receiver takes at most ``rate_hz`` samples a second from one sender
  (the channel's capacity per sender); the rest are dropped (:class:`RateLimiter`).

Determinism: every random draw is a pure function of (seed, sender, receiver, the sample's
send time in milliseconds, draw index) through the SplitMix64 mixer, never of wall time or
arrival order. A vehicle's state sample carries its send time (``time_s``), so the bench,
which samples each sender at the same bus rate, sees exactly the losses ``up`` does.

Frames and units: swarm ENU, metres, seconds of swarm time, probabilities in 0..1.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from functools import cached_property
from typing import Iterable, Mapping

LINK_KINDS = ("partition", "link", "radio-off")

#: Inclusive ranges of the link parameters (docs/scenarios.md, ``[network]``).
RANGES: dict[str, tuple[float, float]] = {
    "loss": (0.0, 1.0),
    "latency_s": (0.0, 10.0),
    "jitter_s": (0.0, 10.0),
    "range_m": (0.001, 1e9),
    "path_loss_exponent": (1.0, 6.0),
    "shadowing_db": (0.0, 30.0),
    "rate_hz": (0.1, 1e6),
}
NO_RATE_LIMIT = math.inf

_MASK = (1 << 64) - 1
_INV_2_53 = 1.0 / (1 << 53)


@dataclass(frozen=True)
class LinkParams:
    """One link's qualities. ``rate_hz`` inf = no limit; defaults are a perfect link."""
    loss: float = 0.0
    latency_s: float = 0.0
    jitter_s: float = 0.0
    range_m: float = 1e9
    path_loss_exponent: float = 2.0
    shadowing_db: float = 0.0
    rate_hz: float = NO_RATE_LIMIT

    def __post_init__(self) -> None:
        problems = []
        for f in fields(self):
            value = getattr(self, f.name)
            low, high = RANGES[f.name]
            if f.name == "rate_hz" and value == NO_RATE_LIMIT:
                continue
            if not (isinstance(value, (int, float)) and not isinstance(value, bool)
                    and math.isfinite(value) and low <= value <= high):
                problems.append(f"{f.name}: expected a number {low:g}..{high:g}, got {value!r}")
        if problems:
            raise ValueError("; ".join(problems))

    @property
    def perfect(self) -> bool:
        return self == PERFECT

    def with_(self, **changes) -> "LinkParams":
        return replace(self, **changes)

    def as_dict(self) -> dict:
        """Plain values (``rate_hz`` None when unlimited), for JSON and ``network show``."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        if out["rate_hz"] == NO_RATE_LIMIT:
            out["rate_hz"] = None
        return out


PERFECT = LinkParams()
PARAM_NAMES = tuple(f.name for f in fields(LinkParams))


@dataclass(frozen=True)
class NetworkFault:
    """A scheduled network fault, in force for ``at_s <= t < until_s`` (swarm seconds).

    ``partition``: ``groups`` (disjoint sysid tuples) cannot hear each other; a vehicle in no
    group hears and is heard by everyone. ``link``: pairs with an end in ``sysids`` (every
    pair when empty) use ``params`` instead of the base link. ``radio-off``: vehicle
    ``sysid`` sends and receives nothing.
    """
    kind: str
    at_s: float
    until_s: float = math.inf
    groups: tuple[tuple[int, ...], ...] = ()
    sysids: tuple[int, ...] = ()
    sysid: int | None = None
    params: LinkParams | None = None

    def active(self, t_s: float) -> bool:
        return self.at_s <= t_s < self.until_s

    @cached_property
    def group_index(self) -> dict[int, int]:
        return group_of(self.groups)


def group_of(groups: Iterable[Iterable[int]]) -> dict[int, int]:
    """sysid -> index of its group (a sysid in no group is absent)."""
    return {s: k for k, members in enumerate(groups) for s in members}


def split(groups_by_sysid: Mapping[int, int], a: int, b: int) -> bool:
    """True when a and b are both in groups, and in different ones."""
    ga, gb = groups_by_sysid.get(a), groups_by_sysid.get(b)
    return ga is not None and gb is not None and ga != gb


def _mix(z: int) -> int:
    """SplitMix64's finaliser: a bijective 64-bit mixer (Steele, Lea, Flood 2014)."""
    z = (z + 0x9E3779B97F4A7C15) & _MASK
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK
    return z ^ (z >> 31)


def uniform(seed: int, sender: int, receiver: int, t_ms: int, draw: int) -> float:
    """A uniform number in [0, 1), a pure function of its arguments."""
    z = _mix((seed & _MASK) ^ 0x5DEECE66D)
    z = _mix(z ^ ((sender & 0xFFFFFF) << 40) ^ ((receiver & 0xFFFFFF) << 16) ^ (draw & 0xFFFF))
    z = _mix(z ^ (t_ms & _MASK))
    return (z >> 11) * _INV_2_53


def _normal(u1: float, u2: float) -> float:
    """A standard normal draw from two uniforms (Box-Muller)."""
    return math.sqrt(-2.0 * math.log(1.0 - u1)) * math.cos(2.0 * math.pi * u2)


def range_delivery_probability(params: LinkParams, distance_m: float) -> float:
    """P(a sample crosses ``distance_m``) under the range / path-loss model (module doc)."""
    if distance_m > params.range_m:
        return 0.0
    if params.shadowing_db <= 0.0:
        return 1.0
    d = max(distance_m, 1e-3)
    margin_db = 10.0 * params.path_loss_exponent * math.log10(params.range_m / d)
    return 0.5 * (1.0 + math.erf(margin_db / (params.shadowing_db * math.sqrt(2.0))))


@dataclass
class LinkModel:
    """The swarm's radio: base link, scheduled faults, live overrides (``swarm-gcs network``).

    ``deliver`` is the one decision both the bus and the bench call. Live changes
    (:meth:`set_base`, :meth:`partition`, :meth:`heal`, :meth:`radio`) replace the base link
    or add a live partition; scheduled faults keep applying in their windows.
    """
    base: LinkParams = PERFECT
    seed: int = 0
    faults: tuple[NetworkFault, ...] = ()
    live_groups: tuple[tuple[int, ...], ...] = ()
    radios_off: frozenset[int] = frozenset()
    _live_split: dict[int, int] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        self._live_split = group_of(self.live_groups)

    @property
    def perfect(self) -> bool:
        """True when no sample can ever be lost or delayed (the thesis's network)."""
        return (self.base.perfect and not self.faults and not self.live_groups
                and not self.radios_off)

    def params_for(self, sender: int, receiver: int, t_s: float) -> LinkParams | None:
        """The link from ``sender`` to ``receiver`` at ``t_s``; None when there is none."""
        if sender in self.radios_off or receiver in self.radios_off:
            return None
        if split(self._live_split, sender, receiver):
            return None
        params = self.base
        for fault in self.faults:
            if not fault.active(t_s):
                continue
            if fault.kind == "radio-off" and fault.sysid in (sender, receiver):
                return None
            if fault.kind == "partition" and split(fault.group_index, sender, receiver):
                return None
            if fault.kind == "link" and (not fault.sysids or sender in fault.sysids
                                         or receiver in fault.sysids):
                params = fault.params or params
        return params

    def deliver(self, sender: int, receiver: int, t_s: float, distance_m: float) -> float | None:
        """Delay in seconds after which the sample sent at ``t_s`` arrives, or None if lost."""
        params = self.params_for(sender, receiver, t_s)
        if params is None:
            return None
        if params.perfect:
            return 0.0
        t_ms = int(round(t_s * 1000.0))
        p = (1.0 - params.loss) * range_delivery_probability(params, distance_m)
        if p <= 0.0 or (p < 1.0 and uniform(self.seed, sender, receiver, t_ms, 0) >= p):
            return None
        delay = params.latency_s
        if params.jitter_s > 0.0:
            u1 = uniform(self.seed, sender, receiver, t_ms, 1)
            u2 = uniform(self.seed, sender, receiver, t_ms, 2)
            delay += params.jitter_s * _normal(u1, u2)
        return max(0.0, delay)

    # ------------------------------------------------------------ live control

    def set_base(self, **changes) -> None:
        """Change base link parameters (validated by :class:`LinkParams`)."""
        unknown = sorted(set(changes) - set(PARAM_NAMES))
        if unknown:
            raise ValueError(f"{unknown[0]}: unknown link parameter (known: {', '.join(PARAM_NAMES)})")
        self.base = self.base.with_(**changes)

    def partition(self, groups: Iterable[Iterable[int]]) -> None:
        """Split the swarm live into ``groups`` (disjoint sysid lists), until :meth:`heal`."""
        groups = tuple(tuple(int(s) for s in g) for g in groups)
        check_groups(groups)
        self.live_groups = groups
        self._live_split = group_of(groups)

    def heal(self) -> None:
        """End the live partition and turn every radio back on (scheduled faults stay)."""
        self.live_groups = ()
        self._live_split = {}
        self.radios_off = frozenset()

    def radio(self, sysid: int, on: bool) -> None:
        self.radios_off = self.radios_off - {sysid} if on else self.radios_off | {sysid}

    def snapshot(self, t_s: float | None = None) -> dict:
        """What the model is now, as plain data (``swarm-gcs network show``)."""
        active = [f for f in self.faults if t_s is None or f.active(t_s)]
        return {"base": self.base.as_dict(), "seed": self.seed,
                "partition": [list(g) for g in self.live_groups],
                "radios_off": sorted(self.radios_off),
                "scheduled": [{"kind": f.kind, "at_s": f.at_s,
                               "until_s": None if math.isinf(f.until_s) else f.until_s}
                              for f in active]}


def check_groups(groups: tuple[tuple[int, ...], ...]) -> None:
    """At least two non-empty, disjoint groups of sysids 1..255; else ValueError naming why."""
    if len(groups) < 2 or any(not g for g in groups):
        raise ValueError("groups: expected at least two non-empty groups of sysids")
    seen: set[int] = set()
    for g in groups:
        for s in g:
            if not 1 <= s <= 255:
                raise ValueError(f"groups: sysid {s} is not 1..255")
            if s in seen:
                raise ValueError(f"groups: sysid {s} is in two groups")
            seen.add(s)


class RateLimiter:
    """At most ``rate_hz`` samples a second from each sender, by send time (deterministic).

    A sample is taken when at least 1 / rate_hz swarm seconds passed since the last one
    taken from that sender; memory is one float per sender (bounded by the roster).
    """

    def __init__(self) -> None:
        self._last: dict[int, float] = {}

    def admit(self, sender: int, t_s: float, rate_hz: float) -> bool:
        if rate_hz == NO_RATE_LIMIT:
            return True
        last = self._last.get(sender)
        if last is not None and t_s - last < 1.0 / rate_hz - 1e-9:
            return False
        self._last[sender] = t_s
        return True
