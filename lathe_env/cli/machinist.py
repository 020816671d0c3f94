"""``python train.py machinist``: the machinist's benchmark (:mod:`lathe_env.evaluation.machinist`) of the
passive holder, speed selection, the cascade PID and the LQG designed on the nominal model (practical) and on each
true plant (oracle), and with ``--models`` every learned model trained on the rig (practical: trained on a spread of
plants the held-out ones lie outside): the table (``machinist.md``), every search (``machinist_searches.csv.gz``) and
the removal rate against speed (``mrr_speed.png``); ``--quick`` writes ``machinist_quick.md`` and
``mrr_speed_quick.png`` instead, so that the shipped full score is only replaced on purpose."""

from __future__ import annotations

import dataclasses
import functools
import itertools
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agents.baselines.registry import baseline
from lathe_env import __version__
from lathe_env.atomic import atomic_write
from lathe_env.cli.common import CLIError, check_version, command_line, require_plotting, show_progress
from lathe_env.evaluation.machinist import (
    Entry,
    MachinistConfig,
    MachinistResult,
    held_out_mrr,
    machinist_score,
    mrr_gain,
)
from lathe_env.evaluation.surface import kinematic_ra
from lathe_env.evaluation.tables import write_runs
from lathe_env.params import TurningParams, default_params

#: The order and the names of the rows.
ROWS = ("passive", "speed selection", "pid", "lqg", "lqg oracle")
NAMES = {
    "passive": "passive holder at the programmed speed",
    "speed selection": "speed selection (passive, nominal lobes)",
    "pid": "cascade PID",
    "lqg": "LQG on the nominal model",
    "lqg oracle": "LQG on the true plant",
}


@dataclass
class MachinistArgs:
    """The machinist's benchmark on the whole bar: chatter-free removal rate against choosing the speed."""

    out: str = "results/v2"
    """output folder: machinist.md, machinist_searches.csv.gz, mrr_speed.png (with --quick: *_quick.*)"""
    quick: bool = False
    """the programmed speed and the lobes' peak, one held-out plant, no refinement (for the demo and checks)"""
    version: int = dataclasses.field(default=2, metadata={"choices": ("1", "2")})
    """rig version: 2 the cutting process as it is (the score's rig), 1 the realistic rig without it"""
    progress: bool | None = None
    """a progress bar of the batches of passes on stderr (default: when stderr is a terminal)"""
    workers: int = 2
    """processes the searches of each stage are dealt to (the same results; 1: all in this one)"""
    models: str = ""
    """folder searched (recursively) for SB3 model .zip files trained on this rig version, each scored as a
    practical holder beside the baselines (empty: the baselines only)"""


def rows(res: MachinistResult) -> list[str]:
    """The order of the rows: the baselines of :data:`ROWS`, then every other holder scored (learned models)."""
    return [n for n in ROWS if n in res.scores] + [n for n in res.scores if n not in ROWS]


def _same(policy: Any, _plant: TurningParams) -> Any:
    """``policy`` on every plant (a practical holder's ``make``)."""
    return policy


def model_entries(folder: str, version: int) -> tuple[list[Entry], list[str]]:
    """An :class:`Entry` (practical) for every SB3 model under ``folder`` trained on rig ``version``, and a line
    describing each; a CLIError when there is none."""
    from lathe_env.cli.benchmark import model_policies

    where = Path(folder)
    if not where.is_dir():
        raise CLIError(f"--models {folder!r}: no such folder")
    found = model_policies(where, version, set(ROWS))
    if not found:
        raise CLIError(f"--models {folder!r}: no SB3 model trained on rig v{version} there")
    # a model is one controller on every plant (practical); it pickles as its file for the search processes
    ents = [Entry(lp.name, "practical", functools.partial(_same, lp.policy)) for lp in found]
    return ents, [f"{lp.name}: {lp.description}" for lp in found]


