"""Stability along the bar: the analytic limit ``b_lim`` over (tool position x spindle speed).

A slender bar is soft in the middle and stiff near its supports, and the tool travels the whole length in a
pass, so the stable width of cut changes along it (:mod:`lathe_env.workpiece`: the bar's single mode reduced to
the cutting point, ``m_w(x) = m_modal / phi_1(x)^2``, ``k_ws(x) = m_w(x) omega_1^2``). :func:`lobes_along_bar`
solves the lobes (:func:`lathe_env.analysis.frequency.lobes`) of the machine with the workpiece of each position,
passive or with one linear controller whose gains do not change along the pass (a controller tuned at one
position runs the whole bar), and :class:`BarLobes` gives what a machinist asks first: the depth of cut that holds
over the whole bar at each speed (the minimum over positions) and where along the bar it is decided.

>>> import numpy as np
>>> from lathe_env import default_params
>>> bl = lobes_along_bar(default_params(), [0.1, 0.5], [1500.0])
>>> bool(bl.b_lim[0, 0] > bl.b_lim[1, 0])  # stiffer near the tailstock
True
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from lathe_env.analysis.frequency import LinearController, lobes
from lathe_env.params import TurningParams
from lathe_env.statespace import FloatArray
from lathe_env.workpiece import bar_at

__all__ = ["BarLobes", "lobes_along_bar"]


@dataclass(frozen=True)
class BarLobes:
    """Analytic stability limits over (position x speed).

    ``positions`` (n_pos,) [m from the tailstock end], ``rpm`` (n_rpm,) [1/min], ``b_lim`` (n_pos, n_rpm) [m]
    (``inf`` where no lobe crosses), ``f_chatter`` (n_pos, n_rpm) [Hz] at the limit (NaN where none).
    """

    positions: FloatArray
    rpm: FloatArray
    b_lim: FloatArray
    f_chatter: FloatArray

    @property
    def whole_bar(self) -> FloatArray:
        """The width of cut stable over every position of the grid at each speed, ``min_x b_lim(x, rpm)`` [m]."""
        return np.asarray(np.min(self.b_lim, axis=0))

    @property
    def weakest(self) -> FloatArray:
        """The position [m from the tailstock end] that sets :attr:`whole_bar` at each speed."""
        return np.asarray(self.positions[np.argmin(self.b_lim, axis=0)])

    def stable(self, b0: float) -> FloatArray:
        """``(n_pos, n_rpm)`` booleans: the width of cut ``b0`` [m] is below the limit there."""
        return np.asarray(b0 < self.b_lim)


def lobes_along_bar(
    params: TurningParams,
    positions: ArrayLike,
    rpm: ArrayLike,
    *,
    controller: LinearController | None = None,
    df_hz: float = 0.02,
    progress: Callable[[int, int], None] | None = None,
) -> BarLobes:
    """The lobes of ``params``'s machine with the workpiece of ``params.bar`` at each of ``positions``.

    Everything but the workpiece's ``m_w``, ``k_ws``, ``h_ws`` stays as in ``params``
    (:func:`lathe_env.workpiece.bar_at`); ``controller`` (``None``: passive) is the same at every position. A
    position where the controlled loop is unstable without cutting raises ``ValueError`` naming it. ``progress``
    is called with ``(done, total)`` after each position.
    """
    pos = np.atleast_1d(np.asarray(positions, dtype=float))
    if pos.ndim != 1 or pos.size == 0:
        raise ValueError(f"positions must be a non-empty 1-D sequence [m], got shape {pos.shape}")
    rpm_arr = np.atleast_1d(np.asarray(rpm, dtype=float))
    b = np.empty((pos.size, rpm_arr.size))
    f = np.empty_like(b)
    for k, x in enumerate(pos):
        p = bar_at(params, float(x))
        try:
            res = lobes(p, rpm_arr, df_hz=df_hz, controller=controller)
        except ValueError as exc:
            raise ValueError(f"position {x:.4g} m: {exc}") from exc
        b[k], f[k] = res.b_lim, res.f_chatter
        if progress is not None:
            progress(k + 1, pos.size)
    return BarLobes(positions=pos, rpm=rpm_arr, b_lim=b, f_chatter=f)
