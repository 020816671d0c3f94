r"""Stable-Baselines3 agents for the lathe: set-ups, hyperparameters, training environments and policy files.

Hyperparameters live in ``agents/hyperparams/<algo>.yml`` in rl-zoo3's format, keyed by env id, so the same file
drives ``python train.py train`` and ``python -m rl_zoo3.train --conf-file agents/hyperparams/<algo>.yml``::

    lathe_env/TurningRandom-v0:
      n_envs: 8                 # parallel envs (one native vector env, one physics call per step)
      n_timesteps: !!float 3e5  # budget
      policy: MlpPolicy
      normalize: "dict(norm_obs=True, norm_reward=False)"   # VecNormalize options (or true / false)
      env_kwargs: {history: 16, action_volts: 0.05}         # TurningEnv options
      learning_rate: lin_3e-4   # "lin_<v>": linear decay from v to 0; numbers are constants
      policy_kwargs: "dict(net_arch=[64, 64])"              # evaluated with dict / nn (torch.nn) in scope

``residual_volts: 0.005`` (train.py only) makes a residual policy: the agent's action 1.0 adds 5 mV to the tuned
cascade PID's voltage, so learning starts from the PID and refines it (files ``*_residual.yml``).

A trained policy is stored as ``<algo>_<env>_seed<S>.zip`` (the SB3 model) beside ``<same stem>.json``: the
algorithm, env id and env options, the observation normalisation statistics (``mean``, ``var``, ``clip_obs``,
``epsilon`` of ``VecNormalize``, as ``obs_n = clip((obs - mean) / sqrt(var + epsilon), +-clip_obs)``), the
hyperparameters, seed, budget and the command that trained it. :func:`load_policy` returns an object with SB3's
``predict`` that applies that normalisation, so a shipped model is evaluated exactly like the PID
(:func:`lathe_env.evaluation.evaluate` with the model's ``env_kwargs``).
"""

from __future__ import annotations

import importlib
import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray

from lathe_env.atomic import atomic_output, atomic_write
from lathe_env.envs.config import EnvConfig

__all__ = [
    "ALGOS",
    "HYPERPARAMS_DIR",
    "SB3Policy",
    "Setup",
    "algo_class",
    "env_config_for",
    "load_policy",
    "make_training_env",
    "normalization_stats",
    "read_hyperparams",
    "record_env_config",
    "save_policy",
    "setup_from_hyperparams",
]

#: Algorithm name (as in rl-zoo3's ``--algo``) -> ``module:class``.
ALGOS: dict[str, str] = {
    "ppo": "stable_baselines3:PPO",
    "sac": "stable_baselines3:SAC",
    "td3": "stable_baselines3:TD3",
    "a2c": "stable_baselines3:A2C",
    "recurrentppo": "sb3_contrib:RecurrentPPO",
}
#: Off-policy algorithms (their replay buffer is checkpointed with the model).
OFF_POLICY = frozenset({"sac", "td3"})
#: Recurrent algorithms (their ``predict`` carries an LSTM state).
RECURRENT = frozenset({"recurrentppo"})
HYPERPARAMS_DIR = Path(__file__).resolve().with_name("hyperparams")
#: Keys of the YAML entry that are not arguments of the algorithm's constructor.
_SETUP_KEYS = frozenset(
    {"n_envs", "n_timesteps", "policy", "normalize", "env_kwargs", "residual_volts", "noise_type", "noise_std"}
)
_SCHEDULED = ("learning_rate", "clip_range", "clip_range_vf")


def algo_class(algo: str) -> Any:
    """The SB3 class of ``algo`` (``ppo``, ``sac``, ``td3``, ``a2c``, ``recurrentppo``); ``ValueError`` otherwise."""
    key = algo.lower()
    if key not in ALGOS:
        raise ValueError(f"unknown algorithm {algo!r}; known: {', '.join(sorted(ALGOS))}")
    module, name = ALGOS[key].split(":")
    try:
        return getattr(importlib.import_module(module), name)
    except ImportError as exc:
        raise ValueError(f"algorithm {algo!r} needs the package {module!r} (pip install lathe_env[sb3])") from exc