def entries(p: TurningParams) -> list[Entry]:
    """The baselines of the benchmark on the nominal machine ``p``: the passive holder, the PID and the LQG
    (practical: designed on ``p``), and the LQG designed on each plant it runs on (oracle)."""
    from agents.lqg import LQG

    passive, pid = (baseline(n).make(params=p) for n in ("passive", "pid"))
    # the registry's LQG, with the Riccati solver that makes the thousands of designs of a score affordable
    # (agents.baselines.lqg.SOLVERS: the same designs to 1e-4); the oracle is designed again on each plant
    lqg = LQG(p, solver="doubling", sparse=True)
    oracles: dict[TurningParams, Any] = {}

    def oracle(q: TurningParams) -> Any:
        if q not in oracles:
            oracles[q] = LQG(q, solver="doubling", sparse=True)
        return oracles[q]

    return [
        Entry("passive", "passive", lambda _q: passive),
        # the PID's analytic whole-bar limit is 1.0-1.9 x the passive holder's over 1000-2500 rpm (machinist.md's
        # curve table), so a bracket reaching 2.4 x holds it (the LQG's, 1.9-4 x, needs the default)
        Entry("pid", "practical", lambda _q: pid, reach=2.0),
        Entry("lqg", "practical", lambda _q: lqg),
        Entry("lqg oracle", "oracle", oracle, nominal_as="lqg"),
    ]


def _f(v: float, digits: int = 3) -> str:
    return "-" if not math.isfinite(v) else f"{v:.{digits}g}"


