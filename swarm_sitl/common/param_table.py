"""A vehicle's parameter table (the MAVLink PARAM protocol's data model).

Names are at most 16 characters (MAVLink param_id). Values are floats; ``kind`` says how
they are encoded on the wire (REAL32 or INT32). Order is insertion order and is the
``param_index`` the protocol reports.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

Listener = Callable[[str, float], None]


@dataclass
class Parameter:
    name: str
    value: float
    minimum: float = -math.inf
    maximum: float = math.inf
    kind: str = "REAL32"           # "REAL32" | "INT32"
    readonly: bool = False
    description: str = ""

    def __post_init__(self) -> None:
        if not 0 < len(self.name) <= 16:
            raise ValueError(f"parameter name {self.name!r} must be 1..16 characters")
        if self.kind not in ("REAL32", "INT32"):
            raise ValueError(f"parameter {self.name}: kind must be REAL32 or INT32")


class ParamError(ValueError):
    """A parameter change refused; the message says why (unknown, read-only, range)."""


class ParamTable:
    """Ordered parameters with validation and change listeners."""

    def __init__(self, params: list[Parameter] | None = None) -> None:
        self._params: dict[str, Parameter] = {}
        self._listeners: list[Listener] = []
        for p in params or []:
            self.add(p)

    def add(self, param: Parameter) -> None:
        if param.name in self._params:
            raise ValueError(f"duplicate parameter {param.name}")
        self._params[param.name] = param

    def __len__(self) -> int:
        return len(self._params)

    def __contains__(self, name: str) -> bool:
        return name in self._params

    def names(self) -> list[str]:
        return list(self._params)

    def index_of(self, name: str) -> int:
        return self.names().index(name)

    def by_index(self, index: int) -> Parameter:
        if not 0 <= index < len(self._params):
            raise ParamError(f"parameter index {index} out of range 0..{len(self._params) - 1}")
        return list(self._params.values())[index]

    def get(self, name: str) -> Parameter:
        try:
            return self._params[name]
        except KeyError:
            raise ParamError(f"unknown parameter {name!r}") from None

    def value(self, name: str) -> float:
        try:                                  # hot path: several reads per vehicle tick
            return self._params[name].value
        except KeyError:
            raise ParamError(f"unknown parameter {name!r}") from None

    def set(self, name: str, value: float) -> Parameter:
        """Validate and store; notify listeners. Raises :class:`ParamError`."""
        p = self.get(name)
        if p.readonly:
            raise ParamError(f"parameter {name} is read-only")
        if not math.isfinite(value):
            raise ParamError(f"parameter {name}: value {value!r} is not finite")
        if p.kind == "INT32":
            if value != int(value):
                raise ParamError(f"parameter {name} is an integer, got {value!r}")
            value = float(int(value))
        if not p.minimum <= value <= p.maximum:
            raise ParamError(f"parameter {name}: {value:g} outside [{p.minimum:g}, {p.maximum:g}]")
        p.value = float(value)
        for listener in self._listeners:
            listener(name, p.value)
        return p

    def subscribe(self, listener: Listener) -> None:
        self._listeners.append(listener)
