"""Rows 1 and 2 of ``bench/throughput.py``: the single env (steps/s and reset time against CartPole-v1) and the
vector env (env-steps/s at each N against CartPole's vector env, lathe seconds per wall second, memory per env)."""

from __future__ import annotations

import functools
import os
import subprocess
import sys
import time
from typing import Any

import gymnasium as gym
import numpy as np
from table import Budget, Row, fmt_rate, fmt_ratio, pass_miss
from timing import medians, one_thread, peak_kb_per_env, reset_time_ms, steps_per_second, vector_steps_per_second

import lathe_env  # noqa: F401  (registers lathe_env/Turning-v0 and lathe_env/TurningRandom-v0)

#: Absolute target for the single Turning-v0 env [steps/s].
TARGET_RATE = 50_000.0
#: Target for the ratio Turning-v0 / CartPole-v1 of single-env step rates.
TARGET_RATIO = 0.5
#: Number of envs at which the vector targets apply.
VEC_TARGET_N = 256
#: Absolute target for the vector env at :data:`VEC_TARGET_N` envs [env-steps/s].
TARGET_VEC_RATE = 1_500_000.0
#: Target for the ratio of vector env-steps/s, Turning with numba on ONE thread / CartPole (numpy, one thread
#: too), at :data:`VEC_TARGET_N` envs: the same hardware on both sides.
TARGET_VEC_RATIO = 0.3
#: Under load (both cores busy with other processes) the automatic kernel choice must not be slower than the
#: serial kernel; the ratio is measured, so it gets the noise of the measurement as slack.
TARGET_LOAD_RATIO = 0.95
#: Numbers of envs of the vector rows.
VEC_SIZES = (1, 16, 256, 1024)
#: The realistic rig (valve input stage, end stops, sensor filter, latency) against the ideal one, same run.
TARGET_V1_RATIO = 0.8
#: Turning-v2 (the real cut: the Kienzle law, the force noise) against Turning-v1, same measurement and target.
TARGET_V2_RATIO = 0.8


