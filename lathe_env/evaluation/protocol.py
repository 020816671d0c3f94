"""The evaluation protocol: one fixed grid of cutting conditions and seeds on which every policy is scored
(the conditions; :mod:`lathe_env.evaluation.scoring` runs and scores them)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from lathe_env.analysis.frequency import b_lim
from lathe_env.params import VERSIONS, TurningParams, default_params
from lathe_env.plant.rigs import rig_for
from lathe_env.workpiece import bar_at

__all__ = ["POSITIONS_V1", "EvalProtocol", "default_protocol"]

#: Where along the bar the realistic rig's protocol cuts [m from the tailstock end]: near the tailstock centre
#: (stiff: 4.8 x mid-span's static stiffness), mid-span (the softest region) and toward the chuck (stiff again).
POSITIONS_V1 = (0.1, 0.5, 0.8)


@dataclass(frozen=True)
class EvalProtocol:
    """A grid of cutting conditions and seeds; ``b_ratios`` are multiples of the passive floor (module doc)."""

    rpm_grid: tuple[float, ...] = (1200.0, 1400.0, 1600.0, 1800.0, 2000.0)
    b_ratios: tuple[float, ...] = (0.7, 1.2, 1.6, 2.0)
    seeds: tuple[int, ...] = (0, 1, 2)
    #: episode [s]: long enough for the slowest baseline to settle before the steady window
    episode_s: float = 3.0
    #: the steady window [s]: the last ``steady_s`` of the episode, where the steady metrics are measured; None:
    #: the last third (1 s of the default 3 s)
    steady_s: float | None = None
    start: str = "entry"
    #: rig version whose default machine the grid is built on (0: the paper's, 1: the realistic rig)
    version: int = 0
    #: the tool's positions along the bar [m from the tailstock end], the workpiece of each run the bar's there
    #: (:func:`lathe_env.workpiece.bar_at`); empty: the parameters' own workpiece (v0's protocol)
    positions: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if isinstance(self.version, bool) or self.version not in VERSIONS:
            raise ValueError(f"version must be one of {VERSIONS}, got {self.version!r}")
        if not self.rpm_grid or any(not (math.isfinite(r) and r > 0) for r in self.rpm_grid):
            raise ValueError(f"rpm_grid must be non-empty, finite and > 0, got {self.rpm_grid}")
        if not self.b_ratios or any(not (math.isfinite(b) and b >= 0) for b in self.b_ratios):
            raise ValueError(f"b_ratios must be non-empty, finite and >= 0, got {self.b_ratios}")
        if not self.seeds:
            raise ValueError("seeds must be non-empty")
        if not (math.isfinite(self.episode_s) and self.episode_s > 0):
            raise ValueError(f"episode_s must be finite and > 0, got {self.episode_s}")
        if self.steady_s is not None and not (math.isfinite(self.steady_s) and 0 < self.steady_s <= self.episode_s):
            raise ValueError(f"steady_s must be finite, > 0 and <= episode_s = {self.episode_s}, got {self.steady_s}")
        if self.start not in ("entry", "steady"):
            raise ValueError(f"start must be 'entry' or 'steady', got {self.start!r}")
        if any(not (math.isfinite(x) and x > 0) for x in self.positions):
            raise ValueError(f"positions must be finite and > 0 [m from the tailstock end], got {self.positions}")
        object.__setattr__(self, "positions", tuple(float(x) for x in self.positions))

    @property
    def steady_window(self) -> float:
        """The steady window [s]: ``steady_s``, or the last third of the episode."""
        return self.episode_s / 3.0 if self.steady_s is None else float(self.steady_s)

    def machines(self, params: TurningParams | None = None) -> list[tuple[float | None, TurningParams]]:
        """``(position, machine)`` of every position of the grid (``[(None, base)]`` without positions)."""
        base = default_params(self.version) if params is None else params
        if not self.positions:
            return [(None, base)]
        return [(x, bar_at(base, x)) for x in self.positions]

    def floor(self, params: TurningParams | None = None) -> float:
        """``b_floor`` [m]: the smallest passive limit between the grid's lowest and highest speed (and over its
        positions along the bar: one depth for the whole pass, as a machinist chooses it)."""
        lo, hi = min(self.rpm_grid), max(self.rpm_grid)
        rpm = np.linspace(lo, hi, 401) if hi > lo else np.array([lo])
        return min(float(np.min(b_lim(m, rpm))) for _, m in self.machines(params))

    @property
    def n_runs(self) -> int:
        """Runs per policy."""
        return len(self.rpm_grid) * len(self.b_ratios) * len(self.seeds) * max(1, len(self.positions))

    def conditions(
        self,
        params: TurningParams | None = None,
        variation: Callable[[TurningParams], TurningParams] | None = None,
    ) -> list[dict[str, Any]]:
        """Every run of the grid: ``rpm``, ``b_ratio``, ``b0 = b_ratio * b_floor`` [m], ``b_lim`` (the passive
        limit of the run's machine at that speed) [m], ``seed``, its ``params``, and ``position`` [m] when the
        grid has positions.

        ``variation`` changes each run's machine last (after the bar's modes at the position and the cutting
        condition are in it), e.g. a plant error of a robustness check; ``b_floor``, ``b0`` and ``b_lim`` stay
        those of the nominal machine: the depths a machinist programmes do not know the error."""
        floor = self.floor(params)
        runs = []
        for position, machine in self.machines(params):
            where = {} if position is None else {"position": position}
            for rpm in self.rpm_grid:
                limit = float(b_lim(machine, rpm))
                for ratio in self.b_ratios:
                    p = machine.replace(
                        cut=machine.cut.replace(rpm=rpm, b0=ratio * floor),
                        sim=machine.sim.replace(episode_s=self.episode_s),
                    )
                    if variation is not None:
                        p = variation(p)
                    for seed in self.seeds:
                        runs.append(
                            {
                                **where,
                                "rpm": rpm,
                                "b_ratio": ratio,
                                "b0": ratio * floor,
                                "b_lim": limit,
                                "seed": seed,
                                "params": p,
                            }
                        )
        return runs


def default_protocol(version: int = 0) -> EvalProtocol:
    """The published protocol (:mod:`lathe_env.evaluation.scoring`): 5 speeds x 4 widths of cut x 3 seeds, 3 s
    from entry, the steady metrics over the last second; on the realistic rig (``version=1``) at each of
    :data:`POSITIONS_V1` along the bar too."""
    return EvalProtocol(version=version, positions=POSITIONS_V1 if rig_for(version).along_bar else ())
