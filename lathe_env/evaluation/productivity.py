"""The productivity score: the deepest chatter-free cut of a whole pass and the material removal rate it allows.

A machinist asks of a holder how much metal it lets them remove per minute over the whole bar. At a spindle
speed ``n`` [1/min] the answer is the deepest width of cut ``b0`` [m] at which a whole pass of the tool along the
bar's working length (:func:`lathe_env.evaluation.bar_pass.simulate_pass`, at the real feed, with the process
noise of the rig on) has no chattering window; :func:`pass_limit` finds it by bisection and
:func:`material_removal_rate` turns it into a removal rate,

    MRR = v_c f a_p,    v_c = pi D n,

with ``D = params.bar.d`` [m] the bar's diameter at the cut (the model's bar keeps its diameter; the machined
diameter ``D - 2 a_p`` is at most 3 % smaller at the deepest cuts here, 1.3 mm on 40 mm), ``f = params.cut.a0``
[m/rev] the feed per revolution and ``a_p = b0`` [m] the depth of cut (in turning the width of the chip ``b0`` is
the depth of cut). With ``v_c`` in m/min and ``f``, ``a_p`` in mm the product is in cm^3/min
(1 m x 1 mm x 1 mm = 1e3 mm^3 = 1 cm^3): at the v2 default, 40 mm, 1500 rpm, 0.1 mm/rev and 0.2 mm,
``v_c = 188.5 m/min`` and ``MRR = 188.5 x 0.1 x 0.2 = 3.77 cm^3/min``. :func:`productivity_curve` gives the
limit over a grid of speeds and :func:`best_speed` the speed of the largest removal rate.

Bisection: ``b_lo`` must cut the pass without chatter and ``b_hi`` must chatter (checked by simulating both,
``check_bracket=True``); each step simulates the pass at the geometric mean ``sqrt(b_lo b_hi)`` and keeps the
half that still brackets the limit, until ``b_hi / b_lo - 1 <= rtol``, so ``ceil(log2(ln(b_hi / b_lo) /
ln(1 + rtol)))`` passes after the bracket. The limit reported is the last chatter-free depth ``b_lo`` (a cut
that was simulated clean, never an interpolation); the true limit lies in ``[b0, b0 (1 + rtol))``.

The chatter rule. A window chatters when its vibration RMS exceeds ``chatter_um`` (default the benchmark's
:data:`~lathe_env.evaluation.scoring.CHATTER_RMS_UM`, 1 um) or its segment ended at the damage limit. On v2 the
cutting force's 5 % noise drives the bar's mode even when the cut is stable, by about 2.5 um RMS per mm of depth at
mid-span (2 mm windows, linear in depth far from the limit, amplified close to it), so at 1 um the pass limit is
where that forced vibration reaches 1 um, below the stability limit: 0.84 x the analytic limit at 1500 rpm and
0.57 x at 2050 rpm on mid-span (table below). With ``chatter_um = 5`` only growth reaches the threshold and the
passive holder's pass limit is its analytic whole-bar limit (``tests/evaluation/test_productivity.py``). The
machinist's benchmark (:mod:`lathe_env.evaluation.machinist`) scores with 5 um and reads the surface apart; the
1 um limit is a surface criterion as much as a stability one.

Cost and the bias of the segment shortcut. A pass at 0.1 mm/rev cuts 2.5 mm/s at 1500 rpm (3.4 mm/s at
2050 rpm), so the 0.9 m working length is 360 s of cutting, 720 000 control steps.
:func:`~lathe_env.evaluation.bar_pass.simulate_pass` cuts the pass into ``segments`` pieces run side by side on
one vector env, each from steady cutting at its first position with a 1 um kick. A segment starts without the
vibration the cut before it left (which could make the limit deeper than that of the continuous pass,
``segments=1``) and with a kick (which could make it shallower). Measured on the 0.1 m stretch of mid-span
450-550 mm (``bar.margin = 0.45``; the analytic whole-bar limit of the stretch, 41 positions, is decided at the
550 mm end at 1500 rpm and at the 450 mm end at 2050 rpm), passive holder, v2 with its process noise, seed 0,
``rtol = 2e-2``, on one core of a shared 2-core machine; limit in mm, ratio to the analytic limit in brackets,
then the wall time of the search and of one pass::

    rule    rpm   analytic  segments=8                       segments=1                       8 against 1
    1 um    1500  0.1633    0.1371 (0.839)   6.8 s, 0.85 s   0.1313 (0.804)  64.2 s, 8.0 s    +4.4 %
    1 um    2050  0.4882    0.2805 (0.575)   7.6 s, 0.85 s   0.3264 (0.669)  54.6 s, 6.1 s    -14.1 %
    5 um    1500  0.1633    0.1721 (1.054)  17.8 s, 2.0 s    0.1666 (1.020)  80.1 s, 10.0 s   +3.3 %
    5 um    2050  0.4882    0.4873 (0.998)  11.8 s, 1.3 s    0.4873 (0.998)  33.3 s, 4.2 s    0.0 %

(1 um: bracket 0.6-1.2 x the analytic limit at 1500 rpm, 0.3-1.2 x at 2050 rpm; 5 um: 0.3-1.2 x with 8 segments,
0.6-1.2 x with one; 8 or 9 passes per search, the wall times on a loaded machine.) Where growth decides (5 um) the
segments agree with the continuous pass to 3.3 % at 1500 rpm, where the weakest position is the pass's last and a
segment's restart leaves the instability less time, and exactly at 2050 rpm; where the noise floor decides (1 um)
the limit is the largest of many noisy window RMS values and moves by up to 14 % with the noise draw and the kicks
(8 segments add 8 kicked first windows), the same order as the difference between the two. Segments are 8-10 x
cheaper in wall time.

The whole bar, 50-950 mm (``--margin 0.05 --segments 36``; analytic whole-bar limit over 41 positions 0.1578 mm
at 1500 rpm, 0.4573 mm at 2050 rpm; same machine)::

    rule    rpm   segments=36                       segments=1                         36 against 1
    1 um    1500  0.1282 (0.813)  92.1 s, 10.2 s    not run
    1 um    2050  0.3025 (0.661)  41.0 s,  4.6 s    not run
    5 um    1500  0.1592 (1.009)  86.2 s, 10.8 s    0.1543 (0.978)  532.5 s, 76.1 s    +3.2 %
    5 um    2050  0.4665 (1.020)  39.9 s,  5.0 s    0.4619 (1.010)  456.7 s, 65.2 s    +1.0 %

(1 um: bracket 0.3-1.2; 5 um: 0.6-1.2 with 36 segments, 0.85-1.2 with one; 7-9 passes per search.) Over the
whole bar the 36 segments find a limit 1-3 % deeper than the continuous pass (of the order of ``rtol``; the
restarts' bias is towards the deeper cut) for a sixth to a tenth of the wall time.

The tables' command lines (``PYTHONPATH=. OMP_NUM_THREADS=1 python -W ignore -m lathe_env.evaluation.productivity``
followed by the options below; the defaults are ``--margin 0.45 --rpm 1500 2050 --segments 8 1 --rtol 0.02 --seed 0``)::

    --rpm 1500 --bracket 0.6 1.2
    --rpm 2050 --bracket 0.3 1.2
    --segments 8 --bracket 0.3 1.2 --chatter-um 5
    --segments 1 --bracket 0.6 1.2 --chatter-um 5
    --margin 0.05 --segments 36 --bracket 0.3 1.2
    --margin 0.05 --segments 36 --bracket 0.6 1.2 --chatter-um 5
    --margin 0.05 --segments 1 --bracket 0.85 1.2 --chatter-um 5 --rpm 1500   (and --rpm 2050)
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from lathe_env.envs.config import EnvConfig
from lathe_env.evaluation.bar_pass import PassResult, simulate_pass, simulate_passes
from lathe_env.evaluation.rollout import Policy, policy_env_config
from lathe_env.evaluation.scoring import CHATTER_RMS_UM
from lathe_env.params import TurningParams

__all__ = ["PassLimit", "best_speed", "material_removal_rate", "pass_limit", "pass_limits", "productivity_curve"]


def _finite(value: object, name: str, *, positive: bool) -> float:
    """``value`` as a float if it is a finite real number (``> 0`` when ``positive``, else ``>= 0``), else a
    one-line ``ValueError`` naming ``name``."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | float | np.integer | np.floating):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or (v <= 0.0 if positive else v < 0.0):
        raise ValueError(f"{name} must be finite and {'> 0' if positive else '>= 0'}, got {value!r}")
    return v


