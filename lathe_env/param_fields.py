"""The field machinery of the parameter groups: a field with unit, source and range check, and the mixin that
validates a group at construction (:mod:`lathe_env.params` declares the groups)."""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import field
from typing import Any, Self

import numpy as np

__all__ = ["RANGES", "Group", "choice", "param"]

#: The ranges in which the lumped model of a lathe means something, by unit: a mass of 0.1 g to 100 t, a
#: stiffness of 1 N/m to 1e15 N/m (a rigid tool is 1e12), a damping up to 1e9 N s/m. Values decades outside
#: (a workpiece of 1e-100 kg) give matrices whose exponential is not finite, so they are refused by name.
RANGES = {"kg": (1e-4, 1e5), "N/m": (1.0, 1e15), "N s/m": (0.0, 1e9)}


def param(default: float, unit: str, source: str, check: str = ">0") -> Any:
    """A dataclass field with unit, source and range check (``>0``, ``>=0`` or ``finite``; masses, stiffnesses
    and dampings also within their range of :data:`RANGES`)."""
    return field(default=default, metadata={"unit": unit, "source": source, "check": check})


def choice(default: str, choices: tuple[str, ...], source: str) -> Any:
    """A dataclass field holding one of the names ``choices`` (check ``choice``; unit ``-``: a name, no quantity)."""
    return field(default=default, metadata={"unit": "-", "source": source, "check": "choice", "choices": choices})


class Group:
    """Mixin: validation at construction and ``replace``."""

    _group: str = ""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            value = getattr(self, f.name)
            name = f"{self._group}.{f.name}"
            check = f.metadata.get("check", "finite")
            if check == "choice":
                choices = f.metadata["choices"]
                if not isinstance(value, str) or value not in choices:
                    raise ValueError(f"{name} must be one of {', '.join(map(repr, choices))}, got {value!r}")
                object.__setattr__(self, f.name, str(value))  # a str subclass is stored as a plain str
                continue
            if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real):
                raise ValueError(f"{name} must be a real number, got {value!r}")
            fv = float(value)
            if not math.isfinite(fv):
                raise ValueError(f"{name} must be finite, got {value!r}")
            if check == ">0" and not fv > 0:
                raise ValueError(f"{name} must be > 0, got {value!r}")
            if check == ">=0" and not fv >= 0:
                raise ValueError(f"{name} must be >= 0, got {value!r}")
            if check == "int>=1" and (not fv.is_integer() or fv < 1):
                raise ValueError(f"{name} must be a whole number >= 1, got {value!r}")
            if check == "int>=0" and (not fv.is_integer() or fv < 0):
                raise ValueError(f"{name} must be a whole number >= 0, got {value!r}")
            if check == "fraction" and not 0 <= fv < 1:
                raise ValueError(f"{name} must be a fraction of rated current in [0, 1), got {value!r}")
            if check == "signed fraction" and not -1 < fv < 1:
                raise ValueError(f"{name} must be a fraction of rated current in (-1, 1), got {value!r}")
            unit = f.metadata.get("unit", "")
            if unit in RANGES and fv != 0.0:  # 0 is an allowed "absent" (no spring, no damper) where check allows
                lo, hi = RANGES[unit]
                if not (lo <= fv <= hi):
                    raise ValueError(
                        f"{name} = {value!r} {unit} is outside the range in which the lathe model means something "
                        f"({lo:g} to {hi:g} {unit})"
                    )
            # numpy scalars are welcome; store plain Python numbers so that hashing and equality are exact
            object.__setattr__(self, f.name, int(fv) if check in ("int>=1", "int>=0") else fv)
        self._check()

    def _check(self) -> None:
        """Cross-field checks of one group (overridden where needed)."""

    def replace(self, **changes: Any) -> Self:
        """A copy with ``changes`` applied (validated again), like :func:`dataclasses.replace`."""
        return dataclasses.replace(self, **changes)  # type: ignore[type-var]
