"""Helpers shared by the tests of the single env (tests/envs/test_env*.py)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

import lathe_env

TURNING = "lathe_env/Turning-v0"
RANDOM = "lathe_env/TurningRandom-v0"
ENV_IDS = [TURNING, RANDOM]
OBS_MODES = ["measured", "full"]

#: The DESIGN contract of ``info`` at every step, plus the derived and saturation entries.
CONTRACT_KEYS = ("x_w", "x_ct", "d", "F_mp", "F_ext", "u", "i", "x_v", "P_L", "in_cut", "t")
FLOAT_KEYS = ("x_w", "x_ct", "d", "F_mp", "F_ext", "u", "i", "x_v", "P_L", "t", "vibration", "d_eq", "stroke")
BOOL_KEYS = ("in_cut", "action_clipped", "spool_saturated", "pressure_saturated", "at_end_stop")


def make(env_id: str = TURNING, **kwargs: Any) -> gym.Env[Any, Any]:
    """``gym.make`` with the given keyword arguments (the registered wrappers included)."""
    return gym.make(env_id, **kwargs)


def act(value: float) -> NDArray[np.float32]:
    """An action of the documented shape and dtype."""
    return np.array([value], dtype=np.float32)


def action_sequence(n: int, seed: int = 12345, amplitude: float = 1.2) -> NDArray[np.float32]:
    """A fixed pseudo-random action sequence (n, 1), uniform in +-amplitude (beyond 1 to include clipping)."""
    return np.random.default_rng(seed).uniform(-amplitude, amplitude, size=(n, 1)).astype(np.float32)


def rollout(env_id: str, seed: int, n_steps: int = 200, **kwargs: Any) -> list[tuple[Any, ...]]:
    """Reset with ``seed`` and step through :func:`action_sequence`, resetting (unseeded) at episode ends."""
    env = make(env_id, **kwargs)
    obs, info = env.reset(seed=seed)
    record: list[tuple[Any, ...]] = [("reset", obs, info)]
    for a in action_sequence(n_steps):
        obs, reward, terminated, truncated, info = env.step(a)
        record.append(("step", obs, reward, terminated, truncated, info))
        if terminated or truncated:
            obs, info = env.reset()
            record.append(("reset", obs, info))
    env.close()
    return record


def assert_same_record(a: list[tuple[Any, ...]], b: list[tuple[Any, ...]]) -> None:
    """Two rollouts are identical: observations bit for bit, rewards, flags and info dicts exactly."""
    assert len(a) == len(b)
    for ra, rb in zip(a, b, strict=True):
        assert ra[0] == rb[0]
        assert ra[1].dtype == rb[1].dtype == np.float32
        np.testing.assert_array_equal(ra[1], rb[1])
        assert ra[2:] == rb[2:]


def p_with(**groups: Any) -> lathe_env.TurningParams:
    """Default parameters with whole groups replaced."""
    return lathe_env.default_params().replace(**groups)


# ------------------------------------------------------------------------------------ API checkers
