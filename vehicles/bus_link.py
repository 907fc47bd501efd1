"""The vehicle's side of the neighbour bus: how often it publishes and reads, and the
loop that hands the neighbours' states, fault reports and losses to the autopilot.

Each bus period it also puts its TRUE position on the truth channel (when the bus has
one: :mod:`swarm_sitl.bus.truth`) and, about once a second or at once after a live
change, its network report (:mod:`swarm_sitl.bus.network_control`): the link model it
applied, its neighbour count and the age of its oldest neighbour state (also in
``autopilot.status`` as ``neighbour_oldest_age_s``, streamed over MAVLink).

Times: ``clock`` is the swarm clock (:class:`~swarm_sitl.common.clock.Clock`); rates are
per swarm second, with wall-time floors so a fast swarm does not flood the bus.
"""
from __future__ import annotations

from swarm_sitl.common.clock import Clock, sleep_wall

BUS_RATE_HZ = 10.0          # bus publications per swarm second (--bus-rate) ...
BUS_DELIVERIES_PER_S = 200.0  # ... default: at most n * rate = 200 states/s to decode ...
BUS_MIN_RATE_HZ = 2.0       # ... but at least 2 Hz
BUS_MIN_WALL_PERIOD_S = 0.05  # ... but at most 20 per wall second
BUS_MAX_PERIOD_S = 0.5      # and at least 2 per swarm second (freshness is 2 swarm s)
LOSS_CHECK_WALL_S = 0.04    # wall seconds between liveliness checks within a bus period


def default_bus_rate(n_vehicles: int) -> float:
    """10 Hz, or fewer so that one vehicle decodes at most ~200 states/s (~7 ms CPU)."""
    return max(BUS_MIN_RATE_HZ, min(BUS_RATE_HZ, BUS_DELIVERIES_PER_S / max(n_vehicles, 1)))


async def bus_loop(bus, autopilot, clock: Clock, rate_hz: float = BUS_RATE_HZ,
                   control=None) -> None:
    """Publish our state and read the neighbours' (and publish our fault reports).
    ``control``: the vehicle's network ControlReceiver (its reports), or None."""
    from swarm_sitl.bus import FaultReport, NeighbourState, PayloadError
    from swarm_sitl.bus.truth import truth_payload
    period = min(max(1.0 / rate_hz, BUS_MIN_WALL_PERIOD_S * clock.speedup), BUS_MAX_PERIOD_S)
    next_t = clock.now()
    next_report_t = next_t
    while True:
        try:                     # a state out of the payload's bounds is not sent, not fatal
            bus.publish(NeighbourState(**autopilot.neighbour_state_fields()))
            for report in autopilot.drain_fault_reports():
                bus.publish_fault(FaultReport(**report))
            if bus.has_truth:
                bus.publish_extra("truth", truth_payload(autopilot.sysid, autopilot.time_s,
                                                         autopilot.vehicle.state.position))
        except PayloadError as exc:
            bus.stats["unsendable"] = bus.stats.get("unsendable", 0) + 1
            bus.stats["last_error"] = f"publish: {exc}"
        fresh = bus.neighbours()
        autopilot.update_neighbours(fresh, bus.lost())
        autopilot.receive_fault_reports(bus.faults())
        autopilot.status["bus_connected"] = bus.connected
        now = clock.now()
        oldest = max((now - s.time_s for s in fresh.values()), default=None)
        autopilot.status["neighbour_oldest_age_s"] = None if oldest is None else round(oldest, 3)
        if control is not None and (control.changed or now >= next_report_t):
            from swarm_sitl.bus.network_control import REPORT_PERIOD_S, report_payload
            control.changed = False
            next_report_t = now + REPORT_PERIOD_S
            bus.publish_extra("network", report_payload(autopilot.sysid, now, control.link,
                                                        len(fresh), oldest))
        next_t = max(next_t + period, clock.now())
        await _sleep_watching_losses(bus, autopilot, clock, next_t)


async def _sleep_watching_losses(bus, autopilot, clock: Clock, until_t: float) -> None:
    """Sleep until swarm time ``until_t``, but hand a change of liveliness (an agent lost or
    back) to the autopilot at once, so K(t) drops a killed vehicle within about
    ``LOSS_CHECK_WALL_S`` of its token vanishing instead of a bus period later (issue 5:
    <= 0.1 s from SIGKILL; at 50 vehicles the period is 0.25 s)."""
    lost = bus.lost()
    while True:
        delay = clock.wall_delay(until_t)
        if delay <= 0:
            return
        await sleep_wall(clock, min(delay, LOSS_CHECK_WALL_S))
        bus.poll()               # drain the rings often: a flood on a key cannot outrun them
        now_lost = bus.lost()
        if now_lost != lost:
            lost = now_lost
            autopilot.update_neighbours(bus.neighbours(), now_lost)


def bus_stats(bus) -> dict:
    """The bus part of the stderr line at exit: what was received and dropped, by reason."""
    stats = bus.stats
    out = {"received": stats["received"], "malformed": stats["malformed"],
           "dropped": dict(stats["dropped"])}
    if bus.link is not None:          # the link model's counters, by reason
        out["link"] = dict(bus.link.stats)
    return out


def radio_for(scenario, autopilot, seed: int):
    """(link layer, control receiver, truth channel wanted) of one vehicle: the scenario's
    link model seeded with the run's ``--seed`` (perfect without a scenario or a
    ``[network]``: then the layer is bypassed until a live change), applied from this
    vehicle's TRUE position; the truth channel only with a proximity sensor."""
    from swarm_sitl.bus.link_layer import LinkLayer
    from swarm_sitl.bus.network_control import ControlReceiver
    from swarm_sitl.scenario.model import NetworkSpec
    spec = NetworkSpec() if scenario is None else scenario.network
    link = LinkLayer(spec.model(seed), autopilot.sysid, lambda: autopilot.vehicle.state.position,
                     lease_s=spec.lease_s)
    truth = scenario is not None and scenario.sensors.proximity_range_m > 0
    return link, ControlReceiver(link, link.stats), truth
