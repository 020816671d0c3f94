"""The measures of a vibration record, one implementation each: used by the scores, the stability maps and the
figures alike (so a growth rate in a table and in a plot are the same number).

All take the vibration ``v = d - d_eq`` [m] (or its mean square) sampled every ``dt`` seconds along axis 0;
trailing axes are a batch of runs.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["dominant_frequency", "envelope", "growth_fit", "growth_rate", "peak", "rms", "settling_time"]

FloatArray = NDArray[np.float64]


def rms(v: ArrayLike) -> FloatArray | float:
    """Root mean square over axis 0 (same unit as ``v``)."""
    a = np.asarray(v, dtype=float)
    r = np.sqrt(np.mean(a * a, axis=0))
    return float(r) if np.ndim(r) == 0 else r


def peak(v: ArrayLike) -> FloatArray | float:
    """Largest ``|v|`` over axis 0."""
    r = np.max(np.abs(np.asarray(v, dtype=float)), axis=0)
    return float(r) if np.ndim(r) == 0 else r


def growth_fit(msv: ArrayLike, dt: float, *, window: float = 0.02, skip: float = 0.5) -> tuple[FloatArray, FloatArray]:
    """Exponential growth rate ``sigma`` [1/s] of a vibration from its mean-square samples ``msv`` (n_steps, ...)
    and its standard error [1/s].

    The RMS over windows of ``window`` seconds (longer than a chatter period) is fitted by ``exp(sigma t)`` by
    least squares on its logarithm, after the first ``skip`` seconds (the entry transient of the non-critical
    modes). ``sigma > 0``: chatter grows; ``sigma < 0``: it decays. The standard error is the fit's, from its
    residuals (``s / sqrt(sum (t - t_mean)^2)``): a flat noise floor's windows scatter, and their slope is zero
    within it, while chatter's is many standard errors above zero. Works on trailing batch axes.
    """
    m = np.asarray(msv, dtype=float)
    w = max(1, round(window / dt))
    n = (m.shape[0] // w) * w
    if n < 3 * w:
        raise ValueError(f"need at least 3 windows of {window} s, got {m.shape[0] * dt:.3g} s")
    r = np.sqrt(m[:n].reshape(n // w, w, *m.shape[1:]).mean(axis=1))
    t = (np.arange(n // w) + 0.5) * w * dt
    sel = t > skip
    k = int(sel.sum())
    if k < 3:
        raise ValueError(f"skip = {skip} s leaves fewer than 3 windows")
    logr = np.log(np.maximum(r[sel], 1e-300)).reshape(k, -1)
    ts = t[sel]
    (slope, icpt) = np.polyfit(ts, logr, 1)
    resid = logr - (slope[None, :] * ts[:, None] + icpt[None, :])
    stderr = np.sqrt(np.sum(resid**2, axis=0) / (k - 2) / np.sum((ts - ts.mean()) ** 2))
    return np.asarray(slope.reshape(m.shape[1:])), np.asarray(stderr.reshape(m.shape[1:]))


def growth_rate(msv: ArrayLike, dt: float, *, window: float = 0.02, skip: float = 0.5) -> FloatArray:
    """Exponential growth rate [1/s] of a vibration from its mean-square samples ``msv`` (n_steps, ...): the
    slope of :func:`growth_fit` (see there)."""
    return growth_fit(msv, dt, window=window, skip=skip)[0]


def envelope(t: ArrayLike, v: ArrayLike, window_s: float = 0.01) -> tuple[FloatArray, FloatArray]:
    """Peak ``|v|`` in consecutive windows of ``window_s`` seconds, and the window centres [s] (for plots)."""
    ta, va = np.asarray(t, dtype=float), np.asarray(v, dtype=float)
    dt = float(ta[1] - ta[0]) if len(ta) > 1 else window_s
    n = max(1, round(window_s / dt))
    m = len(ta) // n
    peaks = np.abs(va[: m * n]).reshape(m, n).max(axis=1)
    return ta[: m * n].reshape(m, n).mean(axis=1), peaks


def dominant_frequency(v: ArrayLike, dt: float, *, n_fft: int | None = None) -> FloatArray | float:
    """Frequency [Hz] of the largest spectral peak of ``v`` along axis 0, the mean removed, DC left out.

    ``n_fft`` zero-pads the record (``1 << 16`` reads a 0.5 s peak to about 0.03 Hz instead of ``1/T``); by
    default the record's own length. NaN for fewer than 8 samples.
    """
    a = np.asarray(v, dtype=float)
    if a.shape[0] < 8:
        return math.nan if a.ndim == 1 else np.full(a.shape[1:], np.nan)
    nf = a.shape[0] if n_fft is None else max(int(n_fft), a.shape[0])
    spec = np.abs(np.fft.rfft(a - a.mean(axis=0), nf, axis=0))
    freqs = np.fft.rfftfreq(nf, dt)
    f = freqs[np.argmax(spec[1:], axis=0) + 1]
    return float(f) if np.ndim(f) == 0 else np.asarray(f)


def settling_time(v: ArrayLike, dt: float, *, window_s: float = 0.01, fraction: float = 0.1) -> float:
    """The end [s] of the last window of ``window_s`` whose RMS exceeds ``fraction`` of the largest window RMS
    of the record; the record's length when the vibration never settles (its last window is still above)."""
    a = np.asarray(v, dtype=float)
    n = a.shape[0]
    w = max(1, round(window_s / dt))
    nw = n // w
    win = np.sqrt(np.mean(a[: nw * w].reshape(nw, w) ** 2, axis=1)) if nw else np.sqrt(np.mean(a**2, keepdims=True))
    above = np.flatnonzero(win > fraction * win.max()) if win.max() > 0 else np.array([], dtype=int)
    return float(n * dt if above.size == 0 or above[-1] == win.size - 1 else (above[-1] + 1) * w * dt)
