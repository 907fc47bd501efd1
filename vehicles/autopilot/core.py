"""The orchestrator :class:`Autopilot`: the mode state machine, the tick, and the parts it
delegates to (package docstring: ``vehicles.autopilot``)."""
from __future__ import annotations

import functools
import math
from collections import deque
from typing import Any, Callable

import numpy as np

from swarm_sitl.common.vehicle_api import Event, FlightMode, LandedState, Severity, VehicleSnapshot
from swarm_sitl.fcs.control import Reference
from swarm_sitl.fcs.hexarotor import SimulatedHexarotor
from swarm_sitl.fcs.vehicle_io import VehicleIO
from swarm_sitl.planning.config import PlannerParams
from vehicles import parameters as vp
from vehicles.autopilot.commands import CommandHandler
from vehicles.autopilot.failsafes import Failsafes
from vehicles.autopilot.nav_modes import NavCommands
from vehicles.autopilot.faults import MOTORS, FaultManager
from vehicles.autopilot.guidance import Guidance
from vehicles.autopilot.modes import Modes
from vehicles.autopilot.navigation import EstimatedVehicle
from vehicles.autopilot.planner import PlannerGlue
from vehicles.autopilot.plans import PlanStore
from vehicles.autopilot.safety import Safety


def _part(part: str, name: str) -> property:
    """A read-only attribute that is ``self.<part>.<name>``."""
    return property(lambda self: getattr(getattr(self, part), name),
                    doc=f"``{part}.{name}`` (read-only).")


def _delegate(part: str, method: Callable) -> Callable:
    """A method of the autopilot that is ``self.<part>.<method>`` (same signature and doc)."""
    @functools.wraps(method)
    def forward(self, *args, **kwargs):
        return method(getattr(self, part), *args, **kwargs)
    return forward