def read_hyperparams(algo: str, env_id: str, conf_file: str | Path | None = None) -> dict[str, Any]:
    """The YAML entry of ``env_id`` in ``conf_file`` (default ``agents/hyperparams/<algo>.yml``)."""
    algo_class(algo)  # unknown algorithms are rejected before any file is read
    path = Path(conf_file) if conf_file is not None else HYPERPARAMS_DIR / f"{algo.lower()}.yml"
    if not path.is_file():
        raise ValueError(f"hyperparameter file {str(path)!r} does not exist")
    with path.open() as fh:
        data = yaml.safe_load(fh) or {}
    if not isinstance(data, dict) or env_id not in data:
        known = ", ".join(sorted(data)) if isinstance(data, dict) else "none"
        raise ValueError(f"{path}: no entry for env {env_id!r} (entries: {known})")
    entry = data[env_id]
    if not isinstance(entry, dict):
        raise ValueError(f"{path}: the entry of {env_id!r} must be a mapping, got {type(entry).__name__}")
    return dict(entry)


def _eval_kwargs(text: str, where: str) -> dict[str, Any]:
    """rl-zoo3 writes keyword dicts as Python (``"dict(net_arch=[64, 64], activation_fn=nn.Tanh)"``)."""
    import torch.nn as nn

    try:
        value = eval(text, {"__builtins__": {}}, {"dict": dict, "nn": nn, "list": list, "True": True, "False": False})
    except Exception as exc:
        raise ValueError(f"{where}: cannot evaluate {text!r}: {exc}") from exc
    if not isinstance(value, dict):
        raise ValueError(f"{where}: {text!r} must evaluate to a dict, got {type(value).__name__}")
    return value


def _action_noise(kind: str, std: float, where: str) -> Any:
    """rl-zoo3's ``noise_type`` / ``noise_std`` for the 1-D action: ``normal`` or ``ornstein-uhlenbeck``."""
    from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

    if not (math.isfinite(std) and std >= 0):
        raise ValueError(f"{where}: noise_std must be >= 0, got {std!r}")
    if kind == "normal":
        return NormalActionNoise(np.zeros(1), std * np.ones(1))
    if kind == "ornstein-uhlenbeck":
        return OrnsteinUhlenbeckActionNoise(np.zeros(1), std * np.ones(1))
    raise ValueError(f"{where}: noise_type must be 'normal' or 'ornstein-uhlenbeck', got {kind!r}")


def linear_schedule(initial: float) -> Callable[[float], float]:
    """``lr(progress_remaining) = progress_remaining * initial`` (rl-zoo3's ``lin_<initial>``)."""

    def schedule(progress_remaining: float) -> float:
        return progress_remaining * initial

    return schedule


@dataclass
class Setup:
    """A training set-up read from a hyperparameter entry."""

    algo: str
    env_id: str
    n_envs: int
    n_timesteps: int
    policy: str
    normalize: dict[str, Any] | None
    """VecNormalize keyword arguments, or None for no normalisation"""
    env_kwargs: dict[str, Any]
    algo_kwargs: dict[str, Any] = field(default_factory=dict)
    """constructor arguments of the algorithm (schedules and policy_kwargs already converted)"""
    hyperparams: dict[str, Any] = field(default_factory=dict)
    """the YAML entry as read (JSON-able), for the record"""
    residual_volts: float | None = None
    """if set, the agent's action 1.0 adds this voltage to the tuned PID's (a residual policy; train.py only,
    rl-zoo3 does not know the key)"""


