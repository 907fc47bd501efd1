"""The vehicle's side of the neighbour bus: how often it publishes and reads, and the
loop that hands the neighbours' states, fault reports and losses to the autopilot.

Each bus period it also puts its TRUE position on the truth channel (when the bus has
one: :mod:`swarm_sitl.bus.truth`) and, about once a second or at once after a live
change, its network report (:mod:`swarm_sitl.bus.network_control`): the link model it
applied, its neighbour count and the age of its oldest neighbour state (also in
``autopilot.status`` as ``neighbour_oldest_age_s``, streamed over MAVLink).

With a finite neighbourhood (eq. 3.6; :mod:`swarm_sitl.bus.neighbourhood`) it also puts a
beacon every 2 swarm s (and on a K(t) change) and, every ``RESELECT_S``, watches the
neighbourhood's full-rate states only (the watched count is ``bus_watched`` in ``autopilot.status`` and ``watched``
in the network report); the bus rate is then 10 Hz up to 50 vehicles, 500 / n above.

Every vehicle publishes on the swarm clock's grid of bus periods and hands over half a
period later (:func:`aligned`): the router then batches a period's states.

Times: ``clock`` is the swarm clock (:class:`~swarm_sitl.common.clock.Clock`); rates are
per swarm second, with wall-time floors so a fast swarm does not flood the bus.
"""
from __future__ import annotations

import math

from swarm_sitl.common.clock import Clock, sleep_wall
from swarm_sitl.common.vehicle_api import Severity

BUS_RATE_HZ = 10.0          # bus publications per swarm second (--bus-rate) ...
BUS_DELIVERIES_PER_S = 200.0  # ... default: at most n * rate = 200 states/s to decode ...
BUS_MIN_RATE_HZ = 2.0       # ... but at least 2 Hz
BUS_HANDOVERS_PER_S = 500.0   # with a finite neighbourhood: at most n * rate = 500 states/s handed over
BUS_MIN_WALL_PERIOD_S = 0.05  # ... but at most 20 per wall second
BUS_MAX_PERIOD_S = 0.5      # and at least 2 per swarm second (freshness is 2 swarm s)
LOSS_CHECK_WALL_S = 0.04    # wall seconds between liveliness checks within a bus period
RESELECT_S = 0.5            # swarm s between two choices of the watched neighbourhood


def default_bus_rate(n_vehicles: int, neighbourhood: bool = False) -> float:
    """10 Hz, or fewer so that one vehicle decodes at most ~200 states/s (~7 ms CPU). With
    a finite ``neighbourhood`` it decodes only its watched neighbours' states and the
    beacons, but still hands the autopilot every known vehicle's state each period (the
    planner's table, per swarm): 10 Hz, or fewer so that is at most ~500 states/s (5 Hz at
    100 vehicles: about the CPU of the complete graph's 2 Hz, benchmarks/bench_bus_cost.py)."""
    budget = BUS_HANDOVERS_PER_S if neighbourhood else BUS_DELIVERIES_PER_S
    return max(BUS_MIN_RATE_HZ, min(BUS_RATE_HZ, budget / max(n_vehicles, 1)))


def scenario_neighbourhood(scenario, lockstep: bool = False):
    """The scenario planner's finite neighbourhood (``bus.neighbourhood.Neighbourhood``),
    or None: the complete graph, no scenario, or lock-step (whose windows wait for every
    member's state, so it watches the whole swarm)."""
    from swarm_sitl.bus.neighbourhood import Neighbourhood
    return None if scenario is None or lockstep else Neighbourhood.of(scenario.planner)


