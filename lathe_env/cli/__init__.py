"""Score, compare and tune chatter controllers of lathe_env on the fixed evaluation protocol (CleanRL style).

Commands (one ``@dataclass`` config each; ``python train.py COMMAND --help`` lists its fields)::

    python train.py evaluate --policy passive|pid|lqg|PATH.zip|module:attr [--env ID] [--out runs/evaluate]
                             [--reduced] [--version 0|1|2]
    python train.py benchmark [--out results] [--reduced] [--models models] [--version 0|1|2]
    python train.py robustness [--out results] [--reduced] [--models models] [--version 0|1|2]
    python train.py tune-pid [--trials N] [--seed S] [--out agents/pid_gains.json] [--method optuna|de] [--version 0|1]
    python train.py tune-lqg [--version 0|1] [--out agents/lqg_weights.json --force]
    python train.py sweep --algo sac|td3|ppo|pid [--trials N] [--study NAME] [--storage URL] [--out runs/sweeps]
    python train.py train --algo sac --env lathe_env/TurningRandom-v0 [--timesteps N] [--seed S] [--out runs]
                          [--resume] [--save-to models]
    python train.py lobes [--out results] [--map --policy pid|PATH.zip]
    python train.py bar-map [--out results/v1] [--positions 37] [--b0-mm 0.3] [--pass-rpm 1500] [--no-pass]
    python train.py valve-sweep [--out results] [--freqs 75,150,300] [--trials N]
    python train.py demo [--out results]
    python train.py rig-report [--out results/v1] [--seconds 1] [--bias-seconds 10] [--bias 0.02]
    python train.py response [--out results/v1] [--models models] [--version 0|1]
    python train.py headroom [--runs A_runs.csv,B_runs.csv] [--baseline lqg] [--out results/v1/headroom.md]
    python train.py machinist [--out results/v2] [--quick] [--version 2|1]

``evaluate`` scores one policy with :func:`lathe_env.evaluation.evaluate` on the rig of ``--env`` (a registered
id), of the policy's record, or else on the recommended ``lathe_env/Turning-v2``, and writes ``OUT/eval_<name>.csv``;
``benchmark`` scores the passive holder, the cascade PID and every SB3 model under ``--models`` and writes
``OUT/benchmark.md``, ``OUT/benchmark_runs.csv.gz``, ``OUT/fig8.png`` and ``OUT/benchmark_bars.png``; ``robustness``
runs the same policies, unchanged, on plant errors and on the held-out grid (``OUT/robustness.md``); ``tune-pid``
tunes the PID gains (:func:`agents.pid.tune`); ``train`` trains an SB3 agent (:mod:`agents.training`); ``lobes``
draws the analytic lobes with and without the PID; ``bar-map`` maps them along the bar (tool position x speed,
passive and PID, the depth that holds over the whole bar) and simulates one pass per policy (``OUT/bar_map.md``,
``OUT/bar_map.png``, ``OUT/bar_pass.png``); ``valve-sweep`` re-tunes the PID per servovalve bandwidth;
``demo`` draws the passive reference (lobes, Fig. 8, ``summary.md``); ``rig-report`` shows what the PID puts on the
realistic rig's hardware and what each of its nonidealities costs (``OUT/rig_report.md``); ``response`` draws
the PID, the LQG and every trained model of a rig as linear laws (frequency responses, closed-loop compliance,
analytic limits: ``OUT/response.md``, ``OUT/response.png``); ``headroom`` splits every policy's mean steady RMS
on the shipped per-run tables into the noise it feeds back where the passive machine survives, the vibration it
holds and its chatter runs (``results/v1/headroom.md``); ``machinist`` asks how much metal per minute each holder
removes over the whole bar against choosing the spindle speed (``OUT/machinist.md``, ``OUT/mrr_speed.png``:
:mod:`lathe_env.evaluation.machinist`). Every result file is
written atomically (temporary file in the same folder, then :func:`os.replace`). The same commands are the console
script ``lathe-env``.

One module per command (its config dataclass and its ``run(cfg, argv)``), the shared pieces in
:mod:`lathe_env.cli.common`. The command line is the top layer: it imports :mod:`agents` and the rest of
:mod:`lathe_env`, and nothing imports it. The optional dependencies (the extras: torch, SB3, optuna, matplotlib,
PyYAML, tqdm) are imported by the functions that use them, so that ``--help`` stays fast and works on a core
install; a command that needs an extra says in one line which one to install
(:func:`lathe_env.cli.common.require_extra`, ``ci/core_install.sh``).
"""

