"""The LQG's filter step on many envs at once, its big matrix ``A_e`` sparse (``out[e] = A_e x[e] + ...``).

The LQG's fused filter matrix ``F (I - M H)`` (:meth:`agents.baselines.lqg.LQGDesign.fused`) is mostly the delay
line's shift: at 1000 rpm 881 of its 139 x 139 entries are non-zero (4.6 %). The dense batched product reads every
entry of every env at every step (155 kB an env, memory-bound: 9 ms a step for 576 envs), the sparse one only the
non-zero ones (:func:`filter_step`, compiled: about 20 x less memory, and the filter's other products in the same
pass). Each env keeps its own pattern (speeds differ in their delay, positions in their bar), padded to the
batch's largest with zeros.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = ["CooStack", "filter_step"]


@dataclass(frozen=True)
class CooStack:
    """The non-zero entries of ``n`` matrices, each padded to ``k`` entries (padding: value 0 at row 0, col 0)."""

    rows: NDArray[np.int64]  #: (n, k)
    cols: NDArray[np.int64]  #: (n, k)
    vals: NDArray[np.float64]  #: (n, k)
    size: int  #: rows of the product (the largest matrix's)

    @classmethod
    def of(cls, mats: Sequence[NDArray[np.float64]], size: int) -> CooStack:
        """The stack of ``mats`` (square, at most ``size`` rows each)."""
        nz = [np.nonzero(m) for m in mats]
        k = max(1, max(len(r) for r, _ in nz))
        rows, cols = np.zeros((len(mats), k), np.int64), np.zeros((len(mats), k), np.int64)
        vals = np.zeros((len(mats), k))
        for e, (m, (r, c)) in enumerate(zip(mats, nz, strict=True)):
            rows[e, : len(r)], cols[e, : len(r)], vals[e, : len(r)] = r, c, m[r, c]
        return cls(rows, cols, vals, size)


@njit(cache=True)
def _filter_step(rows: NDArray[np.int64], cols: NDArray[np.int64], vals: NDArray[np.float64],
                 FM: NDArray[np.float64], G: NDArray[np.float64], KA1: NDArray[np.float64], KM: NDArray[np.float64],
                 zp: NDArray[np.float64], y: NDArray[np.float64], u_max: float, u: NDArray[np.float64],
                 out: NDArray[np.float64]) -> None:  # fmt: skip
    n, N = zp.shape
    p = y.shape[1]
    for e in range(n):
        s = 0.0
        for i in range(N):
            s += KA1[e, i] * zp[e, i]
        for j in range(p):
            s += KM[e, j] * y[e, j]
        ue = min(max(-s, -u_max), u_max)
        u[e] = ue
        for i in range(N):
            acc = G[e, i] * ue
            for j in range(p):
                acc += FM[e, i, j] * y[e, j]
            out[e, i] = acc
        for k in range(vals.shape[1]):
            out[e, rows[e, k]] += vals[e, k] * zp[e, cols[e, k]]


def filter_step(
    FA1: CooStack,
    FM: NDArray[np.float64],
    G: NDArray[np.float64],
    KA1: NDArray[np.float64],
    KM: NDArray[np.float64],
    zp: NDArray[np.float64],
    y: NDArray[np.float64],
    u_max: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """One step of the LQG's fused filter on every env (:meth:`agents.baselines.lqg.LQG.predict`), in one
    compiled pass that reads each env's matrices once: the voltage ``u = clip(-(K A1 z + K M y), -u_max, u_max)``
    [V] and the next prior ``z+ = F A1 z + F M y + G u``, with ``F A1`` sparse (``FA1``) and the rest dense
    (``FM`` (n, N, p), ``G``, ``KA1`` (n, N), ``KM`` (n, p)); ``zp`` (n, N) the prior, ``y`` (n, p) the
    sensors."""
    n = zp.shape[0]
    u, out = np.empty(n), np.empty((n, FA1.size))
    _filter_step(FA1.rows, FA1.cols, FA1.vals, FM, G, KA1, KM, np.ascontiguousarray(zp, dtype=np.float64),
                 np.ascontiguousarray(y, dtype=np.float64), float(u_max), u, out)  # fmt: skip
    return u, out
