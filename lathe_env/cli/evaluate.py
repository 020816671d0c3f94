"""``python train.py evaluate``: score one policy on the evaluation protocol and write its runs."""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from agents.baselines.registry import baseline_names, compared_names
from lathe_env.atomic import atomic_write
from lathe_env.cli.common import (
    CLIError,
    LoadedPolicy,
    check_version,
    load_baseline,
    load_policy,
    parse_env_kwargs,
    protocol,
    require_extra,
    run_evaluation,
)
from lathe_env.envs import EnvConfig
from lathe_env.evaluation.tables import best_baseline, position_table, runs_csv, summary_table

#: The env a policy is scored on when neither it nor the command line names one: the rig the README recommends.
DEFAULT_ENV = "lathe_env/Turning-v2"


@dataclass
class EvaluateArgs:
    """Score one policy on the evaluation protocol (lathe_env.evaluation) and write OUT/eval_<name>.csv."""

    policy: str
    """a baseline: 'passive' (valve voltage 0), 'pid' (agents.pid.CascadePID with the tuned gains) or 'lqg' (the
    scheduled LQG; agents.baselines.registry), the path of a
    Stable-Baselines3 model .zip (with its .json record; algorithm from the record or the file name prefix
    ppo_/sac_/td3_/a2c_/recurrentppo_; the policy's name is the file stem) or module:attr (your own policy object
    with predict, or a class or factory that makes one)"""
    env: str | None = None
    """a registered env id, as rl-zoo3's --env: its rig and options are those the policy is scored with (e.g.
    lathe_env/Turning-v2, lathe_env/TurningRandom-v1); default: the policy's own (a model's record), else
    lathe_env/Turning-v2, the recommended rig. A bare SB3 model (no record) needs it or --env-kwargs"""
    out: str = "runs/evaluate"
    """output folder (the tracked results/ folder only when asked for)"""
    env_kwargs: str | None = None
    """JSON object of env options on top of --env's (or of the rig of --version), for a model without a record or
    for module:attr, e.g. '{"history": 16}'"""
    vecnormalize: str | None = None
    """the VecNormalize file (VecNormalize.save) of a model trained with observation normalisation but saved
    without our record; an rl-zoo3 run folder (or its <env>.zip) is read whole without it"""
    progress: bool | None = None
    """show a progress bar (default: when stderr is a terminal)"""
    reduced: bool = False
    """use the reduced protocol (1300, 1900 rpm x b0 = 0.7, 1.6 x the passive floor x seed 0, 0.3 s; on the rigs
    with a bar (1, 2) at two tool positions: 8 runs, on rig 0 4) instead of the default one, for tests"""
    version: int | None = None
    """rig version of the protocol (0: Turning-v0, 1: Turning-v1, 2: Turning-v2); default: that of --env, else the
    policy's own (a model's record), else 2"""


def env_id_options(env_id: str) -> dict[str, Any]:
    """The registered options of the lathe_env id ``env_id``; another id is a :class:`CLIError` listing ours."""
    import gymnasium as gym

    ours = sorted(k for k in gym.registry if k.startswith("lathe_env/"))
    if env_id not in ours:
        raise CLIError(f"--env {env_id!r}: not a registered lathe_env id; expected one of {', '.join(ours)}")
    return dict(gym.spec(env_id).kwargs)


