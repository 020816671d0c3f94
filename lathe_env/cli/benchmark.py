"""``python train.py benchmark``: the passive holder, the cascade PID and every trained model on one protocol;
the table (``benchmark.md``), every run (``benchmark_runs.csv.gz``) and the figures (``fig8.png``,
``benchmark_bars.png``)."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from agents.baselines.registry import baseline_names, compared_names, palette
from lathe_env import __version__
from lathe_env.atomic import atomic_write
from lathe_env.cli.common import (
    LoadedPolicy,
    check_version,
    command_line,
    load_baseline,
    load_sb3,
    protocol,
    require_plotting,
    run_evaluation,
)
from lathe_env.evaluation import EvalProtocol, EvalResult, record_episode
from lathe_env.evaluation.tables import (
    best_baseline,
    harm_table,
    part_table,
    position_table,
    protocol_text,
    seed_groups,
    seed_table,
    summary_table,
    write_runs,
)
from lathe_env.figures import plot_bars, plot_fig8
from lathe_env.params import default_params
from lathe_env.stability import b_lim

#: The table of every run (gzip-compressed CSV: :func:`lathe_env.evaluation.tables.write_runs`).
RUNS_FILE = "benchmark_runs.csv.gz"
FILES = ("benchmark.md", RUNS_FILE, "fig8.png", "benchmark_bars.png")


@dataclass
class BenchmarkArgs:
    """Score passive, pid and every SB3 model under --models; write the table, all runs and the figures."""

    out: str = "results"
    """output folder: benchmark.md, benchmark_runs.csv.gz, fig8.png, benchmark_bars.png"""
    reduced: bool = False
    """use the reduced protocol (1300, 1900 rpm x b0 = 0.7, 1.6 x the passive floor x seed 0, 0.3 s; on the rigs
    with a bar (1, 2) at two tool positions: 8 runs per policy, on rig 0 4), for tests"""
    models: str = "models"
    """folder searched (recursively) for SB3 model .zip files; skipped when it does not exist (models trained on
    another rig version are left out)"""
    version: int = dataclasses.field(default=0, metadata={"choices": ("0", "1", "2")})
    """rig version: 0 the paper's idealised rig (Turning-v0), 1 the realistic rig (Turning-v1), 2 with the real cut
    (Turning-v2)"""


def model_files(folder: Path) -> list[Path]:
    """The SB3 model files under ``folder`` (recursively, sorted); none if it does not exist."""
    return sorted(p for p in folder.rglob("*.zip") if p.is_file()) if folder.is_dir() else []


def policies_to_score(models: Path, version: int = 0) -> list[LoadedPolicy]:
    """Every registered baseline (:func:`agents.baselines.registry.baseline_names`: passive, pid, lqg) on rig
    ``version`` and every model under ``models`` trained on it, with unique names."""
    policies = [load_baseline(name, version) for name in baseline_names()]
    return policies + model_policies(models, version, {lp.name for lp in policies})


def model_policies(models: Path, version: int, taken: set[str] | None = None) -> list[LoadedPolicy]:
    """Every SB3 model under ``models`` trained on rig ``version``, named by its file's stem, or by its path
    relative to ``models`` when in a subfolder or when the stem is in ``taken`` (a baseline's name)."""
    policies: list[LoadedPolicy] = []
    used = set(taken or ())
    for f in model_files(models):
        lp = load_sb3(f)
        if int(lp.env_kwargs.get("version", 0)) != version:
            continue
        # a model in a subfolder (another set-up of the same algorithm and seed, such as condition/), or a stem
        # already taken (a model called passive/pid/lqg), is named by its path relative to ``models``
        if lp.name in used or f.parent != models:
            lp.name = f.relative_to(models).with_suffix("").as_posix()
        used.add(lp.name)
        policies.append(lp)
    return policies


def markdown(
    policies: Sequence[LoadedPolicy],
    proto: EvalProtocol,
    reduced: bool,
    table: str,
    by_seed: str,
    argv: Sequence[str],
    by_position: str = "",
    part: str = "",
    harm: str = "",
) -> str:
    """The text of ``benchmark.md``: the command, the protocol, the policies, the tables, the figures."""
    md = [
        f"# Benchmark: active chatter suppression on lathe_env/Turning-v{proto.version}",
        "",
        f"Produced by `{command_line(argv)}` (lathe_env {__version__}); every run is in `benchmark_runs.csv.gz`.",
        "",
        protocol_text(proto, reduced),
        "**Policies**:",
        "",
        *(f"- {lp.name}: {lp.description}" for lp in policies),
        "",
        table,
        *(
            [
                "**Along the bar** (the same runs by tool position: mean RMS and chatter-free runs; the bar is stiff "
                "near its supports and soft mid-span):",
                "",
                by_position,
            ]
            if by_position
            else []
        ),
        *(
            [
                "**The part** (the surface each run leaves in its steady window, `lathe_env.evaluation.surface`: "
                "roundness of a section about its least-squares circle, Ra and Rz along the axis, the nose's feed "
                "marks at the heights the surface kept; the kinematic Ra of these feed marks alone is 0.40 um; "
                "median and 90th percentile over the runs, with the coil current):",
                "",
                part,
                "**Do no harm**: every run in which a policy chatters and the passive holder, same condition and "
                "seed, does not:",
                "",
                harm or "none.\n",
            ]
            if part
            else []
        ),
        *(
            [
                "**Trained agents over their training seeds** (mean ± std over the seeds of each seed's mean over the "
                "runs; the changes are of the means against the best baseline):",
                "",
                by_seed,
            ]
            if by_seed
            else []
        ),
        "The stability gain of each policy from every start, its robustness (unchanged, on a fixed set of plant "
        "errors) and the held-out grid (speeds and depths no tuner or trainer sees): `robustness.md`, written by "
        f"`python train.py robustness --version {proto.version}`.",
        "",
        f"Figures: `fig8.png` (the paper's Fig. 8 at the default condition of Turning-v{proto.version}, passive, "
        "PID, LQG and the best trained model), "
        "`benchmark_bars.png` (the means of the table, error bars = std over the runs).",
        "",
    ]
    return "\n".join(md)


def draw_fig8(policies: Sequence[LoadedPolicy], results: Sequence[EvalResult], path: Path, version: int = 0) -> None:
    """Fig. 8 at the default of rig ``version``: the baselines (passive, pid, lqg) and the trained model with the
    lowest mean RMS."""
    p = default_params(version)
    fig_policies = [lp for lp in policies if lp.name in baseline_names()]
    trained = [(res.summary()["rms_um_mean"], i) for i, res in enumerate(results) if policies[i] not in fig_policies]
    if trained:  # the trained model with the lowest mean RMS joins the figure
        fig_policies.append(policies[min(trained)[1]])
    # the trace starts at tool entry whatever start the policy was trained with (the reset option overrides it)
    traces = [
        (lp.name, record_episode(lp.policy, p, 0, "entry", **{k: v for k, v in lp.env_kwargs.items() if k != "start"}))
        for lp in fig_policies
    ]
    limit = float(b_lim(p, p.cut.rpm))
    title = (
        f"Fig. 8 at the Turning-v{version} default: {p.cut.rpm:.0f} rpm, $b_0$ = {p.cut.b0 * 1e3:.4f} mm = "
        f"{p.cut.b0 / limit:.2f} x $b_{{lim}}$; tool enters the cut at t = 0, seed 0"
    )
    plot_fig8(traces, path, title=title, palette=palette())


def run(cfg: BenchmarkArgs, argv: Sequence[str]) -> int:
    """Passive, pid and the SB3 models of ``--models`` on one protocol; table, runs, figures."""
    require_plotting("benchmark")
    t0 = time.perf_counter()
    out = Path(cfg.out)
    check_version(cfg.version)
    policies = policies_to_score(Path(cfg.models), cfg.version)
    proto = protocol(cfg.reduced, cfg.version)
    results = [run_evaluation(lp, proto) for lp in policies]
    passive = results[0]

    write_runs(out / RUNS_FILE, [run for res in results for run in res.runs])
    best = best_baseline(results, compared_names())
    table = summary_table(results, reference=[passive] + ([best] if best is not None else []))
    by_seed = seed_table(results, best) if best is not None and seed_groups(results) else ""
    by_position = position_table(results)
    part, harm = part_table(results), harm_table(results, passive)
    atomic_write(
        out / "benchmark.md", markdown(policies, proto, cfg.reduced, table, by_seed, argv, by_position, part, harm)
    )

    draw_fig8(policies, results, out / "fig8.png", cfg.version)
    n_runs = len(passive.runs)
    plot_bars(
        results,
        out / "benchmark_bars.png",
        f"{'reduced' if cfg.reduced else 'default'} evaluation protocol, {n_runs} runs per policy, steady = the last "
        f"{proto.steady_window:g} s of {proto.episode_s:g} s; error bars: std over the runs (clipped at the physical "
        "range)",
        palette=palette(),
    )

    print()
    print(table)
    if by_position:
        print(by_position)
    print(part)
    if by_seed:
        print(by_seed)
    print(f"results in {out.resolve()}/: {', '.join(FILES)}")
    print(f"({len(policies)} policies x {n_runs} runs, {time.perf_counter() - t0:.1f} s)")
    return 0