def setup_from_hyperparams(algo: str, env_id: str, hp: dict[str, Any]) -> Setup:
    """Convert an rl-zoo3 entry into a :class:`Setup`; bad values raise ``ValueError`` naming the key."""
    where = f"hyperparameters of {algo} on {env_id}"
    algo_kwargs: dict[str, Any] = {}
    for key, value in hp.items():
        if key in _SETUP_KEYS:
            continue
        if key in _SCHEDULED and isinstance(value, str):
            kind, _, start = value.partition("_")
            if kind != "lin":
                raise ValueError(f"{where}: {key} = {value!r}: only 'lin_<value>' schedules are known")
            algo_kwargs[key] = linear_schedule(float(start))
        elif key in ("policy_kwargs", "replay_buffer_kwargs") and isinstance(value, str):
            algo_kwargs[key] = _eval_kwargs(value, f"{where}: {key}")
        elif key == "train_freq" and isinstance(value, list):
            algo_kwargs[key] = tuple(value)
        elif key in ("env_wrapper", "vec_env_wrapper", "frame_stack", "callback"):
            raise ValueError(f"{where}: {key!r} is not supported by train.py (use env_kwargs)")
        else:
            algo_kwargs[key] = value
    if "noise_type" in hp:
        algo_kwargs["action_noise"] = _action_noise(str(hp["noise_type"]), float(hp.get("noise_std", 0.1)), where)
    norm = hp.get("normalize", False)
    normalize: dict[str, Any] | None
    if isinstance(norm, str):
        normalize = _eval_kwargs(norm, f"{where}: normalize")
    elif isinstance(norm, dict):
        normalize = dict(norm)
    elif norm is True:
        normalize = {}
    elif norm in (False, None):
        normalize = None
    else:
        raise ValueError(f"{where}: normalize must be a bool, a dict or a dict string, got {norm!r}")
    if normalize is not None and "gamma" in hp:
        normalize.setdefault("gamma", hp["gamma"])  # as rl-zoo3: the return normaliser discounts like the agent
    n_envs = int(hp.get("n_envs", 1))
    n_timesteps = int(float(hp.get("n_timesteps", 0)))
    if n_envs < 1:
        raise ValueError(f"{where}: n_envs must be >= 1, got {n_envs}")
    env_kwargs = dict(hp.get("env_kwargs") or {})
    residual = hp.get("residual_volts")
    if residual is not None:
        residual = float(residual)
        if not (math.isfinite(residual) and residual > 0):
            raise ValueError(f"{where}: residual_volts must be > 0, got {hp['residual_volts']!r}")
        if "action_volts" in env_kwargs:
            raise ValueError(f"{where}: a residual policy acts in units of u_max; drop env_kwargs.action_volts")
    return Setup(
        algo=algo.lower(),
        env_id=env_id,
        n_envs=n_envs,
        n_timesteps=n_timesteps,
        policy=str(hp.get("policy", "MlpPolicy")),
        normalize=normalize,
        env_kwargs=env_kwargs,
        algo_kwargs=algo_kwargs,
        hyperparams=json.loads(json.dumps(hp, default=str)),  # the record; action_noise is rebuilt from it
        residual_volts=residual,
    )


def make_training_env(
    env_id: str,
    n_envs: int,
    seed: int,
    env_kwargs: dict[str, Any],
    normalize: dict[str, Any] | None,
    residual_volts: float | None = None,
) -> Any:
    """``VecNormalize(VecMonitor(TurningSB3VecEnv))`` (no VecNormalize when ``normalize`` is None): ``n_envs``
    native sub-envs of ``env_id`` seeded ``seed + i``. With ``residual_volts`` the agent acts on top of the
    tuned cascade PID (:func:`residual_wrapper`, inside the normaliser so that the PID sees raw measurements)."""
    from stable_baselines3.common.vec_env import VecNormalize

    from lathe_env.envs.sb3 import make_sb3_vec_env  # imports SB3: used only when training

    venv = make_sb3_vec_env(env_id, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs)
    if residual_volts is not None:
        venv = residual_wrapper(venv, residual_volts)
    if normalize is not None:
        venv = VecNormalize(venv, **normalize)
    return venv


def residual_wrapper(venv: Any, residual_volts: float) -> Any:
    """``venv`` wrapped so that its action is the tuned PID's plus ``residual_volts`` x the agent's action.

    The env's action must be the voltage over ``valve.u_max`` (no ``action_volts``), as the PID's is. The
    PID's memory is cleared on the step after an episode ended (SB3 resets finished envs within the step).
    """
    from stable_baselines3.common.vec_env import VecEnvWrapper

    from agents.pid import CascadePID

    if not (math.isfinite(residual_volts) and residual_volts > 0):
        raise ValueError(f"residual_volts must be finite and > 0, got {residual_volts!r}")

    class ResidualPID(VecEnvWrapper):
        """Action = tuned cascade PID + ``residual_volts / u_max`` x agent action (both in units of u_max)."""

        def __init__(self, inner: Any) -> None:
            super().__init__(inner)
            self.pid = CascadePID()
            self.k = residual_volts / self.pid.u_max
            self._obs: Any = None
            self._state: Any = None
            self._start = np.ones(self.num_envs, dtype=bool)

        def reset(self) -> Any:
            self._obs = self.venv.reset()
            self._state = None
            self._start[:] = True
            return self._obs

        def step_async(self, actions: NDArray[Any]) -> None:
            assert self._obs is not None, "reset() before step()"
            base, self._state = self.pid.predict(self._obs, self._state, self._start)
            self._start[:] = False
            self.venv.step_async(base + self.k * np.asarray(actions, dtype=np.float32).reshape(base.shape))

        def step_wait(self) -> Any:
            obs, rewards, dones, infos = self.venv.step_wait()
            self._obs = obs
            self._start = np.asarray(dones, dtype=bool).copy()
            return obs, rewards, dones, infos

    return ResidualPID(venv)