def _version_pair(b: Budget, new: int, ref: int, label: str, target: float) -> list[Row]:
    """Turning-v{new} against Turning-v{ref} in the same process: the single env and the vector env at N=256 on
    one thread (each ratio the median of interleaved repeats, so that both see the same machine load)."""
    rows = []
    single = [gym.make(f"lathe_env/Turning-v{v}") for v in (new, ref)]
    a1 = np.zeros(1, np.float32)
    for env in single:
        env.reset(seed=0)
        steps_per_second(env, a1, min(b.single_steps, 5_000))
    r1, r0 = medians([functools.partial(steps_per_second, env, a1, b.single_steps) for env in single], b.repeats)
    for env in single:
        env.close()
    n = VEC_TARGET_N
    n_steps = min(b.vec_max_steps, max(b.vec_min_steps, b.vec_env_steps // n))
    vecs = [
        gym.make_vec(f"lathe_env/Turning-v{v}", num_envs=n, vectorization_mode="vector_entry_point") for v in (new, ref)
    ]
    an = np.zeros((n, 1), np.float32)
    for venv in vecs:
        venv.reset(seed=0)
        one_thread(vector_steps_per_second, venv, an, max(1, n_steps // 5))
    v1, v0 = medians(
        [functools.partial(one_thread, vector_steps_per_second, venv, an, n_steps) for venv in vecs], b.repeats
    )
    for venv in vecs:
        venv.close()
    for what, x1, x0 in (("single env steps/s", r1, r0), (f"vector env-steps/s, N={n}, numba on 1 thread", v1, v0)):
        rows.append(
            Row(
                f"{what}, Turning-v{new} ({label}) vs Turning-v{ref}",
                fmt_rate(x1),
                fmt_rate(x0),
                fmt_ratio(x1 / x0),
                f">= {target}x",
                pass_miss(x1 / x0 >= target),
            )
        )
    return rows


def version_rows(b: Budget) -> list[Row]:
    """Each rig against the one before it: Turning-v1 against Turning-v0, Turning-v2 against Turning-v1."""
    return _version_pair(b, 1, 0, "realistic rig", TARGET_V1_RATIO) + _version_pair(
        b, 2, 1, "the real cut", TARGET_V2_RATIO
    )


def single_env_rows(b: Budget) -> list[Row]:
    """Row 1: single-env steps/s against CartPole-v1, and the reset time of TurningRandom-v0."""
    turning = gym.make("lathe_env/Turning-v0")
    cartpole = gym.make("CartPole-v1")
    a_turning = np.zeros(1, np.float32)
    a_cartpole = 0
    turning.reset(seed=0)
    cartpole.reset(seed=0)
    # warm-up: numba compilation (or loading from its cache) and the interpreter's first passes
    warm = min(b.single_steps, 5_000)
    steps_per_second(turning, a_turning, warm)
    steps_per_second(cartpole, a_cartpole, warm)
    rate_t, rate_c = medians(
        [
            lambda: steps_per_second(turning, a_turning, b.single_steps),
            lambda: steps_per_second(cartpole, a_cartpole, b.single_steps),
        ],
        b.repeats,
    )
    rnd = gym.make("lathe_env/TurningRandom-v0")
    reset_rnd, reset_fix = medians(
        [lambda: reset_time_ms(rnd, b.n_resets), lambda: reset_time_ms(turning, b.n_resets)], b.repeats
    )
    for env in (turning, cartpole, rnd):
        env.close()
    ratio = rate_t / rate_c
    return [
        Row(
            "single env steps/s, Turning-v0 vs CartPole-v1 (gym.make)",
            fmt_rate(rate_t),
            fmt_rate(rate_c),
            fmt_ratio(ratio),
            f">= {TARGET_RATIO}x",
            pass_miss(ratio >= TARGET_RATIO),
        ),
        Row(
            "single env steps/s, Turning-v0 absolute",
            fmt_rate(rate_t),
            target=f">= {TARGET_RATE:,.0f}",
            status=pass_miss(rate_t >= TARGET_RATE),
        ),
        Row(
            "reset [ms], TurningRandom-v0 vs Turning-v0",
            f"{reset_rnd:.3g}",
            f"{reset_fix:.3g}",
            fmt_ratio(reset_rnd / reset_fix),
        ),
    ]


def vector_rows(b: Budget, dt_control: float) -> list[Row]:
    """Row 2: vector env-steps/s against CartPole's vector env at each N (and, at :data:`VEC_TARGET_N`, against
    the same env with numba on one thread), lathe seconds per wall second, memory per env."""
    rates: list[Row] = []
    sims: list[Row] = []
    mems: list[Row] = []
    for n in VEC_SIZES:
        n_steps = min(b.vec_max_steps, max(b.vec_min_steps, b.vec_env_steps // n))
        a_t = np.zeros((n, 1), np.float32)
        a_c = np.zeros(n, np.int64)

        def make_t(n: int = n) -> gym.vector.VectorEnv[Any, Any, Any]:
            return gym.make_vec("lathe_env/Turning-v0", num_envs=n, vectorization_mode="vector_entry_point")

        def make_c(n: int = n) -> gym.vector.VectorEnv[Any, Any, Any]:
            return gym.make_vec("CartPole-v1", num_envs=n, vectorization_mode="vector_entry_point")

        turning, cartpole = make_t(), make_c()
        turning.reset(seed=0)
        cartpole.reset(seed=0)
        warm = max(1, n_steps // 5)  # warm-up: kernel loading, and from PARALLEL_MIN_ENVS the timing of both kernels
        vector_steps_per_second(turning, a_t, warm)
        vector_steps_per_second(cartpole, a_c, warm)
        at_target = n == VEC_TARGET_N
        measures = [
            functools.partial(vector_steps_per_second, turning, a_t, n_steps),
            functools.partial(vector_steps_per_second, cartpole, a_c, n_steps),
        ]
        if at_target:  # the target is on one core: numba's kernels on one thread, as numpy's CartPole runs
            measures.append(functools.partial(one_thread, vector_steps_per_second, turning, a_t, n_steps))
        rate_t, rate_c, *rate_1 = medians(measures, b.repeats)
        turning.close()
        cartpole.close()
        mem_t = peak_kb_per_env(make_t, a_t, b.mem_steps)
        mem_c = peak_kb_per_env(make_c, a_c, b.mem_steps)
        ratio = rate_t / rate_c
        if at_target:
            ratio_1 = rate_1[0] / rate_c
            rates.append(
                Row(
                    f"vector env-steps/s, N={n}, Turning-v0 with numba on 1 thread vs CartPole-v1 (numpy, 1 thread)",
                    fmt_rate(rate_1[0]),
                    fmt_rate(rate_c),
                    fmt_ratio(ratio_1),
                    f">= {TARGET_VEC_RATIO}x",
                    pass_miss(ratio_1 >= TARGET_VEC_RATIO),
                )
            )
            rates.append(
                Row(
                    f"vector env-steps/s, N={n}, Turning-v0 all threads (automatic kernel choice) vs CartPole-v1",
                    fmt_rate(rate_t),
                    fmt_rate(rate_c),
                    fmt_ratio(ratio),
                )
            )
            rates.append(
                Row(
                    f"vector env-steps/s, N={n}, Turning-v0: what the other threads add (all vs 1)",
                    fmt_rate(rate_t),
                    fmt_rate(rate_1[0]),
                    fmt_ratio(rate_t / rate_1[0]),
                )
            )
            rates.append(
                Row(
                    f"vector env-steps/s, N={n}, Turning-v0 absolute (all threads)",
                    fmt_rate(rate_t),
                    target=f">= {TARGET_VEC_RATE:,.0f}",
                    status=pass_miss(rate_t >= TARGET_VEC_RATE),
                )
            )
        else:
            rates.append(
                Row(
                    f"vector env-steps/s, N={n}, Turning-v0 vs CartPole-v1",
                    fmt_rate(rate_t),
                    fmt_rate(rate_c),
                    fmt_ratio(ratio),
                )
            )
        sims.append(Row(f"lathe s per wall s, N={n}, Turning-v0 vector env", fmt_rate(rate_t * dt_control)))
        mems.append(
            Row(
                f"peak memory per env [kB], N={n}, Turning-v0 vs CartPole-v1",
                f"{mem_t:.3g}",
                f"{mem_c:.3g}",
                fmt_ratio(mem_t / mem_c),
            )
        )
    return rates + sims + mems


#: A process that keeps one core busy for a bounded time [s] (the load of :func:`under_load_rows`).
_BURN = "import sys, time\nend = time.perf_counter() + float(sys.argv[1])\nwhile time.perf_counter() < end:\n    pass\n"


def under_load_rows(b: Budget) -> list[Row]:
    """The automatic kernel choice against the serial kernel while other processes keep every core busy.

    One busy process per core, bounded in time, started after the warm-up and stopped after the measurement; the
    two modes alternate so both see the same load.
    """
    n = VEC_TARGET_N
    n_steps = min(b.vec_max_steps, max(b.vec_min_steps, b.vec_env_steps // n))
    a_t = np.zeros((n, 1), np.float32)
    envs = {}
    for mode in (None, False):
        env = gym.make_vec("lathe_env/Turning-v0", num_envs=n, vectorization_mode="vector_entry_point")
        env.reset(seed=0)
        env.unwrapped.batch.core.parallel = mode  # type: ignore[attr-defined]
        vector_steps_per_second(env, a_t, max(1, n_steps // 5))
        envs[mode] = env
    budget_s = 60.0 + 10.0 * b.repeats  # the burners end by themselves even if this process dies
    burners = [subprocess.Popen([sys.executable, "-c", _BURN, str(budget_s)]) for _ in range(os.cpu_count() or 1)]
    try:
        time.sleep(0.5)  # let the load settle
        rate_auto, rate_serial = medians(
            [
                functools.partial(vector_steps_per_second, envs[None], a_t, n_steps),
                functools.partial(vector_steps_per_second, envs[False], a_t, n_steps),
            ],
            b.repeats,
        )
    finally:
        for p in burners:
            p.terminate()
            p.wait()
        for env in envs.values():
            env.close()
    ratio = rate_auto / rate_serial
    return [
        Row(
            f"vector env-steps/s, N={n}, every core busy with another process: automatic choice vs serial kernel",
            fmt_rate(rate_auto),
            fmt_rate(rate_serial),
            fmt_ratio(ratio),
            f">= {TARGET_LOAD_RATIO}x",
            pass_miss(ratio >= TARGET_LOAD_RATIO),
        )
    ]