def material_removal_rate(params: TurningParams, b0: float, rpm: float) -> float:
    """The material removal rate [cm^3/min] of turning the bar at depth of cut ``b0`` [m] and ``rpm`` [1/min].

    ``MRR = v_c f a_p`` with the cutting speed ``v_c = pi D n`` [m/min] (``D = params.bar.d`` [m], ``n = rpm``),
    the feed per revolution ``f = params.cut.a0`` [m/rev] and the depth of cut ``a_p = b0`` [m]:
    ``pi D n a0 b0`` [m^3/min] x 1e6 [cm^3/m^3]. At 40 mm, 1500 rpm, 0.1 mm/rev and 0.2 mm: 3.77 cm^3/min.
    """
    b = _finite(b0, "b0 (depth of cut [m])", positive=False)
    n = _finite(rpm, "rpm (spindle speed [1/min])", positive=True)
    v_c = math.pi * params.bar.d * n  # [m/min]
    return v_c * params.cut.a0 * b * 1e6


@dataclass(frozen=True)
class PassLimit:
    """The deepest chatter-free whole pass at one speed (:func:`pass_limit`)."""

    #: the deepest width (depth) of cut simulated without a chattering window [m]
    b0: float
    #: the shallowest width of cut simulated with one [m] (the limit lies in ``[b0, b_chatter)``)
    b_chatter: float
    #: spindle speed [1/min]
    rpm: float
    #: the material removal rate at ``(b0, rpm)`` [cm^3/min] (:func:`material_removal_rate`)
    mrr: float
    #: the number of whole passes simulated (bracket checks included)
    n_passes: int
    #: wall time of the search [s]
    wall_s: float
    #: the number of segments of each simulated pass
    segments: int
    #: the pass simulated at ``b0`` (:func:`pass_limits`; ``None`` from :func:`pass_limit` or where ``b0`` is 0)
    at_limit: PassResult | None = None

    def summary(self) -> str:
        """One line: speed, limit, removal rate, cost."""
        return (
            f"{self.rpm:.0f} rpm: b0 {self.b0 * 1e3:.4g} mm (chatters at {self.b_chatter * 1e3:.4g} mm), "
            f"MRR {self.mrr:.3g} cm^3/min ({self.n_passes} passes of {self.segments} segments, {self.wall_s:.1f} s)"
        )


