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

__all__ = ["END_STOP_FLAG", "Clamp", "EndStop", "Plant", "ValveInput"]

#: The flag column of the end stops (every plant has it, so that the output layout is the same: 0 without stops).
END_STOP_FLAG = "at_end_stop"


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


@dataclass(frozen=True)
class ValveInput:
    """A servovalve's nonideal input stage: the held input ``command`` of the linear part is a nonlinear function
    of the state ``source`` (the coil current), recomputed at every sub-step.

    With ``m`` the mean of ``source`` over the sub-step divided by ``scale`` (the rated current) plus
    ``null_bias`` (the valve's null shift)::

        y = clip(y_prev, m - hysteresis / 2, m + hysteresis / 2)     play (backlash) operator: loop width = hysteresis
        command = y - threshold   if y >  threshold
                  y + threshold   if y < -threshold
                  0               otherwise                          dead band of half-width threshold

    so a current within ``threshold`` of the null (after the play) moves no spool, a reversal moves nothing until
    the current has come back by ``hysteresis``, and the flow is zero at ``i = -null_bias * scale`` (the centre of
    the band). With all three zero, ``command`` is the sub-step mean of ``source / scale``: the linear valve.
    The source's own row of the linear part must depend on itself and the voltage only (a coil), so that its
    sub-step mean is exact (:func:`lathe_env.plant.maps.discretise` checks it).
    """

    source: int
    command: str
    scale: float
    threshold: float
    hysteresis: float
    null_bias: float


@dataclass(frozen=True)
class EndStop:
    """Two-sided end stops on the coordinate ``s = x[a] - x[b]`` (the cylinder's stroke), ``|s| <= limit``.

    Beyond a stop the contact is a stiff spring with damping on ``s`` acting through the input ``force`` of the
    linear part (``+F`` on ``a``, ``-F`` on ``b``)::

        F = -stiffness (s - limit sign(s)) - damping s'      while |s| > limit, else 0

    linear within the contact, so the sub-step is exact on a contact map chosen at the start of each sub-step
    (:mod:`lathe_env.plant.kernel`); the stroke ``s`` and its rate are the outputs ``coordinate`` and ``rate``.
    """

    a: int
    b: int
    force: str
    coordinate: str
    rate: str
    limit: float
    stiffness: float
    damping: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.limit) and self.limit > 0):
            raise ValueError(f"end stop: need a finite limit > 0, got {self.limit}")


@dataclass(frozen=True, eq=False)
class Plant:
    """A plant as the integrator sees it.

    ``linear_model(params)`` is its linear part as a :class:`StateSpace` with inputs ``("u", "F_mp")`` (valve
    voltage [V], cutting force [N]) and at least the output ``"d"`` (the relative displacement of the cut [m],
    ``x[d_states[0]] - x[d_states[1]]``); ``probes`` names the outputs computed at every control instant
    (sensor signals and forces; they may have feedthrough from ``F_mp``). ``equilibrium(params)`` gives the state
    and ``d_eq`` of steady cutting, ``limits(params)`` the :class:`Clamp` rules in the order they act, and
    ``state_scale`` the typical size of each state (the similarity scaling of the matrix exponential).

    Optional nonlinear stages: ``valve(params)`` a :class:`ValveInput` (or ``None``), ``stop(params)`` an
    :class:`EndStop` (or ``None``). ``n_core`` is the number of leading states that the trailing ones (sensor
    filters) do not drive: the kernel skips the zero block of the map (``None``: all states).
    """

    name: str
    state_names: tuple[str, ...]
    state_scale: NDArray[np.float64]
    linear_model: Callable[[TurningParams], StateSpace]
    equilibrium: Callable[[TurningParams], tuple[NDArray[np.float64], float]]
    limits: Callable[[TurningParams], tuple[Clamp, ...]]
    d_states: tuple[int, int]
    probes: tuple[str, ...]
    valve: Callable[[TurningParams], ValveInput | None] = lambda p: None
    stop: Callable[[TurningParams], EndStop | None] = lambda p: None
    n_core: int | None = None
    analysis_model: Callable[[TurningParams], StateSpace] | None = None

    def linear_part(self, params: TurningParams) -> StateSpace:
        """The linear model the analysis uses (inputs ``("u", "F_mp")``): ``analysis_model`` when the plant has
        nonlinear stages, else its ``linear_model``."""
        return (self.analysis_model or self.linear_model)(params)

    @property
    def n_states(self) -> int:
        """Number of continuous states."""
        return len(self.state_names)

    def limit_names(self, params: TurningParams) -> tuple[str, ...]:
        """The flags of the plant's limits, in the order they act, then the end stops' contact flag."""
        return (*(c.name for c in self.limits(params)), END_STOP_FLAG)
