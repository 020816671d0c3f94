"""What a plant declares to the integrator: :class:`Plant` (states, linear part, sensors, rules) and its rules.

The kernel (:mod:`lathe_env.plant.kernel`) runs any plant given as a :class:`Plant`: it integrates the linear
part exactly (:mod:`lathe_env.plant.maps`), closes the cutting contact between the two states of ``d_states``
(the process, the same for every plant) and applies the plant's nonlinear sub-step rules, given as data. The
rule kinds it knows are listed here; a plant variant with a new kind of nonlinearity adds the kind here and its
lane-wise update in the kernel, so that every plant keeps one integrator.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from lathe_env.params import TurningParams
from lathe_env.statespace import StateSpace

__all__ = ["Clamp", "Plant"]


@dataclass(frozen=True)
class Clamp:
    """A hard limit ``lo <= x[state] <= hi`` applied after every sub-step (an end stop, a relief valve).

    At the limit the state is set to it and, when ``rate`` names a state (its time derivative), a rate into the
    stop is removed (an inelastic stop). ``name`` is the flag reported per control step: ``info[name]`` is True
    when the limit acted in any of its sub-steps.
    """

    name: str
    state: int
    lo: float
    hi: float
    rate: int = -1

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lo) and math.isfinite(self.hi) and self.lo <= self.hi):
            raise ValueError(f"limit {self.name}: need finite lo <= hi, got {self.lo}, {self.hi}")


@dataclass(frozen=True, eq=False)
class Plant:
    """A plant as the integrator sees it.

    ``linear_model(params)`` is its linear part as a :class:`StateSpace` with inputs ``("u", "F_mp")`` (valve
    voltage [V], cutting force [N]) and at least the output ``"d"`` (the relative displacement of the cut [m],
    ``x[d_states[0]] - x[d_states[1]]``); ``probes`` names the outputs computed at every control instant
    (sensor signals and forces; they may have feedthrough from ``F_mp``). ``equilibrium(params)`` gives the state
    and ``d_eq`` of steady cutting, ``limits(params)`` the :class:`Clamp` rules in the order they act, and
    ``state_scale`` the typical size of each state (the similarity scaling of the matrix exponential).
    """

    name: str
    state_names: tuple[str, ...]
    state_scale: NDArray[np.float64]
    linear_model: Callable[[TurningParams], StateSpace]
    equilibrium: Callable[[TurningParams], tuple[NDArray[np.float64], float]]
    limits: Callable[[TurningParams], tuple[Clamp, ...]]
    d_states: tuple[int, int]
    probes: tuple[str, ...]

    @property
    def n_states(self) -> int:
        """Number of continuous states."""
        return len(self.state_names)

    def limit_names(self, params: TurningParams) -> tuple[str, ...]:
        """The flags of the plant's limits, in the order they act."""
        return tuple(c.name for c in self.limits(params))
