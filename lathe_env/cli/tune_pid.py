"""``python train.py tune-pid``: tune the cascade PID gains (an Optuna sweep or differential evolution) and print
them with their units."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import agents.sweep
from lathe_env.cli.common import CLIError, check_version, command_line, require_extra, require_pid, show_progress
from lathe_env.params import default_params
from lathe_env.plant.rigs import plant_for


@dataclass
class TunePidArgs:
    """Tune the cascade PID gains on training conditions (an Optuna sweep with --algo pid, or agents.pid.tune's
    differential evolution) and print them."""

    trials: int | None = None
    """objective evaluations (default: 100 trials of the sweep; the default of agents.pid.tune with --method de)"""
    seed: int = 0
    """seed of the training conditions and the optimiser"""
    out: str = "runs/tune-pid/pid_gains.json"
    """gains file to write; CascadePID() reads the shipped agents/pid_gains.json, which is replaced only with
    --out agents/pid_gains.json --force"""
    force: bool = False
    """replace an existing gains file (the shipped baseline everyone is compared with, say)"""
    method: str = dataclasses.field(default="optuna", metadata={"choices": ("optuna", "de")})
    """'optuna': `train.py sweep --algo pid` (the space of agents/hyperparams/search_spaces.yml, resumable, and
    shared by workers with --storage); 'de': scipy's differential evolution over the tuner's full bounds (how the
    shipped agents/pid_gains.json was made; the sweep starts from its gains)"""
    storage: str | None = None
    """--method optuna: the study's storage URL (default: SQLite under runs/sweeps/)"""
    version: int = dataclasses.field(default=0, metadata={"choices": ("0", "1", "2")})
    """rig version: 0 the paper's (its analytic objective), 1 the realistic rig (agents.pid.tune_v1: by
    simulation, with latency, filter, threshold, hysteresis and null bias in the loop; always differential
    evolution; the shipped file is agents/pid_gains_v1.json)"""


def run(cfg: TunePidArgs, argv: Sequence[str]) -> int:
    """:func:`agents.pid.tune` or a PID sweep, then print the gains with their units."""
    mod = require_pid("tune-pid")
    if cfg.method not in ("optuna", "de"):
        raise CLIError(f"--method must be 'optuna' or 'de', got {cfg.method!r}")
    if cfg.trials is not None and cfg.trials < 1:
        raise CLIError(f"--trials must be >= 1, got {cfg.trials}")
    check_version(cfg.version)
    if Path(cfg.out).exists() and not cfg.force:
        raise CLIError(f"--out {cfg.out}: the file exists (the shipped baseline?); pass --force to replace it")
    t0 = time.perf_counter()
    # differential evolution (v1 always; v0 with --method de): the tuner's defaults unless --trials
    kwargs: dict[str, Any] = {"seed": cfg.seed, "out": cfg.out, "progress": show_progress(None)}
    if cfg.trials is not None:
        kwargs["n_trials"] = cfg.trials
    p = default_params(cfg.version)
    plant = plant_for(p)
    if plant.valve(p) is not None or plant.stop(p) is not None:
        # a rig with nonlinear stages (the valve's input stage, end stops): tuned on simulations of them
        if cfg.storage is not None:
            raise CLIError("--storage is for --method optuna on version 0")
        gains = mod.tune_v1(**kwargs)
    elif cfg.method == "optuna":
        require_extra("tune-pid --method optuna", "optuna", "yaml", "tqdm", purpose="(--method de does not)")
        sweep = agents.sweep.SweepConfig(
            algo="pid",
            trials=cfg.trials or 100,
            study=f"tune-pid_seed{cfg.seed}",
            storage=cfg.storage,
            seed=cfg.seed,
            gains_out=cfg.out,
        )
        try:
            agents.sweep.run_sweep(sweep, command=command_line(argv))
        except ValueError as exc:
            raise CLIError(str(exc)) from exc
        gains = mod.PIDGains.load(cfg.out)
    else:
        if cfg.storage is not None:
            raise CLIError("--storage is for --method optuna")
        gains = mod.tune(**kwargs)
    print()
    print("| gain | value | unit |")
    print("|---|---:|---|")
    for f in dataclasses.fields(gains):
        print(f"| {f.name} | {getattr(gains, f.name):.6g} | {f.metadata.get('unit', '')} |")
    print(f"\nwrote {cfg.out} ({time.perf_counter() - t0:.1f} s)")
    return 0
