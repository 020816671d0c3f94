"""Many pass-limit searches in shared batches: :func:`pass_limits` (a list of searches at once) and
:class:`SearchPool` (searches that join while others run, so that a benchmark's later stages fill the batches its
earlier ones leave half empty).

Every round simulates one pass of each open search in one batch (:func:`~lathe_env.evaluation.bar_pass.
simulate_passes`); a pass's record does not depend on its batch, so a search gives the same limit whichever
searches share its rounds (``tests/evaluation/test_machinist.py``). The bracket, the bisection and the walk of one
search: :func:`pass_limits`; the single search with a checked bracket, the removal rate and the bias of the
segments: :mod:`lathe_env.evaluation.productivity`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from lathe_env.envs.config import EnvConfig
from lathe_env.evaluation.bar_pass import PassResult, simulate_passes
from lathe_env.evaluation.productivity import PassLimit, _finite, _is_clean, material_removal_rate
from lathe_env.evaluation.rollout import Policy, policy_env_config
from lathe_env.evaluation.scoring import CHATTER_RMS_UM
from lathe_env.params import TurningParams

__all__ = ["SearchPool", "pass_limits"]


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
    pool = SearchPool(
        rtol=rtol, grow=grow, b_min=b_min, b_max=b_max, chatter_um=chatter_um, segments=segments,
        segment_s=segment_s, window=window, perturbation=perturbation, seed=seed, env_kwargs=env_kwargs,
        progress=progress, on_round=on_round,
    )  # fmt: skip
    ids = pool.add(policy, params, guess, reach)
    while pool.step():
        pass
    return [pool.result(j) for j in ids]


class SearchPool:
    """Pass-limit searches that share their batches of passes (:func:`pass_limits`' searches, with the same
    arguments): :meth:`add` searches at any time, :meth:`step` runs one round of every open one, :meth:`done` and
    :meth:`result` read them. A search's limit is the same as alone, whenever it joined.
    """

    def __init__(
        self,
        *,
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
    ) -> None:
        self.grow = _finite(grow, "grow (bracket factor)", positive=True)
        if not self.grow > 1.0:
            raise ValueError(f"grow must be > 1, got {grow!r}")
        self.tol = _finite(rtol, "rtol (relative tolerance)", positive=True)
        if not self.tol < self.grow - 1.0:
            raise ValueError(f"rtol must be in (0, grow - 1), got {rtol!r}")
        self.chatter_um = _finite(chatter_um, "chatter_um (window RMS of chatter [um])", positive=True)
        self.b_min = _finite(b_min, "b_min (shallowest depth [m])", positive=True)
        self.b_max = _finite(b_max, "b_max (deepest depth [m])", positive=True)
        self._env_kwargs = env_kwargs
        self._cfg: EnvConfig | None = None
        self._pass_kw: dict[str, Any] = {"segments": segments, "segment_s": segment_s, "window": window,
                         "perturbation": perturbation, "seed": seed, "progress": progress}  # fmt: skip
        self.on_round = on_round
        self.rounds = 0
        self._pols: list[Policy] = []
        self._params: list[TurningParams] = []
        self._searches: list[_Search] = []
        self._started: list[float] = []
        self._wall: list[float] = []

    def add(
        self,
        policy: Policy | Sequence[Policy],
        params: Sequence[TurningParams],
        guess: float | Sequence[float],
        reach: float | Sequence[float] = 1.0,
    ) -> list[int]:
        """Searches of each parameter set from ``guess`` [m] and ``reach`` (:func:`pass_limits`); their indices."""
        plist = list(params)
        n = len(plist)
        guesses = [float(g) for g in np.broadcast_to(np.asarray(guess, dtype=float), (n,))] if np.ndim(guess) == 0 \
            else [float(g) for g in np.asarray(guess, dtype=float)]  # fmt: skip
        if len(guesses) != n:
            raise ValueError(f"pass_limits: one guess or one per parameter set ({n}), got {len(guesses)}")
        for g in guesses:
            _finite(g, "guess (depth of cut [m])", positive=True)
            if not self.b_min <= g <= self.b_max:
                raise ValueError(f"guess {g!r} m is outside [b_min, b_max] = [{self.b_min!r}, {self.b_max!r}] m")
        pols = list(policy) if isinstance(policy, Sequence) else [policy] * n
        if len(pols) != n:
            raise ValueError(f"pass_limits: one policy or one per parameter set ({n}), got {len(pols)}")
        reaches = [float(r) for r in np.broadcast_to(np.asarray(reach, dtype=float), (n,))]
        if not all(math.isfinite(r) and r >= 1.0 for r in reaches):
            raise ValueError(f"reach must be one number >= 1 or one per parameter set, got {reach!r}")
        if n and self._cfg is None:  # the first policy's env options (simulate_passes checks the others agree)
            self._cfg = policy_env_config(pols[0], self._env_kwargs, "pass_limits", plist[0].version)
        first = len(self._searches)
        now = time.perf_counter()
        g_up = self.grow
        for pol, p, g, r in zip(pols, plist, guesses, reaches, strict=True):
            self._pols.append(pol)
            self._params.append(p)
            self._searches.append(_Search(lo=max(g / g_up, self.b_min), hi=min(g * g_up * r, self.b_max)))
            self._started.append(now)
            self._wall.append(math.nan)
        return list(range(first, first + n))

    def done(self, ids: Sequence[int]) -> bool:
        """Whether every search of ``ids`` is over (its next step would simulate nothing)."""
        return all(self._searches[j].done or self._searches[j].next_depth(self.tol) is None for j in ids)

    def step(self) -> int:
        """One round: a pass of every open search, all in one batch; the number of passes (0: none open)."""
        todo = []
        for j, sr in enumerate(self._searches):
            b = None if sr.done else sr.next_depth(self.tol)
            if b is None:
                if not sr.done:
                    sr.done = True
                    self._wall[j] = time.perf_counter() - self._started[j]
            else:
                todo.append((j, b))
        if not todo:
            return 0
        runs = [self._params[j].replace(cut=self._params[j].cut.replace(b0=b)) for j, b in todo]
        results = simulate_passes([self._pols[j] for j, _ in todo], runs, env_kwargs=self._cfg, **self._pass_kw)
        for (j, b), res in zip(todo, results, strict=True):
            self._searches[j].update(b, _is_clean(res, self.chatter_um), res, self.grow, self.b_min, self.b_max)
        self.rounds += 1
        if self.on_round is not None:
            self.on_round(self.rounds, len(todo))
        return len(todo)

    def result(self, j: int) -> PassLimit:
        """The limit of search ``j`` (:class:`~lathe_env.evaluation.productivity.PassLimit`; it must be done)."""
        if not self.done([j]):
            raise ValueError(f"SearchPool.result: search {j} is still open")
        sr, p = self._searches[j], self._params[j]
        wall = self._wall[j] if math.isfinite(self._wall[j]) else time.perf_counter() - self._started[j]
        return PassLimit(
            b0=sr.lo,
            b_chatter=sr.hi,
            rpm=float(p.cut.rpm),
            mrr=material_removal_rate(p, sr.lo, p.cut.rpm),
            n_passes=sr.count,
            wall_s=wall,
            segments=int(self._pass_kw["segments"]) if sr.lo_seen is None else len(sr.lo_seen.segment_starts),
            at_limit=sr.lo_seen,
        )
