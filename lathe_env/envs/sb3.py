"""Stable-Baselines3 on the native vector env: an SB3 ``VecEnv`` over :class:`TurningVectorEnv`.

SB3 algorithms take their own ``VecEnv`` API (4-tuple ``step``, reset of finished envs inside the same step, the
last observation in ``info["terminal_observation"]``, ``info["TimeLimit.truncated"]``). :class:`TurningSB3VecEnv`
gives them that over the batch-first physics, with the semantics of SB3's ``DummyVecEnv`` over ``TurningEnv``
(same observations, rewards, dones and infos, tested), but one physics call per step for all envs:

>>> from stable_baselines3 import PPO
>>> from lathe_env.envs.sb3 import make_sb3_vec_env
>>> venv = make_sb3_vec_env("lathe_env/TurningRandom-v0", n_envs=8, seed=0)   # VecMonitor(TurningSB3VecEnv)
>>> model = PPO("MlpPolicy", venv).learn(10_000)

Needs the ``sb3`` extra (``pip install lathe_env[sb3]``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from numpy.typing import NDArray
from stable_baselines3.common.vec_env import VecEnv, VecMonitor
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvStepReturn

import lathe_env  # noqa: F401  (registers the ids: gym.spec below reads them)
from lathe_env.envs.vector_env import TurningVectorEnv

__all__ = ["TurningSB3VecEnv", "make_sb3_vec_env"]


class TurningSB3VecEnv(VecEnv):
    """SB3 ``VecEnv`` over a :class:`TurningVectorEnv` (created here from its keyword arguments, or passed).

    ``step`` returns ``(obs, rewards, dones, infos)``: ``dones = terminated | truncated``; a finished env is reset
    in the same step and its ``infos[i]`` (the single env's step info) carries ``terminal_observation`` and
    ``TimeLimit.truncated``; its reset info goes to ``reset_infos[i]``. ``seed(s)`` seeds env ``i`` with
    ``s + i`` at the next ``reset`` and ``set_options`` sets its reset options, as in SB3. Attributes asked of
    the sub-envs (``get_attr``) are the vector env's, which all sub-envs share.
    """

    def __init__(self, venv: TurningVectorEnv | None = None, **vector_kwargs: Any) -> None:
        if venv is None:
            venv = TurningVectorEnv(autoreset_mode=AutoresetMode.DISABLED, **vector_kwargs)
        elif vector_kwargs:
            raise ValueError(f"pass either venv or vector env arguments, not both (got {sorted(vector_kwargs)})")
        if not isinstance(venv, TurningVectorEnv):
            raise ValueError(f"venv must be a TurningVectorEnv, got {type(venv).__name__}")
        if venv.autoreset_mode != AutoresetMode.DISABLED:
            raise ValueError(
                f"venv must have autoreset_mode DISABLED (resets are done here), got {venv.autoreset_mode}"
            )
        self.venv = venv
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._actions = np.zeros((venv.num_envs, 1))
        self.render_mode = None

    def reset(self) -> NDArray[np.float32]:
        """Reset every env (with the seeds and options set since the last reset, then forgotten)."""
        n = self.num_envs
        groups: dict[str, list[int]] = {}
        for i, opt in enumerate(self._options):
            groups.setdefault(repr(sorted(opt.items())), []).append(i)
        obs = np.zeros((n, *self.observation_space.shape), dtype=np.float32)  # type: ignore[misc]
        for idx in groups.values():
            mask = np.zeros(n, dtype=bool)
            mask[idx] = True
            seeds: list[int | None] = [self._seeds[i] for i in range(n)]
            options = dict(self._options[idx[0]])
            options["reset_mask"] = mask
            o, info = self.venv.reset(seed=seeds, options=options)
            obs[mask] = o[mask]
            for i in idx:
                self.reset_infos[i] = _unbatch(info, i)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: NDArray[Any]) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, terminated, truncated, info = self.venv.step(self._actions)
        dones = terminated | truncated
        keys = [k for k in info if not k.startswith("_")]
        cols = [info[k].tolist() for k in keys]  # C-level conversion to Python scalars, as the single env returns
        infos: list[dict[str, Any]] = [dict(zip(keys, vals, strict=True)) for vals in zip(*cols, strict=True)]
        if dones.any():
            for i in np.flatnonzero(dones).tolist():
                infos[i]["terminal_observation"] = obs[i].copy()
                infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
            new_obs, reset_info = self.venv.reset(options={"reset_mask": dones})
            obs[dones] = new_obs[dones]
            for i in np.flatnonzero(dones).tolist():
                self.reset_infos[i] = _unbatch(reset_info, i)
        for i in np.flatnonzero(~dones).tolist():
            infos[i]["TimeLimit.truncated"] = False
        return obs, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    def _indices(self, indices: VecEnvIndices) -> list[int]:
        return list(self._get_indices(indices))

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        if not hasattr(self.venv, attr_name):
            raise AttributeError(f"TurningVectorEnv has no attribute {attr_name!r}")
        return [getattr(self.venv, attr_name) for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        if len(self._indices(indices)) != self.num_envs:
            raise ValueError("the sub-envs share one TurningVectorEnv: set attributes of all of them at once")
        setattr(self.venv, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
        method = getattr(self.venv, method_name)
        return [method(*method_args, **method_kwargs) for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._indices(indices)]

    def get_images(self) -> Sequence[NDArray[Any] | None]:
        return [None for _ in range(self.num_envs)]


def _unbatch(info: dict[str, Any], i: int) -> dict[str, Any]:
    """Env ``i``'s entries of a Gymnasium batched info (as the single env returned them)."""
    out: dict[str, Any] = {}
    for k, v in info.items():
        if k.startswith("_") or not info.get("_" + k, np.zeros(i + 1, dtype=bool))[i]:
            continue
        out[k] = v[i].item() if isinstance(v, np.ndarray) and v.dtype != object else v[i]
    return out


def make_sb3_vec_env(
    env_id: str = "lathe_env/Turning-v0",
    n_envs: int = 8,
    seed: int | None = None,
    *,
    monitor: bool = True,
    env_kwargs: dict[str, Any] | None = None,
) -> VecEnv:
    """An SB3 ``VecEnv`` of ``n_envs`` native sub-envs of ``env_id`` (its registered kwargs updated by
    ``env_kwargs``), seeded ``seed + i`` at the first reset and wrapped in ``VecMonitor`` (episode returns and
    lengths in ``info["episode"]``, as SB3's logger expects) unless ``monitor=False``."""
    spec = gym.spec(env_id)
    if spec.vector_entry_point != "lathe_env.envs.vector_env:TurningVectorEnv":
        raise ValueError(f"{env_id!r} is not a lathe_env environment with a native vector env")
    kwargs = {**spec.kwargs, **(env_kwargs or {})}
    venv: VecEnv = TurningSB3VecEnv(num_envs=n_envs, **kwargs)
    if seed is not None:
        venv.seed(seed)
    if monitor:
        venv = VecMonitor(venv)
    return venv
