"""The scenario as data: frozen dataclasses and the constants of the format.

What the keys mean, their units and ranges: :mod:`swarm_sitl.scenario.loader` and
``docs/scenarios.md``. Frames: swarm ENU, metres (x east, y north, origin the
scenario's (0, 0) on the ground).
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from swarm_sitl.planning.config import PlannerParams
from swarm_sitl.sim.radio import LINK_KINDS, PERFECT, LinkModel, LinkParams, NetworkFault

DEFAULT_DURATION_S = 300.0
DEFAULT_ALTITUDE_M = 5.0
SHAPES = ("circle", "distances")
ASSIGNMENTS = ("fixed", "anonymous")
VEHICLE_FAULT_KINDS = ("motor", "agent-loss", "process-kill")
#: Every ``[[faults]]`` kind: the vehicle faults, then the network faults (sim.radio).
FAULT_KINDS = VEHICLE_FAULT_KINDS + LINK_KINDS
#: Kinds after which K(t) (eq. 5.1) drops the vehicle for good.
LOSS_KINDS = ("agent-loss", "process-kill")
MOTOR_COUNT = 6
#: ``[network] lease_s``: default (the bus's freshness, swarm s) and range.
LEASE_S = 2.0
LEASE_RANGE_S = (0.1, 60.0)


class ScenarioError(ValueError):
    """A scenario that cannot be flown; ``problems`` lists each ``key: reason``."""

    def __init__(self, source: str, problems: list[str]):
        self.source = source
        self.problems = list(problems)
        super().__init__(f"{source}: " + "; ".join(self.problems))


@dataclass(frozen=True)
class FormationSpec:
    """The desired formation: Pd, the shape (circle radius or Ad), altitude, assignment."""
    rendezvous: tuple[float, float]
    shape: str = "circle"
    radius: float | None = None
    distances: tuple[tuple[float, ...], ...] | None = None
    altitude: float = DEFAULT_ALTITUDE_M
    assignment: str = "fixed"


@dataclass(frozen=True)
class VehicleSpec:
    sysid: int
    start: tuple[float, float]


@dataclass(frozen=True)
class FaultSpec:
    """A scheduled fault. ``motor``/``thrust`` are None unless ``kind`` is "motor"."""
    at_s: float
    sysid: int
    kind: str
    motor: int | None = None
    thrust: float | None = None


@dataclass(frozen=True)
class NetworkSpec:
    """``[network]`` and the network ``[[faults]]``: the radio (:mod:`swarm_sitl.sim.radio`).

    Absent, the links are perfect and instant, as the thesis assumes.
    """
    link: LinkParams = PERFECT
    faults: tuple[NetworkFault, ...] = ()
    lease_s: float = LEASE_S       # swarm s unheard through the model before K(t) drops one

    @property
    def perfect(self) -> bool:
        return self.link.perfect and not self.faults

    def model(self, seed: int) -> LinkModel:
        """A fresh link model for one run seeded ``seed``."""
        return LinkModel(base=self.link, seed=seed, faults=self.faults)


@dataclass(frozen=True)
class SensorsSpec:
    """``[sensors]``: how a vehicle knows where it is and what is near (docs/scenarios.md).

    GNSS: white noise ``gnss_noise_m`` (1 sigma per horizontal axis, m), a bias drifting as
    a first-order Gauss-Markov process of 1-sigma ``gnss_bias_m`` and time constant
    ``gnss_bias_tau_s``, fixes at ``gnss_rate_hz``, each fix missing with probability
    ``gnss_dropout``. Proximity: vehicles within ``proximity_range_m`` (0 = no sensor) are
    seen directly, without the radio, with 1-sigma noise ``proximity_noise_m``.
    Absent, every vehicle knows its true position (the thesis).
    """
    gnss_noise_m: float = 0.0
    gnss_bias_m: float = 0.0
    gnss_bias_tau_s: float = 60.0
    gnss_rate_hz: float = 10.0
    gnss_dropout: float = 0.0
    proximity_range_m: float = 0.0
    proximity_noise_m: float = 0.0

    @property
    def exact_position(self) -> bool:
        """True when the GNSS model adds nothing (the vehicle flies on its true position)."""
        return self.gnss_noise_m == 0.0 and self.gnss_bias_m == 0.0 and self.gnss_dropout == 0.0


@dataclass(frozen=True)
class Scenario:
    name: str
    formation: FormationSpec
    planner: PlannerParams
    vehicles: tuple[VehicleSpec, ...]
    obstacles: tuple[tuple[float, float], ...] = ()
    faults: tuple[FaultSpec, ...] = ()
    network: NetworkSpec = NetworkSpec()
    sensors: SensorsSpec = SensorsSpec()
    duration_s: float = DEFAULT_DURATION_S
    description: str = ""
    source: str = ""

    @property
    def n(self) -> int:
        return len(self.vehicles)

    @property
    def starts(self) -> np.ndarray:
        """(n, 2) start positions, metres, swarm ENU."""
        return np.array([v.start for v in self.vehicles], dtype=float).reshape(-1, 2)

    @property
    def obstacle_positions(self) -> np.ndarray:
        """(m, 2) obstacle positions, metres, swarm ENU (m may be 0)."""
        return np.array(self.obstacles, dtype=float).reshape(-1, 2)

    def with_planner(self, **changes) -> "Scenario":
        """A copy with some planner parameters changed (validated by PlannerParams)."""
        return replace(self, planner=self.planner.with_(**changes))