def headline(res: MachinistResult) -> str:
    """The headline table (markdown)."""
    p, sel = res.params, res.scores["speed selection"]
    i_max = p.valve.i_max
    lines = [
        f"| holder | designed on | MRR at {res.config.programmed_rpm:.0f} rpm | best speed | MRR there | vs speed "
        "selection | roundness | Ra | coil current RMS | MRR, held-out plants | chatters where passive does not |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    n_plants = len(res.config.plants)
    for name in rows(res):
        s = res.scores[name]
        at_prog = "-" if name == "speed selection" else _f(s.at(res.config.programmed_rpm).mrr)
        surf = s.common.surface if s.common is not None else None
        i_rms = s.common.i_rms if s.common is not None else math.nan
        gain = 0.0 if name == "speed selection" else mrr_gain(s, sel)
        kind = {"passive": "-", "practical": "nominal model", "oracle": "true plant"}[s.kind]
        if name not in ROWS:
            kind = "training spread"  # a learned model (practical: none of the held-out plants is in it)
        harm = ", ".join(s.harm) if s.harm else f"none of {n_plants + 1}"
        label = NAMES.get(name, name)
        lines.append(
            f"| {label} | {kind} | {at_prog} | {s.best.rpm:.0f} | {_f(s.best.mrr)} | {100 * gain:+.0f} % | "
            f"{_f(surf.roundness_um if surf else math.nan)} | {_f(surf.ra_um if surf else math.nan)} | "
            f"{1e3 * i_rms:.2f} mA ({100 * i_rms / i_max:.0f} %) | {_f(held_out_mrr(s))} | {harm} |"
        )
    return "\n".join(lines)


def held_out_table(res: MachinistResult) -> str:
    """Depth limit and removal rate of every policy on every held-out plant (markdown)."""
    plants = list(res.config.plants)
    lines = ["| holder | speed | " + " | ".join(plants) + " |", "|---|---:|" + "---:|" * len(plants)]
    for name in rows(res):
        s = res.scores[name]
        if not s.held_out:
            continue
        cells = [f"{s.held_out[n].b0 * 1e3:.3f} mm, {_f(s.held_out[n].mrr)}" for n in plants]
        lines.append(f"| {NAMES.get(name, name)} | {s.chosen_rpm:.0f} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def curve_table(res: MachinistResult, analytic: dict[str, dict[float, float]] | None = None) -> str:
    """The pass limit [mm] of each searched policy at each simulated speed, with the analytic whole-bar limit of
    the linear laws in ``analytic`` (name -> rpm -> [m]) beside their own column (markdown)."""
    names = [n for n in rows(res) if n not in ("speed selection", "lqg oracle")]
    an = analytic or {}
    speeds = sorted({round(lim.rpm, 6) for n in names for lim in res.scores[n].curve})
    head = [h for n in names for h in ([n, f"{n}, analytic"] if n in an else [n])]
    lines = ["| rpm | " + " | ".join(head) + " |", "|---:|" + "---:|" * len(head)]
    for r in speeds:
        cells = []
        for n in names:
            hit = [lim for lim in res.scores[n].curve if abs(lim.rpm - r) < 1e-6]
            cells.append(f"{hit[0].b0 * 1e3:.3f}" if hit else "")
            if n in an:
                b = an[n].get(r)
                cells.append(f"{b * 1e3:.3f}" if b is not None and hit else "")
        lines.append(f"| {r:.0f} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def hardware_table(res: MachinistResult) -> str:
    """Peak coil current and stroke of the clean pass at each active holder's best limit (markdown)."""
    v, hy = res.params.valve, res.params.hydraulic
    lines = ["| holder | speed | depth | peak coil current | peak stroke |", "|---|---:|---:|---:|---:|"]
    for name in rows(res):
        s = res.scores[name]
        if s.kind == "passive" or name in ("speed selection", "lqg oracle"):
            continue
        r = s.best.at_limit
        if r is None:
            continue
        stroke = f"{r.stroke_peak * 1e3:.3f} mm" + (
            f" ({100 * r.stroke_peak / hy.stroke_max:.0f} % of the {hy.stroke_max * 1e3:g} mm half stroke)"
            if hy.stroke_max > 0 else ""
        )  # fmt: skip
        lines.append(
            f"| {NAMES.get(name, name)} | {s.best.rpm:.0f} | {s.best.b0 * 1e3:.3f} mm | {r.i_peak * 1e3:.2f} mA "
            f"({100 * r.i_peak / v.i_max:.0f} % of rated) | {stroke} |"
        )
    return "\n".join(lines)


def lowered(res: MachinistResult) -> str:
    """The speeds of the nominal curve where an active holder's pass limit is below the passive holder's by more
    than the bisection's tolerance (it lowers the depth a machinist could cut there without it): markdown."""
    pas = res.scores["passive"]
    lines = []
    for name in rows(res):
        s = res.scores[name]
        if s.kind == "passive" or name in ("speed selection", "lqg oracle"):
            continue
        both = [(lim, pas.at(lim.rpm)) for lim in s.curve if any(abs(q.rpm - lim.rpm) < 1e-6 for q in pas.curve)]
        low = [f"{a.rpm:.0f} rpm ({a.b0 * 1e3:.3f} against {b.b0 * 1e3:.3f} mm)" for a, b in both
               if a.b0 * (1.0 + res.config.rtol) < b.b0]  # fmt: skip
        lines.append(f"- {NAMES.get(name, name)}: " + (", ".join(low) if low else "none") + f" (of {len(both)} speeds)")
    return "\n".join(lines)


def analytic_limits(res: MachinistResult, controllers: dict[str, Any]) -> dict[str, dict[float, float]]:
    """The analytic whole-bar limit [m] of each linear law of ``controllers`` (name -> controller, ``None``: the
    passive holder) at the speeds its curve simulated: the minimum over 41 positions of the lobes with the law
    (:func:`lathe_env.analysis.along_bar.lobes_along_bar`; the PID's valve nonlinearities left out)."""
    from lathe_env.analysis.along_bar import lobes_along_bar

    x0, x1 = res.params.bar.working_range
    out = {}
    for name, ctrl in controllers.items():
        if ctrl is not None and not hasattr(ctrl, "discrete_state_space"):
            continue  # not a linear law (lathe_env.analysis.frequency.LinearController)
        speeds = [lim.rpm for lim in res.scores[name].curve]
        whole = lobes_along_bar(res.params, np.linspace(x0, x1, 41), speeds, controller=ctrl).whole_bar
        out[name] = {round(r, 6): float(b) for r, b in zip(speeds, whole, strict=True)}
    return out


def markdown(
    res: MachinistResult,
    argv: Sequence[str],
    stem: str = "",
    analytic: dict[str, dict[float, float]] | None = None,
    models: Sequence[str] = (),
) -> str:
    """The text of ``machinist.md`` (``models``: a line describing each learned model scored)."""
    cfg, p = res.config, res.params
    x0, x1 = p.bar.working_range
    ra_floor = kinematic_ra(p.cut.a0, p.cut.r_eps) * 1e6
    segs = f"segments of {cfg.segment_s:g} s of cutting" if cfg.segment_s else f"{cfg.segments} segments"
    speeds = sorted(cfg.speeds)
    steps = {round(b - a, 6) for a, b in itertools.pairwise(speeds)}
    grid = (
        f"{speeds[0]:.0f}-{speeds[-1]:.0f} rpm in steps of {steps.pop():g}"
        if len(steps) == 1 and len(speeds) > 2
        else ", ".join(f"{r:.0f}" for r in speeds) + " rpm"
    )
    refine = (
        f", refined by {', '.join(f'{r:g}' for r in cfg.refine)} rpm around each holder's best" if cfg.refine else ""
    )
    sel, pas = res.scores["speed selection"], res.scores["passive"]
    active = [s for s in res.scores.values() if s.kind == "practical"]
    best = max(active, key=lambda s: s.best.mrr) if active else None
    best_name = NAMES.get(best.name, best.name) if best is not None else ""
    answer = ""
    if best is not None:
        answer = (
            f"**The answer for this lathe**: choosing the speed from the nominal lobes ({res.lobe_rpm:.0f} rpm) "
            f"raises the removal rate from {_f(pas.at(cfg.programmed_rpm).mrr)} to {_f(sel.best.mrr)} cm^3/min "
            f"({sel.best.mrr / pas.at(cfg.programmed_rpm).mrr:.1f} x). The best practical active holder "
            f"({best_name}) at its best speed adds {100 * mrr_gain(best, sel):+.0f} % on the nominal plant "
            f"and {100 * (held_out_mrr(best) / held_out_mrr(sel) - 1):+.0f} % on the held-out plants (mean removal "
            f"rate at the speed each was given on the nominal plant)."
        )
    return "\n".join(
        [
            f"# The machinist's benchmark on lathe_env/Turning-v{p.version}",
            "",
            # no wall time here: a re-run that finds the same leaves the tracked file unchanged (it is printed)
            f"Produced by `{command_line(argv)}` (lathe_env {__version__}); every search is in "
            f"`machinist_searches{stem}.csv.gz`.",
            "",
            answer,
            "",
            headline(res),
            "",
            f"- **MRR** [cm^3/min] = pi D n f a_p of the deepest depth a whole pass ({x0 * 1e3:.0f}-"
            f"{x1 * 1e3:.0f} mm, tool entry, feed {p.cut.a0 * 1e3:.2f} mm/rev, process noise on) "
            f"cuts without chatter (window RMS above {cfg.chatter_um:g} um or damage), found by bisection to "
            f"{100 * cfg.rtol:.0f} %; {segs} side by side, workpiece bins of "
            f"{cfg.traverse_bin * 1e3:g} mm. Best speed: of {grid}{refine}.",
            f"- **Speed selection**: the passive holder at {res.lobe_rpm:.0f} rpm, the speed of the largest analytic "
            f"whole-bar removal rate of the nominal machine ({res.lobe_b_lim * 1e3:.3f} mm; lobes on a "
            f"{cfg.lobe_step:g}-rpm grid, 41 positions), scored by simulation on each plant.",
            f"- **Surface and current** at the common depth {res.common_b0 * 1e3:.3f} mm "
            f"({cfg.common_fraction:g} x the speed-selection limit) at {res.lobe_rpm:.0f} rpm: roundness and Ra [um] "
            f"(mean over the segments), the kinematic Ra of the feed marks alone {ra_floor:.2f} um; coil current "
            f"RMS (and % of the rated {p.valve.i_max * 1e3:.0f} mA).",
            f"- **Held-out plants** ({len(cfg.plants)}): each holder at the speed it was given on the nominal plant "
            "(passive: the programmed speed; speed selection: the lobe speed; the others: their nominal best). The LQG "
            "on the nominal model is the same controller on every plant (practical); the oracle is designed again on "
            "each; on the nominal plant both are one design.",
            "- **Do no harm**: on the nominal and every held-out plant, a pass at the passive holder's own clean limit "
            "at the holder's speed; listed where it chatters.",
            *(
                [
                    "- **Learned models** (practical: trained on a spread of plants none of the held-out ones is in; "
                    "deterministic actions, the observations they were trained on):"
                ]
                if models
                else []
            ),
            *(f"  - {line}" for line in models),
            "",
            "## On the held-out plants",
            "",
            "Depth limit and MRR [cm^3/min] at the holder's speed:",
            "",
            held_out_table(res),
            "",
            "## The productivity curve",
            "",
            "Deepest chatter-free pass [mm] at each simulated speed (nominal plant), with the analytic whole-bar "
            "limit of the linear laws beside it (41 positions; the PID as a linear law, its valve's threshold and "
            "hysteresis left out):",
            "",
            curve_table(res, analytic),
            "",
            "Speeds where an active holder cuts less deep than the passive holder (beyond the bisection's tolerance):",
            "",
            lowered(res),
            "",
            "## The hardware at the limit",
            "",
            "In the deepest clean pass at each holder's best speed (nominal plant): the peak coil current and the peak "
            "eliminator stroke against the rig's limits (a holder must not win by a current or a stroke no rig has):",
            "",
            hardware_table(res),
            "",
            f"![MRR against speed](mrr_speed{stem}.png)",
            "",
        ]
    )


def runs(res: MachinistResult) -> list[dict[str, Any]]:
    """Every search as a row: holder, plant, speed, the limit and its chattering neighbour, MRR, passes."""
    rows = []

    def add(name: str, plant: str, lim: Any) -> None:
        rows.append({"holder": name, "plant": plant, "rpm": lim.rpm, "b0_mm": lim.b0 * 1e3,
                     "b_chatter_mm": lim.b_chatter * 1e3, "mrr_cm3_min": lim.mrr, "passes": lim.n_passes})  # fmt: skip

    for name, s in res.scores.items():
        if name == "speed selection":
            continue
        for lim in s.curve:
            add(name, "nominal", lim)
        if s.kind != "passive":  # the passive holder's are all in passive_at
            for plant, lim in s.held_out.items():
                add(name, plant, lim)
    for (plant, _r), lim in res.passive_at.items():
        if plant != "nominal":
            add("passive", plant, lim)
    return rows


def run(cfg: MachinistArgs, argv: Sequence[str]) -> int:
    check_version(cfg.version)
    if cfg.version not in (1, 2):
        raise CLIError(f"--version {cfg.version}: the machinist's benchmark needs a bar along its length (1 or 2)")
    require_plotting("machinist")
    from lathe_env.figures.machinist import plot_mrr_speed

    p = default_params(cfg.version)
    if isinstance(cfg.workers, bool) or not isinstance(cfg.workers, int) or cfg.workers < 1:
        raise CLIError(f"--workers must be a whole number >= 1, got {cfg.workers!r}")
    learned, described = model_entries(cfg.models, cfg.version) if cfg.models else ([], [])
    mcfg = dataclasses.replace(MachinistConfig.quick(p) if cfg.quick else MachinistConfig.full(p), workers=cfg.workers)
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    bar = None
    if show_progress(cfg.progress):
        try:
            from tqdm.auto import tqdm  # optional (the sb3 extra): without it, the stage lines only
        except ImportError:
            tqdm = None
        if tqdm is not None:
            bar = tqdm(desc="batches of passes", unit="batch")

    def log(line: str) -> None:
        print(f"[{time.perf_counter() - t0:6.0f} s] {line}", flush=True)

    def on_round(k: int, n_open: int) -> None:
        if bar is not None:
            bar.update(1)
            bar.set_postfix_str(f"{n_open} searches in this batch")

    ents = entries(p)
    res = machinist_score(ents + learned, p, mcfg, on_round=on_round, log=log)
    if bar is not None:
        bar.close()
    analytic = analytic_limits(res, {"passive": None, "pid": ents[1].make(p)})
    stem = "_quick" if cfg.quick else ""
    write_runs(out / f"machinist_searches{stem}.csv.gz", runs(res))
    plot_mrr_speed(res, out / f"mrr_speed{stem}.png", names={**NAMES, "passive": "passive holder"}, order=rows(res))
    atomic_write(out / f"machinist{stem}.md", markdown(res, argv, stem, analytic, described).encode("utf-8"))
    print(headline(res))
    print(f"wrote {out / f'machinist{stem}.md'} in {res.wall_s / 60:.1f} min")
    return 0
