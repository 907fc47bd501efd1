"""The scenario's ``[network]`` and ``[sensors]`` tables and its network ``[[faults]]``.

``[network]`` (optional; absent = perfect, instant links, as the thesis assumes). Every key
optional; the link model and its equations: :mod:`swarm_sitl.sim.radio`.
    ``loss``                number 0..1: probability that one bus sample is lost; default 0.
    ``latency_s``           number 0..10, s: mean one-way delay of a sample; default 0.
    ``jitter_s``            number 0..10, s: standard deviation of that delay; default 0.
    ``range_m``             number 0.001..1e9, m: nothing arrives from farther; default 1e9.
    ``path_loss_exponent``  number 1..6: n of log-distance path loss; default 2 (only used
                            with shadowing).
    ``shadowing_db``        number 0..30, dB: log-normal shadowing; 0 (default) = a disc:
                            certain delivery inside ``range_m``. With it, delivery falls with
                            distance to 50 % at ``range_m``.
    ``rate_hz``             number 0.1..1e6: samples a second a receiver takes from one
                            sender; default no limit.
    ``lease_s``             number 0.1..60, s: a neighbour not heard through the link
                            model for this long is dropped from K(t) (eq. 5.1) by the
                            vehicle that does not hear it, and rejoins when heard again;
                            default 2 (the bus's freshness). Unused with perfect links.

``[sensors]`` (optional; absent = every vehicle knows its true position)
    ``gnss_noise_m``        number 0..100, m: white noise of a fix, 1 sigma per horizontal axis.
    ``gnss_bias_m``         number 0..100, m: 1-sigma of the slowly drifting bias.
    ``gnss_bias_tau_s``     number 1..100000, s: the bias's correlation time; default 60.
    ``gnss_rate_hz``        number 0.1..100: fixes a second; default 10.
    ``gnss_dropout``        number 0..1: probability that a fix is missing; default 0.
    ``proximity_range_m``   number 0..100, m: range of the on-board proximity sensor that
                            sees nearby vehicles without the radio; default 0 (none).
    ``proximity_noise_m``   number 0..10, m: 1-sigma noise of what it measures; default 0.

Network ``[[faults]]`` (beside the vehicle faults of :mod:`.loader`); ``at_s`` as there,
``until_s`` number > ``at_s`` and <= ``duration_s`` (default: the end of the run).
    ``kind = "partition"``  ``groups``: two or more disjoint, non-empty lists of sysids
                            1..n; the groups cannot hear each other; a vehicle in no group
                            hears everyone.
    ``kind = "link"``       optional ``sysids`` (list of sysids 1..n; default all): links with
                            an end among them take the fault's values; plus any ``[network]``
                            key as the degraded value (the others stay the base link's).
    ``kind = "radio-off"``  ``sysid`` 1..n: that vehicle sends and receives nothing.
"""
from __future__ import annotations

import math

from swarm_sitl.scenario import bounds as B
from swarm_sitl.scenario.bounds import is_number, number, unknown_keys
from swarm_sitl.scenario.model import LEASE_RANGE_S, LEASE_S, NetworkSpec, SensorsSpec
from swarm_sitl.sim.radio import PARAM_NAMES, PERFECT, RANGES, LinkParams, NetworkFault

SENSOR_RANGES: dict[str, tuple[float, float]] = {
    "gnss_noise_m": (0.0, 100.0),
    "gnss_bias_m": (0.0, 100.0),
    "gnss_bias_tau_s": (1.0, 100_000.0),
    "gnss_rate_hz": (0.1, 100.0),
    "gnss_dropout": (0.0, 1.0),
    "proximity_range_m": (0.0, 100.0),
    "proximity_noise_m": (0.0, 10.0),
}
_UNITS = {"latency_s": " s", "jitter_s": " s", "range_m": " m", "shadowing_db": " dB",
          "rate_hz": " Hz", "gnss_noise_m": " m", "gnss_bias_m": " m", "gnss_bias_tau_s": " s",
          "gnss_rate_hz": " Hz", "proximity_range_m": " m", "proximity_noise_m": " m"}
_FAULT_KEYS = {
    "partition": ("at_s", "until_s", "kind", "groups"),
    "link": ("at_s", "until_s", "kind", "sysids") + PARAM_NAMES,
    "radio-off": ("at_s", "until_s", "kind", "sysid"),
}


def _link_values(table: dict, prefix: str, base: LinkParams, errs: list[str]) -> LinkParams:
    """The link keys of ``table`` over ``base`` (each checked against sim.radio.RANGES)."""
    changes = {}
    for name in PARAM_NAMES:
        if name in table:
            value = number(table[name], prefix + name, errs, *RANGES[name], unit=_UNITS.get(name, ""))
            if not math.isnan(value):
                changes[name] = value
    return base.with_(**changes)


