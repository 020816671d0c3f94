"""``python train.py tune-lqg``: choose the LQG baseline's weights for the worst case of the robustness set
(:func:`agents.lqg.tune`) and print every candidate."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from lathe_env.cli.common import CLIError, check_version, show_progress


@dataclass
class TuneLqgArgs:
    """Choose the LQG's weights (a grid of voltage weight x filter force noise) for the worst plant error of the
    robustness set on the model-selection grid, and print every candidate."""

    out: str = "runs/tune-lqg/lqg_weights.json"
    """weights file to write; LQG() reads the shipped agents/lqg_weights.json (v1: agents/lqg_weights_v1.json),
    replaced only with --out <that file> --force"""
    force: bool = False
    """replace an existing weights file (the shipped baseline, say)"""
    version: int = dataclasses.field(default=0, metadata={"choices": ("0", "1", "2")})
    """rig version: 0 the paper's idealised rig, 1 the realistic rig, 2 the realistic rig with the real cut"""


def run(cfg: TuneLqgArgs, argv: Sequence[str]) -> int:
    """:func:`agents.lqg.tune`, then the table of candidates."""
    from agents.lqg import tune  # the search imports SB3's training module: not for --help

    check_version(cfg.version)
    if Path(cfg.out).exists() and not cfg.force:
        raise CLIError(f"--out {cfg.out}: the file exists (the shipped baseline?); pass --force to replace it")
    t0 = time.perf_counter()
    chosen, rows = tune(cfg.version, cfg.out, show_progress(None))
    print("| u_ref [V] | force_noise [N] | nominal RMS [um] | mean RMS [um] | worst chatter-free | worst RMS [um] |")
    print("|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        w = r["weights"]
        print(
            f"| {w['u_ref']:g} | {w['force_noise']:g} | {r['nominal_rms_um']:.4g} | {r['mean_rms_um']:.4g} | "
            f"{100 * r['worst_no_chatter']:.0f} % ({r['worst_chatter_variation']}) | {r['worst_rms_um']:.4g} "
            f"({r['worst_rms_variation']}) |"
        )
    print(f"chosen: u_ref = {chosen.u_ref:g} V, force_noise = {chosen.force_noise:g} N -> {cfg.out} "
          f"({time.perf_counter() - t0:.0f} s)")  # fmt: skip
    return 0