def pass_limit(
    policy: Policy,
    params: TurningParams,
    rpm: float,
    *,
    b_lo: float,
    b_hi: float,
    rtol: float = 2e-2,
    segments: int = 36,
    window: float = 2e-3,
    perturbation: float = 1e-6,
    seed: int = 0,
    check_bracket: bool = True,
    chatter_um: float = CHATTER_RMS_UM,
    env_kwargs: EnvConfig | Mapping[str, Any] | None = None,
    progress: bool = False,
) -> PassLimit:
    """The deepest width of cut [m] at which ``policy`` cuts a whole pass at ``rpm`` [1/min] without a chattering
    window, by bisection between ``b_lo`` (chatter-free) and ``b_hi`` (chatters) [m] to ``b_hi / b_lo - 1 <=
    rtol`` (module docstring).

    Every pass is :func:`~lathe_env.evaluation.bar_pass.simulate_pass` of ``params`` (its process noise, feed and
    working range) with ``segments``, ``window``, ``perturbation``, ``seed`` and the policy's own env options
    (``env_kwargs`` on top). ``check_bracket``: simulate ``b_lo`` and ``b_hi`` first and raise ``ValueError`` if
    ``b_lo`` chatters or ``b_hi`` does not (``False``: trust them, two passes fewer). ``chatter_um`` [um]: the
    window RMS above which a window chatters (default the benchmark's
    :data:`~lathe_env.evaluation.scoring.CHATTER_RMS_UM`, as in :func:`~lathe_env.evaluation.bar_pass.simulate_pass`);
    a window whose segment ended at the damage limit chatters at any value. Bad input is a one-line ``ValueError``.
    """
    n = _finite(rpm, "rpm (spindle speed [1/min])", positive=True)
    lo = _finite(b_lo, "b_lo (chatter-free width of cut [m])", positive=True)
    hi = _finite(b_hi, "b_hi (chattering width of cut [m])", positive=True)
    if not lo < hi:
        raise ValueError(f"b_lo must be smaller than b_hi, got b_lo = {b_lo!r} m, b_hi = {b_hi!r} m")
    tol = _finite(rtol, "rtol (relative tolerance)", positive=True)
    if not tol < 1.0:
        raise ValueError(f"rtol must be in (0, 1), got {rtol!r}")
    thr = _finite(chatter_um, "chatter_um (window RMS of chatter [um])", positive=True)
    # resolved here, so that a contradicting option is refused under this function's name before any pass
    cfg = policy_env_config(policy, env_kwargs, "pass_limit")
    t0 = time.perf_counter()
    count = 0

    def clean(b0: float) -> bool:
        nonlocal count
        count += 1
        res = simulate_pass(
            policy,
            params,
            b0=b0,
            rpm=n,
            segments=segments,
            window=window,
            perturbation=perturbation,
            seed=seed,
            env_kwargs=cfg,
            progress=progress,
        )
        return _is_clean(res, thr)

    if check_bracket:
        if not clean(lo):
            raise ValueError(f"b_lo = {lo:.4g} m chatters in a pass at {n:.0f} rpm: choose a smaller b_lo")
        if clean(hi):
            raise ValueError(f"b_hi = {hi:.4g} m cuts a pass at {n:.0f} rpm without chatter: choose a larger b_hi")
    while hi / lo - 1.0 > tol:
        mid = math.sqrt(lo * hi)
        if clean(mid):
            lo = mid
        else:
            hi = mid
    return PassLimit(
        b0=lo,
        b_chatter=hi,
        rpm=n,
        mrr=material_removal_rate(params, lo, n),
        n_passes=count,
        wall_s=time.perf_counter() - t0,
        segments=segments,
    )