def normalization_stats(venv: Any) -> dict[str, Any] | None:
    """The observation statistics of a ``VecNormalize`` in ``venv``'s wrapper chain (JSON-able), or None."""
    from stable_baselines3.common.vec_env import VecNormalize, unwrap_vec_wrapper

    vn = unwrap_vec_wrapper(venv, VecNormalize) if venv is not None else None
    if vn is None or not isinstance(vn, VecNormalize) or not vn.norm_obs:
        return None
    rms: Any = vn.obs_rms  # a RunningMeanStd for Box observations
    return {
        "mean": np.asarray(rms.mean, dtype=np.float64).tolist(),
        "var": np.asarray(rms.var, dtype=np.float64).tolist(),
        "count": float(rms.count),
        "clip_obs": float(vn.clip_obs),
        "epsilon": float(vn.epsilon),
    }


class SB3Policy:
    """A trained SB3 model with its observation normalisation, behind SB3's ``predict``.

    ``predict(observation, state, episode_start, deterministic)`` normalises the raw env observations as
    ``VecNormalize`` did in training and calls the model (recurrent models get ``state`` and ``episode_start``).
    ``env_config`` holds the env options the model was trained with (observation history, action range; the
    evaluation draws no conditions itself, so its ``randomize`` does not matter there).
    """

    def __init__(
        self,
        model: Any,
        norm: dict[str, Any] | None,
        env_config: EnvConfig | dict[str, Any],
        name: str,
        algo: str,
        residual_volts: float | None = None,
    ) -> None:
        self.model = model
        self.residual_volts = residual_volts
        self._pid: Any = None
        if residual_volts is not None:
            from agents.pid import CascadePID

            self._pid = CascadePID()
        self.name = name
        self.algo = algo
        self.env_config = EnvConfig.from_kwargs(env_config)
        self._norm = norm
        if norm is not None:
            self._mean = np.asarray(norm["mean"], dtype=np.float64)
            self._scale = 1.0 / np.sqrt(np.asarray(norm["var"], dtype=np.float64) + norm["epsilon"])
            self._clip = float(norm["clip_obs"])
            shape = getattr(model.observation_space, "shape", None)
            if shape is not None and tuple(shape) != self._mean.shape:
                raise ValueError(
                    f"{name}: normalisation statistics of shape {self._mean.shape} for observations {shape}"
                )

    @property
    def env_kwargs(self) -> dict[str, Any]:
        """The env options as keyword arguments (``gym.make``, :func:`lathe_env.evaluation.evaluate`)."""
        return self.env_config.to_kwargs()

    @property
    def normalization(self) -> dict[str, Any] | None:
        """The observation statistics applied by :meth:`normalize` (None: observations pass unchanged)."""
        return self._norm

    def normalize(self, observation: NDArray[Any]) -> NDArray[np.float32]:
        """``clip((obs - mean) / sqrt(var + epsilon), +-clip_obs)`` (identity without statistics)."""
        obs = np.asarray(observation, dtype=np.float64)
        if self._norm is None:
            return obs.astype(np.float32)
        return np.clip((obs - self._mean) * self._scale, -self._clip, self._clip).astype(np.float32)

    def predict(
        self,
        observation: NDArray[Any],
        state: Any = None,
        episode_start: NDArray[np.bool_] | None = None,
        deterministic: bool = True,
    ) -> tuple[NDArray[Any], Any]:
        """SB3's interface on raw TurningEnv observations ``(n_envs, obs_dim)``; a residual policy's ``state`` is
        the pair (PID memory, model state)."""
        if self._pid is None:
            return self.model.predict(
                self.normalize(observation), state=state, episode_start=episode_start, deterministic=deterministic
            )
        pid_state, model_state = (None, None) if state is None else state
        base, pid_state = self._pid.predict(observation, pid_state, episode_start)
        act, model_state = self.model.predict(
            self.normalize(observation), state=model_state, episode_start=episode_start, deterministic=deterministic
        )
        k = float(self.residual_volts or 0.0) / self._pid.u_max
        return base + k * np.asarray(act, dtype=np.float32).reshape(base.shape), (pid_state, model_state)


