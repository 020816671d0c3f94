"""``python train.py evaluate``: score one policy on the evaluation protocol and write its runs."""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from agents.baselines.registry import baseline_names, compared_names
from lathe_env.atomic import atomic_write
from lathe_env.cli.common import (
    CLIError,
    check_version,
    load_baseline,
    load_policy,
    parse_env_kwargs,
    protocol,
    run_evaluation,
)
from lathe_env.evaluation.tables import best_baseline, position_table, runs_csv, summary_table


@dataclass
class EvaluateArgs:
    """Score one policy on the evaluation protocol (lathe_env.evaluation) and write OUT/eval_<name>.csv."""

    policy: str
    """a baseline: 'passive' (valve voltage 0), 'pid' (agents.pid.CascadePID with the tuned gains) or 'lqg' (the
    scheduled LQG; agents.baselines.registry), the path of a
    Stable-Baselines3 model .zip (with its .json record; algorithm from the record or the file name prefix
    ppo_/sac_/td3_/a2c_/recurrentppo_; the policy's name is the file stem) or module:attr (your own policy object
    with predict, or a class or factory that makes one)"""
    out: str = "runs/evaluate"
    """output folder (the tracked results/ folder only when asked for)"""
    env_kwargs: str | None = None
    """JSON object of env options for a model without a record or for module:attr, e.g. '{"history": 16}'"""
    vecnormalize: str | None = None
    """the VecNormalize file (VecNormalize.save) of a model trained with observation normalisation but saved
    without our record; an rl-zoo3 run folder (or its <env>.zip) is read whole without it"""
    progress: bool | None = None
    """show a progress bar (default: when stderr is a terminal)"""
    reduced: bool = False
    """use the reduced protocol (1300, 1900 rpm x b0 = 0.7, 1.6 x the passive floor x seed 0, 0.3 s: 4 runs)
    instead of the default one (60 runs), for tests"""
    version: int | None = None
    """rig version of the protocol (0: Turning-v0, 1: Turning-v1, 2: Turning-v2); default: the policy's own (a
    model's record, the "version" of --env-kwargs), else 0"""


def run(cfg: EvaluateArgs, argv: Sequence[str]) -> int:
    """Score one policy beside the passive holder, the PID and the LQG; write ``OUT/eval_<name>.csv``, print the
    table."""
    check_version(cfg.version)
    lp = load_policy(cfg.policy, parse_env_kwargs(cfg.env_kwargs), cfg.vecnormalize, cfg.version or 0)
    own = lp.env_kwargs.get("version")
    if own is not None and cfg.version is not None and int(own) != cfg.version:
        raise CLIError(f"--version {cfg.version}: the policy {lp.name} was made for rig version {own}")
    version = int(own) if own is not None else (cfg.version or 0)
    t0 = time.perf_counter()
    proto = protocol(cfg.reduced, version)
    res = run_evaluation(lp, proto, cfg.progress)
    # the rows a reader compares with, on the same protocol (the better of PID and LQG is the "vs" baseline)
    baselines = [
        run_evaluation(load_baseline(name, version), proto, cfg.progress)
        for name in baseline_names()
        if name != lp.name
    ]
    path = Path(cfg.out) / f"eval_{lp.name}.csv"
    atomic_write(path, runs_csv(res.runs))
    print()
    print(f"{lp.name}: {lp.description}")
    print()
    rows = [*baselines, res]
    passive = next((r for r in rows if r.name == "passive"), None)
    refs = [r for r in (passive, best_baseline(rows, compared_names())) if r is not None]
    print(summary_table(rows, reference=refs))
    by_position = position_table(rows)
    if by_position:
        print(by_position)
    print(f"wrote {path} ({len(res.runs)} runs, {time.perf_counter() - t0:.1f} s)")
    return 0