def _is_clean(res: PassResult, chatter_um: float) -> bool:
    """No window of the pass chatters by the rule ``chatter_um`` [um] (module docstring)."""
    rms = np.nan_to_num(res.rms_um, nan=0.0)
    # the windows the pass flags without an RMS above its floor are those of a segment ended at the damage limit
    ended = res.chatter & ~(rms > CHATTER_RMS_UM)
    return not bool(np.any(ended | (rms > chatter_um)))


@dataclass
class _Search:
    """The bracket of one condition of :func:`pass_limits`: ``lo`` clean, ``hi`` chatters, each verified (by a
    simulated pass) or only assumed."""

    lo: float
    hi: float
    lo_seen: PassResult | None = None
    hi_seen: bool = False
    count: int = 0
    done: bool = False
    expanding: bool = False
    stride: float = 1.0

    def next_depth(self, tol: float) -> float | None:
        """The depth to simulate next, or ``None`` when the search is over."""
        if self.lo == 0.0 or math.isinf(self.hi):
            return None  # chatters at the shallowest depth, or clean at the deepest
        # an end moved by a contradiction is checked at once (the limit is beyond the first bracket: walk to it)
        if self.expanding and self.lo_seen is None:
            return self.lo
        if self.expanding and not self.hi_seen:
            return self.hi
        if self.hi / self.lo - 1.0 > tol:
            return math.sqrt(self.lo * self.hi)
        if self.lo_seen is None:
            return self.lo  # converged on an assumed clean end: check it
        if not self.hi_seen:
            return self.hi
        return None

    def update(self, b: float, clean: bool, res: PassResult, grow: float, b_min: float, b_max: float) -> None:
        """Keep the half that still brackets the limit; move an end the simulation contradicted by ``grow``, by
        ``grow^2``, ``grow^4``, ... while the contradictions go on (the walk doubles its stride)."""
        self.count += 1
        stride = self.stride * self.stride if self.expanding else grow
        self.expanding = False
        if clean:
            self.lo, self.lo_seen = b, res
            if b >= self.hi:  # the assumed chattering end is clean: look deeper
                self.hi, self.hi_seen = (math.inf, True) if b >= b_max else (min(b * stride, b_max), False)
                self.expanding, self.stride = True, stride
        else:
            self.hi, self.hi_seen = b, True
            if b <= self.lo:  # the assumed clean end chatters: look shallower
                self.lo, self.lo_seen = (0.0, None) if b <= b_min else (max(b / stride, b_min), None)
                self.expanding, self.stride = True, stride


