"""``python train.py bar-map``: stability along the bar. The analytic limit ``b_lim`` over (tool position x
spindle speed), passive and with the cascade PID (:func:`lathe_env.analysis.along_bar.lobes_along_bar`), the depth
of cut that holds over the whole bar at each speed and where along the bar it is decided, and one simulated pass
along the bar per policy (:func:`lathe_env.evaluation.simulate_pass`): ``OUT/bar_map.png``, ``OUT/bar_pass.png``,
``OUT/bar_map.md``."""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agents.baselines.registry import legend_names, palette
from lathe_env.analysis.along_bar import BarLobes, lobes_along_bar
from lathe_env.atomic import atomic_write
from lathe_env.cli.common import CLIError, check_version, command_line, require_pid, require_plotting
from lathe_env.evaluation import PassivePolicy, PassResult, simulate_pass
from lathe_env.evaluation.bar_pass import runs_of
from lathe_env.evaluation.scoring import CHATTER_RMS_UM
from lathe_env.params import BarParams, default_params
from lathe_env.workpiece import modal_compliance, single_mode_error, static_compliance

#: Positions of the report's tables [m from the tailstock end] (those inside the working range are used).
TABLE_POSITIONS = (0.05, 0.10, 0.20, 0.30, 0.50, 0.70, 0.90)

#: Frequency step of the phase condition [Hz] (coarser than the library's 0.02 Hz default, to keep the map fast).
DF_HZ = 0.05


@dataclass
class BarMapArgs:
    """Stability along the bar: the analytic limit over (tool position x spindle speed), passive and with the
    cascade PID, the depth that holds over the whole bar at each speed and where it is decided, and one simulated
    pass per policy; writes OUT/bar_map.png, OUT/bar_pass.png and OUT/bar_map.md."""

    out: str = "results/v1"
    """output folder: bar_map.png, bar_pass.png, bar_map.md"""
    version: int = dataclasses.field(default=1, metadata={"choices": ("0", "1", "2")})
    """rig version: 0 the paper's idealised rig (Turning-v0), 1 the realistic rig (Turning-v1), 2 with the real
    cut (Turning-v2); the PID is that version's tuned one"""
    positions: int = 37
    """number of tool positions, evenly over the bar's working range (50-950 mm from the tailstock; 37: every
    25 mm)"""
    rpm_min: float = 1000.0
    """lowest spindle speed of the map [1/min]"""
    rpm_max: float = 2500.0
    """highest spindle speed of the map [1/min]"""
    n_rpm: int = 61
    """number of spindle speeds of the map"""
    speeds: str = "1200,1500,2000"
    """spindle speeds of the report's tables [1/min], comma-separated"""
    b0_mm: float = 0.3
    """depth (width) of cut of the simulated passes and of the map's contour [mm]. 0.3 mm is above the whole-bar
    limit at 1500 rpm of both the passive holder (0.15 mm on v1) and the PID (0.29 mm) but below the PID's limit
    over most of the bar: the passive bar chatters from about 170 to 700 mm, the PID in two short stretches (near
    200 and 640 mm). At 0.25 mm the PID cuts the whole bar without chatter, which says less about it."""
    pass_rpm: float = 1500.0
    """spindle speed of the simulated passes [1/min]"""
    segments: int = 36
    """the pass is simulated in this many pieces side by side, each from steady cutting (36: 25 mm, 10 s at
    1500 rpm); fewer is slower (longer pieces), more is faster but a piece may end before chatter has grown"""
    no_pass: bool = False
    """skip the simulated passes (no bar_pass.png)"""


