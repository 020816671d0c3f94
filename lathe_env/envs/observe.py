r"""Observations and sensor noise of ``n`` envs, built from the rig's channels (:class:`lathe_env.plant.rig.Rig`).

:class:`Observer` resolves a rig's observation layout once for a batch: for ``"measured"``, each channel's
source (a column of the core's output, a state, or the action just sent), its scale per env and its noise column;
for ``"full"``, each column's kind, states and scale per env. Its numba functions (:func:`observe_measured`,
:func:`observe_full`) write the observations; :func:`lathe_env.envs.batch.EnvBatch` calls them after each core step
(and, on rows of one env, at its reset). Nothing here knows which rig it observes.

Measured (newest first, ``C`` channels a step)::

    obs[j C + c] = (signal_c(t - j) + noise_c) / scale_c          j = 0 .. history - 1

the history shifted by one block per step and only the new block clipped to ``+-OBS_BOUND`` (the older ones were
when they were new: the same numbers as clipping the whole history again, 6 x faster, measured). Full: each column
``value / scale`` (:class:`~lathe_env.plant.rig.StateColumn`), then with ``full_action_history`` the actions of the
last ``history`` steps, newest first, all clipped.

The sensor noise of a whole episode is drawn at reset (``rng.normal(size=(steps + 1, n_noisy)) * sigma``, one
column per noisy channel in channel order), so the draws of an env depend on its generator only.
"""

from __future__ import annotations

from collections.abc import Sequence

import numba
import numpy as np
from numpy.typing import NDArray

from lathe_env.params import TurningParams
from lathe_env.plant.columns import out_columns
from lathe_env.plant.rig import COLUMN_CODES, OBS_BOUND, SOURCE_CODES, Rig
from lathe_env.plant.rules import Plant

