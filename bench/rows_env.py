"""Rows 1 and 2 of ``bench/throughput.py``: the single env (steps/s and reset time against CartPole-v1) and the
vector env (env-steps/s at each N against CartPole's vector env, lathe seconds per wall second, memory per env)."""

from __future__ import annotations

import functools
from typing import Any

import gymnasium as gym
import numpy as np
from table import Budget, Row, fmt_rate, fmt_ratio, pass_miss
from timing import medians, one_thread, peak_kb_per_env, reset_time_ms, steps_per_second, vector_steps_per_second

import lathe_env  # noqa: F401  (registers lathe_env/Turning-v0 and lathe_env/TurningRandom-v0)

#: Absolute target for the single Turning-v0 env [steps/s].
TARGET_RATE = 50_000.0
#: Target for the ratio Turning-v0 / CartPole-v1 of single-env step rates.
TARGET_RATIO = 0.3
#: Number of envs at which the vector targets apply.
VEC_TARGET_N = 256
#: Absolute target for the vector env at :data:`VEC_TARGET_N` envs [env-steps/s].
TARGET_VEC_RATE = 1_500_000.0
#: Target for the ratio of vector env-steps/s, Turning / CartPole, at :data:`VEC_TARGET_N` envs.
TARGET_VEC_RATIO = 0.3
#: Numbers of envs of the vector rows.
VEC_SIZES = (1, 16, 256, 1024)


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
        if at_target:  # diagnostic: the same env with numba's parallel kernel on one thread
            measures.append(functools.partial(one_thread, vector_steps_per_second, turning, a_t, n_steps))
        rate_t, rate_c, *rate_1 = medians(measures, b.repeats)
        turning.close()
        cartpole.close()
        mem_t = peak_kb_per_env(make_t, a_t, b.mem_steps)
        mem_c = peak_kb_per_env(make_c, a_c, b.mem_steps)
        ratio = rate_t / rate_c
        rates.append(
            Row(
                f"vector env-steps/s, N={n}, Turning-v0 vs CartPole-v1",
                fmt_rate(rate_t),
                fmt_rate(rate_c),
                fmt_ratio(ratio),
                f">= {TARGET_VEC_RATIO}x" if at_target else "-",
                pass_miss(ratio >= TARGET_VEC_RATIO) if at_target else "info",
            )
        )
        if at_target:
            rates.append(
                Row(
                    f"vector env-steps/s, N={n}, Turning-v0 absolute",
                    fmt_rate(rate_t),
                    target=f">= {TARGET_VEC_RATE:,.0f}",
                    status=pass_miss(rate_t >= TARGET_VEC_RATE),
                )
            )
            rates.append(
                Row(
                    f"vector env-steps/s, N={n}, Turning-v0: numba forced to 1 thread vs default",
                    fmt_rate(rate_1[0]),
                    fmt_rate(rate_t),
                    fmt_ratio(rate_1[0] / rate_t),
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