class Autopilot:
    """A vehicle's flight modes, safety checks, fault handling and onboard planner.

    ``tick(t, dt)`` advances the vehicle from swarm time ``t`` by ``dt`` seconds (control,
    allocation, faults and physics in one step of the vehicle). With a scenario and not
    ``manual`` the vehicle arms, takes off to the formation altitude and flies FORMATION
    on its first tick, and scheduled faults apply at their time; otherwise it waits
    disarmed on the ground at its start (``start``, else the scenario's, else the origin)
    for commands. ``speedup`` (swarm s per wall s) scales the timeouts of what a client
    sends on wall time (the offboard setpoint stream).

    The vehicle is seen through ``vehicle`` (a :class:`~swarm_sitl.fcs.vehicle_io.VehicleIO`;
    by default a ``SimulatedHexarotor`` at the start built from ``airframe``, ``gains`` and
    ``physics_dt``). The parts: ``modes`` (one object per flight mode), ``commands`` (the
    VehicleControl commands), ``safety`` (arming, geofence), ``faults`` (injection, FDI,
    termination) and ``planning`` (formation target, onboard planner, neighbour table).
    """

    def __init__(self, sysid: int, airframe, scenario=None, clock=None, *,
                 params=None, manual: bool = False, start: tuple[float, float] | None = None,
                 seed: int = 0, gains=None, physics_dt: float | None = None,
                 speedup: float = 1.0, vehicle: VehicleIO | None = None) -> None:
        if scenario is not None and not 1 <= sysid <= scenario.n:
            raise ValueError(f"sysid {sysid}: scenario {scenario.name!r} has vehicles 1..{scenario.n}")
        self.sysid = sysid
        self.airframe = airframe
        self.scenario = scenario
        self.clock = clock
        self.manual = manual
        if not speedup > 0:
            raise ValueError(f"speedup must be > 0, got {speedup!r}")
        self.speedup = float(speedup)     # swarm seconds per wall second (link timeouts)
        if start is None:
            start = scenario.vehicles[sysid - 1].start if scenario is not None else (0.0, 0.0)
        self.home = np.array([float(start[0]), float(start[1]), 0.0])
        if vehicle is None:
            sim_kwargs: dict[str, Any] = {"position": tuple(self.home), "yaw": 0.0}
            if gains is not None:
                sim_kwargs["gains"] = gains
            if physics_dt is not None:
                sim_kwargs["physics_dt"] = physics_dt
            vehicle = SimulatedHexarotor(airframe, **sim_kwargs)
        #: The GNSS + IMU estimate the vehicle flies on ([sensors] location errors), or None
        #: (exact position: the thesis's, and every default scenario's).
        self.navigation: EstimatedVehicle | None = None
        if scenario is not None and not scenario.sensors.exact_position:
            vehicle = self.navigation = EstimatedVehicle(vehicle, scenario.sensors, seed=seed, sysid=sysid)
        self.vehicle: VehicleIO = vehicle
        self.faults = FaultManager(self, vehicle, seed=seed, scheduled=(
            f for f in (scenario.faults if scenario is not None else ()) if f.sysid == sysid))
        if self.navigation is not None:
            self.navigation.attach_imu(self.faults.fdi)
        self._base_gains = vehicle.gains
        base_planner = scenario.planner if scenario is not None else PlannerParams()
        if params is None:
            params = vp.vehicle_parameters(
                sysid, planner=base_planner, gains=self._base_gains,
                takeoff_altitude_m=scenario.formation.altitude if scenario is not None else None,
                motor_lag_s=airframe.motor_time_constant_s, control_dt_s=vehicle.physics_dt)
        self.params = params
        params.subscribe(self._on_param)

        self.mode = FlightMode.HOLD
        self.armed = False
        self.active = True            # k_i of eq. 5.1 for this vehicle
        #: A "process-kill" fault fell due: the process layer SIGKILLs itself (vehicles.process);
        #: the autopilot itself flies on, as an in-process vehicle would if nobody acts on it.
        self.kill_requested = False
        self._t = 0.0
        self.guidance = Guidance(position=self.home.copy())
        self._reference_key: tuple | None = None
        self._reference_cache: Reference | None = None
        self._events: deque[Event] = deque(maxlen=256)
        self._event_listeners: list[Callable[[Event], None]] = []
        self._auto_pending = scenario is not None and not manual
        #: Process-level figures shown in ``snapshot().extra`` (real-time factor, bus link).
        self.status: dict[str, Any] = {}
        self.planning = PlannerGlue(self, scenario, base_planner,
                                    np.random.default_rng([int(seed), int(sysid)]), seed=seed)
        self.neighbours = self.planning.neighbours
        self.plans = PlanStore(self)
        self.modes = Modes(self)
        self.safety = Safety(self)
        self.failsafes = Failsafes(self, seed)
        if self.navigation is not None:      # an injected GPS failure reaches the estimator
            self.navigation.gnss_fault = self.failsafes.faults.gnss
        self.commands = CommandHandler(self)
        self.nav = NavCommands(self)

    # ----------------------------------------------------------------- the commands
    arm = _delegate("commands", CommandHandler.arm)
    disarm = _delegate("commands", CommandHandler.disarm)
    takeoff = _delegate("commands", CommandHandler.takeoff)
    land = _delegate("commands", CommandHandler.land)
    rtl = _delegate("commands", CommandHandler.rtl)
    set_mode = _delegate("commands", CommandHandler.set_mode)
    goto = _delegate("commands", CommandHandler.goto)
    set_position_target = _delegate("commands", CommandHandler.set_position_target)
    start_formation = _delegate("commands", CommandHandler.start_formation)
    stop_formation = _delegate("commands", CommandHandler.stop_formation)
    orbit = _delegate("nav", NavCommands.orbit)
    manual_control = _delegate("nav", NavCommands.manual_control)
    inject_motor_failure = _delegate("commands", CommandHandler.inject_motor_failure)
    clear_motor_failure = _delegate("commands", CommandHandler.clear_motor_failure)
    # plans (swarm_sitl.common.mission.PlanControl)
    plan = _delegate("commands", CommandHandler.plan)
    set_plan = _delegate("commands", CommandHandler.set_plan)
    set_mission_current = _delegate("commands", CommandHandler.set_mission_current)
    pause_mission = _delegate("commands", CommandHandler.pause_mission)
    mission_status = _delegate("commands", CommandHandler.mission_status)
    # the bus: neighbours heard, FaultReports sent and received
    update_neighbours = _delegate("planning", PlannerGlue.update_neighbours)
    drain_fault_reports = _delegate("faults", FaultManager.drain_reports)
    # sensor, battery and link failures (vehicles.autopilot.failsafes)
    inject_failure = _delegate("failsafes", Failsafes.inject)
    gcs_heard = _delegate("failsafes", Failsafes.gcs_heard)
    rc_signal_failed = _part("failsafes", "rc_signal_failed")
    mavlink_signal_failed = _part("failsafes", "mavlink_signal_failed")
    receive_fault_reports = _delegate("faults", FaultManager.receive_reports)

    # ----------------------------------------------------------------- state queries
    fdi = _part("faults", "fdi")
    terminated = _part("faults", "terminated")
    descending_on_failure = _part("faults", "descending_on_failure")
    lost = _part("faults", "lost")
    faulty = _part("faults", "faulty")
    probes = _part("faults", "probes")
    reconfigured_at_s = _part("planning", "reconfigured_at_s")
    #: The vehicle as a simulation: in-process tests and benchmarks read its truth
    #: (``sim.state``); the autopilot itself uses ``vehicle`` through ``VehicleIO`` only.
    sim = property(lambda self: self.vehicle if self.navigation is None else self.navigation.inner,
                   doc="The simulated vehicle (its ``state`` is the truth, whatever the autopilot believes).")
    _g = property(lambda self: self.guidance)                         # benchmarks/bench_faults.py
    _latencies = _part("faults", "latencies")                         # benchmarks/bench_faults.py

    @property
    def time_s(self) -> float:
        return self._t

    @property
    def in_formation(self) -> bool:
        """k_i as this vehicle publishes it (eq. 5.1): healthy (``active``) and flying the
        formation (or climbing to it, or about to): a vehicle in any other mode (a mission,
        offboard, hold, ...) leaves the formation through K(t) and rejoins when set back."""
        if not self.active:
            return False
        mode = self.mode
        return (mode is FlightMode.FORMATION or self._auto_pending
                or (mode is FlightMode.TAKEOFF and self.modes.takeoff.then is FlightMode.FORMATION))

    @property
    def position(self) -> np.ndarray:
        """Estimated position, ENU m (``VehicleIO.estimate``: the truth unless ``navigation``)."""
        return np.asarray(self.vehicle.estimate().position, dtype=float)

    @property
    def in_air(self) -> bool:
        return not self.vehicle.estimate().on_ground

    @property
    def thrust_factors(self) -> tuple[float, ...]:
        """The injected thrust factors (SITL telemetry, ``motor_thrust_factor``)."""
        return tuple(float(f) for f in self.vehicle.motor_thrust_factors)

    @property
    def isolated_motors(self) -> tuple[int, ...]:
        """Motors the FDI declared, in order of detection (1-based)."""
        return self.faults.fdi.failed_motors

    @property
    def motor_failed(self) -> tuple[bool, ...]:
        """Per motor: the onboard FDI has declared it failed (and dropped it from W)."""
        failed = self.faults.fdi.failed_motors
        return tuple(m in failed for m in range(1, MOTORS + 1))

    @property
    def resting(self) -> bool:
        """Disarmed, on the ground, body still and rotors stopped (below 1e-3 rad/s, where the
        motor lag's exponential decay has nothing left to show): a physics step changes nothing
        (a property of the simulation, so judged on the truth, not on a noisy estimate)."""
        st = self.vehicle.estimate() if self.navigation is None else self.navigation.inner.state
        return (not self.armed and st.on_ground and max(st.motor_speeds) < 1e-3
                and not any(st.velocity) and not any(st.body_rates))

    def landed_state(self) -> LandedState:
        if not self.armed:                 # disarmed in the air (forced): falling
            return LandedState.IN_AIR if self.in_air else LandedState.ON_GROUND
        if self.mode is FlightMode.TAKEOFF:
            return LandedState.TAKING_OFF
        if self.modes.landing:
            return LandedState.LANDING
        return LandedState.IN_AIR if self.in_air else LandedState.ON_GROUND

    def snapshot(self) -> VehicleSnapshot:
        """The vehicle's state for streams, the flight log and tests (built in one pass:
        the MAVLink endpoint takes one per stream tick)."""
        s, v = self.vehicle.estimate(), self.vehicle
        p = self.planning.planner
        faults = self.faults
        fdi = faults.fdi
        isolated = fdi.failed_motors
        latencies = faults.latencies
        reported = self.failsafes.snapshot_extra()
        heading = reported["heading_rad"]
        remaining = reported["battery"]["remaining"] if reported["battery"] else math.nan
        euler = s.euler
        return VehicleSnapshot(
            sysid=self.sysid, time_s=self._t, mode=self.mode, armed=self.armed,
            landed=self.landed_state(),
            position_m=tuple(map(float, s.position)),
            velocity_mps=tuple(map(float, s.velocity)),
            attitude_rad=(float(euler[0]), float(euler[1]),
                          float(euler[2]) if heading is None else float(heading)),
            body_rates_radps=self.failsafes.reported_rates(s.body_rates),
            position_target_m=tuple(map(float, self.guidance.position)) if self.armed else None,
            motor_outputs=tuple(map(float, v.motor_outputs)),
            motor_speeds_radps=tuple(map(float, s.motor_speeds)),
            motor_failed=tuple(m in isolated for m in range(1, MOTORS + 1)),
            motor_thrust_factor=tuple(map(float, v.motor_thrust_factors)),
            yaw_controllable=bool(v.yaw_controllable),
            neighbours=len(self.neighbours),
            home_m=tuple(map(float, self.home)),
            mission=self.modes.mission.status(), battery_remaining=remaining,
            extra={"active": self.active, "in_formation": self.in_formation, "faulty": faults.faulty,
                   "isolated_motors": isolated,
                   "detection_latency_s": tuple(latencies.get(m) for m in isolated),
                   "fdi_cpu_s": round(fdi.cpu_s, 4), "terminated": faults.terminated,
                   "imu": fdi.last_sample,
                   "descending_on_failure": faults.descending_on_failure,
                   "formation_cost": None if p is None else p.last_cost,
                   "planner_steps": 0 if p is None else p.steps, **reported, **self._truth_extra(), **self.status},
        )

    def _truth_extra(self) -> dict[str, Any]:
        """With an estimate: the true position (flight log, judging) and the 1-sigma, m."""
        nav = self.navigation
        if nav is None:
            return {}
        return {"true_position_m": tuple(float(x) for x in nav.inner.state.position),
                "position_sigma_m": round(nav.sigma_m, 4)}

    def neighbour_state_fields(self) -> dict[str, Any]:
        """The fields of the ``bus.NeighbourState`` this vehicle publishes."""
        s = self.vehicle.estimate()
        return {"sysid": self.sysid, "time_s": self._t,
                "position_m": tuple(float(v) for v in s.position),
                "velocity_mps": tuple(float(v) for v in s.velocity),
                "mode": self.mode.value, "armed": self.armed, "active": self.in_formation,
                "faulty": self.faulty, "motor_failed": self.motor_failed,
                "position_sigma_m": self.reported_sigma()}

    def reported_sigma(self) -> float | None:
        """The published ``position_sigma_m``: the navigation filter's 1-sigma per axis,
        m, capped at the payload's bound (a filter that lost GNSS for ~15 min or more, or
        a non-finite one: "anywhere within 1 km"); None with exact sensors."""
        if self.navigation is None:
            return None
        from swarm_sitl.bus.payload import SIGMA_LIMIT_M
        sigma = float(self.navigation.sigma_m)
        return sigma if sigma <= SIGMA_LIMIT_M else SIGMA_LIMIT_M     # NaN: the limit too

    # ----------------------------------------------------------------- events
    def event(self, severity: Severity, text: str) -> None:
        """Say something (STATUSTEXT, flight log): queued for :meth:`drain_events`."""
        event = Event(severity, text)
        self._events.append(event)
        for listener in self._event_listeners:
            listener(event)

    def drain_events(self) -> list[Event]:
        out = list(self._events)
        self._events.clear()
        return out

    def add_event_listener(self, listener: Callable[[Event], None]) -> None:
        """Also hand every event to ``listener`` as it happens (e.g. a flight log)."""
        self._event_listeners.append(listener)

    # ----------------------------------------------------------------- the step
    def run_for(self, seconds: float, dt: float = 0.01, until=None, each=None) -> bool:
        """In-process use (tests, benchmarks): tick ``seconds`` of simulated time from
        ``time_s``, calling ``each(self)`` after every tick; stop early once ``until(self)``
        holds. Returns True if it did (or, without ``until``, always)."""
        for _ in range(int(round(seconds / dt))):
            self.tick(self.time_s, dt)
            if each is not None:
                each(self)
            if until is not None and until(self):
                return True
        return until is None

    def tick(self, t: float, dt: float) -> None:
        """Advance from swarm time ``t`` by ``dt`` seconds."""
        if not dt > 0:
            raise ValueError(f"dt must be > 0, got {dt!r}")
        self._t = t
        self.faults.apply_scheduled(t)
        if self._auto_pending:
            self._auto_pending = False
            self._start_mission()
        if self.armed:
            self.modes.run(dt)
            self.safety.check_geofence()
        else:
            self.guidance.position = self.position.copy()
            self.guidance.velocity = np.zeros(3)
        if not self.resting:
            self.faults.step(t, dt)
        self.failsafes.step(dt)
        if self.navigation is not None:
            self.navigation.update(t + dt)
        if self.armed:
            self.modes.detect_touchdown(t + dt)
        self._t = t + dt

    def reference(self) -> Reference:
        """The controller's reference; rebuilt only when the guidance changed (hot path)."""
        g = self.guidance
        key = (*g.position.tolist(), *g.velocity.tolist(), g.yaw, bool(self.vehicle.yaw_controllable),
               *g.acceleration)
        if key != self._reference_key:
            self._reference_key = key
            self._reference_cache = Reference(position=key[0:3], velocity=key[3:6],
                                              yaw=key[6], yaw_enabled=key[7], acceleration=key[8:11])
        return self._reference_cache

    def _start_mission(self) -> None:
        outcome = self.arm()
        if not outcome.ok:
            self.event(Severity.WARNING, f"mission not started: {outcome.reason}")
            return
        self.modes.takeoff.enter(self.planning.target.altitude, then=FlightMode.FORMATION)

    def _on_param(self, name: str, value: float) -> None:
        if name in vp.PLANNER_PARAMS and self.planning.planner is not None:
            self.planning.on_param(name)
        elif name.startswith(vp.CTL_PREFIX) and self._base_gains is not None:
            try:
                self._base_gains = vp.gains_from_table(self.params, self._base_gains)
            except ValueError as exc:       # a value the controller refuses
                self.event(Severity.ERROR, f"{name}: {exc}")
                return
            self.vehicle.set_gains(self._base_gains)
