r"""Stable-Baselines3 agents for the lathe: set-ups, hyperparameters and training environments.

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
cascade PID's voltage, so learning starts from the PID and refines it (files ``*_residual.yml``);
``residual_on: lqg`` puts it on the scheduled LQG instead (:mod:`agents.residual`).

Trained models and their records are :mod:`agents.policy_files`.
"""

from __future__ import annotations

import functools
import importlib
import inspect
import json
import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from agents.hyperparam_checks import check_algo_kwargs, number, whole_number

if TYPE_CHECKING:
    import yaml

__all__ = [
    "ALGOS",
    "HYPERPARAMS_DIR",
    "OFF_POLICY",
    "Setup",
    "algo_class",
    "hyperparams_path",
    "make_training_env",
    "normalize_kwargs",
    "read_hyperparams",
    "residual_wrapper",
    "setup_from_hyperparams",
    "yaml_error",
]

#: Algorithm name (as in rl-zoo3's ``--algo``) -> ``module:class``.
ALGOS: dict[str, str] = {
    "ppo": "stable_baselines3:PPO",
    "sac": "stable_baselines3:SAC",
    "td3": "stable_baselines3:TD3",
    "a2c": "stable_baselines3:A2C",
    "recurrentppo": "sb3_contrib:RecurrentPPO",
}
#: The same algorithms in SBX (``sbx-rl``: the JAX port of SB3 by its authors, with SB3's API, callbacks, vector
#: envs and replay buffers; the ``sbx`` extra), and two that only it has.
SBX_ALGOS: dict[str, str] = {
    "sac": "sbx:SAC",
    "td3": "sbx:TD3",
    "ppo": "sbx:PPO",
    "tqc": "sbx:TQC",
    "crossq": "sbx:CrossQ",
}
#: The training backends: ``sb3`` (torch) and ``sbx`` (JAX), each its algorithm table.
BACKENDS: dict[str, dict[str, str]] = {"sb3": ALGOS, "sbx": SBX_ALGOS}
#: Off-policy algorithms (their replay buffer is checkpointed with the model).
OFF_POLICY = frozenset({"sac", "td3", "tqc", "crossq"})
#: Recurrent algorithms (their ``predict`` carries an LSTM state).
RECURRENT = frozenset({"recurrentppo"})
#: The folder of the rl-zoo3 hyperparameter files, ``agents/hyperparams/<algo>.yml`` (:func:`hyperparams_path`).
HYPERPARAMS_DIR = Path(__file__).resolve().with_name("hyperparams")
#: Keys of the YAML entry that are not arguments of the algorithm's constructor.
_SETUP_KEYS = frozenset(
    {
        "n_envs",
        "n_timesteps",
        "policy",
        "normalize",
        "env_kwargs",
        "residual_volts",
        "residual_on",
        "noise_type",
        "noise_std",
    }
)
_SCHEDULED = ("learning_rate", "clip_range", "clip_range_vf")


def algo_class(algo: str, backend: str = "sb3") -> Any:
    """The class of ``algo`` in ``backend`` (:data:`BACKENDS`: SB3's ``ppo``, ``sac``, ``td3``, ``a2c``,
    ``recurrentppo``; SBX's ``sac``, ``td3``, ``ppo``, ``tqc``, ``crossq``); ``ValueError`` otherwise.

    SBX's JAX runs on one CPU thread unless ``XLA_FLAGS`` says otherwise (set before JAX is first imported): its
    networks are small, and the simulation needs the other core."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; known: {', '.join(BACKENDS)}")
    table = BACKENDS[backend]
    key = algo.lower()
    if key not in table:
        raise ValueError(f"unknown algorithm {algo!r} for backend {backend}; known: {', '.join(sorted(table))}")
    module, name = table[key].split(":")
    if backend == "sbx":
        os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")
    try:
        return getattr(importlib.import_module(module), name)
    except ImportError as exc:
        extra, pkg = ("sbx", "sbx-rl") if backend == "sbx" else ("sb3", module)
        raise ValueError(f"algorithm {algo!r} of backend {backend} needs the package {pkg!r} "
                         f"(pip install 'lathe_env[{extra}]')") from exc  # fmt: skip


@functools.cache
def _strict_loader() -> type[yaml.SafeLoader]:
    """PyYAML's safe loader that refuses a key given twice in one mapping (the safe loader keeps the last one
    silently); keys brought in by a merge (``<<: *anchor``) may be overridden, as rl-zoo3's files do. Made on
    first use: PyYAML is the sb3 extra's, and a core install imports this module with the command line."""
    import yaml

    class _StrictLoader(yaml.SafeLoader):
        def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
            seen: dict[Any, yaml.Node] = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=True)
                if isinstance(key, str | int | float | bool) and key in seen:
                    raise yaml.constructor.ConstructorError(
                        "while reading a mapping", node.start_mark, f"found the key {key!r} twice", key_node.start_mark
                    )
                seen[key] = key_node
            return super().construct_mapping(node, deep=deep)

    return _StrictLoader


