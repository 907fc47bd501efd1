"""Scenario files (the contract in ``docs/scenarios.md``): the data model and its loader.

Layer: configuration, above ``planning`` (it validates the planner's parameters) and below
the vehicle, the offline runners and the launcher.
"""
from swarm_sitl.scenario.loader import builtin_names, builtin_path, load_scenario, loads_scenario, scenario_from_dict
from swarm_sitl.scenario.model import (
    ASSIGNMENTS, DEFAULT_ALTITUDE_M, DEFAULT_DURATION_S, FAULT_KINDS, LOSS_KINDS, MOTOR_COUNT, SHAPES,
    FaultSpec, FormationSpec, NetworkSpec, Scenario, ScenarioError, SensorsSpec, VehicleSpec)

__all__ = [
    "ASSIGNMENTS", "DEFAULT_ALTITUDE_M", "DEFAULT_DURATION_S", "FAULT_KINDS", "LOSS_KINDS",
    "MOTOR_COUNT", "SHAPES", "FaultSpec", "FormationSpec", "NetworkSpec", "Scenario",
    "ScenarioError", "SensorsSpec", "VehicleSpec", "builtin_names", "builtin_path", "load_scenario", "loads_scenario",
    "scenario_from_dict",
]