def _speeds(text: str) -> list[float]:
    try:
        vals = [float(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise CLIError(f"--speeds must be comma-separated spindle speeds [1/min], got {text!r}") from None
    if not vals or not all(math.isfinite(v) and v > 0 for v in vals):
        raise CLIError(f"--speeds must be comma-separated spindle speeds > 0 [1/min], got {text!r}")
    return vals


def check(cfg: BarMapArgs) -> list[float]:
    """The options' values, each bad one a one-line :class:`CLIError` naming it; the parsed ``--speeds``."""
    check_version(cfg.version)
    if cfg.positions < 2:
        raise CLIError(f"--positions must be a whole number >= 2, got {cfg.positions}")
    if not (math.isfinite(cfg.rpm_min) and math.isfinite(cfg.rpm_max) and 0 < cfg.rpm_min < cfg.rpm_max):
        raise CLIError(f"need 0 < --rpm-min < --rpm-max, got {cfg.rpm_min}, {cfg.rpm_max}")
    if cfg.n_rpm < 2:
        raise CLIError(f"--n-rpm must be a whole number >= 2, got {cfg.n_rpm}")
    speeds = _speeds(cfg.speeds)
    if not (math.isfinite(cfg.b0_mm) and 0 < cfg.b0_mm <= 10):
        raise CLIError(f"--b0-mm must be a depth of cut in (0, 10] mm, got {cfg.b0_mm}")
    if not (math.isfinite(cfg.pass_rpm) and 0 < cfg.pass_rpm <= 10000):
        raise CLIError(f"--pass-rpm must be a spindle speed in (0, 10000] 1/min, got {cfg.pass_rpm}")
    if not 1 <= cfg.segments <= 450:
        raise CLIError(f"--segments must be a whole number in [1, 450] (2 mm each at most), got {cfg.segments}")
    return speeds


def _columns(bl: BarLobes, rpm: Sequence[float]) -> BarLobes:
    """``bl`` at the speeds ``rpm`` only (each one of ``bl.rpm``, exactly), in that order."""
    j = [int(np.flatnonzero(bl.rpm == r)[0]) for r in rpm]
    return BarLobes(bl.positions, bl.rpm[j], bl.b_lim[:, j], bl.f_chatter[:, j])


def _workpiece_note(n_modes: int, passive: BarLobes) -> str:
    """What the workpiece of the analysis is, for ``bar.n_modes``, and the limit at the ends of the grid
    (``passive``: the passive map), where the bar is stiffest."""
    if n_modes == 1:
        what = (
            "the bar's single first mode reduced to the cutting point (`lathe_env.workpiece.bar_at`); near the "
            "supports one mode is far from the beam (table at the end), so the values there are single-mode values"
        )
    else:
        what = (
            f"the bar's first {n_modes} bending modes reduced to the cutting point (`lathe_env.workpiece.bar_at`, "
            f"bar.n_modes = {n_modes}); the table at the end says what the first mode alone would leave out"
        )
    ends = passive.b_lim[[0, -1]]
    freq = float(np.nanmedian(passive.f_chatter[[0, -1]]))
    x0, x1 = passive.positions[0] * 1e3, passive.positions[-1] * 1e3
    return (
        f"The workpiece at each position is {what}. At the ends of the grid ({x0:.0f} and {x1:.0f} mm), where the "
        f"bar is stiffest, the passive limit is {np.min(ends) * 1e3:.2f}-{np.max(ends) * 1e3:.2f} mm with chatter "
        f"near {freq:.0f} Hz: there the rest of the machine sets it."
    )


def _mode_error_table(bar: BarParams, positions: Sequence[float]) -> list[str]:
    """The report's section on the single-mode error at ``positions`` (and the error of the plant's
    ``bar.n_modes`` modes when there are more)."""
    err = single_mode_error(bar, positions)
    n = bar.n_modes
    extra = n > 1
    md = [
        "",
        "## Single-mode error along the bar (`lathe_env.workpiece.single_mode_error`, 200 modes for the beam)",
        "",
        "| position [mm] | static error [%] | dynamic error 120-200 Hz [%] | m_1 [kg] |"
        + (f" static error of {n} modes [%] |" if extra else ""),
        "|---:|---:|---:|---:|" + ("---:|" if extra else ""),
    ]
    for k, x in enumerate(positions):
        row = (
            f"| {x * 1e3:.0f} | {err.static_error[k] * 100:+.1f} | {err.dynamic_error[k] * 100:.3g} | "
            f"{err.m_single[k]:.4g} |"
        )
        if extra:
            row += f" {(modal_compliance(bar, x, n) / static_compliance(bar, x) - 1) * 100:+.1f} |"
        md.append(row)
    if extra:
        used = (
            f"The plant here has {n} modes (bar.n_modes = {n}), so the limits above are not the single mode's; the "
            f"last column is the static error of those {n} (the second mode is left out within a few mm of its node, "
            "where it does not move the cut). Near the supports they are still far from the beam: the limits there "
            f"are the {n} modes' values."
        )
    else:
        used = (
            "Towards the supports the single mode is qualitatively wrong in the band, so the limits above there "
            "are the single mode's, not the beam's."
        )
    ok = [f"{x * 1e3:.0f}" for k, x in enumerate(positions) if abs(err.static_error[k]) < 0.08]
    close = (", ".join(ok) + " mm") if ok else "none"
    md += [
        "",
        "Static error: the modes' static compliance at the cut against the beam's (negative: too stiff). Dynamic: "
        f"the largest |G_1 / G - 1| over the chatter band. The single mode is within 8 % statically at {close} of "
        f"these positions. {used}",
        "",
    ]
    return md


def _span(bl: BarLobes) -> str:
    """The range of the whole-bar limit over the speeds, ``lo-hi`` [mm]."""
    return f"{np.min(bl.whole_bar) * 1e3:.3f}-{np.max(bl.whole_bar) * 1e3:.3f}"


def _stretches(x: np.ndarray, mask: np.ndarray, edges: np.ndarray | None = None) -> str:
    """The stretches of ``mask`` along ``x`` [m] as ``a-b mm`` (``edges``: window edges, else midpoints)."""
    if edges is None:
        mid = 0.5 * (x[1:] + x[:-1])
        edges = np.concatenate([[x[0]], mid, [x[-1]]])
    parts = [f"{edges[a] * 1e3:.0f}-{edges[b] * 1e3:.0f}" for a, b in runs_of(mask)]
    return ", ".join(parts) + " mm" if parts else "none"


def run(cfg: BarMapArgs, argv: Sequence[str]) -> int:
    """The map, the passes and the report (module docstring), the tables printed too."""
    speeds = check(cfg)
    mod = require_pid("bar-map")
    require_plotting("bar-map")
    from lathe_env.figures import plot_bar_map, plot_bar_pass  # matplotlib: imported once it is known to exist

    t_start = time.perf_counter()
    p = default_params(cfg.version)
    ctrl = mod.CascadePID(p)
    lo, hi = p.bar.working_range
    grid = np.linspace(lo, hi, cfg.positions)
    rpm_grid = np.linspace(cfg.rpm_min, cfg.rpm_max, cfg.n_rpm)
    # the table's speeds and the pass's are solved exactly: one call over the union of the speeds
    rpm_all = np.unique(np.concatenate([rpm_grid, speeds, [cfg.pass_rpm]]))
    table_x = [x for x in TABLE_POSITIONS if lo <= x <= hi]
    extra_x = [x for x in table_x if not np.any(np.isclose(grid, x, rtol=0, atol=1e-9))]
    b0 = cfg.b0_mm * 1e-3
    policies: list[tuple[str, str, Any]] = [
        ("passive", "passive (valve closed)", None),
        ("pid", "cascade PID (tuned gains, sampled at 2 kHz)", ctrl),
    ]
    maps: dict[str, BarLobes] = {}  # over the map's grid
    at_speeds: dict[str, BarLobes] = {}  # the grid's positions at --speeds
    at_table: dict[str, BarLobes] = {}  # the table's positions at --speeds
    at_pass: dict[str, np.ndarray] = {}  # b_lim [m] at the grid's positions at --pass-rpm
    walls: dict[str, float] = {}
    for name, _, controller in policies:
        t0 = time.perf_counter()
        try:
            full = lobes_along_bar(p, grid, rpm_all, controller=controller, df_hz=DF_HZ)
        except ValueError as exc:  # a position the workpiece model refuses (a node of a mode): one line
            raise CLIError(f"{name}: {exc}") from None
        maps[name] = _columns(full, list(rpm_grid))
        at_speeds[name] = _columns(full, speeds)
        at_pass[name] = _columns(full, [cfg.pass_rpm]).b_lim[:, 0]
        rows = [int(np.argmin(np.abs(grid - x))) for x in table_x]
        table_b = at_speeds[name].b_lim[rows]
        if extra_x:  # table positions off the grid: solved there exactly
            try:
                ex = lobes_along_bar(p, extra_x, speeds, controller=controller, df_hz=DF_HZ)
            except ValueError as exc:
                raise CLIError(f"{name}: {exc}") from None
            for i, x in enumerate(extra_x):
                table_b[table_x.index(x)] = ex.b_lim[i]
        at_table[name] = BarLobes(np.array(table_x), np.array(speeds), table_b, np.full_like(table_b, np.nan))
        walls[name] = time.perf_counter() - t0
        print(
            f"{name}: b_lim at {grid.size} positions x {rpm_all.size} speeds in {walls[name]:.1f} s (df {DF_HZ:g} Hz)",
            flush=True,
        )

    md = [
        f"# Stability along the bar (Turning-v{cfg.version})",
        "",
        f"Produced by `{command_line(argv)}`. Analytic limits "
        f"(`lathe_env.analysis.along_bar.lobes_along_bar`, df {DF_HZ:g} Hz) over {grid.size} tool positions "
        f"({lo * 1e3:.0f}-{hi * 1e3:.0f} mm from the tailstock, every {(grid[1] - grid[0]) * 1e3:.3g} mm) x "
        f"{rpm_grid.size} speeds ({cfg.rpm_min:.0f}-{cfg.rpm_max:.0f} rpm), passive and with "
        f"`agents.pid.CascadePID(default_params({cfg.version}))` (the same gains at every position); wall time "
        f"{walls['passive']:.1f} s passive, {walls['pid']:.1f} s PID. Figures: `bar_map.png`"
        + ("" if cfg.no_pass else ", `bar_pass.png`")
        + ".",
        "",
        _workpiece_note(p.bar.n_modes, maps["passive"]),
        "",
        "## b_lim along the bar [mm]",
        "",
        "| position [mm] | "
        + " | ".join(f"passive {s:.0f} rpm" for s in speeds)
        + " | "
        + " | ".join(f"PID {s:.0f} rpm" for s in speeds)
        + " |",
        "|---:|" + "---:|" * (2 * len(speeds)),
    ]
    for i, x in enumerate(table_x):
        cells = [f"{at_table[name].b_lim[i, j] * 1e3:.3f}" for name in ("passive", "pid") for j in range(len(speeds))]
        md.append(f"| {x * 1e3:.0f} | " + " | ".join(cells) + " |")
    md += [
        "",
        f"## Whole-bar limit (min over the {grid.size} positions) and where it is decided",
        "",
        "| speed [rpm] | passive [mm] | at [mm] | PID [mm] | at [mm] | PID / passive |",
        "|---:|---:|---:|---:|---:|---:|",
    ]
    sp, sc = at_speeds["passive"], at_speeds["pid"]
    for j, r in enumerate(speeds):
        bp, bc = sp.whole_bar[j], sc.whole_bar[j]
        md.append(
            f"| {r:.0f} | {bp * 1e3:.3f} | {sp.weakest[j] * 1e3:.0f} | {bc * 1e3:.3f} | {sc.weakest[j] * 1e3:.0f} | "
            f"{bc / bp:.2f} |"
        )
    md.append("")
    for name, label, _ in policies:
        bl = maps[name]
        k, k_min = int(np.argmax(bl.whole_bar)), int(np.argmin(bl.whole_bar))
        md.append(
            f"- {label}: over {cfg.rpm_min:.0f}-{cfg.rpm_max:.0f} rpm the whole-bar limit is "
            f"{bl.whole_bar[k_min] * 1e3:.3f} mm at worst ({bl.rpm[k_min]:.0f} rpm, decided at "
            f"{bl.weakest[k_min] * 1e3:.0f} mm), {bl.whole_bar[k] * 1e3:.3f} mm at best ({bl.rpm[k]:.0f} rpm, "
            f"decided at {bl.weakest[k] * 1e3:.0f} mm)"
        )
    md += ["", f"## A simulated pass at b0 = {cfg.b0_mm:g} mm, {cfg.pass_rpm:.0f} rpm", ""]
    for name, label, _ in policies:
        md.append(
            f"- {label}, analytic: b_lim < b0 at {_stretches(grid, at_pass[name] < b0)} "
            f"(whole-bar limit {float(np.min(at_pass[name])) * 1e3:.3f} mm at this speed)"
        )
    passes: list[tuple[str, PassResult]] = []
    if cfg.no_pass:
        md += ["", "(simulated passes skipped: `--no-pass`)"]
    else:
        md.append("")
        for name, label, _ in policies:
            pol = PassivePolicy() if name == "passive" else mod.CascadePID(p)
            try:
                res = simulate_pass(pol, p, b0=b0, rpm=cfg.pass_rpm, segments=cfg.segments)
            except ValueError as exc:
                raise CLIError(f"{name} pass: {exc}") from None
            passes.append((name, res))
            print(f"{name} pass: {res.summary()}", flush=True)
            where = _stretches(res.positions, res.chatter, res.edges)
            md.append(f"- {label}, simulated: {res.summary()}; chatters at {where}")
        md += [
            "",
            f"The pass is cut in {cfg.segments} pieces run side by side, each from steady cutting at its first "
            "position (`lathe_env.evaluation.simulate_pass`; windows of 2 mm, a window chatters above "
            f"{CHATTER_RMS_UM:g} um RMS or after the damage limit): a piece's first windows are quiet while chatter "
            "grows, so the chatter-free fraction is an upper bound that grows with the number of pieces.",
        ]
    md += _mode_error_table(p.bar, table_x)

    out = Path(cfg.out)
    mp, mc = maps["passive"], maps["pid"]
    plot_bar_map(
        [("passive", mp), ("pid", mc)],
        out / "bar_map.png",
        b0=b0,
        labels=[label for _, label, _ in policies],
        speeds=speeds,
        palette=palette(),
        legend=legend_names(),
        title=(
            f"Analytic stable depth of cut along the bar (Turning-v{cfg.version}); whole-bar limit over "
            f"{cfg.rpm_min:.0f}-{cfg.rpm_max:.0f} rpm: {_span(mp)} mm passive, {_span(mc)} mm with the PID"
        ),
    )
    if passes:
        fr = ", ".join(
            f"{legend_names().get(name, name)} {100 * res.chatter_free_fraction:.1f} %" for name, res in passes
        )
        plot_bar_pass(
            passes,
            [(grid, at_pass[name]) for name, _, _ in policies],
            out / "bar_pass.png",
            title=(
                f"Simulated pass along the bar (Turning-v{cfg.version}) at $b_0$ = {cfg.b0_mm:g} mm, "
                f"{cfg.pass_rpm:.0f} rpm, {cfg.segments} pieces; chatter-free: {fr}"
            ),
            chatter_rms_um=CHATTER_RMS_UM,
            palette=palette(),
            legend=legend_names(),
        )
    md.append(f"Total wall time {time.perf_counter() - t_start:.0f} s.")
    md.append("")
    text = "\n".join(md)
    atomic_write(out / "bar_map.md", text)
    print(text)
    print(f"wrote {out / 'bar_map.md'}, {out / 'bar_map.png'}" + ("" if cfg.no_pass else f", {out / 'bar_pass.png'}"))
    return 0
