"""The env layer: one configuration, the batch logic, the single env, the native vector env, rendering.

* :mod:`~lathe_env.envs.config`: :class:`EnvConfig` (every env option) and :class:`RandomConditions`;
* :mod:`~lathe_env.envs.batch`: :class:`EnvBatch`, observations, noise, reward, termination and infos of n envs;
* :mod:`~lathe_env.envs.env`: :class:`TurningEnv` (Gymnasium), the batch of one;
* :mod:`~lathe_env.envs.vector_env`: :class:`TurningVectorEnv` (``gymnasium.vector.VectorEnv``), the batch of N;
* :mod:`~lathe_env.envs.render`: ``rgb_array`` frames;
* :mod:`~lathe_env.envs.sb3`: the Stable-Baselines3 ``VecEnv`` adapter (imports SB3: not imported here).
"""

from lathe_env.envs.batch import EnvBatch
from lathe_env.envs.config import EnvConfig, RandomConditions
from lathe_env.envs.env import TurningEnv
from lathe_env.envs.vector_env import TurningVectorEnv

__all__ = ["EnvBatch", "EnvConfig", "RandomConditions", "TurningEnv", "TurningVectorEnv"]