def pass_limits(
    policy: Policy | Sequence[Policy],
    params: Sequence[TurningParams],
    guess: float | Sequence[float],
    *,
    reach: float | Sequence[float] = 1.0,
    rtol: float = 2e-2,
    grow: float = 1.2,
    b_min: float = 1e-6,
    b_max: float = 5e-3,
    chatter_um: float = CHATTER_RMS_UM,
    segments: int = 18,
    segment_s: float | None = None,
    window: float = 2e-3,
    perturbation: float = 1e-6,
    seed: int = 0,
    env_kwargs: EnvConfig | Mapping[str, Any] | None = None,
    progress: bool = False,
    on_round: Any = None,
) -> list[PassLimit]:
    """The pass limit of each parameter set (its plant, at its own ``cut.rpm``), all searched at once: every
    round simulates one pass of each unfinished condition in one batch (:func:`simulate_passes`), so a grid of
    speeds (or of plants) costs about as many batches as one search has passes. ``policy``: one for every set,
    or one per set (several controllers searched in one batch).

    Each search starts from the bracket ``[guess / grow, guess grow reach]`` [m] (``guess``, ``reach``: one
    value or one per set; ``reach > 1`` for a policy whose limit may lie well above the guess) without
    simulating it, bisects it geometrically to ``b_hi / b_lo - 1 <= rtol``, and then simulates the end it rests
    on if that was only assumed; an end the simulation contradicts moves by ``grow``, and the search walks on,
    its stride doubling (``grow^2``, ``grow^4``, ...), until the limit is bracketed again. So the result is
    always a pair of simulated passes, ``b0`` clean and ``b_chatter`` chattering (the same as :func:`pass_limit`
    with a checked bracket), and a bad guess costs passes, not a wrong answer (a guess 3 x off: 12-14 passes
    instead of 5). A
    pass clean at ``b_max`` [m] gives ``b0 = b_max``, ``b_chatter = inf``; one that chatters at ``b_min`` [m] gives
    ``b0 = 0``. ``on_round(k, n_open)``: called after each round. Other arguments as :func:`pass_limit` (the
    bias of the segments against a continuous pass: module docstring).
    """
    plist = list(params)
    guesses = (
        list(np.broadcast_to(np.asarray(guess, dtype=float), (len(plist),)))
        if np.ndim(guess) == 0
        else [float(g) for g in np.asarray(guess, dtype=float)]
    )
    if len(guesses) != len(plist):
        raise ValueError(f"pass_limits: one guess or one per parameter set ({len(plist)}), got {len(guesses)}")
    g_up = _finite(grow, "grow (bracket factor)", positive=True)
    if not g_up > 1.0:
        raise ValueError(f"grow must be > 1, got {grow!r}")
    tol = _finite(rtol, "rtol (relative tolerance)", positive=True)
    if not tol < g_up - 1.0:
        raise ValueError(f"rtol must be in (0, grow - 1), got {rtol!r}")
    thr = _finite(chatter_um, "chatter_um (window RMS of chatter [um])", positive=True)
    lo_b = _finite(b_min, "b_min (shallowest depth [m])", positive=True)
    hi_b = _finite(b_max, "b_max (deepest depth [m])", positive=True)
    for g in guesses:
        _finite(g, "guess (depth of cut [m])", positive=True)
        if not lo_b <= g <= hi_b:
            raise ValueError(f"guess {g!r} m is outside [b_min, b_max] = [{lo_b!r}, {hi_b!r}] m")
    pols = list(policy) if isinstance(policy, Sequence) else [policy] * len(plist)
    if len(pols) != len(plist):
        raise ValueError(f"pass_limits: one policy or one per parameter set ({len(plist)}), got {len(pols)}")
    for pol in {id(q): q for q in pols}.values():  # a contradiction with a policy's own options fails here, once
        policy_env_config(pol, env_kwargs, "pass_limits", plist[0].version if plist else None)
    reaches = [float(r) for r in np.broadcast_to(np.asarray(reach, dtype=float), (len(plist),))]
    if not all(math.isfinite(r) and r >= 1.0 for r in reaches):
        raise ValueError(f"reach must be one number >= 1 or one per parameter set, got {reach!r}")
    searches = [
        _Search(lo=max(g / g_up, lo_b), hi=min(g * g_up * r, hi_b)) for g, r in zip(guesses, reaches, strict=True)
    ]
    t0 = time.perf_counter()
    k = 0
    while True:
        todo = []
        for j, sr in enumerate(searches):
            b = None if sr.done else sr.next_depth(tol)
            if b is None:
                sr.done = True
            else:
                todo.append((j, b))
        if not todo:
            break
        runs = [plist[j].replace(cut=plist[j].cut.replace(b0=b)) for j, b in todo]
        results = simulate_passes(
            [pols[j] for j, _ in todo], runs, segments=segments, segment_s=segment_s, window=window,
            perturbation=perturbation, seed=seed,
            env_kwargs=env_kwargs, progress=progress,
        )  # fmt: skip
        for (j, b), res in zip(todo, results, strict=True):
            searches[j].update(b, _is_clean(res, thr), res, g_up, lo_b, hi_b)
        k += 1
        if on_round is not None:
            on_round(k, len(todo))
    wall = time.perf_counter() - t0
    return [
        PassLimit(
            b0=sr.lo,
            b_chatter=sr.hi,
            rpm=float(p.cut.rpm),
            mrr=material_removal_rate(p, sr.lo, p.cut.rpm),
            n_passes=sr.count,
            wall_s=wall,
            segments=segments if sr.lo_seen is None else len(sr.lo_seen.segment_starts),
            at_limit=sr.lo_seen,
        )
        for p, sr in zip(plist, searches, strict=True)
    ]


