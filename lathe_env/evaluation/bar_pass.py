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
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from lathe_env.envs.config import EnvConfig
from lathe_env.evaluation.rollout import Policy, PolicyBatch, policy_env_config, progress_bar, run_lockstep
from lathe_env.evaluation.scoring import CHATTER_RMS_UM
from lathe_env.evaluation.surface import SurfaceMetrics, surface_metrics
from lathe_env.params import TurningParams

__all__ = ["PassResult", "runs_of", "simulate_pass", "simulate_passes"]


#: The start of each segment left out of its surface metrics [s]: the 1 um kick decays in a few tens of milliseconds
#: at a stable cut, so 0.2 s leaves the surface of steady cutting.
SURFACE_SETTLE_S = 0.2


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
    #: wall time of the simulation [s] (of the whole batch when the pass shared one: :func:`simulate_passes`)
    wall_s: float
    #: the coil current over the pass: RMS and peak magnitude [A] (0 for the passive holder)
    i_rms: float = math.nan
    i_peak: float = math.nan
    #: the largest eliminator stroke magnitude over the pass [m]
    stroke_peak: float = math.nan
    #: the part's surface (:func:`lathe_env.evaluation.surface.surface_metrics`), the mean over the segments of each
    #: one's metrics after its first :data:`SURFACE_SETTLE_S` (the kick's transient); ``None`` unless asked for
    surface: SurfaceMetrics | None = None
    #: the worst segment's roundness [um] (``nan`` unless the surface was asked for)
    roundness_max_um: float = math.nan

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
    surface: bool = False,
) -> PassResult:
    """Cut the bar's working length (``params.bar.working_range``) at ``(b0, rpm)`` (default: ``params.cut``'s)
    with ``policy``, in ``segments`` pieces side by side (module docstring); windows of ``window`` metres.

    ``env_kwargs`` are the policy's env options (its observation, action scale), by default its own (its
    ``env_kwargs``; a caller's other value of one of those is a ``ValueError``:
    :func:`~lathe_env.evaluation.rollout.policy_env_config`); ``start``, ``position`` and the traverse are set
    here (``traverse_bin`` may be given). Deterministic for a given ``seed`` (sensor and process noise of segment
    ``k``: ``seed + k``). ``surface``: compute the part's surface metrics too (:attr:`PassResult.surface`).
    """
    own = policy_env_config(policy, env_kwargs, "simulate_pass", params.version)
    cut = params.cut.replace(b0=params.cut.b0 if b0 is None else b0, rpm=params.cut.rpm if rpm is None else rpm)
    return simulate_passes(
        policy,
        [params.replace(cut=cut)],
        segments=segments,
        window=window,
        perturbation=perturbation,
        seed=seed,
        env_kwargs=own,
        progress=progress,
        surface=surface,
    )[0]


