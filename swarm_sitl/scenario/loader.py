"""Scenario files: what a swarm flies (the contract: docs/scenarios.md).

A scenario is a TOML file (read with the standard library's ``tomllib``). Frames: swarm ENU,
metres, x east, y north, origin the scenario's (0, 0) on the ground. Every key:

Top level (all optional)
    ``name``         str; default the file's stem. Shown in reports.
    ``description``  str; free text.
    ``duration_s``   number > 0 and <= 3600, simulated seconds a run lasts; default 300.

``[formation]`` (required)
    ``rendezvous``   [x, y] numbers: Pd, the rendezvous point (Ch. 4). Every coordinate
                     of the file (Pd, starts, obstacles) is within +-10000 m.
    ``shape``        "circle" (regular polygon on a circle of ``radius`` around Pd, the Ad
                     matrix of Sec. 4.2.1) | "distances" (explicit desired matrix Ad);
                     default "circle", or "distances" when only ``distances`` is given.
    ``radius``       number 0..1000, metres: ddip, desired distance of every vehicle to Pd.
                     Required for "circle"; optional for "distances" (then the rendezvous
                     term uses it; without it the distances-to-Pd default to 0).
    ``distances``    n x n array of numbers 0..2000, symmetric, zero diagonal (Ad, metres);
                     only with shape "distances"; n = number of vehicles.
    ``altitude``     number 0.5..500, metres above ground the formation flies at; default 5.
    ``assignment``   "fixed" (vehicle i takes polygon vertex i, the thesis's Ad) |
                     "anonymous" (vehicles take whichever vertices they reach; our
                     compatible extension); default "fixed".

``[planner]`` (optional; every key optional, defaults are the thesis's Tables 4.1, 4.2, 4.4)
    Exactly the fields of :class:`swarm_sitl.planning.config.PlannerParams` (``algorithm``,
    ``period_s``, ``step_bound``, ``population``, ``limit``, ``max_iterations``,
    ``tolerance``, ``rho``, ``sigma``, ``safety_distance``, ``neighbourhood_range``,
    ``lambda_nearest``, ``gbest_c``, ``pso_inertia``, ``pso_cognitive``, ``pso_social``
    (pairs ``[a, b]``), ``error_norm``, ``hard_safety``, ``stop``, ``stall_iterations``,
    ``stall_tolerance``), validated (with their ranges, ``config.RANGES``) by that class.

``[[vehicles]]`` (1..255) — one table per vehicle; sysid = 1, 2, ... in file order.
    ``start``        [x, y] numbers, metres: where the vehicle stands on the ground at t=0.
    Starts must be at least ``planner.safety_distance`` apart and that far from every
    obstacle (else the hard safety constraint has no feasible first step).

``[[obstacles]]`` (optional, at most 1000) — one table per known, point-like obstacle.
    ``position``     [x, y] numbers, metres.

``[[faults]]`` (optional, at most 1000) — scheduled faults, applied in simulated time.
    ``at_s``         number >= 0 and <= duration_s: when (0 = before take-off).
    ``sysid``        integer 1..n: which vehicle.
    ``kind``         "motor" (actuator failure, Sec. 5.3) | "agent-loss" (the vehicle is
                     lost and stays where it is; K(t) of eq. 5.1 drops it, Sec. 5.2) |
                     "process-kill" (our addition to the contract: the vehicle's process
                     is killed with SIGKILL at ``at_s``. It says no goodbye; the others find
                     out when its Zenoh liveliness token vanishes, Sec. 5.2. In-process runs
                     stop its motors and drop it from K(t) at ``at_s``).
    ``motor``        integer 1..6; required for "motor", not allowed otherwise.
    ``thrust``       number 0.0..1.0, remaining thrust factor of that motor; default 0.0;
                     only for "motor".
    Faults are kept sorted by ``at_s`` (stable for equal times).
    Network faults (kinds "partition", "link", "radio-off") and the ``[network]`` and
    ``[sensors]`` tables: :mod:`.network_keys`; they land in ``Scenario.network`` and
    ``Scenario.sensors``, the vehicle faults above in ``Scenario.faults``.

Sizes, and the memory bound on population x vehicles x obstacles: :mod:`.bounds`.

Errors: unknown keys and bad values raise :class:`ScenarioError` naming the file, the key
(``planner.population``, ``vehicles[2].start``; array indices are 1-based, so
``vehicles[i]`` is sysid i) and the reason; every problem found is reported at once.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import fields
from importlib import resources
from pathlib import Path

import numpy as np

from swarm_sitl.planning.config import PlannerParams, field_names as planner_field_names
from swarm_sitl.scenario import bounds as B
from swarm_sitl.scenario import network_keys
from swarm_sitl.scenario.bounds import (is_number as _is_number, matrix as _matrix, number as _number,
                                        point as _point, table_of as _table, unknown_keys as _unknown_keys)
from swarm_sitl.scenario.model import (
    ASSIGNMENTS, DEFAULT_ALTITUDE_M, DEFAULT_DURATION_S, FAULT_KINDS, MOTOR_COUNT, SHAPES,
    FaultSpec, FormationSpec, Scenario, ScenarioError, VehicleSpec)
from swarm_sitl.sim.radio import LINK_KINDS, LinkParams

_TOP_KEYS = ("name", "description", "duration_s", "formation", "planner", "vehicles",
             "obstacles", "faults", "network", "sensors")
_FORMATION_KEYS = ("rendezvous", "shape", "radius", "distances", "altitude", "assignment")
_VEHICLE_KEYS = ("start",)
_OBSTACLE_KEYS = ("position",)
_FAULT_KEYS = ("at_s", "sysid", "kind", "motor", "thrust")


# ---------------------------------------------------------------- loading

def builtin_names() -> list[str]:
    """Names of the scenarios shipped in ``swarm_sitl/scenario/builtin/`` (sorted)."""
    folder = resources.files("swarm_sitl.scenario") / "builtin"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def builtin_path(name: str) -> Path:
    return Path(str(resources.files("swarm_sitl.scenario") / "builtin" / f"{name}.toml"))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load a built-in scenario by name, or any TOML file by path."""
    text_arg = str(name_or_path)
    path = Path(text_arg)
    if path.is_file():
        source = path.name
    elif text_arg in builtin_names():
        path = builtin_path(text_arg)
        source = path.name
    else:
        raise ScenarioError(
            text_arg, [f"no such file, and not a built-in scenario "
                       f"(built-ins: {', '.join(builtin_names())})"])
    try:
        with path.open("rb") as f:
            data = f.read(B.MAX_FILE_BYTES + 1)
        if len(data) > B.MAX_FILE_BYTES:
            raise ScenarioError(source, [f"file: larger than {B.MAX_FILE_BYTES} bytes"])
        text = data.decode("utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(source, [f"cannot read: {exc}"]) from None
    return loads_scenario(text, source=source, default_name=path.stem)


def loads_scenario(text: str, *, source: str = "<string>", default_name: str = "scenario") -> Scenario:
    """Parse scenario TOML text; ``source`` prefixes every error message."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(source, [f"not valid TOML: {exc}"]) from None
    except RecursionError:                    # arrays or tables nested thousands deep
        raise ScenarioError(source, ["not valid TOML: nested too deeply"]) from None
    return scenario_from_dict(data, source=source, default_name=default_name)


def scenario_from_dict(data: dict, *, source: str = "<dict>", default_name: str = "scenario") -> Scenario:
    """Validate a parsed scenario table; raise ScenarioError listing every problem."""
    errs: list[str] = []
    _unknown_keys(data, _TOP_KEYS, "", errs)

    name = data.get("name", default_name)
    if not isinstance(name, str) or not name.strip() or len(name) > B.MAX_NAME_CHARS:
        errs.append(f"name: expected a non-empty string of at most {B.MAX_NAME_CHARS} "
                    f"characters, got {B._short(name)}")
        name = default_name
    description = data.get("description", "")
    if not isinstance(description, str) or len(description) > B.MAX_DESCRIPTION_CHARS:
        errs.append(f"description: expected a string of at most {B.MAX_DESCRIPTION_CHARS} "
                    f"characters, got {B._short(description)}")
        description = ""
    duration_s = _number(data.get("duration_s", DEFAULT_DURATION_S), "duration_s", errs,
                         *B.DURATION_RANGE_S, strict_low=True, unit=" s")

    planner = _planner(_table(data, "planner", errs, required=False), errs)
    vehicles = _vehicles(data.get("vehicles"), errs)
    formation = _formation(_table(data, "formation", errs, required=True), len(vehicles), errs)
    obstacles = _obstacles(data.get("obstacles", []), errs)
    network_table = _table(data, "network", errs, required=False)
    link = network_keys.network(network_table, errs)
    lease_s = network_keys.lease(network_table, errs)
    sensors = network_keys.sensors(_table(data, "sensors", errs, required=False), errs)
    faults, link_faults = _faults(data.get("faults", []), len(vehicles), duration_s, link, errs)

    if not errs:
        B.check_planner_memory(planner, len(vehicles), len(obstacles), errs)
        _check_geometry(formation, planner, vehicles, obstacles, errs)
    if errs:
        raise ScenarioError(source, errs)
    return Scenario(name=name, formation=formation, planner=planner, vehicles=vehicles,
                    obstacles=obstacles, faults=faults, duration_s=float(duration_s),
                    network=network_keys.network_spec(link, link_faults, lease_s),
                    sensors=sensors,
                    description=description, source=source)


# ---------------------------------------------------------------- sections

def _formation(table: dict, n: int, errs: list[str]) -> FormationSpec:
    _unknown_keys(table, _FORMATION_KEYS, "formation.", errs)
    if "rendezvous" not in table:
        errs.append("formation.rendezvous: required ([x, y] numbers, metres)")
        rendezvous = (0.0, 0.0)
    else:
        rendezvous = _point(table["rendezvous"], "formation.rendezvous", errs)
    has_radius, has_distances = "radius" in table, "distances" in table
    shape = table.get("shape", "distances" if has_distances and not has_radius else "circle")
    if shape not in SHAPES:
        errs.append(f"formation.shape: must be one of {', '.join(map(repr, SHAPES))}, got {B._short(shape)}")
        shape = "circle"
    radius = None
    if has_radius:
        radius = _number(table["radius"], "formation.radius", errs, *B.RADIUS_RANGE_M, unit=" m")
    distances = None
    if shape == "circle":
        if not has_radius:
            errs.append("formation.radius: required for shape 'circle' (number >= 0, metres)")
        if has_distances:
            errs.append("formation.distances: only allowed with shape = \"distances\"")
    else:
        if not has_distances:
            errs.append("formation.distances: required for shape 'distances' (n x n matrix, metres)")
        else:
            distances = _matrix(table["distances"], n, "formation.distances", errs)
    altitude = _number(table.get("altitude", DEFAULT_ALTITUDE_M), "formation.altitude", errs,
                       *B.ALTITUDE_RANGE_M, unit=" m")
    assignment = table.get("assignment", "fixed")
    if assignment not in ASSIGNMENTS:
        errs.append(f"formation.assignment: must be one of "
                    f"{', '.join(map(repr, ASSIGNMENTS))}, got {B._short(assignment)}")
        assignment = "fixed"
    return FormationSpec(rendezvous=rendezvous, shape=shape,
                         radius=None if radius is None else float(radius),
                         distances=distances, altitude=float(altitude), assignment=assignment)


def _planner(table: dict, errs: list[str]) -> PlannerParams:
    known = planner_field_names()
    _unknown_keys(table, known, "planner.", errs)
    defaults = PlannerParams()
    kwargs = {}
    for f in fields(PlannerParams):
        if f.name not in table:
            continue
        value, default = table[f.name], getattr(defaults, f.name)
        key = f"planner.{f.name}"
        if isinstance(default, bool):
            if not isinstance(value, bool):
                errs.append(f"{key}: expected true or false, got {B._short(value)}")
                continue
        elif isinstance(default, tuple):
            if not (isinstance(value, list) and len(value) == len(default)
                    and all(_is_number(x) for x in value)):
                errs.append(f"{key}: expected [{', '.join('number' for _ in default)}], got {B._short(value)}")
                continue
            value = tuple(float(x) for x in value)
        elif isinstance(default, int):
            if not (isinstance(value, int) and not isinstance(value, bool)):
                errs.append(f"{key}: expected an integer, got {B._short(value)}")
                continue
        elif isinstance(default, float):
            if not (_is_number(value) or (isinstance(value, float) and f.name == "neighbourhood_range")):
                errs.append(f"{key}: expected a finite number, got {B._short(value)}")
                continue
            value = float(value)
        elif isinstance(default, str) and not isinstance(value, str):
            errs.append(f"{key}: expected a string, got {B._short(value)}")
            continue
        kwargs[f.name] = value
    try:
        return PlannerParams(**kwargs)
    except ValueError as exc:
        errs.extend(f"planner.{p}" for p in str(exc).split("; "))
        return defaults


def _vehicles(value, errs: list[str]) -> tuple[VehicleSpec, ...]:
    if value is None:
        errs.append("vehicles: required (at least one [[vehicles]] table with start = [x, y])")
        return ()
    if value == []:
        errs.append("vehicles: at least one vehicle is required")
    elif isinstance(value, list) and len(value) > B.MAX_VEHICLES:
        errs.append(f"vehicles: at most {B.MAX_VEHICLES} (MAVLink system ids 1..255), got {len(value)}")
        return ()
    points = _points_of_tables(value, "vehicles", "start", _VEHICLE_KEYS, errs)
    return tuple(VehicleSpec(sysid=i, start=p) for i, p in enumerate(points, start=1))


def _obstacles(value, errs: list[str]) -> tuple[tuple[float, float], ...]:
    if isinstance(value, list) and len(value) > B.MAX_OBSTACLES:
        errs.append(f"obstacles: at most {B.MAX_OBSTACLES}, got {len(value)}")
        return ()
    return tuple(_points_of_tables(value, "obstacles", "position", _OBSTACLE_KEYS, errs))


def _points_of_tables(value, section: str, point_key: str, known, errs: list[str]):
    """The ``point_key`` [x, y] of each [[section]] table ((0, 0) stands in for a bad one)."""
    if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
        errs.append(f"{section}: expected [[{section}]] tables")
        return []
    points = []
    for i, table in enumerate(value, start=1):
        key = f"{section}[{i}]"
        _unknown_keys(table, known, key + ".", errs)
        if point_key not in table:
            errs.append(f"{key}.{point_key}: required ([x, y] numbers, metres)")
            points.append((0.0, 0.0))
        else:
            points.append(_point(table[point_key], f"{key}.{point_key}", errs))
    return points


def _faults(value, n: int, duration_s: float, link: LinkParams, errs: list[str]):
    """(vehicle faults, network faults), each sorted by at_s."""
    if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
        errs.append("faults: expected [[faults]] tables")
        return (), ()
    if len(value) > B.MAX_FAULTS:
        errs.append(f"faults: at most {B.MAX_FAULTS}, got {len(value)}")
        return (), ()
    out, network_out = [], []
    for i, table in enumerate(value, start=1):
        key = f"faults[{i}]"
        before = len(errs)
        kind = table.get("kind", "motor")
        for required in ("at_s", "kind") + (() if kind in LINK_KINDS else ("sysid",)):
            if required not in table:
                errs.append(f"{key}.{required}: required")
        at_s = _number(table.get("at_s", 0.0), f"{key}.at_s", errs, *B.DURATION_RANGE_S, unit=" s")
        if _is_number(at_s) and _is_number(duration_s) and at_s > duration_s:
            errs.append(f"{key}.at_s: {at_s:g} s is after the end of the run (duration_s = {duration_s:g})")
        if kind in LINK_KINDS:
            fault = network_keys.network_fault(table, key, kind, at_s, n, duration_s, link, errs)
            if fault is not None and len(errs) == before:
                network_out.append(fault)
            continue
        _unknown_keys(table, _FAULT_KEYS, key + ".", errs)
        sysid = table.get("sysid", 1)
        if not (isinstance(sysid, int) and not isinstance(sysid, bool) and 1 <= sysid <= max(n, 1)):
            errs.append(f"{key}.sysid: expected an integer 1..{n} (a vehicle of this scenario), got {B._short(sysid)}")
        motor = thrust = None
        if kind not in FAULT_KINDS:
            errs.append(f"{key}.kind: must be one of {', '.join(map(repr, FAULT_KINDS))}, got {B._short(kind)}")
        elif kind == "motor":
            motor = table.get("motor")
            if motor is None:
                errs.append(f"{key}.motor: required for kind 'motor' (integer 1..{MOTOR_COUNT})")
            elif not (isinstance(motor, int) and not isinstance(motor, bool) and 1 <= motor <= MOTOR_COUNT):
                errs.append(f"{key}.motor: expected an integer 1..{MOTOR_COUNT}, got {B._short(motor)}")
            thrust = _number(table.get("thrust", 0.0), f"{key}.thrust", errs, *B.THRUST_RANGE)
        else:
            for extra in ("motor", "thrust"):
                if extra in table:
                    errs.append(f"{key}.{extra}: only allowed with kind 'motor'")
        if len(errs) == before:
            out.append(FaultSpec(at_s=float(at_s), sysid=sysid, kind=kind, motor=motor,
                                 thrust=None if thrust is None else float(thrust)))
    return tuple(sorted(out, key=lambda f: f.at_s)), tuple(network_out)


def _check_geometry(formation: FormationSpec, planner: PlannerParams,
                    vehicles: tuple[VehicleSpec, ...], obstacles, errs: list[str]) -> None:
    """Cross-checks that need every section valid: a feasible start and formation."""
    c = planner.safety_distance
    for a in range(len(vehicles)):
        for b in range(a + 1, len(vehicles)):
            d = math.dist(vehicles[a].start, vehicles[b].start)
            if d < c:
                errs.append(f"vehicles[{b + 1}].start: {d:.3g} m from vehicles[{a + 1}].start, "
                            f"closer than planner.safety_distance = {c:g}")
        for k, obstacle in enumerate(obstacles, start=1):
            d = math.dist(vehicles[a].start, obstacle)
            if d < c:
                errs.append(f"vehicles[{a + 1}].start: {d:.3g} m from obstacles[{k}], "
                            f"closer than planner.safety_distance = {c:g}")
    n = len(vehicles)
    if formation.shape == "circle" and n >= 2 and formation.radius is not None:
        side = 2.0 * formation.radius * math.sin(math.pi / n)
        if side < c:
            errs.append(f"formation.radius: a {n}-vehicle circle of radius {formation.radius:g} "
                        f"puts neighbours {side:.3g} m apart, closer than "
                        f"planner.safety_distance = {c:g}")
    if formation.shape == "distances" and formation.distances is not None:
        m = np.array(formation.distances)
        off = m[~np.eye(n, dtype=bool)]
        if off.size and off.min() < c:
            errs.append(f"formation.distances: a desired distance of {off.min():.3g} m is closer "
                        f"than planner.safety_distance = {c:g}")
