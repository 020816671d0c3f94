"""The levels a policy's run puts on the hardware, as fractions of what the rig offers: is every signal where a
real servovalve and cylinder can follow it (a command above the valve's threshold, a stroke inside the cylinder,
a pressure below supply)?"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from lathe_env.params import TurningParams

__all__ = ["LEVEL_KEYS", "hardware_levels"]

#: Keys of :func:`hardware_levels`, each a fraction of the named range (RMS over the window, peak over the run).
LEVEL_KEYS = (
    "u_rms",  # of u_max
    "u_peak",
    "i_rms",  # of the rated current i_max
    "i_peak",
    "x_v_rms",  # of the spool's full stroke
    "x_v_peak",
    "P_L_peak",  # of the supply pressure P_s
    "stroke_peak_m",  # [m], the largest |x_e - x_b|
    "stroke_peak",  # of the half stroke (v1; nan on v0, which has no stops)
    "end_stop_frac",  # share of the steps on an end stop
)


def _rms(x: NDArray[Any]) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def hardware_levels(
    rec: dict[str, NDArray[Any]], params: TurningParams, window: slice = slice(None)
) -> dict[str, float]:
    """The levels of one run's record (``rec[key]`` of shape ``(n_steps,)``, the keys of
    :func:`lathe_env.evaluation.run_lockstep`) on the rig ``params``: RMS over ``window`` (e.g. the steady-state
    half) and peaks over the whole run, as fractions of ``u_max``, ``i_max``, full spool, ``P_s`` and the half
    stroke (:data:`LEVEL_KEYS`)."""
    v, hy = params.valve, params.hydraulic
    u, i, xv, pl, st = (np.asarray(rec[k], dtype=float) for k in ("u", "i", "x_v", "P_L", "stroke"))
    stop = float(np.max(np.abs(st)))
    return {
        "u_rms": _rms(u[window]) / v.u_max,
        "u_peak": float(np.max(np.abs(u))) / v.u_max,
        "i_rms": _rms(i[window]) / v.i_max,
        "i_peak": float(np.max(np.abs(i))) / v.i_max,
        "x_v_rms": _rms(xv[window]),
        "x_v_peak": float(np.max(np.abs(xv))),
        "P_L_peak": float(np.max(np.abs(pl))) / hy.P_s,
        "stroke_peak_m": stop,
        "stroke_peak": stop / hy.stroke_max if hy.stroke_max > 0 else float("nan"),
        "end_stop_frac": float(np.mean(np.asarray(rec["at_end_stop"], dtype=bool))),
    }
