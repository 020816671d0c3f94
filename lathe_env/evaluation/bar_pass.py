"""A whole pass along the bar: where a policy cuts without chatter and where chatter starts.

The tool travels the bar's working length at the real feed (``cut.a0`` [m/rev] x ``rpm / 60``: 2.5 mm/s at
0.1 mm/rev and 1500 rpm, so a 0.9 m pass is 360 s of cutting) while the workpiece under it changes
(:mod:`lathe_env.workpiece`; the env's ``traverse`` option, the plant of each ``traverse_bin`` of position).
:func:`simulate_pass` cuts the pass in ``segments`` pieces run side by side on one vector env, each from steady
cutting at its first position with a ``perturbation`` kick (``segments=1``: the whole pass as one continuous
episode from its first position). Along the pass the vibration RMS is taken over windows of ``window`` metres;
a window chatters when its RMS exceeds :data:`lathe_env.evaluation.scoring.CHATTER_RMS_UM` (the benchmark's
floor between a closed loop's noise and chatter) or when its segment already ended at the damage limit.

Segments restart from steady cutting, so a segment after a chattering one is not carried into chatter by it:
the chatter-free fraction is that of the positions where the cut is stable on its own (what a machinist can
reach by choosing where to start a cut); ``segments=1`` gives the continuous pass, in which chatter once
started may persist into positions that are stable.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from lathe_env.envs.config import EnvConfig
from lathe_env.evaluation.rollout import Policy, policy_env_config, progress_bar, run_lockstep
from lathe_env.evaluation.scoring import CHATTER_RMS_UM
from lathe_env.params import TurningParams

__all__ = ["PassResult", "runs_of", "simulate_pass"]


def runs_of(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """The ``[start, stop)`` index ranges of the runs of True in ``mask`` (the chattering stretches of a pass)."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], np.asarray(mask, dtype=int), [0]])))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


@dataclass(frozen=True)
class PassResult:
    """One simulated pass (:func:`simulate_pass`); arrays per window of the pass, in order of position."""

    #: window edges [m from the tailstock end], (n_windows + 1,)
    edges: NDArray[np.float64]
    #: vibration RMS in each window [um] (NaN where the segment had ended before it)
    rms_um: NDArray[np.float64]
    #: the window chatters (RMS above the floor, or its segment ended at the damage limit before or in it)
    chatter: NDArray[np.bool_]
    #: the first position of each segment [m]
    segment_starts: NDArray[np.float64]
    #: the cutting condition: width of cut [m], spindle speed [1/min], feed speed [m/s]
    b0: float
    rpm: float
    feed_speed: float
    #: wall time of the simulation [s]
    wall_s: float

    @property
    def positions(self) -> NDArray[np.float64]:
        """The centre of each window [m from the tailstock end]."""
        return np.asarray(0.5 * (self.edges[:-1] + self.edges[1:]))

    @property
    def chatter_free_fraction(self) -> float:
        """The fraction of the pass's length cut without chatter."""
        w = np.diff(self.edges)
        return float(np.sum(w[~self.chatter]) / np.sum(w))

    @property
    def chatter_starts(self) -> float | None:
        """The start [m from the tailstock end] of the first chattering window; ``None`` if none chatters."""
        hit = np.flatnonzero(self.chatter)
        return None if hit.size == 0 else float(self.edges[hit[0]])

    def summary(self) -> str:
        """One line: condition, chatter-free fraction, where chatter starts, wall time."""
        where = "nowhere" if self.chatter_starts is None else f"at {self.chatter_starts * 1e3:.0f} mm"
        return (
            f"b0 {self.b0 * 1e3:.3g} mm, {self.rpm:.0f} rpm: {100 * self.chatter_free_fraction:.1f} % of the pass "
            f"({self.edges[0] * 1e3:.0f}-{self.edges[-1] * 1e3:.0f} mm) chatter-free, chatter starts {where} "
            f"({len(self.segment_starts)} segments, {self.wall_s:.1f} s)"
        )