async def bus_loop(bus, autopilot, clock: Clock, rate_hz: float = BUS_RATE_HZ,
                   control=None) -> None:
    """Publish our state and read the neighbours' (and publish our fault reports).
    ``control``: the vehicle's network ControlReceiver (its reports), or None."""
    period = min(max(1.0 / rate_hz, BUS_MIN_WALL_PERIOD_S * clock.speedup), BUS_MAX_PERIOD_S)
    next_report_t = clock.now()
    beacons = Beacons(bus, autopilot) if bus.has_beacon else None
    while True:
        bus.poll()                 # every ring, at the boundary (and at the hand-over below)
        state = publish_own(bus, autopilot)
        if beacons is not None:
            beacons.step(state, clock.now())
        boundary = aligned(clock.now(), period)       # the next multiple of the period
        await _sleep_watching_losses(bus, autopilot, clock, boundary - 0.5 * period)
        fresh = hand_over(bus, autopilot)
        now = clock.now()
        if control is not None and (control.changed or now >= next_report_t):
            if control.changed:
                margins_follow_the_network(autopilot, control.link)
            next_report_t = now + report_network(bus, autopilot, control, fresh, now)
        await _sleep_watching_losses(bus, autopilot, clock, boundary)


def aligned(t: float, period: float) -> float:
    """The first multiple of ``period`` after swarm time ``t`` (s): every vehicle of the
    swarm publishes on the same swarm-clock grid, so the router forwards the period's
    states to each vehicle in a few batched messages instead of one wake-up per state."""
    return (math.floor(t / period) + 1.0) * period


def publish_own(bus, autopilot):
    """Publish our state and pending fault reports (one out of the payload's bounds is
    counted as unsendable, not fatal); returns the state published (None: unsendable)."""
    from swarm_sitl.bus import FaultReport, NeighbourState, PayloadError
    state = None
    try:
        state = NeighbourState(**autopilot.neighbour_state_fields())
        bus.publish(state)
        for report in autopilot.drain_fault_reports():
            bus.publish_fault(FaultReport(**report))
        if bus.has_truth:        # the emulator's ground truth, for proximity sensors
            from swarm_sitl.bus.truth import truth_payload
            bus.publish_extra("truth", truth_payload(autopilot.sysid, autopilot.time_s,
                                                     autopilot.vehicle.state.position))
    except PayloadError as exc:
        bus.stats["unsendable"] = bus.stats.get("unsendable", 0) + 1
        bus.stats["last_error"] = f"publish: {exc}"
    return state


class Beacons:
    """A finite neighbourhood's side of the bus loop: put our beacon in the first bus
    period after each multiple of ``BEACON_PERIOD_S`` of swarm time (the swarm's beacons
    come together, so Zenoh batches them) and at once when our K(t) fields change (active,
    faulty, armed, mode); every ``RESELECT_S`` swarm s, watch the neighbourhood of the
    planner's current l and lambda (``FORM_RANGE``, ``FORM_LAMBDA`` once the planner runs;
    l = inf and lambda = 0: the whole swarm) around our published position."""

    def __init__(self, bus, autopilot) -> None:
        self.bus, self.autopilot = bus, autopilot
        self.next_beacon_s = self.next_select_s = -math.inf
        self._said = None
        self._params, self._nbhd = None, None

    def step(self, state, now: float) -> None:
        """After publishing ``state`` (None: unsendable) at swarm time ``now``."""
        from swarm_sitl.bus.neighbourhood import BEACON_PERIOD_S, Neighbourhood
        if state is None:
            return
        said = (state.active, state.faulty, state.armed, state.mode)
        if now >= self.next_beacon_s or said != self._said:
            self.bus.publish_extra("beacon", state.encode())
            self._said = said
            self.next_beacon_s = (math.floor(now / BEACON_PERIOD_S) + 1.0) * BEACON_PERIOD_S
        if now < self.next_select_s:
            return
        self.next_select_s = now + RESELECT_S
        glue = self.autopilot.planning
        params = glue.base_planner if glue.planner is None else glue.planner.params
        if params is not self._params:
            self._params, self._nbhd = params, Neighbourhood.of(params)
        watched = watch_neighbourhood(self.bus, self._nbhd, state.position_m)
        self.autopilot.status["bus_watched"] = None if watched is None else len(watched)
        if watched is not None:           # for the exit line: the mean over the flight
            stats = self.bus.stats
            stats["watch_choices"] = stats.get("watch_choices", 0) + 1
            stats["watched_total"] = stats.get("watched_total", 0) + len(watched)


