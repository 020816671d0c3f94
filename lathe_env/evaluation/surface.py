r"""The part the tool leaves: roundness and waviness around the circumference, roughness along the axis.

Input: the surface height ``s(t)`` [m] the tool leaves (``info["surface"]``: ``min(d, s(t - tau) + a0)``, the
relative tool-workpiece position where the tool cut, outward positive: material left standing), sampled at the
control rate, the spindle period ``tau = 60 / rpm``, the feed ``f = a0`` [m/rev] and the nose radius ``r_eps``.

* **Around the circumference** (a section of the part, one revolution of ``s``): the least-squares circle is
  removed (the mean and the once-per-revolution harmonic: size and eccentricity, not form; ISO 12181's LSCI), and
  what is left gives the **roundness** (peak to valley, RONt) and the **waviness** (its RMS) of that section. Both
  are the mean over the whole revolutions of the window.
* **Along the axis** (a generatrix at one angle): pass ``k`` of the tool tip at axial position ``y_k = k f`` leaves
  the nose's arc at the height ``s_k`` it cut there; the material left at ``y`` is the lowest of those arcs::

      z(y) = min_k [ s_k + r_eps - sqrt(r_eps^2 - (y - y_k)^2) ]

  with ``s_k = s(t_0 + (k + phi) tau)`` (linear interpolation of the samples) at the angle ``phi`` of the
  revolution. **Ra** is the mean ``|z - mean z|`` and **Rz** the mean over sampling lengths of the peak to valley
  (ISO 4287 / 4288: five sampling lengths of 0.8 mm for Ra 0.1-2 um, here as many whole ones as the window holds,
  the whole profile when it is shorter; no profile filter: the window is a few millimetres), both the mean over
  :data:`N_ANGLES` generatrices. A cut without vibration leaves the kinematic feed marks, ``Ra = 4 f^2 /
  (9 sqrt(3) 8 r_eps)`` for the parabola the arc is near its tip, about the textbook ``f^2 / (32 r_eps)``.

All results in micrometres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["N_ANGLES", "SAMPLING_LENGTH", "SurfaceMetrics", "kinematic_ra", "surface_metrics"]

FloatArray = NDArray[np.float64]

#: Generatrices (angles) the axial profile is taken at.
N_ANGLES = 16
#: The roughness sampling length [m] (ISO 4288 for Ra 0.1-2 um, periodic profiles of 0.04-0.13 mm spacing ... 0.8 mm).
SAMPLING_LENGTH = 0.8e-3
#: Points of the axial profile per feed.
_POINTS_PER_FEED = 64


@dataclass(frozen=True)
class SurfaceMetrics:
    """What a machinist measures on the part [um] (module docstring)."""

    roundness_um: float
    waviness_um: float
    ra_um: float
    rz_um: float


def kinematic_ra(feed: float, r_eps: float) -> float:
    """Ra [m] of the ideal feed marks: the textbook ``f^2 / (32 r_eps)`` (the exact value for the parabolic tip,
    ``f^2 / (18 sqrt(3) r_eps)``, is 2.6 % above it)."""
    return feed**2 / (32.0 * r_eps)


def _sections(s: FloatArray, dt: float, tau: float) -> list[FloatArray]:
    """The whole revolutions of ``s`` (from its end backwards), each as ``(angle [rad], height)`` samples."""
    per_rev = tau / dt
    n_rev = int(len(s) * dt / tau)
    out = []
    for k in range(n_rev):
        lo = len(s) - math.floor((k + 1) * per_rev)
        hi = len(s) - math.floor(k * per_rev)
        out.append(s[lo:hi])
    return out


def _roundness(s: FloatArray, dt: float, tau: float) -> tuple[float, float]:
    """Mean peak-to-valley and RMS [m] of the revolutions of ``s`` about their least-squares circles."""
    pv, rms = [], []
    for sec in _sections(s, dt, tau):
        if len(sec) < 4:
            continue
        theta = 2.0 * math.pi * np.arange(len(sec)) * dt / tau
        basis = np.column_stack([np.ones_like(theta), np.cos(theta), np.sin(theta)])
        resid = sec - basis @ np.linalg.lstsq(basis, sec, rcond=None)[0]
        pv.append(float(np.ptp(resid)))
        rms.append(float(np.sqrt(np.mean(resid**2))))
    if not pv:
        return math.nan, math.nan
    return float(np.mean(pv)), float(np.mean(rms))


def _axial_profile(heights: FloatArray, feed: float, r_eps: float) -> FloatArray:
    """``z(y)`` [m] over the passes' span (the first and last half feed left out: one side has no neighbour)."""
    n = len(heights)
    y = np.arange(_POINTS_PER_FEED * (n - 1) + 1) * (feed / _POINTS_PER_FEED)
    z = np.full(y.shape, np.inf)
    reach = min(r_eps, 3.0 * feed)  # arcs further away than a few feeds are far above the nearest ones
    for k, sk in enumerate(heights):
        dy = y - k * feed
        near = np.abs(dy) < reach
        z[near] = np.minimum(z[near], sk + r_eps - np.sqrt(r_eps**2 - dy[near] ** 2))
    keep = (y >= 0.5 * feed) & (y <= (n - 1.5) * feed)
    return z[keep]


def _roughness(z: FloatArray, dy: float) -> tuple[float, float]:
    """Ra and Rz [m] of the profile ``z`` sampled every ``dy`` [m]."""
    ra = float(np.mean(np.abs(z - np.mean(z))))
    per = round(SAMPLING_LENGTH / dy)
    n_len = len(z) // per
    if n_len < 1:
        return ra, float(np.ptp(z))
    rz = float(np.mean([np.ptp(z[i * per : (i + 1) * per]) for i in range(n_len)]))
    return ra, rz


def surface_metrics(s: ArrayLike, dt: float, tau: float, feed: float, r_eps: float) -> SurfaceMetrics:
    """Roundness, waviness, Ra and Rz [um] of the surface ``s`` [m] sampled every ``dt`` [s] (module docstring);
    ``tau`` the spindle period [s], ``feed`` [m/rev], ``r_eps`` the nose radius [m]. NaN where the window holds
    too few revolutions (one for the roundness, four for the roughness)."""
    sa = np.asarray(s, dtype=float)
    if sa.ndim != 1:
        raise ValueError(f"the surface must be one run's samples (1-D), got shape {sa.shape}")
    for name, v in (("dt", dt), ("tau", tau), ("feed", feed), ("r_eps", r_eps)):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be finite and > 0, got {v!r}")
    if not np.all(np.isfinite(sa)):
        return SurfaceMetrics(math.nan, math.nan, math.nan, math.nan)
    rnd, wav = _roundness(sa, dt, tau)
    n_rev = int(len(sa) * dt / tau)
    ra = rz = math.nan
    if n_rev >= 4:
        t = np.arange(len(sa)) * dt
        t0 = t[-1] - n_rev * tau
        ras, rzs = [], []
        for phi in np.arange(N_ANGLES) / N_ANGLES:
            heights = np.interp(t0 + (np.arange(n_rev) + phi) * tau, t, sa)
            ra_k, rz_k = _roughness(_axial_profile(heights, feed, r_eps), feed / _POINTS_PER_FEED)
            ras.append(ra_k)
            rzs.append(rz_k)
        ra, rz = float(np.mean(ras)), float(np.mean(rzs))
    return SurfaceMetrics(rnd * 1e6, wav * 1e6, ra * 1e6, rz * 1e6)
