"""Timing helpers of ``bench/throughput.py``: step rates of single and vector envs, reset times, interleaved
repeats and their medians, peak memory per env, and numba forced to one thread.

Imported by ``bench/throughput.py`` (which sets single-threaded BLAS before numpy loads; see its docstring).
"""

from __future__ import annotations

import statistics
import time
import tracemalloc
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numba


def steps_per_second(env: gym.Env[Any, Any], action: Any, n_steps: int) -> float:
    """Step ``env`` ``n_steps`` times with the constant ``action``; return the rate [steps/s].

    The env is reset whenever an episode ends (inside the timed loop); it must have been reset before. Time
    is measured with :func:`time.perf_counter`.
    """
    step = env.step
    reset = env.reset
    t0 = time.perf_counter()
    for _ in range(n_steps):
        _, _, terminated, truncated, _ = step(action)
        if terminated or truncated:
            reset()
    elapsed = time.perf_counter() - t0
    return n_steps / elapsed


def vector_steps_per_second(env: gym.vector.VectorEnv[Any, Any, Any], action: Any, n_steps: int) -> float:
    """Step the vector ``env`` ``n_steps`` times with the constant batched ``action``; return env-steps/s.

    The env must have been reset; sub-envs that end are reset by the env itself (its autoreset), inside the
    timed loop.
    """
    step = env.step
    t0 = time.perf_counter()
    for _ in range(n_steps):
        step(action)
    elapsed = time.perf_counter() - t0
    return n_steps * env.num_envs / elapsed


def reset_time_ms(env: gym.Env[Any, Any], n_resets: int) -> float:
    """Median wall time of one ``env.reset()`` [ms] over ``n_resets`` resets (after one warm-up reset)."""
    env.reset(seed=0)
    times = []
    for _ in range(n_resets):
        t0 = time.perf_counter()
        env.reset()
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def interleaved(measures: Sequence[Callable[[], float]], repeats: int) -> list[list[float]]:
    """Call each of ``measures`` ``repeats`` times in alternating order (as listed in even repeats, reversed in
    odd ones), so that a drift of the machine's speed falls on all of them alike; the results, per measure."""
    results: list[list[float]] = [[] for _ in measures]
    for r in range(repeats):
        order = range(len(measures)) if r % 2 == 0 else range(len(measures) - 1, -1, -1)
        for i in order:
            results[i].append(measures[i]())
    return results


def medians(measures: Sequence[Callable[[], float]], repeats: int) -> list[float]:
    """Medians of :func:`interleaved`."""
    return [statistics.median(r) for r in interleaved(measures, repeats)]


def peak_kb_per_env(make: Callable[[], gym.vector.VectorEnv[Any, Any, Any]], action: Any, n_steps: int) -> float:
    """Peak traced memory [kB] of creating, resetting and stepping ``n_steps`` times the vector env ``make()``,
    divided by its number of envs (:mod:`tracemalloc`; numpy reports its buffers to it)."""
    tracemalloc.start()
    try:
        env = make()
        env.reset(seed=0)
        for _ in range(n_steps):
            env.step(action)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    n = env.num_envs
    env.close()
    return peak / n / 1e3


def _timed(fn: Callable[[], object]) -> float:
    """Wall time of one call of ``fn`` [s]."""
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def one_thread(fn: Callable[..., float], *args: Any) -> float:
    """``fn(*args)`` with numba's parallel kernels on one thread (the thread count restored after)."""
    n = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        return fn(*args)
    finally:
        numba.set_num_threads(n)