def watch_neighbourhood(bus, nbhd, own_position) -> frozenset | None:
    """``bus.watch`` the vehicles ``nbhd`` selects around ``own_position`` (ENU, m) from
    the live vehicles' latest states (``nbhd`` None: the whole swarm); the watched set."""
    if nbhd is None:
        bus.watch(None)
    else:
        lost = bus.lost()
        known = {s: (h.state.position_m[0], h.state.position_m[1], h.state.active)
                 for s, h in bus.heard().items() if s not in lost}
        bus.watch(nbhd.select(own_position, known, bus.watched or ()))
    return bus.watched


def hand_over(bus, autopilot) -> dict:
    """Give the autopilot the neighbours' latest states, the losses and fault reports, and
    note the oldest neighbour state's age (swarm s) in its status; returns the states.
    By sysid: the planner's neighbour table keeps the order it first hears them in, and
    its sums over neighbours must not depend on which state happened to arrive first."""
    fresh = dict(sorted(bus.neighbours().items()))
    autopilot.update_neighbours(fresh, sorted(bus.lost()))
    autopilot.receive_fault_reports(bus.faults())
    autopilot.status["bus_connected"] = bus.connected
    duplicates = bus.stats["dropped"].get("duplicate-sysid", 0)
    if duplicates and not autopilot.status.get("bus_duplicate_sysid"):
        autopilot.event(Severity.CRITICAL, f"bus: another process publishes as vehicle "
                                           f"{autopilot.sysid} (duplicate sysid)")
    if duplicates:
        autopilot.status["bus_duplicate_sysid"] = duplicates
    oldest = max((autopilot.time_s - s.time_s for s in fresh.values()), default=None)
    autopilot.status["neighbour_oldest_age_s"] = None if oldest is None else round(oldest, 3)
    return fresh


def margins_follow_the_network(autopilot, link) -> bool:
    """A live change (``swarm-gcs network set|partition``) that makes a perfect network
    imperfect turns on the planner's age and uncertainty margin (planning.margin): a swarm
    started on a thesis scenario plans as the thesis until then, and with old states after.
    Once on it stays on (healing does not make the states already heard fresh). Returns
    whether it was turned on now."""
    planning = autopilot.planning
    if planning.information_aware or link.model.perfect:
        return False
    planning.information_aware = True
    autopilot.event(Severity.NOTICE, "network no longer perfect: planning with the age margin")
    return True


def report_network(bus, autopilot, control, fresh: dict, now: float) -> float:
    """Publish what link model this vehicle applies (``swarm-gcs network show``); returns
    the swarm seconds until the next report."""
    from swarm_sitl.bus.network_control import REPORT_PERIOD_S, report_payload
    control.changed = False
    oldest = autopilot.status.get("neighbour_oldest_age_s")
    bus.publish_extra("network", report_payload(autopilot.sysid, now, control.link, len(fresh), oldest,
                                                watched=autopilot.status.get("bus_watched")))
    return REPORT_PERIOD_S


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
        bus.poll(members=False)  # the shared rings often: a flood on one key cannot outrun them
        now_lost = bus.lost()
        if now_lost != lost:
            lost = now_lost
            autopilot.update_neighbours(bus.neighbours(), now_lost)


def bus_stats(bus) -> dict:
    """The bus part of the stderr line at exit: what was received and dropped, by reason."""
    stats = bus.stats
    out = {"received": stats["received"], "malformed": stats["malformed"],
           "dropped": dict(stats["dropped"])}
    if bus.watched is not None:       # a finite neighbourhood: full-rate states watched
        out["watched"] = len(bus.watched)          # at exit (others stopping: fewer)
        choices = stats.get("watch_choices", 0)
        out["watched_mean"] = round(stats.get("watched_total", 0) / choices, 2) if choices else None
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