def atomic_json(path: Path, data: dict[str, Any]) -> None:
    """Write ``data`` as indented JSON to ``path`` atomically."""
    text = json.dumps(data, indent=2, sort_keys=False, default=_json_default) + "\n"
    atomic_write(path, text)


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    return str(obj)


def save_model_atomic(model: Any, path: Path) -> None:
    """``model.save`` to ``path`` (a .zip) through a temporary file and a rename."""
    # SB3 appends .zip to names without it: the temporary name must end in .zip itself
    atomic_output(path, lambda tmp: model.save(tmp), suffix=".zip")


def save_policy(model: Any, path: str | Path, config: dict[str, Any], venv: Any = None) -> Path:
    """Write the model ``path`` (.zip) and its sidecar ``path.with_suffix('.json')``: ``config`` plus the
    observation normalisation statistics of ``venv``. Both atomically, the model first."""
    p = Path(path)
    if p.suffix != ".zip":
        raise ValueError(f"model path must end in .zip, got {str(p)!r}")
    save_model_atomic(model, p)
    meta = {**config, "normalization": normalization_stats(venv)}
    atomic_json(p.with_suffix(".json"), meta)
    return p


def env_config_for(env_id: str, env_kwargs: dict[str, Any] | None = None) -> EnvConfig:
    """The full env configuration of ``env_id`` (its registered options) with ``env_kwargs`` on top."""
    import gymnasium as gym

    spec = gym.spec(env_id)
    return EnvConfig.from_kwargs(dict(spec.kwargs), **(env_kwargs or {}))


def record_env_config(meta: dict[str, Any], where: str) -> EnvConfig | None:
    """The env configuration a model record stores: ``env_config`` (every option), or for records written before
    it existed ``env_id`` + ``env_kwargs`` (the registered options of the id with the run's on top); ``None``
    when the record has neither."""
    try:
        if "env_config" in meta:
            return EnvConfig.from_dict(meta["env_config"])
        if "env_kwargs" in meta:
            return env_config_for(str(meta.get("env_id", "lathe_env/Turning-v0")), dict(meta["env_kwargs"]))
    except (ValueError, TypeError) as exc:
        raise ValueError(f"{where}: bad env options in the model record: {exc}") from None
    return None


def read_record(path: Path) -> dict[str, Any]:
    """The JSON record ``path`` of a model, or ``{}`` when there is none; a file that is not a JSON object is a
    ``ValueError`` naming it."""
    if not path.is_file():
        return {}
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: unreadable model record: {exc}") from None
    if not isinstance(meta, dict):
        raise ValueError(f"{path}: a model record must be a JSON object, got {type(meta).__name__}")
    return meta


def _positive_number(v: Any) -> bool:
    """A finite real number > 0 (not a bool)."""
    return not isinstance(v, bool) and isinstance(v, int | float) and math.isfinite(v) and v > 0


