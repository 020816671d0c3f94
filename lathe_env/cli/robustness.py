"""``python train.py robustness``: every policy of the benchmark, its stability gain from every start
(:func:`lathe_env.evaluation.stability_gain`), and, unchanged, on the robustness set (plant errors:
:data:`lathe_env.evaluation.ROBUSTNESS_V0` / ``ROBUSTNESS_V1``) and on the held-out grid
(:func:`lathe_env.evaluation.held_out_protocol`: speeds, depths, seeds and positions no tuner or trainer sees);
the tables (``robustness.md``) and every run (``robustness_runs.csv.gz``)."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from agents.baselines.registry import compared_names
from lathe_env import __version__
from lathe_env.atomic import atomic_write
from lathe_env.cli.benchmark import policies_to_score
from lathe_env.cli.common import (
    LoadedPolicy,
    check_version,
    command_line,
    protocol,
    run_evaluation,
    show_progress,
)
from lathe_env.evaluation import (
    EvalProtocol,
    RobustnessResult,
    StabilityGain,
    evaluate_robustness,
    held_out_protocol,
    stability_gain,
)
from lathe_env.evaluation.tables import best_baseline, summary_table, write_runs
from lathe_env.params import TurningParams, default_params
from lathe_env.plant.rigs import rig_for
from lathe_env.stability import b_lim
from lathe_env.workpiece import DEFAULT_POSITION, bar_at

#: The table of every run (gzip-compressed CSV: :func:`lathe_env.evaluation.tables.write_runs`).
RUNS_FILE = "robustness_runs.csv.gz"
FILES = ("robustness.md", RUNS_FILE)


@dataclass
class RobustnessArgs:
    """Every benchmark policy, unchanged, on plant errors and on the held-out grid (robustness.md, runs CSV)."""

    out: str = "results"
    """output folder: robustness.md, robustness_runs.csv.gz"""
    reduced: bool = False
    """the reduced protocol of the benchmark (8 runs per variation on the rigs with a bar, 4 on rig 0), for tests"""
    models: str = "models"
    """folder searched (recursively) for SB3 model .zip files of the rig version"""
    version: int = dataclasses.field(default=0, metadata={"choices": ("0", "1", "2")})
    """rig version: 0 the paper's idealised rig, 1 the realistic rig, 2 the realistic rig with the real cut"""


#: Depths of the stability-gain maps, multiples of the smallest passive limit over the speeds (21,
#: geometric: 15 % apart, up to 8 x: the LQG's analytic gain is about 6.6 at 1500 rpm).
GAIN_DEPTHS = tuple(float(x) for x in np.geomspace(0.5, 8.0, 21))


def gain_machine(version: int) -> TurningParams:
    """The machine of the stability-gain maps: rig ``version``'s default; on v1 the bar at mid-span, where its
    first mode is softest (the positions near the supports are stable far beyond the protocol's depths)."""
    p = default_params(version)
    return bar_at(p, DEFAULT_POSITION) if rig_for(version).along_bar else p


def gain_table(policies: Sequence[LoadedPolicy], proto: EvalProtocol, reduced: bool) -> tuple[str, list[StabilityGain]]:
    """Markdown: each policy's simulated stability gain per start (kicks of 1, 10, 50 um from steady cutting,
    and tool entry) and the worst of them (:func:`lathe_env.evaluation.stability_gain`, no sensor noise, 2 s
    runs) over the protocol's speeds; and the gains."""
    p = gain_machine(proto.version)
    rpm = proto.rpm_grid[:1] if reduced else proto.rpm_grid
    floor = float(np.min(b_lim(p, np.array(rpm))))
    depths = floor * np.array(GAIN_DEPTHS[::5] if reduced else GAIN_DEPTHS)
    gains = [
        stability_gain(
            lp.policy, p, rpm, b_grid=depths, duration=0.6 if reduced else 2.0, env_kwargs=lp.env_kwargs or None
        )
        for lp in policies
    ]
    starts = list(gains[0].by_start)
    heads = ["policy", *(f"from {k}" if isinstance(k, str) else f"{k * 1e6:g} um kick" for k in starts), "worst"]
    lines = ["| " + " | ".join(heads) + " |", "|---|" + "---:|" * (len(heads) - 1)]
    top = float(depths[-1] / floor)
    for lp, g in zip(policies, gains, strict=True):
        cells = [f"{'>= ' if v >= top else ''}{v:.2f}" for v in (*g.by_start.values(), g.worst)]
        lines.append("| " + " | ".join([lp.name, *cells]) + " |")
    return "\n".join(lines) + "\n", gains