def productivity_curve(
    policy: Policy,
    params: TurningParams,
    rpm_grid: ArrayLike,
    *,
    b_lo: float | Sequence[float],
    b_hi: float | Sequence[float],
    **kwargs: Any,
) -> list[PassLimit]:
    """:func:`pass_limit` at each speed of ``rpm_grid`` [1/min]: the productivity of ``policy`` against speed.

    ``b_lo`` and ``b_hi`` [m]: one bracket for every speed, or one per speed (same length as the grid; e.g. from
    the analytic whole-bar limit, :func:`lathe_env.analysis.along_bar.lobes_along_bar`). ``kwargs`` go to
    :func:`pass_limit`.
    """
    grid = np.atleast_1d(np.asarray(rpm_grid, dtype=float))
    if grid.ndim != 1 or grid.size == 0:
        raise ValueError(f"rpm_grid must be a non-empty 1-D sequence of speeds [1/min], got shape {grid.shape}")
    los = np.broadcast_to(np.asarray(b_lo, dtype=float), grid.shape) if np.ndim(b_lo) == 0 else np.asarray(b_lo)
    his = np.broadcast_to(np.asarray(b_hi, dtype=float), grid.shape) if np.ndim(b_hi) == 0 else np.asarray(b_hi)
    if los.shape != grid.shape or his.shape != grid.shape:
        raise ValueError(
            f"b_lo and b_hi must be one value or one per speed ({grid.size}), got {los.shape}, {his.shape}"
        )
    cfg = policy_env_config(policy, kwargs.pop("env_kwargs", None), "productivity_curve")
    return [
        pass_limit(policy, params, float(r), b_lo=float(a), b_hi=float(b), env_kwargs=cfg, **kwargs)
        for r, a, b in zip(grid, los, his, strict=True)
    ]


