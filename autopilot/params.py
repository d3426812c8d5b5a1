"""The core's parameter table, loaded from ``autopilot/data/params.toml`` (the single source).

The table gives every parameter's name, type, unit, default and inclusive bounds. It is what the
Python core, the generated C header and the MAVLink parameter protocol all use.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from importlib import resources

__all__ = ["ParamDef", "ParamError", "PARAM_TABLE", "Params", "parse_assignment"]

_MAX_NAME = 16  # MAVLink param_id length


class ParamError(ValueError):
    """A parameter name is unknown, or a value is non-finite, not an integer where one is needed,
    or outside the table's bounds."""


@dataclass(frozen=True)
class ParamDef:
    """One row of the parameter table."""

    name: str
    type: str  # "float" or "int"
    default: float
    min: float
    max: float
    unit: str
    desc: str
    reset: bool = False

    def check(self, value: float) -> float:
        """Return ``value`` converted to the row's type.

        Raises:
            ParamError: non-finite, non-integer for an int parameter, or outside [min, max].
        """
        try:
            v = float(value)
        except (TypeError, ValueError) as exc:
            raise ParamError(f"{self.name}: {value!r} is not a number") from exc
        if not math.isfinite(v):
            raise ParamError(f"{self.name}: {value!r} is not finite")
        if self.type == "int":
            if v != math.floor(v):
                raise ParamError(f"{self.name}: {value!r} is not an integer")
        if not (self.min <= v <= self.max):
            raise ParamError(
                f"{self.name}: {v:g} {self.unit} is outside [{self.min:g}, {self.max:g}]"
            )
        return float(int(v)) if self.type == "int" else v


def _load_table() -> dict[str, ParamDef]:
    raw = tomllib.loads(resources.files("autopilot").joinpath("data/params.toml").read_text())
    table: dict[str, ParamDef] = {}
    for name, row in raw.items():
        if len(name) > _MAX_NAME:
            raise RuntimeError(f"parameter name {name!r} is longer than {_MAX_NAME} characters")
        d = ParamDef(
            name=name,
            type=row["type"],
            default=float(row["default"]),
            min=float(row["min"]),
            max=float(row["max"]),
            unit=row["unit"],
            desc=row["desc"],
            reset=bool(row.get("reset", False)),
        )
        d.check(d.default)
        table[name] = d
    return table


PARAM_TABLE: Mapping[str, ParamDef] = _load_table()


class Params:
    """A validated, immutable set of parameter values (defaults unless overridden).

    Attribute access by lower-case name is provided for the core, e.g. ``p.guid_k1``.

    Raises:
        ParamError: on any unknown name or invalid value in ``overrides``.
    """

    __slots__ = ("_values",) + tuple(n.lower() for n in PARAM_TABLE)

    def __init__(self, overrides: Mapping[str, float] | None = None) -> None:
        values = {n: d.default for n, d in PARAM_TABLE.items()}
        for name, value in (overrides or {}).items():
            key = name.upper()
            if key not in PARAM_TABLE:
                raise ParamError(f"unknown parameter {name!r}")
            values[key] = PARAM_TABLE[key].check(value)
        _check_structure(values)
        object.__setattr__(self, "_values", values)
        for n, v in values.items():
            object.__setattr__(self, n.lower(), v)

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError("Params is immutable; use replace()")

    def replace(self, **changes: float) -> Params:
        """A copy with ``changes`` applied (names in any case). Raises ParamError."""
        merged = dict(self._values)
        merged.update({k.upper(): v for k, v in changes.items()})
        return Params(merged)

    def as_dict(self) -> dict[str, float]:
        """Name -> value, in table order."""
        return dict(self._values)

    def __getitem__(self, name: str) -> float:
        return self._values[name.upper()]

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Params) and other._values == self._values

    def __repr__(self) -> str:
        changed = {
            k: v for k, v in self._values.items() if v != PARAM_TABLE[k].default
        }
        return f"Params({changed})"


MAX_RULES = 256
N_FUZZY_INPUTS = 6


def _check_structure(values: Mapping[str, float]) -> None:
    n_in = bin(int(values["FZ_IN_MASK"])).count("1")
    rules = int(values["FZ_N_MF"]) ** n_in
    if rules > MAX_RULES:
        raise ParamError(
            f"FZ_N_MF={int(values['FZ_N_MF'])} with {n_in} inputs gives {rules} rules, "
            f"more than {MAX_RULES}"
        )


def parse_assignment(items: Iterable[str]) -> dict[str, float]:
    """Parse ``NAME=VALUE`` strings (as given to ``--param``) into a dict.

    Raises:
        ParamError: on a malformed item, an unknown name or a value that is not a number.
    """
    out: dict[str, float] = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise ParamError(f"--param expects NAME=VALUE, got {item!r}")
        key = name.strip().upper()
        if key not in PARAM_TABLE:
            raise ParamError(f"unknown parameter {name.strip()!r}")
        out[key] = PARAM_TABLE[key].check(value.strip())
    return out