__all__ = ["Observer", "observe_full", "observe_measured"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

# the source and column codes as module ints (numba reads globals as compile-time constants)
_SRC_OUTPUT, _SRC_STATE = SOURCE_CODES["output"], SOURCE_CODES["state"]
_COL_DEVIATION, _COL_RELATIVE, _COL_RAW = COLUMN_CODES["deviation"], COLUMN_CODES["relative"], COLUMN_CODES["raw"]
_COL_SURFACE = COLUMN_CODES["surface"]


@numba.njit(cache=True, inline="always")
def observe_measured(
    e: int,
    obs: FloatArray,
    obs32: NDArray[np.float32],
    x: FloatArray,
    out: FloatArray,
    act: float,
    src: IntArray,
    idx: IntArray,
    noise_col: IntArray,
    scale: FloatArray,
    noise: FloatArray,
    row: int,
) -> None:
    """Shift env ``e``'s measured history by one block (newest first) and put the channels now in front.

    Channel ``c`` reads ``out[e, idx[c]]`` (``src[c] = 0``), ``x[e, idx[c]]`` (``1``) or ``act`` (``2``), adds
    ``noise[row, e, noise_col[c]]`` when ``noise_col[c] >= 0``, and is divided by ``scale[e, c]``; the new block is
    written clipped to ``obs32``."""
    n_ch = src.shape[0]
    for j in range(obs.shape[1] - 1, n_ch - 1, -1):
        obs[e, j] = obs[e, j - n_ch]
        obs32[e, j] = obs32[e, j - n_ch]
    for c in range(n_ch):
        k = src[c]
        if k == _SRC_OUTPUT:
            v = out[e, idx[c]]
        elif k == _SRC_STATE:
            v = x[e, idx[c]]
        else:
            v = act
        q = noise_col[c]
        if q >= 0:
            v = v + noise[row, e, q]
        v = v / scale[e, c]
        obs[e, c] = v
        obs32[e, c] = min(max(v, -OBS_BOUND), OBS_BOUND)


@numba.njit(cache=True)
def observe_full(
    obs: FloatArray,
    obs32: NDArray[np.float32],
    x: FloatArray,
    x_eq: FloatArray,
    s_del: FloatArray,
    d_eq: FloatArray,
    play: FloatArray,
    act: FloatArray,
    kind: IntArray,
    col_a: IntArray,
    col_b: IntArray,
    scale: FloatArray,
    action_history: bool,
) -> None:
    """Every env's full observation: column ``c`` by ``kind[c]`` (:data:`lathe_env.plant.rig.COLUMN_CODES`;
    ``col_a[c] < 0``: the plant has no such state, 0) divided by ``scale[e, c]``; with ``action_history`` the
    actions after them shifted by one and ``act[e]`` put first; all written clipped to ``obs32``.

    Column by column over the envs, so that each column's kind is read once (env by env with a branch per
    column, the 13 columns of the ideal rig took 40 instead of 33 us for 256 envs, measured)."""
    n = x.shape[0]
    n_fixed = kind.shape[0]
    if action_history:
        for e in range(n):
            for j in range(obs.shape[1] - 1, n_fixed, -1):
                obs[e, j] = obs[e, j - 1]
            obs[e, n_fixed] = act[e]
    for c in range(n_fixed):
        k = kind[c]
        a = col_a[c]
        b = col_b[c]
        if (k == _COL_DEVIATION or k == _COL_RAW) and a < 0:
            for e in range(n):
                obs[e, c] = 0.0
        elif k == _COL_DEVIATION:
            for e in range(n):
                obs[e, c] = (x[e, a] - x_eq[e, a]) / scale[e, c]
        elif k == _COL_RELATIVE:
            for e in range(n):
                obs[e, c] = (x[e, a] - x[e, b]) / scale[e, c]
        elif k == _COL_RAW:
            for e in range(n):
                obs[e, c] = x[e, a] / scale[e, c]
        elif k == _COL_SURFACE:
            for e in range(n):
                obs[e, c] = (s_del[e] - d_eq[e]) / scale[e, c]
        else:
            for e in range(n):
                obs[e, c] = play[e] / scale[e, c]
    for e in range(n):
        for j in range(obs.shape[1]):
            obs32[e, j] = min(max(obs[e, j], -OBS_BOUND), OBS_BOUND)


class Observer:
    """A rig's observation layout ``obs`` (``"measured"`` or ``"full"``) resolved for a batch of ``n`` envs on
    ``plant`` (the indices of the channels' sources and the full columns' states; the scales per env,
    :meth:`set_scales`)."""

    def __init__(self, rig: Rig, plant: Plant, params: TurningParams, obs: str, n: int) -> None:
        self.rig = rig
        self.measured = obs == "measured"
        cols = out_columns(plant, params)
        states = plant.state_names
        ch = rig.sensors
        #: measured channels: source code, index into the output columns or the states, noise column (-1: none)
        self.src = np.array([SOURCE_CODES[c.source] for c in ch], dtype=np.int64)
        self.idx = np.zeros(len(ch), dtype=np.int64)
        self.noise_col = np.full(len(ch), -1, dtype=np.int64)
        q = 0
        for j, c in enumerate(ch):
            if c.source == "output":
                self.idx[j] = cols.index(c.ref)
            elif c.source == "state":
                self.idx[j] = states.index(c.ref)
            if c.noise is not None:
                self.noise_col[j] = q
                q += 1
        #: the noisy channels' ``params.sensor`` fields (the noise draws' columns)
        self.noise_fields = rig.noise_fields
        #: the probes to read at a reset (its measurement of t = 0 is not in the last step's output)
        self.probe_names = tuple(c.ref if c.source == "output" else "" for c in ch)
        full = rig.full
        self.kind = np.array([COLUMN_CODES[c.kind] for c in full], dtype=np.int64)
        self.col_a = np.array([states.index(c.a) if c.a in states else -1 for c in full], dtype=np.int64)
        self.col_b = np.array([states.index(c.b) if c.b in states else -1 for c in full], dtype=np.int64)
        for col, a, b in zip(full, self.col_a, self.col_b, strict=True):
            if col.kind == "relative" and (a < 0 or b < 0):
                raise ValueError(f"rig {rig.name}: full column {col.name} needs states {col.a!r} and {col.b!r}")
        self.action_history = rig.full_action_history
        self.channel_scale = np.zeros((n, len(ch)))
        # a reset's measurement of t = 0 in the output columns the channels read (the last step's are not it)
        self._out_now = np.zeros((n, int(self.idx.max()) + 1))
        self._noise_now = np.zeros((1, n, len(self.noise_fields)))
        self.full_scale = np.zeros((n, len(full)))

    @property
    def n_noise(self) -> int:
        """Number of noisy channels (columns of the noise draws)."""
        return len(self.noise_fields)

    def set_scales(self, e: int, p: TurningParams) -> None:
        """Env ``e``'s channel and column scales for its parameters ``p``."""
        self.channel_scale[e] = self.rig.channel_scales(p)
        self.full_scale[e] = self.rig.full_scales(p)

    def draw_noise(self, p: TurningParams, rng: np.random.Generator, steps: int) -> FloatArray:
        """The sensor noise of an episode of ``steps`` rows: ``(steps, n_noise)``, each column the noisy channel's
        standard deviation (``params.sensor``) times a standard normal draw (zeros, and no draw, when all are 0)."""
        sigma = np.array([getattr(p.sensor, f) for f in self.noise_fields])
        nn = self.n_noise
        return rng.normal(size=(steps, nn)) * sigma if np.any(sigma > 0) else np.zeros((steps, nn))

    def reset_measured(
        self, e: int, obs: FloatArray, obs32: NDArray[np.float32], x: FloatArray, probes: Sequence[float],
        history: int, first_noise: FloatArray,
    ) -> None:  # fmt: skip
        """Fill env ``e``'s measured history with its first measurement (the probes now, ``probes`` in channel
        order; action 0) and the episode's first noise draws ``first_noise`` ``(n_noise,)``."""
        out_now = self._out_now
        self._noise_now[0, e] = first_noise
        for j, v in enumerate(probes):
            if self.src[j] == _SRC_OUTPUT:
                out_now[e, self.idx[j]] = v
        for _ in range(history):
            observe_measured(
                e, obs, obs32, x, out_now, 0.0, self.src, self.idx, self.noise_col, self.channel_scale,
                self._noise_now, 0,
            )  # fmt: skip
