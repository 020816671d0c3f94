"""``python train.py headroom``: where every policy's steady RMS comes from on the shipped per-run tables (the
noise it feeds back where the passive machine survives, the vibration it holds, its chatter runs) and the oracle
switch bound (:mod:`lathe_env.evaluation.headroom`), written to ``OUT`` (Markdown). Reads the tables only: no
simulation, a second."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from lathe_env.atomic import atomic_write
from lathe_env.cli.common import CLIError, command_line


@dataclass
class HeadroomArgs:
    """Where each policy's steady RMS comes from, per protocol grid, read from per-run tables."""

    runs: str = "results/v1/benchmark_runs.csv.gz,results/v1/robustness_runs.csv.gz"
    """comma-separated per-run tables (benchmark/robustness *_runs.csv.gz, or plain .csv), each with its passive runs"""
    baseline: str = "lqg"
    """the policy the changes are against (a policy name of the tables)"""
    out: str = "results/v1/headroom.md"
    """the Markdown file written"""


def run(cfg: HeadroomArgs, argv: Sequence[str]) -> int:
    """Read the tables, write ``cfg.out`` and print its table."""
    from lathe_env.evaluation.headroom import read_runs, rms_sources, sources_table

    paths = [p for p in cfg.runs.split(",") if p.strip()]
    if not paths:
        raise CLIError(f"--runs must name at least one per-run CSV, got {cfg.runs!r}")
    try:
        sources = rms_sources(read_runs(p.strip() for p in paths))
    except ValueError as exc:
        raise CLIError(str(exc)) from exc
    if cfg.baseline not in {s.policy for s in sources}:
        raise CLIError(f"--baseline {cfg.baseline!r} is not a policy of the tables")
    table = sources_table(sources, baseline=cfg.baseline)
    text = (
        "# Where the steady RMS comes from\n\n"
        f"`{command_line(argv)}`, from {', '.join(f'`{p.strip()}`' for p in paths)}.\n\n"
        "Each run against its passive twin (same condition, plant error and seed). *Passive survives*: neither "
        "chatters, the policy's RMS there is what it makes (sensor noise fed back; the quiet part, the same runs "
        "without sensor noise, is the valve's play). *Held*: the passive twin chatters, the policy does not. "
        "*Policy chatters*: the chatter rule counts the run. A part is its runs' RMS summed over all runs of the "
        "grid: the three add up to the mean. *Switch bound*: the mean if the policy were silent (the passive "
        "twin's RMS) on every run of *passive survives* where that is the smaller; an oracle (it knows each run's"
        " plant and outcome), a bound on what engaging only where the cut needs it could gain, not a controller "
        "(`lathe_env.evaluation.headroom`).\n\n" + table
    )
    Path(cfg.out).parent.mkdir(parents=True, exist_ok=True)
    atomic_write(cfg.out, text)
    print(table, end="")
    print(f"wrote {cfg.out}")
    return 0