def check_normalization(norm: Any, n_obs: int, where: str) -> dict[str, Any] | None:
    """The observation statistics of a record, checked: ``mean`` and ``var`` finite of length ``n_obs`` with
    ``var > 0``, ``clip_obs`` and ``epsilon`` finite and > 0. ``None`` passes (no normalisation)."""
    if norm is None:
        return None
    if not isinstance(norm, dict):
        raise ValueError(f"{where}: normalization must be an object or null, got {type(norm).__name__}")
    for key in ("mean", "var", "clip_obs", "epsilon"):
        if key not in norm:
            raise ValueError(f"{where}: normalization.{key} is missing")
    for key in ("mean", "var"):
        try:
            arr = np.asarray(norm[key], dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"{where}: normalization.{key} must be a list of numbers") from None
        if arr.shape != (n_obs,):
            raise ValueError(f"{where}: normalization.{key} has shape {arr.shape}, the observations ({n_obs},)")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{where}: normalization.{key} must be finite")
        if key == "var" and not np.all(arr > 0):
            raise ValueError(f"{where}: normalization.var must be > 0 everywhere, got {arr.min():g}")
    for key in ("clip_obs", "epsilon"):
        v = norm[key]
        if not _positive_number(v):
            raise ValueError(f"{where}: normalization.{key} must be a finite number > 0, got {v!r}")
    return norm


def check_spaces(model: Any, cfg: EnvConfig, where: str) -> None:
    """The model's spaces must be a lathe_env policy's under ``cfg``: observations ``Box((cfg.n_obs,))``, actions
    ``Box(-1, 1, (1,))``; a model of another env (or of other options) is refused, not scored."""
    from gymnasium import spaces

    obs_space, act_space = model.observation_space, model.action_space
    if not isinstance(obs_space, spaces.Box) or tuple(obs_space.shape) != (cfg.n_obs,):
        raise ValueError(
            f"{where}: the model observes {obs_space}, but its env options give observations of shape ({cfg.n_obs},)"
            f" (obs={cfg.obs!r}, history={cfg.history})"
        )
    if (
        not isinstance(act_space, spaces.Box)
        or tuple(act_space.shape) != (1,)
        or not (np.all(act_space.low == -1.0) and np.all(act_space.high == 1.0))
    ):
        raise ValueError(f"{where}: the model acts in {act_space}, a lathe_env policy in Box(-1.0, 1.0, (1,))")


def load_policy(path: str | Path, env_config: EnvConfig | None = None) -> SB3Policy:
    """The policy stored at ``path`` (a .zip with its .json record) as an :class:`SB3Policy`.

    The algorithm, the env options (:class:`EnvConfig`) and the normalisation come from the record, and are
    checked against the model (:func:`check_spaces`, :func:`check_normalization`). A bare SB3 file (no record)
    gets its algorithm from the file name prefix (``ppo_``, ``sac_``, ...; without one PPO, SAC and TD3 are
    tried) and no normalisation, and needs its env options as ``env_config``: they are not guessed from the
    observation shape (a wrong guess scores a policy on observations it never saw). Errors are one-line
    ``ValueError`` naming the file and the field.

    Loading unpickles the model's objects: load model files from trusted sources only.
    """
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"no such model file: {str(p)!r}")
    meta_path = p.with_suffix(".json")
    meta = read_record(meta_path)
    cfg = env_config if env_config is not None else record_env_config(meta, str(meta_path))
    if cfg is None:
        what = "no model record" if not meta else "a model record without env options"
        raise ValueError(f"{p}: {what} ({meta_path.name}); pass env_config=EnvConfig(...)")
    residual = meta.get("residual_volts")
    if residual is not None and not _positive_number(residual):
        raise ValueError(f"{meta_path}: residual_volts must be a finite number > 0 or null, got {residual!r}")
    algo = str(meta.get("algo", "")).lower()
    if algo and algo not in ALGOS:
        raise ValueError(f"{meta_path}: algo must be one of {sorted(ALGOS)}, got {algo!r}")
    if not algo:
        algo = next((a for a in sorted(ALGOS, key=len, reverse=True) if p.stem.lower().startswith(a + "_")), "")
    candidates = [algo] if algo else ["ppo", "sac", "td3"]
    errors = []
    for name in candidates:
        cls = algo_class(name)
        try:
            model = cls.load(p, device="cpu")
        except Exception as exc:  # a file of another algorithm fails in many ways
            errors.append(f"{name}: {type(exc).__name__}: {exc}")
            continue
        check_spaces(model, cfg, str(p))
        norm = check_normalization(meta.get("normalization"), cfg.n_obs, str(meta_path))
        return SB3Policy(model, norm, cfg, p.stem, name, residual_volts=residual)
    raise ValueError(f"{p}: cannot load as {' / '.join(candidates)}: " + "; ".join(errors))