def simulate_passes(
    policy: Policy | Sequence[Policy],
    params: Sequence[TurningParams],
    *,
    segments: int = 36,
    segment_s: float | None = None,
    window: float = 2e-3,
    perturbation: float = 1e-6,
    seed: int = 0,
    env_kwargs: EnvConfig | Mapping[str, Any] | None = None,
    progress: bool = False,
    surface: bool = False,
) -> list[PassResult]:
    """One whole pass (:func:`simulate_pass`) of each parameter set, at its own ``cut.b0`` and ``cut.rpm``, all
    in one vector env (``len(params) x segments`` runs side by side), so that the policy sees the whole batch at
    each step: a search over many depths, speeds and plants costs one Python loop, not one per pass.

    The parameter sets must share a rig version and a working range. Each pass is the same as alone (a run's
    record does not depend on its batch: :func:`~lathe_env.evaluation.rollout.run_lockstep`); the batch runs for
    the longest pass (the slowest feed), the others hold their last values. ``wall_s`` of every result is the
    batch's. ``policy``: one for every pass, or one per parameter set (a benchmark of several controllers, or of
    controllers designed for each plant, in one batch: :class:`~lathe_env.evaluation.rollout.PolicyBatch`); the
    passes of policies on other env options (a learned model's observation history beside a baseline's) run as a
    batch of their own, with the same results. ``segment_s`` [s]: instead of ``segments`` for every pass, as many
    segments as make each one at most ``segment_s`` of cutting at its pass's feed (so that every segment of a batch of
    speeds ends together: no run idles while the slowest feed finishes, and every position has the same time to
    grow chatter).
    """
    plist = list(params)
    if not plist:
        raise ValueError("simulate_passes needs at least one parameter set")
    if isinstance(segments, bool) or not isinstance(segments, int) or segments < 1:
        raise ValueError(f"segments must be a whole number >= 1, got {segments!r}")
    if segment_s is not None and not (
        isinstance(segment_s, int | float) and math.isfinite(segment_s) and segment_s > 0
    ):
        raise ValueError(f"segment_s must be a duration > 0 [s] or None, got {segment_s!r}")
    if not (isinstance(window, int | float) and math.isfinite(window) and window > 0):
        raise ValueError(f"window must be a length > 0 [m], got {window!r}")
    versions = {p.version for p in plist}
    if len(versions) > 1:
        raise ValueError(f"simulate_passes: the parameter sets must share a rig version, got {sorted(versions)}")
    lo, hi = plist[0].bar.working_range
    if any(p.bar.working_range != (lo, hi) for p in plist):
        raise ValueError("simulate_passes: the parameter sets must share a working range (bar.L and bar.margin)")
    if window > hi - lo:
        raise ValueError(f"window = {window!r} m is longer than the working length {hi - lo:.4g} m")
    pols = list(policy) if isinstance(policy, Sequence) else [policy] * len(plist)
    if len(pols) != len(plist):
        raise ValueError(f"simulate_passes: one policy or one per parameter set ({len(plist)}), got {len(pols)}")
    # policies on other env options (a learned model's observation beside the baselines') run as batches of their
    # own, one vector env per set of options; the results come back in the caller's order
    configs: list[tuple[Any, list[int]]] = []
    seen: dict[int, Any] = {}
    for k, pol in enumerate(pols):
        if id(pol) not in seen:
            seen[id(pol)] = policy_env_config(pol, env_kwargs, "simulate_passes", plist[0].version)
        hit = next((idx for cfg, idx in configs if cfg == seen[id(pol)]), None)
        if hit is None:
            configs.append((seen[id(pol)], [k]))
        else:
            hit.append(k)
    if len(configs) > 1:
        merged: list[PassResult | None] = [None] * len(plist)
        for _cfg, idx in configs:
            batch = simulate_passes([pols[k] for k in idx], [plist[k] for k in idx], segments=segments,
                                   segment_s=segment_s, window=window, perturbation=perturbation, seed=seed,
                                   env_kwargs=env_kwargs, progress=progress, surface=surface)  # fmt: skip
            for k, one in zip(idx, batch, strict=True):
                merged[k] = one
        return [one for one in merged if one is not None]
    own = configs[0][0]
    # the segments of each pass: ``segments``, or as many as make each one ``segment_s`` of cutting
    counts = []
    for p in plist:
        if segment_s is None:
            counts.append(segments)
        else:
            counts.append(max(1, math.ceil((hi - lo) / (p.cut.a0 * p.cut.rpm / 60.0 * segment_s) - 1e-9)))
    # the passes of one policy are one slice of the batch, in the order of its first pass (a scheduled policy is
    # told the conditions of one slice: PolicyBatch); the results come back in the caller's order
    first_of: dict[int, int] = {}
    for k, pol in enumerate(pols):
        first_of.setdefault(id(pol), k)
    order = sorted(range(len(plist)), key=lambda k: (first_of[id(pols[k])], k))
    plist, pols, counts = [plist[k] for k in order], [pols[k] for k in order], [counts[k] for k in order]
    groups: list[tuple[Policy, int]] = []
    for pol, n_seg in zip(pols, counts, strict=True):
        if groups and groups[-1][0] is pol:
            groups[-1] = (pol, groups[-1][1] + n_seg)
        else:
            groups.append((pol, n_seg))
    runner: Policy = groups[0][0] if len(groups) == 1 else PolicyBatch([g for g, _ in groups], [n for _, n in groups])
    runs: list[TurningParams] = []
    speeds, all_starts, seeds = [], [], []
    for p, n_seg in zip(plist, counts, strict=True):
        speed = p.cut.a0 * p.cut.rpm / 60.0
        speeds.append(speed)
        seg_len = (hi - lo) / n_seg
        all_starts.append(lo + seg_len * np.arange(n_seg))
        seeds += [seed + k for k in range(n_seg)]
        # one more control step than the segment needs: the env truncates at the end of the working length itself
        episode_s = seg_len / speed + 2.0 * p.sim.dt_control
        runs += [p.replace(sim=p.sim.replace(episode_s=episode_s))] * n_seg
    t0 = time.perf_counter()
    bar = progress_bar(progress, max(q.sim.max_steps for q in runs), f"{len(plist)} passes, {len(runs)} segments")
    on_step = (lambda _k: bar.update(1)) if bar else None
    keys = ["vibration", "position", "i", "stroke"] + (["surface"] if surface else [])
    rec = run_lockstep(
        runner,
        runs,
        seeds,
        {"start": "steady", "perturbation": perturbation, "position": np.concatenate(all_starts)},
        on_step,
        own.replace(traverse=True),
        keys=keys,
    )
    if bar is not None:
        bar.close()
    wall = time.perf_counter() - t0
    out = []
    first = 0
    for j, p in enumerate(plist):
        cols = slice(first, first + counts[j])
        first += counts[j]
        part = {k: v[:, cols] if v.ndim == 2 else v[cols] for k, v in rec.items()}
        seg_len = (hi - lo) / counts[j]
        out.append(_one_pass(p, part, all_starts[j], seg_len, window, speeds[j], wall, surface))
    back: list[PassResult] = [out[0]] * len(out)
    for pos, k in enumerate(order):
        back[k] = out[pos]
    return back


