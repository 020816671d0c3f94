r"""One state-space type for plants and linear controllers, continuous or sampled.

A :class:`StateSpace` is ``x' = A x + B w, y = C x + D w`` (``dt = 0``, continuous) or
``x[k+1] = A x[k] + B w[k], y[k] = C x[k] + D w[k]`` (``dt > 0``, sampled every ``dt`` seconds), with named
inputs and outputs so that a reader never decodes a column number: ``ss.b("u")`` is the input column of the
valve voltage, ``ss.c("a_w")`` the output row of the workpiece acceleration. The plant
(:func:`lathe_env.plant.turning.linear_model`) and the linear controllers (``agents.pid.CascadePID.
discrete_state_space``) both speak it, and the analysis (:mod:`lathe_env.analysis`) reads both through it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

__all__ = ["StateSpace", "zero_order_hold"]

FloatArray = NDArray[np.float64]


def zero_order_hold(omega: NDArray[np.float64], Ts: float) -> NDArray[np.complex128]:
    """The zero-order hold of a sampled controller seen from continuous time, ``(1 - e^{-j omega Ts}) /
    (j omega Ts)`` (1 at ``omega = 0``), at each ``omega`` [rad/s] for the sample time ``Ts`` [s]."""
    w = np.atleast_1d(np.asarray(omega, dtype=float))
    return np.asarray(np.where(w > 0, (1 - np.exp(-1j * w * Ts)) / (1j * np.where(w > 0, w, 1.0) * Ts), 1.0))


@dataclass(frozen=True, eq=False)
class StateSpace:
    """``(A, B, C, D, dt)`` with the names of its inputs, outputs and states (units are the caller's, in SI).

    Shapes: ``A`` (n, n), ``B`` (n, m), ``C`` (p, n), ``D`` (p, m). ``dt`` [s]: 0 for continuous time, the
    sample time otherwise. Invalid shapes, non-finite entries, a negative ``dt`` or names that do not match the
    dimensions raise ``ValueError``.
    """

    A: FloatArray
    B: FloatArray
    C: FloatArray
    D: FloatArray
    dt: float = 0.0
    inputs: tuple[str, ...] = ()
    outputs: tuple[str, ...] = ()
    states: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        mats = {}
        for name in ("A", "B", "C", "D"):
            m = np.atleast_2d(np.asarray(getattr(self, name), dtype=np.float64))
            if not np.all(np.isfinite(m)):
                raise ValueError(f"StateSpace.{name} must be finite")
            mats[name] = m
            object.__setattr__(self, name, m)
        n, m_in, p = mats["A"].shape[0], mats["B"].shape[1], mats["C"].shape[0]
        if mats["A"].shape != (n, n) or mats["B"].shape[0] != n or mats["C"].shape[1] != n:
            raise ValueError(
                f"StateSpace shapes do not fit: A {mats['A'].shape}, B {mats['B'].shape}, C {mats['C'].shape}"
            )
        if mats["D"].shape != (p, m_in):
            raise ValueError(f"StateSpace.D must have shape {(p, m_in)}, got {mats['D'].shape}")
        if not (math.isfinite(self.dt) and self.dt >= 0):
            raise ValueError(f"StateSpace.dt must be finite and >= 0 (0: continuous), got {self.dt!r}")
        for attr, size in (("inputs", m_in), ("outputs", p), ("states", n)):
            names = tuple(getattr(self, attr))
            if names and len(names) != size:
                raise ValueError(f"StateSpace.{attr} names {len(names)} signals, the matrices have {size}")
            object.__setattr__(self, attr, names)

    @property
    def n_states(self) -> int:
        """Number of states ``n``."""
        return int(self.A.shape[0])

    @property
    def sampled(self) -> bool:
        """True for a discrete-time system (``dt > 0``)."""
        return self.dt > 0

    def _index(self, names: tuple[str, ...], what: str, name: str) -> int:
        if name not in names:
            raise ValueError(f"no {what} named {name!r}; known: {list(names)}")
        return names.index(name)

    def b(self, name: str) -> FloatArray:
        """The column of ``B`` of the input ``name``, shape (n,)."""
        return np.asarray(self.B[:, self._index(self.inputs, "input", name)])

    def c(self, name: str) -> FloatArray:
        """The row of ``C`` of the output ``name``, shape (n,)."""
        return np.asarray(self.C[self._index(self.outputs, "output", name)])

    def d(self, output: str, input: str) -> float:
        """The feedthrough ``D`` from ``input`` to ``output``."""
        return float(self.D[self._index(self.outputs, "output", output), self._index(self.inputs, "input", input)])

    def state(self, name: str) -> int:
        """The index of the state ``name``."""
        return self._index(self.states, "state", name)

    def transfer(self, z: NDArray[np.complex128]) -> NDArray[np.complex128]:
        """``C (z I - A)^-1 B + D`` at each complex ``z`` (``s`` of a continuous system), shape
        ``(len(z), p, m)``.

        From the eigen-decomposition of ``A`` (a controller of 100-200 states at 10^4-10^5 frequencies: a solve
        per frequency would take seconds), checked against direct solves at 8 of the points; where they differ by
        more than 1e-6 of the largest value, or where ``A`` has no eigenbasis (a defective ``A``: a shift register),
        by direct solves at every point."""
        zz = np.atleast_1d(np.asarray(z, dtype=np.complex128))
        n = self.n_states
        if n == 0:
            return np.broadcast_to(self.D.astype(np.complex128), (zz.size, *self.D.shape)).copy()

        def direct(pts: NDArray[np.complex128]) -> NDArray[np.complex128]:
            out = np.empty((pts.size, *self.D.shape), dtype=np.complex128)
            for k0 in range(0, pts.size, 64):  # batched solves, 64 points at a time (memory)
                zk = pts[k0 : k0 + 64]
                X = np.linalg.solve(
                    zk[:, None, None] * np.eye(n) - self.A, np.broadcast_to(self.B, (zk.size, *self.B.shape))
                )
                out[k0 : k0 + 64] = np.einsum("pi,wim->wpm", self.C, X) + self.D[None]
            return out

        lam, V = np.linalg.eig(self.A)
        try:
            Vb = np.linalg.solve(V, self.B.astype(np.complex128))
        except np.linalg.LinAlgError:  # no eigenbasis (a shift register's Jordan block)
            return direct(zz)
        T = np.einsum("pi,wi,im->wpm", self.C @ V, 1.0 / (zz[:, None] - lam[None, :]), Vb) + self.D[None]
        probe = np.unique(np.linspace(0, zz.size - 1, min(8, zz.size)).astype(int))
        ref = direct(zz[probe])
        if np.max(np.abs(T[probe] - ref)) > 1e-6 * max(float(np.max(np.abs(ref))), 1e-300):
            T = direct(zz)
        return np.asarray(T)