def simulate_pass(
    policy: Policy,
    params: TurningParams,
    *,
    b0: float | None = None,
    rpm: float | None = None,
    segments: int = 36,
    window: float = 2e-3,
    perturbation: float = 1e-6,
    seed: int = 0,
    env_kwargs: EnvConfig | Mapping[str, Any] | None = None,
    progress: bool = False,
) -> PassResult:
    """Cut the bar's working length (``params.bar.working_range``) at ``(b0, rpm)`` (default: ``params.cut``'s)
    with ``policy``, in ``segments`` pieces side by side (module docstring); windows of ``window`` metres.

    ``env_kwargs`` are the policy's env options (its observation, action scale), by default its own (its
    ``env_kwargs``; a caller's other value of one of those is a ``ValueError``:
    :func:`~lathe_env.evaluation.rollout.policy_env_config`); ``start``, ``position`` and the traverse are set
    here. Deterministic for a given ``seed`` (sensor noise of segment ``k``: ``seed + k``).
    """
    own = policy_env_config(policy, env_kwargs, "simulate_pass", params.version)
    if isinstance(segments, bool) or not isinstance(segments, int) or segments < 1:
        raise ValueError(f"segments must be a whole number >= 1, got {segments!r}")
    if not (math.isfinite(window) and window > 0):
        raise ValueError(f"window must be a length > 0 [m], got {window!r}")
    cut = params.cut.replace(b0=params.cut.b0 if b0 is None else b0, rpm=params.cut.rpm if rpm is None else rpm)
    lo, hi = params.bar.working_range
    if window > hi - lo:
        raise ValueError(f"window = {window!r} m is longer than the working length {hi - lo:.4g} m")
    speed = cut.a0 * cut.rpm / 60.0
    seg_len = (hi - lo) / segments
    starts = lo + seg_len * np.arange(segments)
    # one more control step than the segment needs: the env truncates at the end of the working length itself
    episode_s = seg_len / speed + 2.0 * params.sim.dt_control
    q = params.replace(cut=cut, sim=params.sim.replace(episode_s=episode_s))
    cfg = own.replace(traverse=True)
    t0 = time.perf_counter()
    bar = progress_bar(progress, q.sim.max_steps, f"pass b0={cut.b0 * 1e3:.3g} mm")
    on_step = (lambda _k: bar.update(1)) if bar else None
    rec = run_lockstep(
        policy,
        [q] * segments,
        [seed + k for k in range(segments)],
        {"start": "steady", "perturbation": perturbation, "position": starts},
        on_step,
        cfg,
    )
    if bar is not None:
        bar.close()
    wall = time.perf_counter() - t0

    n_win = max(1, round((hi - lo) / window))
    edges = np.linspace(lo, hi, n_win + 1)
    sq = np.zeros(n_win)
    cnt = np.zeros(n_win)
    ended_at = np.full(n_win, False)
    for k in range(segments):
        x = rec["position"][:, k]
        v = rec["vibration"][:, k]
        if rec["terminated"][k]:
            # the held values after the end are not the cut: keep the steps up to the last new position; every
            # window from there to the segment's end chatters
            last = int(np.flatnonzero(np.diff(x) > 0)[-1]) + 2 if np.any(np.diff(x) > 0) else 1
            x, v = x[:last], v[:last]
            seg_end = starts[k] + seg_len
            ended_at |= (edges[1:] > x[-1]) & (edges[:-1] < seg_end)
        j = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, n_win - 1)
        np.add.at(sq, j, v**2)
        np.add.at(cnt, j, 1.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        rms_um = np.where(cnt > 0, np.sqrt(sq / np.maximum(cnt, 1.0)) * 1e6, np.nan)
    chatter = ended_at | (np.nan_to_num(rms_um, nan=0.0) > CHATTER_RMS_UM)
    return PassResult(
        edges=edges,
        rms_um=rms_um,
        chatter=chatter,
        segment_starts=np.asarray(starts, dtype=np.float64),
        b0=float(cut.b0),
        rpm=float(cut.rpm),
        feed_speed=float(speed),
        wall_s=wall,
    )