def yaml_error(path: Path, exc: yaml.YAMLError) -> str:
    """One line for a YAML error of ``path``: where it is (PyYAML's mark: line and column, counted from 1 here)
    and what PyYAML says is wrong, instead of its multi-line report."""
    mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
    at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
    problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
    return f"{path}: YAML syntax error{at}: {' '.join(str(problem).split())}"


def hyperparams_path(algo: str, conf_file: str | Path | None = None) -> Path:
    """The hyperparameter file of ``algo``: ``conf_file``, or ``agents/hyperparams/<algo>.yml``."""
    return Path(conf_file) if conf_file is not None else HYPERPARAMS_DIR / f"{algo.lower()}.yml"


def read_hyperparams(
    algo: str, env_id: str, conf_file: str | Path | None = None, backend: str = "sb3"
) -> dict[str, Any]:
    """The YAML entry of ``env_id`` in ``conf_file`` (default ``agents/hyperparams/<algo>.yml``); a file that
    does not read or parse is a one-line ``ValueError`` naming it (and the line and column of a syntax error)."""
    algo_class(algo, backend)  # unknown algorithms are rejected before any file is read
    path = hyperparams_path(algo, conf_file)
    if not path.is_file():
        raise ValueError(f"hyperparameter file {str(path)!r} does not exist")
    import yaml  # the sb3 extra (pyyaml): imported when used

    try:
        data = yaml.load(path.read_text(encoding="utf-8"), Loader=_strict_loader()) or {}
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not a text file (UTF-8): {exc.reason} at byte {exc.start}") from None
    except yaml.YAMLError as exc:
        raise ValueError(yaml_error(path, exc)) from None
    if not isinstance(data, dict) or env_id not in data:
        known = ", ".join(sorted(map(str, data))) if isinstance(data, dict) else "none"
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
    """if set, the agent's action 1.0 adds this voltage to the base controller's (a residual policy; train.py only,
    rl-zoo3 does not know the key)"""
    residual_on: str = "pid"
    """the base controller of a residual policy: ``"pid"`` or ``"lqg"`` (:mod:`agents.residual`)"""
    backend: str = "sb3"
    """the library the algorithm is taken from (:data:`BACKENDS`)"""


def normalize_kwargs(norm: Any, where: str) -> dict[str, Any] | None:
    """The ``normalize`` value of an entry as ``VecNormalize`` keyword arguments (None: no normaliser): a bool, a
    mapping or a dict string; keys the wrapper does not take are refused (its signature says which it takes)."""
    from stable_baselines3.common.vec_env import VecNormalize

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
    known = set(inspect.signature(VecNormalize).parameters) - {"venv"}
    unknown = sorted(set(normalize or {}) - known)
    if unknown:
        raise ValueError(f"{where}: normalize: unknown VecNormalize options {unknown}; known: {sorted(known)}")
    return normalize