def robustness_table(results: Sequence[RobustnessResult]) -> str:
    """Markdown: one row per policy, the nominal machine's mean steady RMS and chatter-free runs, the mean over the
    variations and the worst variation (by RMS and by chatter), then one column per variation (mean RMS [um],
    chatter-free [%])."""
    names = [r["variation"] for r in results[0].rows()]
    heads = ["policy", "nominal", "mean over errors", "worst RMS", "worst chatter", *names]
    lines = ["| " + " | ".join(heads) + " |", "|---|" + "---:|" * (len(heads) - 1)]
    for res in results:
        s = res.summary()
        nom, mean, worst = s["nominal"], s["mean"], s["worst"]
        cells = [
            res.name,
            f"{nom['rms_um_mean']:.3g} um, {100 * nom['no_chatter_frac']:.0f} %" if nom else "-",
            f"{mean['rms_um_mean']:.3g} um, {100 * mean['no_chatter_frac']:.0f} %",
            f"{worst['rms_um_mean']:.3g} um ({worst['rms_variation']})",
            f"{100 * worst['no_chatter_frac']:.0f} % ({worst['chatter_variation']})",
            *(f"{r['rms_um_mean']:.3g}, {100 * r['no_chatter_frac']:.0f} %" for r in s["rows"]),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def run(cfg: RobustnessArgs, argv: Sequence[str]) -> int:
    """The benchmark's policies on the robustness set and the held-out grid; tables and runs."""
    t0 = time.perf_counter()
    check_version(cfg.version)
    out = Path(cfg.out)
    policies = policies_to_score(Path(cfg.models), cfg.version)
    proto = protocol(cfg.reduced, cfg.version)
    rob = [
        evaluate_robustness(
            lp.policy, proto, name=lp.name, env_kwargs=lp.env_kwargs or None, progress=show_progress(None)
        )
        for lp in policies
    ]
    held = held_out_protocol(cfg.version)
    if cfg.reduced:
        held = dataclasses.replace(held, rpm_grid=held.rpm_grid[:2], b_ratios=held.b_ratios[-2:], seeds=held.seeds[:1],
                                   positions=held.positions[:1], episode_s=proto.episode_s)  # fmt: skip
    held_res = [run_evaluation(lp, held) for lp in policies]
    gains, _ = gain_table(policies, proto, cfg.reduced)
    runs = [{**run, "grid": "robustness"} for r in rob for res in r.results.values() for run in res.runs]
    runs += [{**run, "grid": "held-out"} for res in held_res for run in res.runs]
    write_runs(out / RUNS_FILE, runs)
    best = best_baseline(held_res, compared_names())
    passive = held_res[0]
    rob_md = robustness_table(rob)
    held_md = summary_table(held_res, reference=[passive] + ([best] if best is not None else []))
    variations = rob[0].variations
    md = [
        f"# Stability gain, robustness and held-out grid on lathe_env/Turning-v{cfg.version}",
        "",
        f"Produced by `{command_line(argv)}` (lathe_env {__version__}); every run is in `robustness_runs.csv.gz`.",
        "",
        "**Stability gain from every start** (the simulated boundary over the protocol's speeds "
        f"{', '.join(f'{r:g}' for r in proto.rpm_grid)} rpm: the smallest stable width of cut over the smallest "
        "passive limit, from steady cutting kicked by 1, 10 and 50 um and from tool entry, no sensor noise, 2 s runs"
        + (", the bar at mid-span" if rig_for(cfg.version).along_bar else "")
        + "; depths 15 % apart, so a gain is good to about 15 %; `>=`: stable at the deepest depth mapped). A linear "
        "controller's gain does not depend on the start; a nonlinear one's does, and only the worst holds for every "
        "disturbance:",
        "",
        gains,
        "**Robustness**: each policy, unchanged (built and tuned or trained on the nominal machine), on the "
        f"{'reduced' if cfg.reduced else 'benchmark'} protocol ({proto.n_runs} runs, `benchmark.md`) with one plant "
        "error at a time; cells: mean steady RMS [um], chatter-free runs [%]:",
        "",
        *(f"- {v.name}: {v.description}" for v in variations),
        "",
        rob_md,
        f"**Held-out grid** ({held.n_runs} runs): speeds {', '.join(f'{r:g}' for r in held.rpm_grid)} rpm (outside the "
        "1200-2000 rpm of every tuner and trainer), widths of cut "
        f"{', '.join(f'{b:g}' for b in held.b_ratios)} x its own passive floor (off the protocol's grid; 2.4 beyond "
        f"the trained 2.0), seeds {', '.join(str(s) for s in held.seeds)}"
        + (f", tool positions {', '.join(f'{1e3 * x:g}' for x in held.positions)} mm" if held.positions else "")
        + f"; {held.episode_s:g} s from entry, steady metrics over the last {held.steady_window:g} s:",
        "",
        held_md,
    ]
    atomic_write(out / "robustness.md", "\n".join(md))
    print(gains)
    print(rob_md)
    print(held_md)
    print(f"results in {out.resolve()}/: {', '.join(FILES)} ({time.perf_counter() - t0:.1f} s)")
    return 0