def network(table: dict, errs: list[str]) -> LinkParams:
    """``[network]`` -> the base link (``lease_s``: :func:`lease`)."""
    unknown_keys(table, PARAM_NAMES + ("lease_s",), "network.", errs)
    return _link_values(table, "network.", PERFECT, errs)


def lease(table: dict, errs: list[str]) -> float:
    """``[network] lease_s`` (default ``LEASE_S``)."""
    if "lease_s" not in table:
        return LEASE_S
    value = number(table["lease_s"], "network.lease_s", errs, *LEASE_RANGE_S, unit=" s")
    return LEASE_S if math.isnan(value) else value


def sensors(table: dict, errs: list[str]) -> SensorsSpec:
    """``[sensors]`` -> SensorsSpec."""
    unknown_keys(table, tuple(SENSOR_RANGES), "sensors.", errs)
    values = {}
    for name, (low, high) in SENSOR_RANGES.items():
        if name in table:
            value = number(table[name], "sensors." + name, errs, low, high, unit=_UNITS.get(name, ""))
            if not math.isnan(value):
                values[name] = value
    return SensorsSpec(**values)


def _sysid(value, key: str, n: int, errs: list[str]) -> int | None:
    if isinstance(value, int) and not isinstance(value, bool) and 1 <= value <= max(n, 1):
        return value
    errs.append(f"{key}: expected an integer 1..{n} (a vehicle of this scenario), got {B._short(value)}")
    return None


def _sysid_list(value, key: str, n: int, errs: list[str]) -> tuple[int, ...] | None:
    if not isinstance(value, list) or not value:
        errs.append(f"{key}: expected a non-empty list of sysids 1..{n}, got {B._short(value)}")
        return None
    out = [_sysid(s, f"{key}[{i}]", n, errs) for i, s in enumerate(value, start=1)]
    return None if None in out else tuple(out)


def _groups(value, key: str, n: int, errs: list[str]):
    if not isinstance(value, list) or len(value) < 2:
        errs.append(f"{key}: expected two or more lists of sysids, e.g. [[1, 2, 3], [4, 5, 6]], "
                    f"got {B._short(value)}")
        return None
    groups = [_sysid_list(g, f"{key}[{i}]", n, errs) for i, g in enumerate(value, start=1)]
    if None in groups:
        return None
    seen: set[int] = set()
    for g in groups:
        for s in g:
            if s in seen:
                errs.append(f"{key}: sysid {s} is in two groups")
                return None
            seen.add(s)
    return tuple(groups)


def network_fault(table: dict, key: str, kind: str, at_s: float, n: int, duration_s: float,
                  base: LinkParams, errs: list[str]) -> NetworkFault | None:
    """One network ``[[faults]]`` table (``kind`` in sim.radio.LINK_KINDS), or None if bad."""
    before = len(errs)
    unknown_keys(table, _FAULT_KEYS[kind], key + ".", errs)
    until_s = math.inf
    if "until_s" in table:
        until_s = number(table["until_s"], f"{key}.until_s", errs, *B.DURATION_RANGE_S, unit=" s")
        if is_number(until_s) and is_number(at_s) and until_s <= at_s:
            errs.append(f"{key}.until_s: {until_s:g} s is not after at_s = {at_s:g} s")
        if is_number(until_s) and is_number(duration_s) and until_s > duration_s:
            errs.append(f"{key}.until_s: {until_s:g} s is after the end of the run "
                        f"(duration_s = {duration_s:g})")
    fault = None
    if kind == "partition":
        if "groups" not in table:
            errs.append(f"{key}.groups: required for kind 'partition' (lists of sysids)")
        else:
            groups = _groups(table["groups"], f"{key}.groups", n, errs)
            fault = groups and NetworkFault("partition", at_s, until_s, groups=groups)
    elif kind == "radio-off":
        if "sysid" not in table:
            errs.append(f"{key}.sysid: required for kind 'radio-off'")
        else:
            sysid = _sysid(table["sysid"], f"{key}.sysid", n, errs)
            fault = sysid and NetworkFault("radio-off", at_s, until_s, sysid=sysid)
    else:
        sysids = ()
        if "sysids" in table:
            sysids = _sysid_list(table["sysids"], f"{key}.sysids", n, errs) or ()
        if not any(name in table for name in PARAM_NAMES):
            errs.append(f"{key}: kind 'link' needs at least one link key "
                        f"({', '.join(PARAM_NAMES)}) as the degraded value")
        params = _link_values(table, key + ".", base, errs)
        fault = NetworkFault("link", at_s, until_s, sysids=sysids, params=params)
    return fault if len(errs) == before and fault else None


def network_spec(link: LinkParams, faults, lease_s: float = LEASE_S) -> NetworkSpec:
    return NetworkSpec(link=link, faults=tuple(sorted(faults, key=lambda f: f.at_s)),
                       lease_s=lease_s)