def setup_from_hyperparams(
    algo: str, env_id: str, hp: dict[str, Any], source: str | None = None, backend: str = "sb3"
) -> Setup:
    """Convert an rl-zoo3 entry into a :class:`Setup`; every key is checked against the constructor of the
    algorithm in ``backend`` (:mod:`agents.hyperparam_checks`) and a bad value raises a one-line ``ValueError``
    naming ``source`` (the file of the entry, if there is one) and the key."""
    where = f"{source}: entry {env_id!r}" if source is not None else f"hyperparameters of {algo} on {env_id}"
    algo_kwargs: dict[str, Any] = {}
    for key, value in hp.items():
        if key in _SETUP_KEYS:
            continue
        if key in _SCHEDULED and isinstance(value, str):
            kind, _, start = value.partition("_")
            if kind != "lin":
                raise ValueError(f"{where}: {key} = {value!r}: only 'lin_<value>' schedules are known")
            try:
                initial = float(start)
            except ValueError:
                raise ValueError(f"{where}: {key} = {value!r}: 'lin_<value>' needs a number") from None
            number(initial, key, where, lambda v: v > 0, "> 0")
            algo_kwargs[key] = linear_schedule(initial)
        elif key in ("policy_kwargs", "replay_buffer_kwargs") and isinstance(value, str):
            algo_kwargs[key] = _eval_kwargs(value, f"{where}: {key}")
        elif key == "train_freq" and isinstance(value, list):
            algo_kwargs[key] = tuple(value)
        elif key in ("env_wrapper", "vec_env_wrapper", "frame_stack", "callback"):
            raise ValueError(f"{where}: {key!r} is not supported by train.py (use env_kwargs)")
        else:
            algo_kwargs[key] = value
    cls = algo_class(algo, backend)
    algo_kwargs = check_algo_kwargs(cls, algo_kwargs, where)
    if "noise_type" in hp:
        if not isinstance(hp["noise_type"], str):
            raise ValueError(f"{where}: noise_type must be 'normal' or 'ornstein-uhlenbeck', got {hp['noise_type']!r}")
        std = number(hp.get("noise_std", 0.1), "noise_std", where, lambda v: v >= 0, ">= 0")
        algo_kwargs["action_noise"] = _action_noise(hp["noise_type"], std, where)
    normalize = normalize_kwargs(hp.get("normalize", False), where)
    if normalize is not None and "gamma" in hp:
        normalize.setdefault("gamma", hp["gamma"])  # as rl-zoo3: the return normaliser discounts like the agent
    n_envs = whole_number(hp.get("n_envs", 1), "n_envs", where, low=1)
    n_timesteps = whole_number(hp.get("n_timesteps", 0), "n_timesteps", where, low=0)
    policy = hp.get("policy", "MlpPolicy")
    aliases = sorted(getattr(cls, "policy_aliases", {}))
    if not isinstance(policy, str) or (aliases and policy not in aliases):
        raise ValueError(f"{where}: policy must be one of {', '.join(aliases)}, got {policy!r}")
    env_kwargs = hp.get("env_kwargs") or {}
    if not isinstance(env_kwargs, dict):
        raise ValueError(f"{where}: env_kwargs must be a mapping of env options, got {env_kwargs!r}")
    env_kwargs = dict(env_kwargs)
    residual = hp.get("residual_volts")
    if residual is not None:
        residual = number(residual, "residual_volts", where, lambda v: v > 0, "> 0")
        if "action_volts" in env_kwargs:
            raise ValueError(f"{where}: a residual policy acts in units of u_max; drop env_kwargs.action_volts")
    from agents.residual import BASES

    residual_on = hp.get("residual_on", "pid")
    if residual_on not in BASES:
        raise ValueError(f"{where}: residual_on must be one of {', '.join(BASES)}, got {hp['residual_on']!r}")
    if "residual_on" in hp and residual is None:
        raise ValueError(f"{where}: residual_on needs residual_volts (the voltage of the agent's action 1.0)")
    return Setup(
        algo=algo.lower(),
        env_id=env_id,
        n_envs=n_envs,
        n_timesteps=n_timesteps,
        policy=policy,
        normalize=normalize,
        env_kwargs=env_kwargs,
        algo_kwargs=algo_kwargs,
        hyperparams=json.loads(json.dumps(hp, default=str)),  # the record; action_noise is rebuilt from it
        residual_volts=residual,
        residual_on=str(residual_on),
        backend=backend,
    )