def best_speed(limits: Sequence[PassLimit]) -> PassLimit:
    """The entry of ``limits`` (:func:`productivity_curve`) with the largest removal rate (the first of equals)."""
    if len(limits) == 0:
        raise ValueError("best_speed needs at least one PassLimit")
    return max(limits, key=lambda lim: lim.mrr)


def _bias_table(argv: Sequence[str] | None = None) -> None:  # pragma: no cover - the measurement of the docstring
    """Print the segment-bias measurement of the module docstring."""
    import argparse

    from lathe_env.analysis.along_bar import lobes_along_bar
    from lathe_env.evaluation.rollout import PassivePolicy
    from lathe_env.params import default_params

    ap = argparse.ArgumentParser(description="pass limit with segments against a continuous pass (passive, v2)")
    ap.add_argument("--margin", type=float, default=0.45)
    ap.add_argument("--rpm", type=float, nargs="+", default=[1500.0, 2050.0])
    ap.add_argument("--segments", type=int, nargs="+", default=[8, 1])
    ap.add_argument("--rtol", type=float, default=2e-2)
    ap.add_argument("--bracket", type=float, nargs=2, default=[0.6, 1.2], help="b_lo, b_hi / analytic limit")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--chatter-um", type=float, default=CHATTER_RMS_UM)
    a = ap.parse_args(argv)
    p = default_params(2)
    p = p.replace(bar=p.bar.replace(margin=a.margin))
    x0, x1 = p.bar.working_range
    whole = lobes_along_bar(p, np.linspace(x0, x1, 41), a.rpm).whole_bar
    for r, b_an in zip(a.rpm, whole, strict=True):
        for s in a.segments:
            lo, hi = a.bracket[0] * b_an, a.bracket[1] * b_an
            lim = pass_limit(
                PassivePolicy(), p, r, b_lo=lo, b_hi=hi, rtol=a.rtol, segments=s, seed=a.seed, chatter_um=a.chatter_um
            )
            print(
                f"{x0 * 1e3:.0f}-{x1 * 1e3:.0f} mm, analytic {b_an * 1e3:.4g} mm; {lim.summary()}; "
                f"{lim.wall_s / lim.n_passes:.2f} s a pass; ratio {lim.b0 / b_an:.4f}",
                flush=True,
            )


if __name__ == "__main__":  # pragma: no cover
    _bias_table()
