"""The discrete algebraic Riccati equation of the LQG's designs (:func:`agents.baselines.lqg.design`): the
regulator's and the Kalman filter's, ``X = A' X A - A' X B (R + B' X B)^-1 B' X A + Q``, by scipy's generalized
Schur method or the structure-preserving doubling algorithm (:data:`SOLVERS`)."""

from __future__ import annotations

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

__all__ = ["SOLVERS", "dare"]

FloatArray = NDArray[np.float64]

#: The Riccati solvers of :func:`agents.baselines.lqg.design`: scipy's generalized Schur method (the shipped
#: results' designs), or the structure-preserving doubling algorithm first (8-10 x faster at the 100-140 states
#: of a pass at 1000-2500 rpm, measured; the two agree to a few 1e-6 of the solution, within the Schur method's
#: own rounding on this ill-conditioned pencil), falling back to the Schur method where it does not converge.
SOLVERS = ("schur", "doubling")

#: The doubling-first solver keeps the doubling solution when its relative residual ``|A'XA - A'XB(R + B'XB)^-1
#: B'XA + Q - X| / (|Q| + |A'XA|)`` is at most this and its loop is stable (the Schur method's fallback keeps
#: 1e-9, as the shipped results were designed). Measured on v2's regulator designs at 1000-2500 rpm, 150-700 mm:
#: the doubling residual is 2e-11 to 1e-7, the Schur method's on the same equations 5e-7 to 3e-5, so the old
#: bound of 1e-9 sent one design in six to a solver 8 x slower that solves it worse.
DOUBLING_RESIDUAL = 1e-6


def _doubling(
    A: FloatArray, B: FloatArray, Q: FloatArray, R: FloatArray, tol: float = 1e-9, stabilising: bool = False
) -> FloatArray | None:
    """The structure-preserving doubling algorithm (Chu, Fan, Lin, Wang 2004: quadratically convergent, no
    eigenvalue ordering) for :func:`dare`'s equation; ``None`` unless its relative residual is at most ``tol``
    and, with ``stabilising``, the loop ``A - B K`` it gives has all its poles inside the unit circle (a
    condition with no stabilising solution can still leave a small residual)."""
    n = A.shape[0]
    Ak, Gk, Hk = A.copy(), B @ np.linalg.solve(R, B.T), Q.copy()
    for _ in range(100):
        Winv = np.linalg.inv(np.eye(n) + Gk @ Hk)
        AW = Ak @ Winv
        Ak, Gk, Hn = AW @ Ak, Gk + AW @ Gk @ Ak.T, Hk + Ak.T @ Hk @ Winv @ Ak
        done = np.linalg.norm(Hn - Hk) <= 1e-13 * np.linalg.norm(Hn)
        Hk = 0.5 * (Hn + Hn.T)
        if done:
            break
    X = Hk
    res = A.T @ X @ A - A.T @ X @ B @ np.linalg.solve(R + B.T @ X @ B, B.T @ X @ A) + Q - X
    if not np.all(np.isfinite(X)) or not np.linalg.norm(res) <= tol * (np.linalg.norm(Q) + np.linalg.norm(A.T @ X @ A)):
        return None
    if stabilising:
        K = np.linalg.solve(R + B.T @ X @ B, B.T @ X @ A)
        if not np.max(np.abs(np.linalg.eigvals(A - B @ K))) < 1.0:
            return None
    return np.asarray(X)


def dare(A: FloatArray, B: FloatArray, Q: FloatArray, R: FloatArray, solver: str = "schur") -> FloatArray:
    """The stabilising solution ``X`` of ``X = A' X A - A' X B (R + B' X B)^-1 B' X A + Q``.

    ``solver="schur"``: scipy's generalized-Schur solver first; where it gives up on an ill-conditioned pencil (a
    few of the Kalman filter's designs: the 100-sample delay line puts many eigenvalues near the origin), the
    doubling algorithm (:func:`_doubling`). ``solver="doubling"``: the other way round (:data:`SOLVERS`)."""
    if solver not in SOLVERS:
        raise ValueError(f"solver must be one of {SOLVERS}, got {solver!r}")
    if solver == "doubling":
        X = _doubling(A, B, Q, R, DOUBLING_RESIDUAL, stabilising=True)
        if X is not None:
            return X
    try:
        return np.asarray(scipy.linalg.solve_discrete_are(A, B, Q, R))
    except (ValueError, np.linalg.LinAlgError):
        pass
    X = _doubling(A, B, Q, R)
    if X is None:
        raise ValueError("the Riccati equation of the LQG design did not converge")
    return X
