"""What a sweep is asked to do: :class:`SweepConfig` (the command line of ``python train.py sweep``), its checks
(:func:`validate`), the study attributes all workers must agree on (:func:`_identity`) and :class:`SweepResult`."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from agents.sweep.space import ParamSpec, load_space
from agents.sweep.storage import _engine_url_and_kwargs

#: Algorithms a sweep knows: the RL ones train with agents.training, ``pid`` evaluates gains analytically.
ALGOS = ("sac", "td3", "ppo", "recurrentppo", "pid")
_STUDY_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,99}$")
#: Study attributes every worker must agree on (they define the objective).
_IDENTITY = ("algo", "env", "seed", "timesteps", "eval_freq", "n_conditions", "space")


@dataclass
class SweepConfig:
    """Optuna sweep of RL hyperparameters (sac, td3, ppo, recurrentppo) or PID gains (pid), scored on
    held-out conditions; run the same command on several machines with one --storage to share the study."""

    algo: str = field(metadata={"choices": ALGOS})
    """what to tune: sac, td3, ppo or recurrentppo (SB3 / sb3-contrib hyperparameters, a training run per trial)
    or pid (cascade PID gains, agents.pid.tune's objective)"""
    trials: int = 20
    """trials of the study in total, over all workers (COMPLETE or PRUNED; failed trials do not count)"""
    study: str | None = None
    """study name (default: <algo>_sweep); workers with the same name and storage share the study"""
    storage: str | None = None
    """Optuna RDB storage URL, e.g. postgresql://user:password@host:5432/db for workers on several machines
    (default: SQLite, sqlite:///OUT/<study>.db)"""
    seed: int = 0
    """seed of the samplers (per trial: seed and trial number), of the RL runs and of the PID training conditions"""
    timesteps: int = 50_000
    """RL: training steps per trial"""
    eval_freq: int = 10_000
    """RL: held-out evaluation (reported to the pruner) every this many steps (0: only at the end)"""
    out: str = "runs/sweeps"
    """output folder: the default storage, <study>_best.yml or <study>_best.json, plots, trials CSV, RL runs"""
    progress: bool | None = None
    """show a progress bar of the finished trials (default: when stderr is a terminal, not into a log file)"""
    env: str = "lathe_env/TurningRandom-v0"
    """RL: environment id to train on (its entry of the hyperparameter file is the base of every trial)"""
    spaces: str | None = None
    """search-space file (default: agents/hyperparams/search_spaces.yml)"""
    conf_file: str | None = None
    """RL: base hyperparameter file in rl-zoo3 format (default: agents/hyperparams/<algo>.yml)"""
    n_conditions: int = 8
    """PID: drawn training conditions of the objective (as tune-pid)"""
    heartbeat: int = 60
    """seconds between heartbeats of a running trial; one without a heartbeat for twice this is failed and
    retried"""
    baseline: bool = True
    """the worker that creates the study queues the current setting (file values, shipped gains) as trial 0"""
    gains_out: str | None = None
    """PID: also write the best gains here (agents/pid_gains.json is the file CascadePID() reads)"""


@dataclass
class SweepResult:
    """What :func:`run_sweep` left behind (the study's state when this worker stopped)."""

    study: str
    storage: str
    """the storage URL with its password hidden"""
    n_finished: int
    best_value: float | None
    best_number: int | None
    best_params: dict[str, Any]
    baseline_value: float | None
    files: list[Path] = field(default_factory=list)
    trials_run: int = 0
    """trials this worker evaluated"""


def validate(cfg: SweepConfig) -> tuple[str, list[ParamSpec], dict[str, Any] | None]:
    """Check ``cfg`` before anything runs or is written; returns ``(study name, search space, base
    hyperparameters or None for pid)``. Errors are ``ValueError``."""
    algo = cfg.algo.lower()
    if algo not in ALGOS:
        raise ValueError(f"unknown algorithm {cfg.algo!r} for a sweep; known: {', '.join(ALGOS)}")
    study = cfg.study if cfg.study is not None else f"{algo}_sweep"
    if not _STUDY_NAME.match(study):
        raise ValueError(f"study name {study!r}: use letters, digits, '_', '.', '-' (at most 100)")
    for name in ("trials", "timesteps", "n_conditions", "heartbeat"):
        if getattr(cfg, name) < 1:
            raise ValueError(f"{name} must be >= 1, got {getattr(cfg, name)}")
    if cfg.eval_freq < 0:
        raise ValueError(f"eval_freq must be >= 0, got {cfg.eval_freq}")
    if cfg.gains_out is not None and algo != "pid":
        raise ValueError("--gains-out is for --algo pid")
    space = load_space(algo, cfg.spaces)
    base = None
    if algo != "pid":
        # gymnasium, lathe_env (numba) and agents.sb3: imported when used, so that `import agents.sweep` stays light
        import gymnasium as gym

        import lathe_env  # noqa: F401  (registers the ids)
        from agents.sb3 import read_hyperparams

        try:
            gym.spec(cfg.env)
        except gym.error.Error as exc:
            raise ValueError(f"unknown env {cfg.env!r}: {exc}") from exc
        base = read_hyperparams(algo, cfg.env, cfg.conf_file)
    if cfg.storage is not None:
        _engine_url_and_kwargs(cfg.storage)  # malformed and unsupported URLs fail here, before anything runs
    return study, space, base


def _identity(cfg: SweepConfig, space: list[ParamSpec]) -> dict[str, Any]:
    algo = cfg.algo.lower()
    ident: dict[str, Any] = {
        "algo": algo,
        "seed": cfg.seed,
        "space": {s.name: s.as_dict() for s in space},
    }
    if algo == "pid":
        ident["n_conditions"] = cfg.n_conditions
    else:
        ident.update(env=cfg.env, timesteps=cfg.timesteps, eval_freq=cfg.eval_freq)
    return ident
