"""A LiPo flight battery: state of charge, voltage under load, current drawn by the motors.

Pure and deterministic (no I/O). Units: SI except where a MAVLink/PX4 habit says otherwise
(capacity in mAh, as PX4's ``BAT1_CAPACITY``).

- The load is the electrical power of the rotors: the shaft power the physics already
  computes, the rotor drag torque ``kt w_i^2`` (eq. 2.6) times the speed ``w_i``, summed
  over the motors, divided by the motor+ESC efficiency, plus a constant avionics draw:
  ``P = sum(kt w_i^3) / eta + P_avionics`` (W).
- The pack is ``cells`` cells in series, each an open-circuit voltage ``OCV(soc)`` (a
  typical LiPo discharge curve, :data:`LIPO_OCV`, V) behind an internal resistance: the
  terminal voltage is ``V = cells OCV(soc) - I R`` (R = pack resistance, ohm), with the
  current ``I`` (A) the one that delivers ``P = V I``:
  ``I = (E - sqrt(E^2 - 4 R P)) / (2 R)``, ``E = cells OCV(soc)`` (beyond the pack's
  maximum power ``E^2 / 4R`` the current is capped at ``E / 2R``).
- The charge counts down by coulomb counting: ``soc -= I dt / (3.6 capacity_mAh)``.

With the default 6S 16 000 mAh pack and the F550-class airframe (hover shaft power
6 kt w^3 = 0.92 kW at w = 581 rad/s) hover draws about 50 A, so a pack lasts ~16 min of hover
to 15 % and the thesis's 300 s scenarios use about a quarter of it: the battery failsafe (15 % by
default) never triggers in them (docs/mavlink.md, "Battery").
"""
from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from typing import Sequence

#: (state of charge 0..1, open-circuit cell voltage V): a typical LiPo cell at 20 C.
LIPO_OCV: tuple[tuple[float, float], ...] = (
    (0.00, 3.27), (0.05, 3.61), (0.10, 3.69), (0.20, 3.73), (0.30, 3.77), (0.40, 3.79),
    (0.50, 3.82), (0.60, 3.87), (0.70, 3.93), (0.80, 4.00), (0.90, 4.08), (1.00, 4.20))
_SOC = [s for s, _ in LIPO_OCV]
_OCV = [v for _, v in LIPO_OCV]


def cell_ocv(soc: float) -> float:
    """Open-circuit cell voltage (V) at state of charge ``soc`` (0..1, clamped): linear
    between the points of :data:`LIPO_OCV`."""
    soc = min(1.0, max(0.0, float(soc)))
    i = min(max(bisect.bisect_right(_SOC, soc), 1), len(_SOC) - 1)
    s0, s1, v0, v1 = _SOC[i - 1], _SOC[i], _OCV[i - 1], _OCV[i]
    return v0 + (v1 - v0) * (soc - s0) / (s1 - s0)


def soc_from_cell_voltage(volts: float) -> float:
    """The inverse of :func:`cell_ocv`: state of charge (0..1) of an open-circuit cell
    voltage (V); clamped to the curve's ends."""
    volts = float(volts)
    if not math.isfinite(volts) or volts <= _OCV[0]:
        return 0.0
    if volts >= _OCV[-1]:
        return 1.0
    i = bisect.bisect_right(_OCV, volts)
    v0, v1, s0, s1 = _OCV[i - 1], _OCV[i], _SOC[i - 1], _SOC[i]
    return s0 + (s1 - s0) * (volts - v0) / (v1 - v0)


@dataclass(frozen=True)
class BatterySpec:
    """The pack: ``cells`` in series, ``capacity_mah`` (mAh), pack internal resistance
    ``resistance_ohm`` (ohm), motor+ESC efficiency ``efficiency`` (0..1] and the avionics
    draw ``avionics_w`` (W)."""

    cells: int = 6
    capacity_mah: float = 16000.0
    resistance_ohm: float = 0.015
    efficiency: float = 0.8
    avionics_w: float = 5.0

    def __post_init__(self) -> None:
        if isinstance(self.cells, bool) or not isinstance(self.cells, int) or not 1 <= self.cells <= 14:
            raise ValueError(f"BatterySpec.cells: must be an integer 1..14, got {self.cells!r}")
        for name, lo in (("capacity_mah", 0.0), ("resistance_ohm", 0.0), ("efficiency", 0.0)):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > lo):
                raise ValueError(f"BatterySpec.{name}: must be a finite number > {lo:g}, got {value!r}")
        if self.efficiency > 1.0:
            raise ValueError(f"BatterySpec.efficiency: must be <= 1, got {self.efficiency!r}")
        if not (math.isfinite(self.avionics_w) and self.avionics_w >= 0.0):
            raise ValueError(f"BatterySpec.avionics_w: must be a finite number >= 0, got {self.avionics_w!r}")


def rotor_power_w(kt: float, speeds_radps: Sequence[float]) -> float:
    """Shaft power of the rotors (W): drag torque ``kt w^2`` (N m) times ``w`` (rad/s), summed."""
    return float(sum(kt * abs(w) ** 3 for w in speeds_radps))


class Battery:
    """One pack's state: ``soc`` (0..1), and after each :meth:`step` the terminal
    ``voltage_v`` (V) and ``current_a`` (A) of that step, and ``consumed_mah``."""

    def __init__(self, spec: BatterySpec = BatterySpec(), soc: float = 1.0) -> None:
        if not (math.isfinite(soc) and 0.0 <= soc <= 1.0):
            raise ValueError(f"soc: must be in [0, 1], got {soc!r}")
        self.spec = spec
        self.soc = float(soc)
        self.current_a = 0.0
        self.consumed_mah = 0.0
        self.voltage_v = self.open_circuit_v

    @property
    def open_circuit_v(self) -> float:
        """Pack open-circuit voltage now (V)."""
        return self.spec.cells * cell_ocv(self.soc)

    def current_for(self, power_w: float) -> float:
        """The current (A) that delivers ``power_w`` (W) at the terminals now."""
        e, r = self.open_circuit_v, self.spec.resistance_ohm
        power_w = max(0.0, float(power_w))
        disc = e * e - 4.0 * r * power_w
        return e / (2.0 * r) if disc <= 0.0 else (e - math.sqrt(disc)) / (2.0 * r)

    def step(self, shaft_power_w: float, dt: float) -> None:
        """Draw the electrical power of ``shaft_power_w`` (W of rotor shaft power) for
        ``dt`` seconds."""
        if not (math.isfinite(dt) and dt >= 0.0):
            raise ValueError(f"dt: must be finite and >= 0, got {dt!r}")
        spec = self.spec
        power = max(0.0, float(shaft_power_w)) / spec.efficiency + spec.avionics_w
        current = self.current_for(power)
        self.current_a = current
        self.voltage_v = self.open_circuit_v - current * spec.resistance_ohm
        used_mah = current * dt / 3.6
        self.consumed_mah += used_mah
        self.soc = max(0.0, self.soc - used_mah / spec.capacity_mah)

    def remaining_from_voltage(self, measured_v: float, current_a: float) -> float:
        """What an autopilot estimates from a voltage reading (V) and the current (A): the
        load-compensated cell voltage ``(V + I R) / cells`` through the OCV curve (0..1)."""
        spec = self.spec
        return soc_from_cell_voltage((measured_v + current_a * spec.resistance_ohm) / spec.cells)
