"""The evaluation protocol: one fixed grid of cutting conditions and seeds on which every policy is scored
(the conditions; :mod:`lathe_env.evaluation.scoring` runs and scores them)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from lathe_env.analysis.frequency import b_lim
from lathe_env.params import TurningParams, default_params

__all__ = ["EvalProtocol", "default_protocol"]


@dataclass(frozen=True)
class EvalProtocol:
    """A grid of cutting conditions and seeds; ``b_ratios`` are multiples of the passive floor (module doc)."""

    rpm_grid: tuple[float, ...] = (1200.0, 1400.0, 1600.0, 1800.0, 2000.0)
    b_ratios: tuple[float, ...] = (0.7, 1.2, 1.6, 2.0)
    seeds: tuple[int, ...] = (0, 1, 2)
    episode_s: float = 1.0
    start: str = "entry"
    #: rig version whose default machine the grid is built on (0: the paper's, 1: the realistic rig)
    version: int = 0

    def __post_init__(self) -> None:
        if self.version not in (0, 1):
            raise ValueError(f"version must be 0 or 1, got {self.version!r}")
        if not self.rpm_grid or any(not (math.isfinite(r) and r > 0) for r in self.rpm_grid):
            raise ValueError(f"rpm_grid must be non-empty, finite and > 0, got {self.rpm_grid}")
        if not self.b_ratios or any(not (math.isfinite(b) and b >= 0) for b in self.b_ratios):
            raise ValueError(f"b_ratios must be non-empty, finite and >= 0, got {self.b_ratios}")
        if not self.seeds:
            raise ValueError("seeds must be non-empty")
        if not (math.isfinite(self.episode_s) and self.episode_s > 0):
            raise ValueError(f"episode_s must be finite and > 0, got {self.episode_s}")
        if self.start not in ("entry", "steady"):
            raise ValueError(f"start must be 'entry' or 'steady', got {self.start!r}")

    def floor(self, params: TurningParams | None = None) -> float:
        """``b_floor`` [m]: the smallest passive limit between the grid's lowest and highest speed."""
        base = default_params(self.version) if params is None else params
        lo, hi = min(self.rpm_grid), max(self.rpm_grid)
        return float(np.min(b_lim(base, np.linspace(lo, hi, 401)))) if hi > lo else float(b_lim(base, lo))

    def conditions(self, params: TurningParams | None = None) -> list[dict[str, Any]]:
        """Every run of the grid: ``rpm``, ``b_ratio``, ``b0 = b_ratio * b_floor`` [m], ``b_lim`` (the passive
        limit at that speed) [m], ``seed`` and its ``params``."""
        base = default_params(self.version) if params is None else params
        floor = self.floor(base)
        runs = []
        for rpm in self.rpm_grid:
            limit = float(b_lim(base, rpm))
            for ratio in self.b_ratios:
                p = base.replace(
                    cut=base.cut.replace(rpm=rpm, b0=ratio * floor),
                    sim=base.sim.replace(episode_s=self.episode_s),
                )
                for seed in self.seeds:
                    runs.append(
                        {"rpm": rpm, "b_ratio": ratio, "b0": ratio * floor, "b_lim": limit, "seed": seed, "params": p}
                    )
        return runs


def default_protocol() -> EvalProtocol:
    """The published protocol (module docstring): 5 speeds x 4 widths of cut x 3 seeds, 1 s from entry."""
    return EvalProtocol()
