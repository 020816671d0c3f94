"""``python train.py evaluate``: score one policy on the evaluation protocol and write its runs."""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from lathe_env.atomic import atomic_write
from lathe_env.cli.common import load_policy, protocol, run_evaluation
from lathe_env.evaluation.tables import runs_csv, summary_table


@dataclass
class EvaluateArgs:
    """Score one policy on the evaluation protocol (lathe_env.evaluation) and write OUT/eval_<name>.csv."""

    policy: str
    """'passive' (valve voltage 0), 'pid' (agents.pid.CascadePID with the tuned gains) or the path of a
    Stable-Baselines3 model .zip (algorithm from the file name prefix ppo_/sac_/td3_/a2c_/recurrentppo_, else
    PPO, SAC, TD3 are tried; the policy's name is the file stem)"""
    out: str = "results"
    """output folder"""
    reduced: bool = False
    """use the reduced protocol (1300, 1900 rpm x b0 = 0.7, 1.6 x the passive floor x seed 0, 0.3 s: 4 runs)
    instead of the default one (60 runs), for tests"""


def run(cfg: EvaluateArgs, argv: Sequence[str]) -> int:
    """Score one policy, write ``OUT/eval_<name>.csv``, print the summary table."""
    lp = load_policy(cfg.policy)
    t0 = time.perf_counter()
    res = run_evaluation(lp, protocol(cfg.reduced))
    path = Path(cfg.out) / f"eval_{lp.name}.csv"
    atomic_write(path, runs_csv(res.runs))
    print()
    print(f"{lp.name}: {lp.description}")
    print()
    print(summary_table([res]))
    print(f"wrote {path} ({len(res.runs)} runs, {time.perf_counter() - t0:.1f} s)")
    return 0
