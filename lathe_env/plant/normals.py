"""Standard normal numbers inside the kernel, one stream per env: the white noise of the cutting force.

Each env keeps one 64-bit state (SplitMix64, Steele, Lea and Flood 2014: a counter through a 64-bit mixing
function, which passes BigCrush), seeded from a :class:`numpy.random.SeedSequence` of the env's seed; its
normals come from the ziggurat of NumPy's ``Generator.standard_normal`` (Marsaglia and Tsang's method with 256
layers, the algorithm and the tables of ``numba.np.random``, the port of NumPy's). An env's numbers depend on its
seed alone, whatever shares its batch and whichever kernel (serial or threaded) steps it.

Why not NumPy's generators: the force noise needs one number per env and physics sub-step; drawing them in NumPy,
one generator per env, cost 10-16 ns a number plus a call per env and block, about a third of the process's time
at 256 envs; here a number costs a few nanoseconds inside the kernel (measured: ``bench/throughput.py``). The
kernel carries an env's state as a value through its sub-steps (:func:`normal_step`) and writes it back once:
read and written through the array at every sub-step, the store and the next load of the same word stood in
every sub-step's way: Turning-v2 ran at 0.80 x of Turning-v1 at 256 envs on one thread, with the
state in a register at 0.86 and 0.88 x (the same-process pair of ``bench/throughput.py``; the same numbers).
"""

from __future__ import annotations

import numba
import numpy as np
from numba.np.random._constants import fi_double, ki_double, wi_double, ziggurat_nor_inv_r, ziggurat_nor_r
from numpy.typing import NDArray

__all__ = ["normal_step", "seed_state", "standard_normal"]

UIntArray = NDArray[np.uint64]

_GAMMA = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11, _S8, _S1 = (np.uint64(k) for k in (30, 27, 31, 11, 8, 1))
_LOW8 = np.uint64(0xFF)
_ONE = np.uint64(1)
_MANT52 = np.uint64(0x000FFFFFFFFFFFFF)
#: 2^-53: a 53-bit integer to a double in [0, 1)
_TO_DOUBLE = 1.0 / 9007199254740992.0
_WI = np.asarray(wi_double, dtype=np.float64)
_KI = np.asarray(ki_double, dtype=np.uint64)
_FI = np.asarray(fi_double, dtype=np.float64)


def seed_state(seed: int | np.random.SeedSequence) -> np.uint64:
    """The 64-bit state of a stream seeded by ``seed`` (through a :class:`numpy.random.SeedSequence`, so that
    nearby seeds give unrelated streams)."""
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    return np.uint64(ss.generate_state(1, np.uint64)[0])


@numba.njit(cache=True, inline="always")
def _mix(z: np.uint64) -> np.uint64:
    """SplitMix64's output function of the counter ``z``."""
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@numba.njit(cache=True, inline="always")
def normal_step(s: np.uint64) -> tuple[float, np.uint64]:
    """A standard normal number from the stream whose state is ``s``, and the state after it (NumPy's ziggurat;
    99 % of the calls take its first branch). The state travels as a value, so that a loop over sub-steps keeps
    it in a register instead of storing and loading it through an array every time."""
    while True:
        s = s + _GAMMA
        r = _mix(s)
        idx = r & _LOW8
        r >>= _S8
        sign = r & _ONE
        rabs = (r >> _S1) & _MANT52
        # (52 bits: converted as a signed integer, one instruction; an unsigned one is several on x86-64)
        x = np.int64(rabs) * _WI[idx]
        if sign & _ONE:
            x = -x
        if rabs < _KI[idx]:
            return x, s
        if idx == 0:
            while True:  # the tail beyond the base layer
                s = s + _GAMMA
                xx = -ziggurat_nor_inv_r * np.log1p(-((_mix(s) >> _S11) * _TO_DOUBLE))
                s = s + _GAMMA
                yy = -np.log1p(-((_mix(s) >> _S11) * _TO_DOUBLE))
                if yy + yy > xx * xx:
                    return (-(ziggurat_nor_r + xx) if (rabs >> _S8) & _ONE else ziggurat_nor_r + xx), s
        else:
            s = s + _GAMMA
            if (_FI[idx - 1] - _FI[idx]) * ((_mix(s) >> _S11) * _TO_DOUBLE) + _FI[idx] < np.exp(-0.5 * x * x):
                return x, s


@numba.njit(cache=True)
def standard_normal(state: UIntArray, e: int, out: NDArray[np.float64]) -> None:
    """Fill ``out`` with the next standard normal numbers of stream ``e`` (the kernel's numbers, from Python)."""
    s = state[e]
    for i in range(out.shape[0]):
        out[i], s = normal_step(s)
    state[e] = s
