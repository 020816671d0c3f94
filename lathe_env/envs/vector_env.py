"""The native vector environment: ``N`` lathes stepped together by one call into the batch-first physics core.

>>> import gymnasium as gym, lathe_env
>>> envs = gym.make_vec("lathe_env/TurningRandom-v0", num_envs=256, vectorization_mode="vector_entry_point")
>>> obs, info = envs.reset(seed=0)          # sub-env i is seeded with 0 + i, as Gymnasium's SyncVectorEnv does
>>> obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from lathe_env.envs.batch import OBS_BOUND, STEP_INFO_KEYS, EnvBatch
from lathe_env.envs.config import EnvConfig
from lathe_env.envs.task import as_real_actions
from lathe_env.params import TurningParams, default_params

__all__ = ["TurningVectorEnv"]


class TurningVectorEnv(VectorEnv[NDArray[np.float32], NDArray[np.float32], NDArray[Any]]):
    """``num_envs`` copies of :class:`lathe_env.envs.env.TurningEnv` advanced in lockstep by one physics call per step.

    Every sub-env is exactly the single env with the same seed: the same observations, rewards, flags and infos
    step by step, bit for bit (tested against Gymnasium's ``SyncVectorEnv`` over ``TurningEnv``), because both run
    the same code, :class:`lathe_env.envs.batch.EnvBatch`, on batches of ``N`` and of 1.

    Arguments: ``num_envs``; ``params`` (one :class:`TurningParams` for all, or a sequence of ``num_envs``, one
    per sub-env: e.g. a grid of cutting conditions); ``autoreset_mode`` (Gymnasium's
    :class:`~gymnasium.vector.AutoresetMode` or its value, default ``NEXT_STEP``); the env options as
    :class:`TurningEnv` takes them, a ``config`` (:class:`~lathe_env.envs.config.EnvConfig`) and/or keywords
    (``randomize`` draws a new condition for each sub-env at each of its resets, from that sub-env's own
    generator).

    Spaces: ``single_observation_space`` / ``single_action_space`` are the single env's;
    ``observation_space`` is ``Box(-100, 100, (N, n_obs), float32)`` and ``action_space``
    ``Box(-1, 1, (N, 1), float32)``; actions of shape ``(N,)`` are accepted too.

    Autoreset (https://farama.org/Vector-Autoreset-Mode), as ``SyncVectorEnv`` does it:

    * ``NEXT_STEP``: a sub-env that ended is reset at the next ``step`` (its action ignored, reward 0, flags
      False, the reset observation and the reset info returned);
    * ``SAME_STEP``: it is reset in the step that ended it; the last observation is in
      ``info["final_obs"]`` (object array) and its info in ``info["final_info"]``;
    * ``DISABLED``: the caller resets with ``reset(options={"reset_mask": mask})``.

    Autoresets use the default reset options (``start="entry"``), as Gymnasium's vector envs do. ``info`` is
    batched: ``info[key]`` an array over the sub-envs and ``info["_" + key]`` a mask of the sub-envs that have it.
    Rendering is not supported (render one :class:`TurningEnv` instead).
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}  # noqa: RUF012 (Gymnasium convention)

    def __init__(
        self,
        num_envs: int = 1,
        params: TurningParams | Sequence[TurningParams] | None = None,
        *,
        config: EnvConfig | None = None,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
        max_episode_steps: int | None = None,
        **options: Any,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, int | np.integer) or num_envs < 1:
            raise ValueError(f"num_envs must be a whole number >= 1, got {num_envs!r}")
        cap = max_episode_steps
        if cap is not None and (isinstance(cap, bool) or not isinstance(cap, int | np.integer) or cap < 1):
            raise ValueError(f"max_episode_steps must be a whole number >= 1 or None, got {cap!r}")
        if render_mode is not None:
            raise ValueError(f"TurningVectorEnv does not render, got render_mode={render_mode!r}")
        try:
            mode = autoreset_mode if isinstance(autoreset_mode, AutoresetMode) else AutoresetMode(autoreset_mode)
        except ValueError:
            known = [m.value for m in AutoresetMode]
            raise ValueError(f"autoreset_mode must be one of {known}, got {autoreset_mode!r}") from None
        n = int(num_envs)
        cfg = EnvConfig.from_kwargs(config, **options)
        if params is None:
            plist = [default_params(cfg.version)] * n
        elif isinstance(params, TurningParams):
            plist = [params] * n
        else:
            plist = list(params)
            if len(plist) != n:
                raise ValueError(f"params: got {len(plist)} parameter sets for num_envs={n}")
        self._batch = EnvBatch(plist, cfg, None if cap is None else int(cap))
        self.config = cfg
        self.num_envs = n
        self.autoreset_mode = mode
        self.metadata = {"render_modes": [], "autoreset_mode": mode}
        self.render_mode = None
        self.single_action_space = gym.spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
        self.single_observation_space = gym.spaces.Box(-OBS_BOUND, OBS_BOUND, (self._batch.n_obs,), dtype=np.float32)
        self.action_space = batch_space(self.single_action_space, n)
        self.observation_space = batch_space(self.single_observation_space, n)
        self._rngs: list[np.random.Generator | None] = [None] * n
        self._autoreset = np.zeros(n, dtype=bool)
        self._actions = np.zeros(n)
        self._mask_keys = ["_" + key for key in STEP_INFO_KEYS]
        all_true = np.ones((len(STEP_INFO_KEYS), n), dtype=bool)
        all_true.flags.writeable = False
        self._all_reported = dict(zip(self._mask_keys, all_true, strict=True))
        self._ready = False  # every sub-env has been reset once

    # ------------------------------------------------------------------ access
    @property
    def batch(self) -> EnvBatch:
        """The shared env logic and physics core (``batch.core``) of all sub-envs."""
        return self._batch

    @property
    def params(self) -> list[TurningParams]:
        """The parameters of each sub-env's current episode."""
        return list(self._batch.params)

    @property
    def sub_np_random(self) -> list[np.random.Generator | None]:
        """The generator of each sub-env (what ``TurningEnv.np_random`` is for the single env)."""
        return list(self._rngs)

    # --------------------------------------------------------------------- API
    def reset(
        self, *, seed: int | Sequence[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Reset all sub-envs (or those of ``options["reset_mask"]``).

        ``seed``: ``None`` (keep each sub-env's generator; fresh entropy the first time), an int (sub-env ``i``
        gets ``seed + i``) or a list of ``num_envs`` ints or ``None``. Other options go to every reset sub-env
        (``start``, ``perturbation``, ``position``, ``at_position``, as :meth:`TurningEnv.reset`; ``position`` and
        ``at_position`` may also be a sequence of ``num_envs`` positions, one per sub-env).
        """
        n = self.num_envs
        if seed is None:
            seeds: list[int | None] = [None] * n
        elif isinstance(seed, int | np.integer) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(n)]
        else:
            seeds = list(seed)  # type: ignore[arg-type]
            if len(seeds) != n:
                raise ValueError(f"seed: a list must have num_envs={n} entries, got {len(seeds)}")
        opts = {} if options is None else dict(options)
        mask = opts.pop("reset_mask", None)
        if mask is None:
            mask = np.ones(n, dtype=bool)
        else:
            if not isinstance(mask, np.ndarray) or mask.dtype != np.bool_ or mask.shape != (n,):
                raise ValueError(f"options['reset_mask'] must be a bool array of shape ({n},), got {mask!r}")
            if not mask.any():
                raise ValueError("options['reset_mask'] must select at least one sub-env")
        if seed is not None:
            self._np_random, self._np_random_seed = seeding.np_random(seeds[0] if isinstance(seeds[0], int) else None)
        per_env: dict[str, Any] = {}
        for name in ("position", "at_position"):
            values = opts.get(name)
            if values is not None and np.ndim(values) == 1:
                if len(values) != n:
                    raise ValueError(f"options[{name!r}]: a sequence must have num_envs={n} entries, got {len(values)}")
                per_env[name] = values
            # (one position for all, or none: the option goes to every sub-env as it is)
        infos: dict[str, Any] = {}
        for i in np.flatnonzero(mask).tolist():
            s = seeds[i]
            if s is not None or self._rngs[i] is None:
                self._rngs[i] = seeding.np_random(s)[0]
            for name, values in per_env.items():
                opts[name] = values[i]
            _, info = self._batch.reset(i, self._rng(i), opts)
            infos = self._add_info(infos, info, i)
        self._autoreset[mask] = False
        self._ready = all(r is not None for r in self._rngs)
        return self._batch.obs32.copy(), infos

    def step(
        self, actions: Any
    ) -> tuple[NDArray[np.float32], NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_], dict[str, Any]]:
        """Step all sub-envs with ``actions`` ``(N, 1)`` or ``(N,)`` (fractions of ``u_max``; clipped to [-1, 1],
        non-finite values raise ``ValueError``)."""
        n = self.num_envs
        shape = np.shape(actions)
        if shape not in ((n, 1), (n,)):
            raise ValueError(f"actions must have shape ({n}, 1) or ({n},), got {shape}")
        if not self._ready:
            raise gym.error.ResetNeeded("call reset() before step()")
        b = self._batch
        resetting = None
        if self.autoreset_mode == AutoresetMode.NEXT_STEP and self._autoreset.any():
            resetting = self._autoreset.copy()
        if self.autoreset_mode == AutoresetMode.DISABLED and self._autoreset.any():
            e = int(np.flatnonzero(self._autoreset)[0])
            raise RuntimeError(
                f"sub-env {e} ended and autoreset_mode is DISABLED: reset it with options={{'reset_mask': mask}}"
            )
        self._actions[:] = np.reshape(as_real_actions(actions, "actions"), n)
        if resetting is not None:
            self._actions[resetting] = 0.0  # ignored: these sub-envs are reset below (may be NaN, say)
        b.set_actions(self._actions)
        out = b.step()
        infos: dict[str, Any] = b.batched_info(out)
        if resetting is None and self.autoreset_mode != AutoresetMode.SAME_STEP:
            # every sub-env reports every key: the masks are all True, one read-only block shared by the steps
            infos.update(self._all_reported)
        else:
            masks = np.ones((len(STEP_INFO_KEYS), n), dtype=bool)  # this step's own: resets clear rows of it
            infos.update(zip(self._mask_keys, masks, strict=True))
        reward = b.reward.copy()
        terminated = b.terminated.copy()
        truncated = b.truncated.copy()
        if resetting is not None:
            for key in STEP_INFO_KEYS:  # these sub-envs report their reset, not this step
                infos[key][resetting] = 0
                infos["_" + key][resetting] = False
            for i in np.flatnonzero(resetting).tolist():
                _, info = b.reset(i, self._rng(i))
                infos = self._add_info(infos, info, i)
            reward[resetting] = 0.0
            terminated[resetting] = False
            truncated[resetting] = False
        done = terminated | truncated
        same_step_resets = self.autoreset_mode == AutoresetMode.SAME_STEP and bool(done.any())
        if same_step_resets:
            for i in np.flatnonzero(done).tolist():
                final = {"final_obs": b.obs32[i].copy(), "final_info": b.info(i, out)}
                infos = self._add_info(infos, final, i)
                for key in STEP_INFO_KEYS:
                    infos[key][i] = 0
                    infos["_" + key][i] = False
                _, info = b.reset(i, self._rng(i))
                infos = self._add_info(infos, info, i)
        else:
            self._autoreset[:] = done
        if resetting is not None or same_step_resets:
            for key in STEP_INFO_KEYS:  # a key no sub-env reports is absent, as in Gymnasium's batched infos
                if key in infos and not infos["_" + key].any():
                    del infos[key], infos["_" + key]
        return b.obs32.copy(), reward, terminated, truncated, infos

    def _rng(self, e: int) -> np.random.Generator:
        rng = self._rngs[e]
        if rng is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        return rng

    def close_extras(self, **kwargs: Any) -> None:
        """Nothing to release (no processes, no windows)."""
