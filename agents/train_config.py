"""The options of one training run (:class:`TrainConfig`, the ``train`` command's ``--help``), what a run returns
(:class:`TrainResult`) and the name of its folder; :func:`agents.training.train` runs it."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from agents.sb3 import ALGOS, BACKENDS, SBX_ALGOS, algo_class

__all__ = ["TrainConfig", "TrainResult", "run_name", "validate"]


@dataclass
class TrainConfig:
    """Train an SB3 agent (PPO, SAC, TD3, RecurrentPPO) on a lathe_env environment, with TensorBoard logs,
    held-out evaluations, atomic checkpoints and --resume."""

    algo: str = dataclasses.field(default="sac", metadata={"choices": tuple(dict.fromkeys([*ALGOS, *SBX_ALGOS]))})
    """algorithm: ppo, sac, td3, a2c or recurrentppo (sb3-contrib); with --backend sbx: sac, td3, ppo, tqc, crossq"""
    backend: str = dataclasses.field(default="sb3", metadata={"choices": tuple(BACKENDS)})
    """the library of the algorithm: sb3 (Stable-Baselines3, torch) or sbx (SBX, its JAX port: the sbx extra)"""
    env: str = "lathe_env/TurningRandom-v0"
    """environment id (its entry in the hyperparameter file is used)"""
    timesteps: int | None = None
    """training budget in env steps (default: n_timesteps of the hyperparameter file)"""
    seed: int = 0
    """seed of everything: torch, numpy, the algorithm and the envs (sub-env i gets seed + i)"""
    out: str = "runs"
    """folder of the runs; this run goes to OUT/<algo>_<env>_seed<S>/"""
    conf_file: str | None = None
    """hyperparameter file in rl-zoo3's format (default: agents/hyperparams/<algo>.yml)"""
    n_envs: int | None = None
    """number of parallel envs (default: n_envs of the hyperparameter file)"""
    eval_freq: int = 20_000
    """evaluate on the held-out conditions every this many steps (0: only at the end)"""
    checkpoint_freq: int = 20_000
    """write a checkpoint every this many steps (0: none)"""
    resume: bool = False
    """continue the run in OUT from its newest complete checkpoint (step counter, normaliser, replay buffer)"""
    force: bool = False
    """start the run in OUT anew although it holds one (its checkpoints and model are replaced); also lets a budget
    beyond the sanity limit of 1e8 steps run (with --resume, only that)"""
    progress: bool | None = None
    """show a progress bar (default: when stderr is a terminal, not into a log file)"""
    tensorboard: bool = True
    """write TensorBoard logs to the run's tb/ folder"""
    save_to: str | None = None
    """also copy the model (.zip, .json) and the learning curve (_curve.png) into this folder, e.g. models"""
    ship: str = dataclasses.field(default="final", metadata={"choices": ("final", "best")})
    """the model --save-to copies: the final one, or the best by the model-selection score (best/ in the run)"""
    selection: str = dataclasses.field(default="rms", metadata={"choices": ("rms", "machinist")})
    """the model-selection score of the held-out evaluations: rms (the held-out RMS, chatter penalised) or
    machinist (also the mean pass-limit removal rate on a selection set of plants, coil current and surface as
    constraints: agents.pass_selection; v2 envs; about a minute an evaluation)"""
    torch_threads: int = 1
    """torch CPU threads (1: the small networks gain nothing from more, and the envs keep the other core)"""
    verbose: int = 0
    """SB3 verbosity (0 none, 1 training info)"""


@dataclass
class TrainResult:
    """What :func:`train` produced."""

    run_dir: Path
    model_path: Path
    num_timesteps: int
    wall_s: float
    evaluations: list[dict[str, float]]
    resumed_from: int | None
    already_finished: bool = False
    """a resume of a run that had finished: nothing was trained or written"""


def run_name(algo: str, env_id: str, seed: int) -> str:
    """``<algo>_<env>_seed<S>`` with the env's namespace dropped (``sac_TurningRandom-v0_seed0``)."""
    return f"{algo.lower()}_{env_id.split('/')[-1]}_seed{seed}"


def validate(cfg: TrainConfig) -> None:
    """The options that need no file: the algorithm, the env id, counts and frequencies."""
    algo_class(cfg.algo, cfg.backend)  # unknown algorithms (and a backend not installed) fail here, before anything
    import gymnasium as gym

    import lathe_env  # noqa: F401  (registers the ids)

    try:
        gym.spec(cfg.env)
    except gym.error.Error as exc:
        raise ValueError(f"unknown env {cfg.env!r}: {exc}") from exc
    for name in ("timesteps", "n_envs"):
        val = getattr(cfg, name)
        if val is not None and val < 1:
            raise ValueError(f"{name} must be >= 1, got {val}")
    for name in ("eval_freq", "checkpoint_freq"):
        if getattr(cfg, name) < 0:
            raise ValueError(f"{name} must be >= 0, got {getattr(cfg, name)}")
    if cfg.selection not in ("rms", "machinist"):
        raise ValueError(f"selection must be 'rms' or 'machinist', got {cfg.selection!r}")
    if cfg.torch_threads < 1:
        raise ValueError(f"torch_threads must be >= 1, got {cfg.torch_threads}")