def requested_config(cfg: EvaluateArgs) -> EnvConfig | None:
    """The env options the command line asks for: ``--env``'s registered options with ``--env-kwargs`` on top, or
    ``--env-kwargs`` alone on the rig of ``--version`` (default: :data:`DEFAULT_ENV`'s); ``None`` when neither is
    given (then a model's record or the default decides). Flags that name different rigs are a
    :class:`CLIError` naming both."""
    extra = parse_env_kwargs(cfg.env_kwargs)  # validated here, so a bad option is reported before any loading
    given: dict[str, Any] = json.loads(cfg.env_kwargs) if extra is not None and cfg.env_kwargs is not None else {}
    if cfg.env is not None:
        base = EnvConfig.from_kwargs(env_id_options(cfg.env))
        if cfg.version is not None and cfg.version != base.version:
            raise CLIError(f"--env {cfg.env} is rig version {base.version}, --version {cfg.version}: give one of them")
        if "version" in given and given["version"] != base.version:
            raise CLIError(f"--env {cfg.env} is rig version {base.version}, --env-kwargs asks for {given['version']}")
        try:
            return base.replace(**given)
        except ValueError as exc:
            raise CLIError(f"--env-kwargs on --env {cfg.env}: {exc}") from None
    if extra is None:
        return None
    if "version" in given:
        if cfg.version is not None and given["version"] != cfg.version:
            raise CLIError(f"--env-kwargs asks for rig version {given['version']}, --version {cfg.version}")
        return extra
    version = cfg.version if cfg.version is not None else EnvConfig.from_kwargs(env_id_options(DEFAULT_ENV)).version
    try:
        return extra.replace(version=version)
    except ValueError as exc:
        raise CLIError(f"--env-kwargs on rig version {version}: {exc}") from None


def resolve(cfg: EvaluateArgs) -> tuple[LoadedPolicy, int]:
    """The policy and the rig version it is scored on: ``--env`` / ``--env-kwargs`` / ``--version`` when given
    (a model's record must agree with them), else the model's record, else :data:`DEFAULT_ENV`."""
    check_version(cfg.version)
    asked = requested_config(cfg)
    default = EnvConfig.from_kwargs(env_id_options(DEFAULT_ENV))
    if cfg.version is not None:  # --version alone: that rig with the default options
        default = default.replace(version=cfg.version)
    version = asked.version if asked is not None else cfg.version
    path = Path(cfg.policy)
    model = path.suffix.lower() == ".zip" or path.is_dir()
    bare = model and path.is_file() and not path.with_suffix(".json").is_file()
    if model and path.exists():  # the extra first: without it nothing about the file can be read
        require_extra(f"the SB3 model {cfg.policy!r}", "stable_baselines3", "torch")
    if bare and asked is None:
        raise CLIError(
            f"--policy {cfg.policy}: a bare SB3 model (no record {path.with_suffix('.json').name} beside it); name "
            f"the env it was trained on with --env (e.g. --env {DEFAULT_ENV}) or its options with --env-kwargs"
        )
    if model and not bare and cfg.env_kwargs is not None:
        raise CLIError(
            f"--env-kwargs: {cfg.policy} has a record that sets its env options; --env-kwargs is for a bare model "
            "or your own policy"
        )
    if bare and cfg.vecnormalize is None:
        print(
            f"warning: {cfg.policy} has no record, so it is scored on raw observations; if it was trained with "
            "VecNormalize, pass its saved statistics with --vecnormalize FILE",
            file=sys.stderr,
        )
    # a model with a record reads its own options (--env / --version only have to name the same rig); a bare
    # model and your own policy take what was asked for, else the default env; a baseline is made for the rig
    chosen = asked if asked is not None else default
    given = chosen if bare else asked  # your own policy may say what it observes (its env_kwargs)
    lp = load_policy(cfg.policy, None if model and not bare else given, cfg.vecnormalize, chosen.version)
    own = lp.env_kwargs.get("version")
    if own is not None and version is not None and int(own) != version:
        flag = f"--env {cfg.env}" if cfg.env is not None else f"--version {version}"
        raise CLIError(f"{flag}: the policy {lp.name} was made for rig version {own} (drop the flag to score it there)")
    return lp, int(own) if own is not None else chosen.version


def run(cfg: EvaluateArgs, argv: Sequence[str]) -> int:
    """Score one policy beside the passive holder, the PID and the LQG; write ``OUT/eval_<name>.csv``, print the
    table."""
    lp, version = resolve(cfg)
    t0 = time.perf_counter()
    proto = protocol(cfg.reduced, version)
    print(f"scoring {lp.name} on rig version {version} (Turning-v{version}), {proto.n_runs} runs")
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