def make_training_env(
    env_id: str,
    n_envs: int,
    seed: int,
    env_kwargs: dict[str, Any],
    normalize: dict[str, Any] | None,
    residual_volts: float | None = None,
    residual_on: str = "pid",
) -> Any:
    """``VecNormalize(VecMonitor(TurningSB3VecEnv))`` (no VecNormalize when ``normalize`` is None): ``n_envs``
    native sub-envs of ``env_id`` seeded ``seed + i``. With ``residual_volts`` the agent acts on top of the
    ``residual_on`` controller, the tuned cascade PID or the LQG (:func:`residual_wrapper`, inside the normaliser
    so that the base sees raw measurements)."""
    from stable_baselines3.common.vec_env import VecNormalize

    from lathe_env.envs.sb3 import make_sb3_vec_env  # imports SB3: used only when training

    venv = make_sb3_vec_env(env_id, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs)
    if residual_volts is not None:
        venv = residual_wrapper(venv, residual_volts, residual_on)
    if normalize is not None:
        venv = VecNormalize(venv, **normalize)
    return venv


def _rig_version(venv: Any) -> int:
    """The rig version of the lathe_env vector env inside SB3 wrappers (``.venv`` down to the env's config)."""
    v = venv
    while not hasattr(v, "config") and hasattr(v, "venv"):
        v = v.venv
    config = getattr(v, "config", None)
    return int(getattr(config, "version", 0))


def residual_wrapper(venv: Any, residual_volts: float, base: str = "pid") -> Any:
    """``venv`` wrapped so that its action is the base controller's (the tuned PID or the scheduled LQG of the
    env's rig) plus ``residual_volts`` x the agent's action (:class:`agents.residual.ResidualController`).

    The env's action must be the voltage over ``valve.u_max`` (no ``action_volts``), as the base's is. The base's
    memory is cleared on the step after an episode ended (SB3 resets finished envs within the step); an LQG base is
    scheduled on each new episode's programmed speed, width of cut and position (the reset info of the native
    vector env, ``reset_infos``), as the evaluation schedules it.
    """
    from stable_baselines3.common.vec_env import VecEnvWrapper

    from agents.residual import ResidualController

    law = ResidualController(residual_volts, base, _rig_version(venv))

    class Residual(VecEnvWrapper):
        """Action = base controller + ``residual_volts / u_max`` x agent action (both in units of u_max)."""

        def __init__(self, inner: Any) -> None:
            super().__init__(inner)
            self.law = law
            self._obs: Any = None
            self._state: Any = None
            self._start = np.ones(self.num_envs, dtype=bool)
            self._conds: list[tuple[float, float, float | None]] = []

        def _schedule(self, envs: list[int]) -> None:
            """Read the programmed condition of the envs just reset from the native env's reset infos."""
            infos = self.venv.unwrapped.reset_infos
            if not self._conds:
                self._conds = [(0.0, 0.0, None)] * self.num_envs
            for i in envs:
                info = infos[i]
                self._conds[i] = (float(info["rpm"]), float(info["b0"]), info.get("position"))
            rpm, b0, pos = zip(*self._conds, strict=True)
            self.law.schedule(rpm, b0, None if pos[0] is None else pos)

        def reset(self) -> Any:
            self._obs = self.venv.reset()
            self._schedule(list(range(self.num_envs)))
            self._state = None
            self._start[:] = True
            return self._obs

        def step_async(self, actions: NDArray[Any]) -> None:
            assert self._obs is not None, "reset() before step()"
            base, state = self.law.base_action(self._obs, self._state, self._start)
            self._start[:] = False
            sent, self._state = self.law.combine(base, actions, state)
            self.venv.step_async(sent)

        def step_wait(self) -> Any:
            obs, rewards, dones, infos = self.venv.step_wait()
            self._obs = obs
            self._start = np.asarray(dones, dtype=bool).copy()
            if self._start.any():
                self._schedule(np.flatnonzero(self._start).tolist())
            return obs, rewards, dones, infos

    return Residual(venv)
