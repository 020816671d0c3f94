"""``python train.py sweep``: one worker of an Optuna study of RL hyperparameters or PID gains
(:func:`agents.sweep.run_sweep`); start it on several machines with one ``--storage`` to share the study."""

from __future__ import annotations

from collections.abc import Sequence

from agents.sweep import SweepConfig, run_sweep
from lathe_env.cli.common import CLIError, command_line, require_extra

#: The options of the command are the fields of :class:`agents.sweep.SweepConfig`.
Args = SweepConfig


def run(cfg: SweepConfig, argv: Sequence[str]) -> int:
    """Run the worker until the study has its trials; print the best trial."""
    training = ("stable_baselines3", "torch") if cfg.algo.lower() != "pid" else ()  # each RL trial trains a model
    require_extra("sweep", "optuna", "yaml", "tqdm", *training)
    try:
        res = run_sweep(cfg, command=command_line(argv))
    except ValueError as exc:
        raise CLIError(str(exc)) from exc
    print(f"\nstudy {res.study!r} on {res.storage}: {res.n_finished} finished trials ({res.trials_run} run here)")
    if res.best_value is not None:
        vs = f", baseline {res.baseline_value:.6g}" if res.baseline_value is not None else ""
        print(f"best value {res.best_value:.6g} at trial {res.best_number}{vs} (lower is better)")
    return 0
