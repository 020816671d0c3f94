"""``python train.py lobes``: the analytic stability lobes, passive and with the tuned cascade PID, their
stability gain, and optionally the simulated stability map of a policy on top (``OUT/lobes_pid.png``)."""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lathe_env.cli.common import CLIError, load_policy, require_pid, require_plotting, show_progress
from lathe_env.evaluation import stability_gain
from lathe_env.figures import plot_controller_lobes
from lathe_env.params import default_params
from lathe_env.stability import b_lim, lobes, stability_map

#: The speeds of ``TurningRandom-v0`` over which the stability gain is the ratio of the smallest limits [1/min].
BAND = (1200.0, 2000.0)


@dataclass
class LobesArgs:
    """Analytic stability lobes, passive and with the PID, and the stability gain; writes OUT/lobes_pid.png."""

    out: str = "results"
    """output folder"""
    rpm_min: float = 1000.0
    """lowest spindle speed of the diagram [1/min]"""
    rpm_max: float = 2500.0
    """highest spindle speed of the diagram [1/min]"""
    n_rpm: int = 301
    """number of spindle speeds"""
    policy: str = "pid"
    """policy whose simulated stability map is overlaid with --map: 'passive', 'pid' or an SB3 model .zip"""
    map: bool = False
    """also run the simulated stability map of --policy (40 speeds x 30 depths, 15-30 s) and overlay it"""
    map_b_max: float = 0.6
    """largest width of cut of the simulated map [mm] (30 depths from 0.05 mm up to it)"""


def run(cfg: LobesArgs, argv: Sequence[str]) -> int:
    """Passive and PID boundaries (analytic, sampled PID), the stability gain over 1200-2000 rpm."""
    mod = require_pid("lobes")
    if not (0 < cfg.rpm_min < cfg.rpm_max) or cfg.n_rpm < 2:
        raise CLIError(
            f"need 0 < --rpm-min < --rpm-max and --n-rpm >= 2, got {cfg.rpm_min}, {cfg.rpm_max}, {cfg.n_rpm}"
        )
    if cfg.map and not (cfg.map_b_max > 0.05):
        raise CLIError(f"--map-b-max must be > 0.05 mm, got {cfg.map_b_max}")
    require_plotting("lobes")
    p = default_params()
    ctrl = mod.CascadePID(p)
    rpm = np.linspace(cfg.rpm_min, cfg.rpm_max, cfg.n_rpm)
    passive = lobes(p, rpm)
    pid = lobes(p, rpm, controller=ctrl)
    band = (rpm >= BAND[0]) & (rpm <= BAND[1])
    pid_min, passive_min = float(np.min(pid.b_lim[band])), float(np.min(passive.b_lim[band]))
    gain = pid_min / passive_min
    smap, map_name, starts_title = None, "", ""
    if cfg.map:
        lp = load_policy(cfg.policy)
        map_name = lp.name
        mrpm = np.linspace(max(cfg.rpm_min, BAND[0]), min(cfg.rpm_max, BAND[1]), 40)
        mb = np.linspace(0.05e-3, cfg.map_b_max * 1e-3, 30)
        t0 = time.perf_counter()
        smap = stability_map(lp.policy, p, mrpm, mb, progress=show_progress(None), env_kwargs=lp.env_kwargs)
        print(f"stability map of {lp.name}: 30 x 40 points in {time.perf_counter() - t0:.1f} s")
        edge = smap.boundary()
        if np.all(np.isfinite(edge)):
            print(
                f"simulated stability gain of {lp.name} (min boundary over {mrpm[0]:.0f}-{mrpm[-1]:.0f} rpm / "
                f"passive floor): {np.min(edge) / passive_min:.3f} (min boundary {np.min(edge) * 1e3:.4f} mm)"
            )
        else:
            print(f"{lp.name}: the map has speeds without a boundary inside its grid (stable at 0.6 mm or at 0.05 mm)")
        # the map is from a 1 um kick; a nonlinear policy's boundary depends on the start: the gain from each
        t0 = time.perf_counter()
        per_start = stability_gain(
            lp.policy, p, np.linspace(mrpm[0], mrpm[-1], 9), b_grid=np.geomspace(0.5 * passive_min, mb[-1], 30),
            env_kwargs=lp.env_kwargs,
        )  # fmt: skip
        print(
            f"simulated {per_start.summary()} (kicks from steady cutting and tool entry, 9 speeds, "
            f"{time.perf_counter() - t0:.1f} s)"
        )
        starts_title = (
            f"\n{lp.name}, simulated: gain {per_start.by_start[1e-6]:.2f} from a 1 um kick, {per_start.worst:.2f} "
            "at worst over kicks of 1, 10, 50 um and tool entry"
        )
    name = "lobes_pid.png" if not cfg.map or cfg.policy == "pid" else f"lobes_{Path(cfg.policy).stem}.png"
    plot_controller_lobes(
        p,
        passive,
        pid,
        Path(cfg.out) / name,
        title=(
            f"Analytic stability lobes; stability gain over {BAND[0]:.0f}-{BAND[1]:.0f} rpm: {gain:.2f} "
            f"(min b_lim {pid_min * 1e3:.3f} vs {passive_min * 1e3:.3f} mm)" + starts_title
        ),
        controller_label="cascade PID (tuned gains, sampled at 2 kHz)",
        band=BAND,
        smap=smap,
        map_name=map_name,
    )
    print("| rpm | passive b_lim [mm] | PID b_lim [mm] | ratio |")
    print("|---:|---:|---:|---:|")
    for r in (1200.0, 1400.0, 1600.0, 1800.0, 2000.0):
        bp, bc = float(b_lim(p, r)), float(b_lim(p, r, controller=ctrl))
        print(f"| {r:.0f} | {bp * 1e3:.4f} | {bc * 1e3:.4f} | {bc / bp:.2f} |")
    print(f"\nstability gain (min over 1200-2000 rpm, PID / passive): {gain:.3f}")
    print(f"wrote {Path(cfg.out).resolve() / name}")
    return 0