def _one_pass(
    p: TurningParams,
    rec: dict[str, NDArray[Any]],
    starts: NDArray[np.float64],
    seg_len: float,
    window: float,
    speed: float,
    wall: float,
    surface: bool,
) -> PassResult:
    """The windows, the current and the surface of one pass from its segments' records (columns of ``rec``)."""
    lo, hi = p.bar.working_range
    n_win = max(1, round((hi - lo) / window))
    edges = np.linspace(lo, hi, n_win + 1)
    sq = np.zeros(n_win)
    cnt = np.zeros(n_win)
    ended_at = np.full(n_win, False)
    i_sq, i_n, i_pk, s_pk = 0.0, 0, 0.0, 0.0
    surfaces: list[SurfaceMetrics] = []
    settle = round(SURFACE_SETTLE_S / p.sim.dt_control)
    for k in range(len(starts)):
        x = rec["position"][:, k]
        v = rec["vibration"][:, k]
        # the steps of this segment's own cut: the batch may run longer (a slower pass), holding the last values
        moved = np.flatnonzero(np.diff(x) > 0)
        last = int(moved[-1]) + 2 if moved.size else 1
        x, v = x[:last], v[:last]
        if rec["terminated"][k]:
            # every window from the end to the segment's end chatters
            seg_end = starts[k] + seg_len
            ended_at |= (edges[1:] > x[-1]) & (edges[:-1] < seg_end)
        j = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, n_win - 1)
        np.add.at(sq, j, v**2)
        np.add.at(cnt, j, 1.0)
        i = rec["i"][:last, k]
        i_sq += float(np.sum(i**2))
        i_n += i.size
        i_pk = max(i_pk, float(np.max(np.abs(i))))
        s_pk = max(s_pk, float(np.max(np.abs(rec["stroke"][:last, k]))))
        if surface and not rec["terminated"][k] and last > settle:
            surfaces.append(
                surface_metrics(rec["surface"][settle:last, k], p.sim.dt_control, p.cut.tau, p.cut.a0, p.cut.r_eps)
            )
    with np.errstate(invalid="ignore", divide="ignore"):
        rms_um = np.where(cnt > 0, np.sqrt(sq / np.maximum(cnt, 1.0)) * 1e6, np.nan)
    chatter = ended_at | (np.nan_to_num(rms_um, nan=0.0) > CHATTER_RMS_UM)
    mean_surface = None
    rnd_max = math.nan
    if surface and surfaces:
        fields = np.array([[m.roundness_um, m.waviness_um, m.ra_um, m.rz_um] for m in surfaces])
        mean_surface = SurfaceMetrics(*(float(v) for v in np.nanmean(fields, axis=0)))
        rnd_max = float(np.nanmax(fields[:, 0]))
    return PassResult(
        edges=edges,
        rms_um=rms_um,
        chatter=chatter,
        segment_starts=np.asarray(starts, dtype=np.float64),
        b0=float(p.cut.b0),
        rpm=float(p.cut.rpm),
        feed_speed=float(speed),
        wall_s=wall,
        i_rms=math.sqrt(i_sq / max(i_n, 1)),
        i_peak=i_pk,
        stroke_peak=s_pk,
        surface=mean_surface,
        roundness_max_um=rnd_max,
    )
