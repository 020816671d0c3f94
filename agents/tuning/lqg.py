"""Tuning of the scheduled LQG (:mod:`agents.baselines.lqg`): its weights chosen for the worst plant error of the
robustness set on the model-selection grid (``python train.py tune-lqg``)."""

from __future__ import annotations

import dataclasses
import json
import os
from dataclasses import asdict
from typing import Any

from agents.baselines.lqg import LQG, LQGWeights
from agents.selection import held_out
from lathe_env.atomic import atomic_write
from lathe_env.params import default_params

__all__ = ["FORCE_NOISES", "U_REFS", "tune"]

#: The candidates of :func:`tune`: voltage weights ``u_ref`` [V] x the filter's force noise ``force_noise`` [N].
U_REFS = (0.3, 1.0, 3.0)
#: The candidates of :func:`tune` for the Kalman filter's force noise ``force_noise`` [N] (x :data:`U_REFS`).
FORCE_NOISES = (0.1, 0.3, 1.0)


def tune(
    version: int = 0,
    out: str | os.PathLike[str] | None = None,
    progress: bool = False,
) -> tuple[LQGWeights, list[dict[str, Any]]]:
    """Choose the LQG's weights for rig ``version`` for the worst case of the robustness set.

    Each candidate of :data:`U_REFS` x :data:`FORCE_NOISES` runs, unchanged, on the nominal machine and under every
    plant error of :func:`lathe_env.evaluation.robustness_variations` (:func:`lathe_env.evaluation.
    evaluate_robustness`), on the model-selection grid (:func:`agents.selection.held_out`: speeds, depths and
    positions of neither the benchmark protocol nor the held-out grid), 3 s from entry. Chosen: the most
    chatter-free runs in the worst variation, then the lowest mean steady RMS in the worst variation, then the
    lowest nominal RMS. Writes the weights and every candidate's figures atomically to ``out`` (None: no file).
    Returns the weights and one row per candidate.
    """
    from lathe_env.evaluation import evaluate_robustness  # read when called: a test stands in for it

    p = default_params(version)
    grid = dataclasses.replace(held_out(version), episode_s=3.0)
    rows: list[dict[str, Any]] = []
    for u_ref in U_REFS:
        for fn in FORCE_NOISES:
            w = LQGWeights(u_ref=u_ref, force_noise=fn)
            s = evaluate_robustness(LQG(p, w), grid, name="lqg", progress=progress).summary()
            rows.append(
                {
                    "weights": asdict(w),
                    "nominal_rms_um": s["nominal"]["rms_um_mean"],
                    "nominal_no_chatter": s["nominal"]["no_chatter_frac"],
                    "mean_rms_um": s["mean"]["rms_um_mean"],
                    "worst_no_chatter": s["worst"]["no_chatter_frac"],
                    "worst_chatter_variation": s["worst"]["chatter_variation"],
                    "worst_rms_um": s["worst"]["rms_um_mean"],
                    "worst_rms_variation": s["worst"]["rms_variation"],
                }
            )
    best = min(rows, key=lambda r: (-r["worst_no_chatter"], r["worst_rms_um"], r["nominal_rms_um"]))
    chosen = LQGWeights(**best["weights"])
    if out is not None:
        data = {
            "weights": asdict(chosen),
            "units": {"d_ref": "m", "u_ref": "V", "s_ref": "m", "force_noise": "N", "bias_walk": "1/step"},
            "objective": "max worst-variation chatter-free fraction, then min worst-variation mean steady RMS, then "
            "min nominal RMS, on agents.selection.held_out(version) at 3 s (see agents.lqg.tune)",
            "chosen": best,
            "candidates": rows,
            "command": f"python train.py tune-lqg --version {version} --out {out} --force",
        }
        atomic_write(out, json.dumps(data, indent=2) + "\n")
    return chosen, rows
