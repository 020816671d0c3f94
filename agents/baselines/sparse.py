"""A batch of sparse matrices times a batch of vectors, ``out[e] = A_e x[e]``, for the LQG's filter on many envs.

The LQG's fused filter matrix ``F (I - M H)`` (:meth:`agents.baselines.lqg.LQGDesign.fused`) is mostly the delay
line's shift: at 1000 rpm 881 of its 139 x 139 entries are non-zero (4.6 %). The dense batched product reads every
entry of every env at every step (155 kB an env, memory-bound: 9 ms a step for 576 envs), the sparse one only the
non-zero ones (:func:`coo_matvec`, compiled: about 20 x less memory). Each env keeps its own pattern (speeds differ
in their delay, positions in their bar), padded to the batch's largest with zeros.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = ["CooStack", "coo_matvec"]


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
def _matvec(rows: NDArray[np.int64], cols: NDArray[np.int64], vals: NDArray[np.float64], x: NDArray[np.float64],
            out: NDArray[np.float64]) -> None:  # fmt: skip
    for e in range(vals.shape[0]):
        for j in range(vals.shape[1]):
            out[e, rows[e, j]] += vals[e, j] * x[e, cols[e, j]]


def coo_matvec(a: CooStack, x: NDArray[np.float64]) -> NDArray[np.float64]:
    """``out[e] = A_e x[e]`` for the stack ``a`` and ``x`` of shape ``(n, size)``."""
    out = np.zeros((a.vals.shape[0], a.size))
    _matvec(a.rows, a.cols, a.vals, np.ascontiguousarray(x, dtype=np.float64), out)
    return out