from __future__ import annotations

import argparse
import dataclasses
import inspect
import sys
from collections.abc import Callable, Sequence
from typing import Any

from lathe_env.cli import (
    bar_map,
    benchmark,
    demo,
    evaluate,
    headroom,
    lobes,
    machinist,
    response,
    rig_report,
    robustness,
    sweep,
    train,
    tune_lqg,
    tune_pid,
    valve_sweep,
)
from lathe_env.cli.common import OPTIONAL_PACKAGES, CLIError, add_dataclass_arguments, extra_error, limit_blas_threads

__all__ = ["COMMANDS", "CLIError", "build_parser", "main"]

#: Every command: its config dataclass (the options) and the function that runs it.
COMMANDS: dict[str, tuple[type, Callable[[Any, Sequence[str]], int]]] = {
    "evaluate": (evaluate.EvaluateArgs, evaluate.run),
    "benchmark": (benchmark.BenchmarkArgs, benchmark.run),
    "robustness": (robustness.RobustnessArgs, robustness.run),
    "train": (train.Args, train.run),
    "tune-pid": (tune_pid.TunePidArgs, tune_pid.run),
    "tune-lqg": (tune_lqg.TuneLqgArgs, tune_lqg.run),
    "lobes": (lobes.LobesArgs, lobes.run),
    "bar-map": (bar_map.BarMapArgs, bar_map.run),
    "valve-sweep": (valve_sweep.ValveSweepArgs, valve_sweep.run),
    "sweep": (sweep.Args, sweep.run),
    "demo": (demo.DemoArgs, demo.run),
    "rig-report": (rig_report.RigReportArgs, rig_report.run),
    "response": (response.ResponseArgs, response.run),
    "headroom": (headroom.HeadroomArgs, headroom.run),
    "machinist": (machinist.MachinistArgs, machinist.run),
}


def build_parser() -> argparse.ArgumentParser:
    """The argument parser: one subcommand per entry of :data:`COMMANDS`, options from its config fields."""
    parser = argparse.ArgumentParser(
        prog="python train.py",
        description=(__doc__ or "").split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        allow_abbrev=False,
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, (cls, _) in COMMANDS.items():
        doc = inspect.getdoc(cls) or ""
        # no abbreviations: `--env` must not be taken for `--env-kwargs` (rl-zoo3's commands have an --env)
        sp = sub.add_parser(name, help=doc, description=doc, allow_abbrev=False)
        add_dataclass_arguments(sp, cls)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` (default: ``sys.argv[1:]``), run the command; 0 on success, 2 on a bad value or a file that
    cannot be read or written (``error: <path>: <reason>``), 1 on a missing optional part (a package of an extra:
    ``error: ... needs <package>: pip install 'lathe_env[<extra>]'``, checked up front where a command can, else
    when its import fails)."""
    args = sys.argv[1:] if argv is None else list(argv)
    ns = build_parser().parse_args(args)
    cls, run = COMMANDS[ns.command]
    cfg = cls(**{f.name: getattr(ns, f.name) for f in dataclasses.fields(cls)})
    try:
        limit_blas_threads()
        return run(cfg, args)
    except CLIError as exc:
        print(f"python train.py {ns.command}: error: {exc}", file=sys.stderr)
        return exc.code
    except ModuleNotFoundError as exc:  # a package of an extra that no up-front check of the command named
        top = (exc.name or "").partition(".")[0]
        if top not in OPTIONAL_PACKAGES:
            raise
        print(f"python train.py {ns.command}: error: {extra_error(ns.command, [top])}", file=sys.stderr)
        return 1
    except OSError as exc:  # a full or read-only disk, a missing folder: the path and the reason, not a traceback
        where = exc.filename if exc.filename is not None else "(no path)"
        print(f"python train.py {ns.command}: error: {where}: {exc.strerror or exc}", file=sys.stderr)
        return 2
