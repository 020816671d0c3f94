"""The scenario of each env's episode: its machine and cutting condition (drawn when randomised), the tool's
position along the bar, and a traverse at the real feed.

:class:`Scenario` keeps, per env, the base parameters (the draw's base), the episode's parameters, the condition
reported in ``info`` and the tool's position; it gives the physics core each episode's parameters and, on a
traverse, the plant of the position bin the tool is in. The reset options it reads are parsed by
:func:`lathe_env.envs.config.parse_reset_options`.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from lathe_env.envs.config import EnvConfig
from lathe_env.params import TurningParams
from lathe_env.plant.core import TurningCore
from lathe_env.plant.process import HardnessProfile
from lathe_env.plant.rigs import rig_for
from lathe_env.workpiece import DEFAULT_POSITION, bar_at

__all__ = ["Scenario"]


class Scenario:
    """Conditions, positions and traverses of ``n`` envs on ``core`` (whose parameters it sets); ``d_eq`` is
    the batch's per-env static displacement [m], kept up to date when a traverse changes the plant, and
    ``position`` the batch's per-env tool position [m], which it sets."""

    def __init__(
        self,
        params: list[TurningParams],
        config: EnvConfig,
        core: TurningCore,
        d_eq: NDArray[np.float64],
        position: NDArray[np.float64],
    ) -> None:
        n = len(params)
        self.config = config
        self.core = core
        self.d_eq = d_eq
        self.base_params = params
        self.params = list(params)
        self.conditions: list[dict[str, float]] = [{} for _ in range(n)]
        #: the tool's position along the bar [m from the tailstock end] (:data:`DEFAULT_POSITION` when the
        #: episode runs the parameters' own workpiece values, which by default are the bar's there); the batch's
        #: array, written in place
        self.position = position
        self.position[:] = DEFAULT_POSITION
        self.bar_len = np.array([q.bar.L for q in params])  # [m]
        # a traverse (config.traverse): the feed [m per control step], the end of the pass [m], the bin the plant
        # is of, and what each bin's plant is made from
        self.feed = np.zeros(n)
        self.pass_end = np.full(n, np.inf)
        self._bin = np.full(n, -1, dtype=np.int64)
        self._traverse_base: list[TurningParams] = list(params)
        self._traverse_factor: list[tuple[float, float, float]] = [(1.0, 1.0, 1.0)] * n
        #: the bar's material of each env's episode (rig version 2: drawn at each reset; None: uniform)
        self.material: list[HardnessProfile | None] = [None] * n
        self._process = rig_for(params[0]).cutting_process

    def start(
        self, e: int, rng: np.random.Generator, position: float | None, at_position: float | None
    ) -> TurningParams:
        """Set env ``e``'s episode up from the reset options ``position`` / ``at_position`` (either ``None``):
        draw or take its parameters, give them to the core, set its position and, with a traverse, its first bin.
        Returns the episode's parameters."""
        cfg = self.config
        if at_position is not None:
            # a run whose parameters already hold the bar's modes at a position (an evaluation protocol's run,
            # perhaps with a plant error on them): the env reports and observes the position and leaves the
            # parameters as they are (``position`` would recompute the modes and undo the error)
            if cfg.traverse or cfg.randomize is not None:
                raise ValueError(
                    "options['at_position'] is for fixed parameters that hold the bar's modes there: not with "
                    "a traverse or a randomised env"
                )
            self.base_params[e].bar.check_position(at_position, "options['at_position']")
        elif position is None:  # (the env's own position is a default; a run that says where it is wins)
            position = cfg.position
        base = self.base_params[e]
        if position is None and cfg.traverse:
            position = base.bar.working_range[0]  # a pass starts at the tailstock end of the working length
        if position is not None:
            base.bar.check_position(position, "options['position']")
        if cfg.randomize is not None:
            p, self.conditions[e] = cfg.randomize.draw(base, rng, position)
        else:
            p = base if position is None else bar_at(base, position)
            self.conditions[e] = {"rpm": p.cut.rpm, "b0": p.cut.b0}
            if position is not None:
                self.conditions[e]["position"] = position
            elif at_position is not None:
                self.conditions[e]["position"] = at_position
        # the bar's material, one bar per episode (rig version 2): its strength where the tool cuts, a factor on the
        # force in the core, the parameters nominal, as the machine's programme knows them
        self.material[e] = None
        factor = None
        if self._process:
            factor = 1.0
            if p.cut.hardness_sigma > 0:
                self.material[e] = material = HardnessProfile.draw(p, rng)
                factor = material.factor(self.conditions[e].get("position", DEFAULT_POSITION))
                self.conditions[e]["kc_factor"] = factor
        if cfg.randomize is not None or p is not self.params[e]:
            self.params[e] = p
            self.core.set_params(e, p, kc_factor=factor)
        elif factor is not None:
            self.core.set_kc_factor(e, factor)
        # without a position, the parameters' own workpiece values: the defaults are the bar's at DEFAULT_POSITION
        self.position[e] = self.conditions[e].get("position", DEFAULT_POSITION)
        if cfg.traverse:
            self._start_traverse(e)
        return self.params[e]

    def _start_traverse(self, e: int) -> None:
        """Set up env ``e``'s traverse from its reset position: the feed per control step, the end of the pass, and
        the plant of the position's bin.

        The bins' plants are ``bar_at(p, bin centre)`` of the episode's parameters ``p`` with the episode's own
        factors on ``m_w``, ``k_ws``, ``h_ws`` kept (a randomised episode's modal spread: 1 otherwise).
        """
        p = self.params[e]
        x0 = float(self.position[e])
        ref = bar_at(p, x0).mech
        m = p.mech
        self._traverse_base[e] = p
        self._traverse_factor[e] = (m.m_w / ref.m_w, m.k_ws / ref.k_ws, m.h_ws / ref.h_ws)
        self.feed[e] = p.cut.a0 * p.cut.rpm / 60.0 * p.sim.dt_control  # [m per control step]
        self.pass_end[e] = p.bar.working_range[1]
        self._enter_bin(e, math.floor(x0 / self.config.traverse_bin))

    def _enter_bin(self, e: int, j: int) -> None:
        """Give env ``e`` the plant of position bin ``j`` (the tool moved into it)."""
        w = self.config.traverse_bin
        self._bin[e] = j
        p = self._traverse_base[e]
        centre = min(max((j + 0.5) * w, w * 1e-3), p.bar.L - w * 1e-3)  # a bin on a support: just inside it
        at = bar_at(p, centre)
        f = self._traverse_factor[e]
        mech = at.mech.replace(m_w=at.mech.m_w * f[0], k_ws=at.mech.k_ws * f[1], h_ws=at.mech.h_ws * f[2])
        q = at.replace(mech=mech)
        self.params[e] = q
        material = self.material[e]
        factor = None if material is None else material.factor(centre)
        # the state is physical: it carries over; the equilibrium is the new plant's
        self.core.set_params(e, q, kc_factor=factor)
        self.d_eq[e] = float(self.core.d_eq(e))

    def advance(self, steps: NDArray[np.int64]) -> None:
        """Before a step of a traverse: move the tools that have stepped by one feed and give each env that
        entered a new bin its plant (the tool's position at the start of the step decides the step's plant)."""
        moving = steps > 0
        self.position[moving] += self.feed[moving]
        bins = np.floor(self.position / self.config.traverse_bin).astype(np.int64)
        for e in np.flatnonzero(bins != self._bin).tolist():
            self._enter_bin(e, int(bins[e]))

    def pass_ended(self) -> NDArray[np.bool_]:
        """Envs whose tool reaches the end of the working length with the next feed (the pass ends there)."""
        return self.position + self.feed >= self.pass_end
