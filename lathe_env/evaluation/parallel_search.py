"""Pass searches on several processes: :func:`pass_limits` of disjoint parts of the conditions, one process each.

One process does not fill two cores with a batch of passes: the compiled plant step spreads over numba's threads,
but the controllers' steps (the LQG's filter, the PID), the workpiece's maps at each bin, the LQG's designs and
Python's cost per step run on one (the machinist's score used 131 % of 2 cores). Each search of
:func:`~lathe_env.evaluation.productivity.pass_limits` is independent of the others in its batch (a run's record
does not depend on its batch), so the conditions can be split into parts searched side by side, each part in a
process of its own with numba and BLAS on one thread: the results are the same bit for bit.

The parts are dealt policy by policy (:func:`deal`): each policy's conditions, the costliest first, each to the
part that has the least of that policy so far, so that every part holds the same mix of controllers and speeds
(their costs per segment differ several times over, and need not be known). The processes are started with
``spawn`` (a fork of a process whose numba or OpenMP threads have run may hang): each imports the package again
and loads the compiled kernels from numba's cache, about 2 s. The policies and the plants are pickled to them;
progress comes back through a queue (``on_round`` is called after every round of every part, with the rounds of
all parts summed).
"""

from __future__ import annotations

import multiprocessing as mp
import queue
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any

from lathe_env.evaluation.productivity import PassLimit, pass_limits
from lathe_env.evaluation.rollout import Policy
from lathe_env.params import TurningParams

__all__ = ["deal", "pass_limits_parallel"]


def deal(keys: Sequence[Any], costs: Sequence[float], parts: int) -> list[list[int]]:
    """The indices of each of ``parts`` parts (module docstring): the conditions of each ``key`` (a policy), in
    order of decreasing ``costs``, each to the part with the least cost of that key so far (ties: the least in
    all), every part's indices in increasing order; empty parts dropped."""
    load = [0.0] * parts
    out: list[list[int]] = [[] for _ in range(parts)]
    for key in dict.fromkeys(keys):
        mine = [0.0] * parts
        for i in sorted((i for i, k in enumerate(keys) if k == key), key=lambda i: (-costs[i], i)):
            j = min(range(parts), key=lambda j: (mine[j], load[j], j))
            out[j].append(i)
            mine[j] += costs[i]
            load[j] += costs[i]
    return [sorted(part) for part in out if part]


def _init_worker(progress: Any) -> None:
    """A worker's set-up: one thread for numba, BLAS and torch (the parts are the parallelism), and the progress
    queue. Torch reads ``OMP_NUM_THREADS`` when a learned policy's unpickling first imports it."""
    import os

    import numba

    os.environ["OMP_NUM_THREADS"] = "1"
    from threadpoolctl import threadpool_limits

    numba.set_num_threads(1)
    threadpool_limits(limits=1, user_api="blas")
    global _PROGRESS
    _PROGRESS = progress


_PROGRESS: Any = None


def _part(part: int, args: tuple[Any, ...], kwargs: dict[str, Any]) -> list[PassLimit]:
    def report(k: int, n_open: int) -> None:
        if _PROGRESS is not None:
            _PROGRESS.put((part, k, n_open))

    return pass_limits(*args, **kwargs, on_round=report)


def pass_limits_parallel(
    policies: Sequence[Policy],
    params: Sequence[TurningParams],
    guesses: Sequence[float],
    *,
    reach: Sequence[float],
    workers: int = 2,
    on_round: Any = None,
    **kwargs: Any,
) -> list[PassLimit]:
    """:func:`~lathe_env.evaluation.productivity.pass_limits` of each ``(policy, params, guess, reach)``, the
    conditions dealt into at most ``workers`` parts (module docstring) searched in as many processes, the results
    in the order of the conditions. ``workers = 1``, or a single condition: in this process. Other keyword
    arguments are :func:`pass_limits`'s."""
    n = len(params)
    if not (len(policies) == len(guesses) == len(reach) == n):
        raise ValueError("pass_limits_parallel: one policy, guess and reach per parameter set")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be a whole number >= 1, got {workers!r}")
    if workers == 1 or n < 2:
        return pass_limits(list(policies), list(params), list(guesses), reach=list(reach), on_round=on_round, **kwargs)
    # a pass's cost: its segments, the working length over the feed speed
    cost = [1.0 / (p.cut.a0 * p.cut.rpm) for p in params]
    parts = deal([id(q) for q in policies], cost, workers)
    ctx = mp.get_context("spawn")
    with ctx.Manager() as manager:
        progress = manager.Queue()
        with ProcessPoolExecutor(len(parts), mp_context=ctx, initializer=_init_worker, initargs=(progress,)) as ex:
            futures = [
                ex.submit(_part, j, ([policies[i] for i in r], [params[i] for i in r], [guesses[i] for i in r]),
                          {"reach": [reach[i] for i in r], **kwargs})
                for j, r in enumerate(parts)
            ]  # fmt: skip
            rounds = [0] * len(parts)
            open_ = [len(r) for r in parts]
            while not all(f.done() for f in futures):
                try:
                    j, k, n_open = progress.get(timeout=0.5)
                except queue.Empty:
                    continue
                rounds[j], open_[j] = k, n_open
                if on_round is not None:
                    on_round(sum(rounds), sum(open_))
            results = [f.result() for f in futures]
    out: list[PassLimit | None] = [None] * n
    for r, res in zip(parts, results, strict=True):
        for i, lim in zip(r, res, strict=True):
            out[i] = lim
    return [lim for lim in out if lim is not None]
