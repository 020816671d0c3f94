"""What a controller designed on the nominal model does not know: the plant uncertainty a randomised env draws
at each reset (:class:`PlantSpread`, ``RandomConditions.plant``), for controllers learned over many plants.

Each entry is a factor (or a choice) drawn uniformly at each reset:

* ``kc``: the force law's coefficient (``cut.kc11`` of the Kienzle law, ``cut.k_s`` of the linear one): a harder
  or softer batch of material;
* ``bar_zeta``: the bar's modal damping ratio ``bar.zeta`` (every bending mode);
* ``holder_damping``: the holder body's and the jaws' dampings ``mech.h_b``, ``mech.h_w`` together;
* ``valve_omega``: the servovalve's natural frequency ``valve.omega_n``;
* ``valve_play``: the valve's dead band and play, ``valve.threshold`` and ``valve.hysteresis`` together;
* ``supports``: the bar's supports (:data:`lathe_env.params.SUPPORTS`), one of the given;
* ``latency_steps``: the control latency ``sim.latency_steps`` [control periods], one of the given.

:data:`ROBUST_V2` (``lathe_env/TurningRobust-v2``) draws inside ranges that none of the machinist's held-out
plants (:func:`lathe_env.evaluation.machinist.held_out_plants`) reaches, so a controller learned on it is scored
on plants it never met (``tests/envs/test_plant_spread.py`` checks the two sets apart).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from lathe_env.params import SUPPORTS, TurningParams

__all__ = ["ROBUST_V2", "PlantSpread", "scale_material"]

_RANGES = ("kc", "bar_zeta", "holder_damping", "valve_omega", "valve_play")


def scale_material(p: TurningParams, factor: float) -> TurningParams:
    """``p`` with the coefficient of its force law times ``factor``: ``cut.kc11`` of the Kienzle law,
    ``cut.k_s`` of the linear one (a harder or softer material)."""
    c = p.cut
    return p.replace(cut=c.replace(kc11=factor * c.kc11) if c.force_law == "kienzle" else c.replace(k_s=factor * c.k_s))


@dataclass(frozen=True)
class PlantSpread:
    """The plant uncertainty drawn at each reset (module docstring): factor ranges ``(lo, hi)`` (``(1, 1)``:
    not drawn) and choices (empty: the parameters' own)."""

    kc: tuple[float, float] = (1.0, 1.0)
    bar_zeta: tuple[float, float] = (1.0, 1.0)
    holder_damping: tuple[float, float] = (1.0, 1.0)
    valve_omega: tuple[float, float] = (1.0, 1.0)
    valve_play: tuple[float, float] = (1.0, 1.0)
    supports: tuple[str, ...] = ()
    latency_steps: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        for name in _RANGES:
            val = getattr(self, name)
            ok = isinstance(val, tuple | list) and len(val) == 2 and all(_number(v) for v in val)
            if not ok or not (0 < float(val[0]) <= float(val[1]) and math.isfinite(float(val[1]))):
                raise ValueError(f"randomize.plant.{name} must be a pair of factors 0 < lo <= hi, got {val!r}")
            object.__setattr__(self, name, (float(val[0]), float(val[1])))
        sup = tuple(self.supports)
        if any(s not in SUPPORTS for s in sup):
            raise ValueError(f"randomize.plant.supports must be some of {SUPPORTS}, got {self.supports!r}")
        object.__setattr__(self, "supports", sup)
        lat = tuple(self.latency_steps)
        if any(isinstance(k, bool) or not isinstance(k, int | np.integer) or k < 0 for k in lat):
            raise ValueError(f"randomize.plant.latency_steps must be whole numbers >= 0, got {self.latency_steps!r}")
        object.__setattr__(self, "latency_steps", tuple(int(k) for k in lat))

    @classmethod
    def of(cls, value: PlantSpread | Mapping[str, Any] | None) -> PlantSpread | None:
        """A spread from itself or from its keywords (a YAML file's mapping); ``None`` stays ``None``."""
        if value is None or isinstance(value, PlantSpread):
            return value
        if not isinstance(value, Mapping):
            raise ValueError(f"randomize.plant must be a PlantSpread or a mapping of its fields, got {value!r}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(value) - known)
        if unknown:
            raise ValueError(f"randomize.plant: unknown fields {unknown}; known: {sorted(known)}")
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in value.items()})

    def draw(self, base: TurningParams, rng: np.random.Generator) -> tuple[TurningParams, dict[str, Any]]:
        """``base`` with this reset's plant, and what was drawn (factors by name, the supports, the latency).
        Only the entries that vary draw from ``rng``, in the order of the fields."""
        p = base
        drawn: dict[str, Any] = {}
        f: dict[str, float] = {}
        for name in _RANGES:
            lo, hi = getattr(self, name)
            if lo != hi or lo != 1.0:
                f[name] = float(rng.uniform(lo, hi)) if hi > lo else lo
        if "kc" in f:
            p = scale_material(p, f["kc"])
        if "bar_zeta" in f:
            p = p.replace(bar=p.bar.replace(zeta=min(f["bar_zeta"] * p.bar.zeta, 0.99)))
        if "holder_damping" in f:
            m = p.mech
            p = p.replace(mech=m.replace(h_b=f["holder_damping"] * m.h_b, h_w=f["holder_damping"] * m.h_w))
        if "valve_omega" in f or "valve_play" in f:
            v = p.valve
            play = f.get("valve_play", 1.0)
            p = p.replace(
                valve=v.replace(
                    omega_n=f.get("valve_omega", 1.0) * v.omega_n,
                    threshold=play * v.threshold,
                    hysteresis=play * v.hysteresis,
                )
            )
        drawn.update({f"plant_{k}": v for k, v in f.items()})
        if self.supports:
            s = self.supports[int(rng.integers(len(self.supports)))]
            p = p.replace(bar=p.bar.replace(supports=s))
            drawn["plant_supports"] = s
        if self.latency_steps:
            k = self.latency_steps[int(rng.integers(len(self.latency_steps)))]
            p = p.replace(sim=p.sim.replace(latency_steps=k))
            drawn["plant_latency_steps"] = k
        return p, drawn


def _number(v: Any) -> bool:
    return isinstance(v, int | float | np.integer | np.floating) and not isinstance(v, bool)


#: The plant uncertainty of ``lathe_env/TurningRobust-v2``: the material +-10 %, the bar's damping 0.7-1.5 x,
#: the holder's dampings 0.7-1.5 x, the valve's bandwidth +-15 % and its dead band and play 0.5-1.5 x, the bar
#: clamped-pinned or clamped-clamped, one or two control periods of latency. The machinist's held-out plants lie
#: outside every range: the material +-20 %, the bar's and the holder's dampings 0.5 x, the valve's bandwidth
#: 0.7 x, the bar pinned-pinned.
ROBUST_V2 = PlantSpread(
    kc=(0.9, 1.1),
    bar_zeta=(0.7, 1.5),
    holder_damping=(0.7, 1.5),
    valve_omega=(0.85, 1.15),
    valve_play=(0.5, 1.5),
    supports=("clamped-pinned", "clamped-clamped"),
    latency_steps=(1, 2),
)
