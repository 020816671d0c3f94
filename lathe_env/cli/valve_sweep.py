"""``python train.py valve-sweep``: the stability gain the cascade PID reaches against the servovalve bandwidth,
re-tuned per valve (``OUT/valve_sweep.md``, ``OUT/valve_sweep.png``)."""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from lathe_env.atomic import atomic_write
from lathe_env.cli.common import CLIError, command_line, require_pid, require_plotting, show_progress
from lathe_env.figures import plot_valve_sweep


@dataclass
class ValveSweepArgs:
    """The stability gain the PID reaches against the servovalve bandwidth (re-tuned per valve)."""

    out: str = "results"
    """output folder: valve_sweep.png, valve_sweep.md"""
    freqs: str = "75,100,150,225,300,450"
    """servovalve natural frequencies omega_n / 2 pi to try [Hz], comma-separated"""
    trials: int = 100
    """tuner evaluations per valve"""


def run(cfg: ValveSweepArgs, argv: Sequence[str]) -> int:
    """:func:`agents.pid.valve_sweep`, a table and a plot of the stability gain."""
    mod = require_pid("valve-sweep")
    try:
        freqs = tuple(float(x) for x in cfg.freqs.split(","))
    except ValueError as exc:
        raise CLIError(f"--freqs must be comma-separated numbers, got {cfg.freqs!r}") from exc
    if not freqs or any(not (f > 0) for f in freqs) or cfg.trials < 1:
        raise CLIError(f"--freqs must be > 0 and --trials >= 1, got {cfg.freqs!r}, {cfg.trials}")
    require_plotting("valve-sweep")
    t0 = time.perf_counter()
    rows = mod.valve_sweep(freqs, n_trials=cfg.trials, progress=show_progress(None))
    lines = [
        "# Stability gain of the cascade PID against the servovalve bandwidth",
        "",
        f"Produced by `{command_line(argv)}`: for each valve natural frequency the PID is re-tuned "
        f"({cfg.trials} evaluations) for the stability gain of the nominal machine (minimum analytic b_lim over "
        "1200-2000 rpm with the PID over the passive one). The default valve is 150 Hz. Each search starts from "
        "the better of the shipped gains and the previous valve's best, so the points are lower bounds of what a "
        "cascade PID can reach.",
        "",
        "| valve [Hz] | stability gain | kp_a | ki_a | kd_a | kp_i |",
        "|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        g = r["gains"]
        cells = (
            f"{r['valve_hz']:g}",
            f"{r['stability_gain']:.3f}",
            *(f"{v:.3g}" for v in (g.kp_a, g.ki_a, g.kd_a, g.kp_i)),
        )
        lines.append("| " + " | ".join(cells) + " |")
    table = "\n".join(lines[-(len(rows) + 2) :])
    atomic_write(Path(cfg.out) / "valve_sweep.md", "\n".join(lines) + "\n")
    plot_valve_sweep(
        [r["valve_hz"] for r in rows], [r["stability_gain"] for r in rows], Path(cfg.out) / "valve_sweep.png"
    )
    print(table)
    print(f"\nwrote {Path(cfg.out).resolve()}/valve_sweep.md, valve_sweep.png ({time.perf_counter() - t0:.0f} s)")
    return 0
