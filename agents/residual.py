r"""Residual policies: a learned correction on top of a model-based controller of the rig.

A residual policy sends the base controller's voltage plus a bounded learned term::

    u[k] = sat(u_base[k] + r a[k], +-1)        (units of u_max: the env's action)

with ``a[k]`` in [-1, 1] the agent's action and ``r = residual_volts / u_max``. Learning then starts from the base
controller (an agent whose action is 0 *is* the base) and only has to find what the base misses: the drawn plant
errors, the valve's nonlinearity, the latency. The bases are the baselines of :mod:`agents.baselines.registry`
that a residual can sit on (:data:`BASES`):

- ``"pid"``: the tuned cascade PID of the rig (:class:`agents.baselines.pid.CascadePID`);
- ``"lqg"``: the scheduled LQG (:class:`agents.baselines.lqg.LQG`). It is told each episode's programmed speed,
  width of cut and tool position (what the machine's control knows, as in the evaluation), and its Kalman filter
  is told the voltage really sent (:meth:`agents.baselines.lqg.LQG.sent`), so the added term is a known input,
  not a disturbance the filter would try to explain and fight.

:class:`ResidualController` holds the law; the training wrapper (:func:`agents.sb3.residual_wrapper`) and the
loaded policy (:class:`agents.policy_files.SB3Policy`) both use it, so training and evaluation run the same sum.
"""

from __future__ import annotations

import math
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from agents.baselines.lqg import LQG
from agents.baselines.pid import CascadePID
from agents.baselines.registry import make_baseline, residual_bases
from lathe_env.params import default_params
from lathe_env.plant.rigs import rig_for

__all__ = ["BASES", "ResidualController"]

#: The base controllers a residual policy can sit on (:func:`agents.baselines.registry.residual_bases`).
BASES = residual_bases()


class ResidualController:
    """``u = sat(u_base + (residual_volts / u_max) a, +-1)`` on rig ``version`` (module docstring).

    Parameters
    ----------
    residual_volts:
        The voltage of the agent's action 1.0 [V], finite and > 0.
    base:
        One of :data:`BASES`: ``"pid"`` or ``"lqg"``.
    version:
        Rig version (0, 1 or 2): the base is that rig's tuned PID or LQG on its nominal machine (on v2 the LQG
        with the doubling Riccati solver and the sparse filter step, as the machinist's benchmark runs it: the
        same designs to 1e-4, affordable for the thousands of conditions of a whole pass).
    """

    def __init__(self, residual_volts: float, base: str = "pid", version: int = 0) -> None:
        if not (isinstance(residual_volts, int | float) and math.isfinite(residual_volts) and residual_volts > 0):
            raise ValueError(f"residual_volts must be finite and > 0, got {residual_volts!r}")
        if base not in BASES:
            raise ValueError(f"residual base must be one of {', '.join(BASES)}, got {base!r}")
        self.base = base
        self.residual_volts = float(residual_volts)
        params = default_params(version)
        if base == "lqg" and rig_for(version).cutting_process:
            self.controller: CascadePID | LQG = LQG(params, solver="doubling", sparse=True)
        else:
            self.controller = cast(CascadePID | LQG, make_baseline(base, params=params))
        self.u_max = params.valve.u_max
        self.k = self.residual_volts / self.u_max

    def schedule(self, rpm: ArrayLike, b0: ArrayLike, position: ArrayLike | None = None) -> None:
        """Tell an LQG base each env's programmed condition (:meth:`agents.baselines.lqg.LQG.schedule`); the PID has no
        schedule.

        Where no LQG can be designed (the Riccati equation has no stabilising solution: at twice the local limit
        near the bar's stiff ends the chatter is at the tool's mode, above the Nyquist frequency, which the valve
        cannot reach; TurningRandom-v1 draws such episodes), the base runs the design at the widest
        ``b0 / 2^j`` (``j <= 8``) that exists: what a machine's control would fall back to. The benchmark's
        conditions all have designs, so there the base is the LQG itself."""
        if not isinstance(self.controller, LQG):
            return
        r = np.atleast_1d(np.asarray(rpm, dtype=float))
        b = np.atleast_1d(np.asarray(b0, dtype=float)).copy()
        x = None if position is None else np.atleast_1d(np.asarray(position, dtype=float))
        for e in range(b.size):
            for _ in range(8):
                try:
                    self.controller.design_for(r[e], b[e], None if x is None else float(x[e]))
                    break
                except ValueError:
                    b[e] *= 0.5
        self.controller.schedule(r, b, x)

    def base_action(
        self, observation: NDArray[Any], state: Any, episode_start: NDArray[np.bool_] | None
    ) -> tuple[NDArray[np.float32], Any]:
        """The base controller's action ``(n, 1)`` on raw observations, and its memory."""
        return self.controller.predict(observation, state, episode_start)

    def combine(self, base: NDArray[Any], action: NDArray[Any], state: Any) -> tuple[NDArray[np.float32], Any]:
        """The action sent, ``clip(base + k a, -1, 1)`` ``(n, 1)``, and the base's memory after it: the LQG's
        filter is told the sum (:meth:`agents.baselines.lqg.LQG.sent`); the PID's memory does not depend on its
        output."""
        base = np.asarray(base, dtype=np.float32).reshape(-1, 1)
        act = np.asarray(action, dtype=np.float32).reshape(base.shape)
        sent = np.clip(base + np.float32(self.k) * act, -1.0, 1.0).astype(np.float32)
        if isinstance(self.controller, LQG):
            state = self.controller.sent(state, base, sent)
        return sent, state

    def describe(self) -> str:
        """``"residual on the LQG (+-30 mV)"``: for reports."""
        return f"residual on the {self.base.upper()} (+-{self.residual_volts * 1e3:g} mV)"
