"""Row 4 of ``bench/throughput.py``: PPO training timesteps/s on Turning-v0 (through our SB3 adapter, and through
SB3's ``make_vec_env``) against Pendulum-v1."""

from __future__ import annotations

import functools
import time
from typing import Any

from table import Budget, Row, fmt_rate, fmt_ratio, pass_miss
from timing import medians

#: Target for PPO timesteps/s, Turning-v0 through the adapter / Pendulum-v1.
TARGET_SB3_RATIO = 0.9
#: PPO settings of row 4.
SB3_ENVS = 8
SB3_N_STEPS = 256
SB3_BATCH_SIZE = 256


def sb3_rows(b: Budget) -> list[Row]:
    """Row 4: PPO training timesteps/s on Turning-v0 (adapter; DummyVecEnv) against Pendulum-v1."""
    # heavy optional dependencies: imported when used
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    from lathe_env.envs.sb3 import make_sb3_vec_env

    torch.set_num_threads(1)  # the same for all three: one thread each, no contention with numba's pool
    venvs = {
        "adapter": make_sb3_vec_env("lathe_env/Turning-v0", n_envs=SB3_ENVS, seed=0),
        "dummy": make_vec_env("lathe_env/Turning-v0", n_envs=SB3_ENVS, seed=0),
        "pendulum": make_vec_env("Pendulum-v1", n_envs=SB3_ENVS, seed=0),
    }
    models = {
        k: PPO("MlpPolicy", v, n_steps=SB3_N_STEPS, batch_size=SB3_BATCH_SIZE, device="cpu", seed=0, verbose=0)
        for k, v in venvs.items()
    }
    for m in models.values():  # warm-up: one rollout and its update
        m.learn(SB3_ENVS * SB3_N_STEPS)

    def rate(m: Any) -> float:
        t0 = time.perf_counter()
        m.learn(b.sb3_timesteps, reset_num_timesteps=True)
        return float(m.num_timesteps / (time.perf_counter() - t0))

    r_a, r_d, r_p = medians([functools.partial(rate, m) for m in models.values()], b.sb3_repeats)
    for v in venvs.values():
        v.close()
    ratio = r_a / r_p
    net = f"MlpPolicy [64,64], {SB3_ENVS} envs, n_steps={SB3_N_STEPS}, batch {SB3_BATCH_SIZE}"
    return [
        Row(
            f"PPO timesteps/s ({net}): Turning-v0 adapter (VecMonitor) vs Pendulum-v1 (DummyVecEnv)",
            fmt_rate(r_a),
            fmt_rate(r_p),
            fmt_ratio(ratio),
            f">= {TARGET_SB3_RATIO}x",
            pass_miss(ratio >= TARGET_SB3_RATIO),
        ),
        Row(
            f"PPO timesteps/s ({net}): Turning-v0 via make_vec_env (DummyVecEnv) vs Pendulum-v1",
            fmt_rate(r_d),
            fmt_rate(r_p),
            fmt_ratio(r_d / r_p),
        ),
        Row(
            "PPO timesteps/s: Turning-v0 adapter vs Turning-v0 DummyVecEnv",
            fmt_rate(r_a),
            fmt_rate(r_d),
            fmt_ratio(r_a / r_d),
        ),
    ]
