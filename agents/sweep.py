r"""Optuna sweeps of RL hyperparameters and PID gains, on one machine or many (``python train.py sweep``).

One study lives in an Optuna storage; every worker is the same command pointed at it and they share its trials::

    python train.py sweep --algo pid --trials 50 --study pid1                 # one machine: SQLite under runs/
    python train.py sweep --algo sac --trials 40 --study sac1 \
        --storage postgresql://user:pw@db-host:5432/optuna                   # on every machine: one study

Objective
    ``pid``: the gains are scored with :func:`agents.pid.tune`'s objective (analytic stability gain of the nominal
    machine and stable-width ratios on ``n_conditions`` drawn training conditions, capped; negated, so lower is
    better), in the tuner's coordinates (:func:`agents.pid._gains_of`). RL (``sac``, ``td3``, ``ppo``): one
    :func:`agents.training.train` run of ``timesteps`` steps on ``TurningRandom-v0`` with the sampled
    hyperparameters (the algorithm's entry of ``agents/hyperparams/<algo>.yml`` with the sampled keys replaced),
    scored by the held-out evaluation (:func:`agents.training.held_out_score`: RMS plus the chatter penalty, lower
    is better). Every held-out evaluation during training is reported to the trial, and Optuna's median pruner
    stops trials that do worse than the median of earlier ones at the same step.

Search spaces
    ``agents/hyperparams/search_spaces.yml`` (beside the hyperparameter files; its header explains the format).

Storage
    Default: SQLite, ``<out>/<study>.db``. Not Optuna's journal file: only RDB storages have heartbeats, and a
    heartbeat is what turns a killed worker's trial from RUNNING into FAIL so that it is retried (a journal file
    would keep it RUNNING for ever). SQLite serialises its writers, which is fine for a few workers on one machine
    whose trials take seconds or more; for many workers or several machines use PostgreSQL (or MySQL) with
    ``--storage``. Every worker records a heartbeat of its running trial every ``heartbeat`` seconds; a trial
    without one for ``2 x heartbeat`` seconds is marked FAIL by the next worker that looks and re-queued with the
    same parameters (:class:`optuna.storages.RetryHeartbeatStaleTrialCallback`, the new name of
    ``RetryFailedTrialCallback``), to be picked up first by the next free worker.

Exactly ``trials`` trials finish (COMPLETE or PRUNED), however many workers: Optuna's
:class:`~optuna.study.MaxTrialsCallback` stops a worker once they have, and because it only looks after a trial
ends (two workers would both start the last trial), each trial first claims one of the ``trials`` slots in the
order of the trial numbers (:func:`_claim`). A trial that finds no free slot ends at once as FAIL with the user
attribute ``not_needed`` (it evaluated nothing), or, while other workers' trials still run and might die, waits
for them in ``standby``. FAIL trials never count.

Seeding
    Every trial samples with its own ``TPESampler(seed=f(seed, trial number))`` (:func:`trial_seeded_tpe`), which
    rebuilds its model from the study's history: a sweep with one worker is reproducible, and workers started with
    the same ``--seed`` still draw different random start-up points (one ``TPESampler(seed)`` per worker would
    draw the same ones in every worker, i.e. evaluate the same parameters twice). With several workers the order
    in which trials finish, and so what TPE has seen, depends on timing. ``constant_liar`` keeps workers from
    crowding the same region while their trials run.

Results (written by each worker when it stops, from the whole study, atomically)
    ``<out>/<study>_best.yml``: the best RL trial as an rl-zoo3 hyperparameter file keyed by the env id (read by
    ``python train.py train --algo A --conf-file ...``; ``n_timesteps`` is the file's full budget, not the trial's);
    ``<out>/<study>_best.json``: the best PID gains (:meth:`agents.pid.PIDGains.save`, read by
    ``CascadePID(gains=PIDGains.load(path))``; ``--gains-out agents/pid_gains.json`` also writes the file that
    ``CascadePID()`` reads); ``<out>/<study>_history.png``, ``<out>/<study>_importances.png``; ``<out>/<study>.csv``
    (every trial). RL trials' runs go to ``<out>/<study>/trial_<N>/``. One line per trial goes to the log.

With ``baseline`` (default) the worker that creates the study queues the current setting as its first trial (the
shipped gains, or the hyperparameter file's values), so the best trial is always reported against it.

The environment variable ``LATHE_ENV_SWEEP_TRIAL_DELAY_S`` (a test hook) makes every trial sleep that long after
sampling, so that tests can kill a worker in the middle of a trial.
"""

from __future__ import annotations

import ast
import contextlib
import csv
import io
import logging
import math
import os
import re
import socket
import sys
import time
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml

if TYPE_CHECKING:
    import optuna

__all__ = [
    "ALGOS",
    "SEARCH_SPACES",
    "ParamSpec",
    "SweepConfig",
    "SweepResult",
    "default_storage_url",
    "load_space",
    "open_storage",
    "run_sweep",
    "trial_seeded_tpe",
]

#: Algorithms a sweep knows: the RL ones train with agents.training, ``pid`` evaluates gains analytically.
ALGOS = ("sac", "td3", "ppo", "pid")
SEARCH_SPACES = Path(__file__).resolve().with_name("hyperparams") / "search_spaces.yml"
#: Test hook: seconds every trial sleeps after sampling (so that a test can kill a worker mid-trial).
DELAY_ENV = "LATHE_ENV_SWEEP_TRIAL_DELAY_S"
_STUDY_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,99}$")
#: A worker stops after this many failed trials in a row.
MAX_FAILS = 5
#: Study attributes every worker must agree on (they define the objective).
_IDENTITY = ("algo", "env", "seed", "timesteps", "eval_freq", "n_conditions", "space")


@dataclass
class SweepConfig:
    """Optuna sweep of RL hyperparameters (sac, td3, ppo) or PID gains (pid) on TurningRandom-v0, scored on
    held-out conditions; run the same command on several machines with one --storage to share the study."""

    algo: str
    """what to tune: sac, td3 or ppo (SB3 hyperparameters, a training run per trial) or pid (cascade PID gains,
    agents.pid.tune's objective)"""
    trials: int = 20
    """trials of the study in total, over all workers (COMPLETE or PRUNED; failed trials do not count)"""
    study: str | None = None
    """study name (default: <algo>_sweep); workers with the same name and storage share the study"""
    storage: str | None = None
    """Optuna RDB storage URL, e.g. postgresql://user:password@host:5432/db for workers on several machines
    (default: SQLite, sqlite:///OUT/<study>.db)"""
    seed: int = 0
    """seed of the samplers (per trial: seed and trial number), of the RL runs and of the PID training conditions"""
    timesteps: int = 50_000
    """RL: training steps per trial"""
    eval_freq: int = 10_000
    """RL: held-out evaluation (reported to the pruner) every this many steps (0: only at the end)"""
    out: str = "runs/sweeps"
    """output folder: the default storage, <study>_best.yml or <study>_best.json, plots, trials CSV, RL runs"""
    progress: bool = True
    """show a progress bar (finished trials of the study)"""
    env: str = "lathe_env/TurningRandom-v0"
    """RL: environment id to train on (its entry of the hyperparameter file is the base of every trial)"""
    spaces: str | None = None
    """search-space file (default: agents/hyperparams/search_spaces.yml)"""
    conf_file: str | None = None
    """RL: base hyperparameter file in rl-zoo3 format (default: agents/hyperparams/<algo>.yml)"""
    n_conditions: int = 8
    """PID: drawn training conditions of the objective (as tune-pid)"""
    heartbeat: int = 60
    """seconds between heartbeats of a running trial; one without a heartbeat for twice this is failed and
    retried"""
    baseline: bool = True
    """the worker that creates the study queues the current setting (file values, shipped gains) as trial 0"""
    gains_out: str | None = None
    """PID: also write the best gains here (agents/pid_gains.json is the file CascadePID() reads)"""


@dataclass(frozen=True)
class ParamSpec:
    """One parameter of a search space (see the header of ``search_spaces.yml``)."""

    name: str
    type: str
    low: float | None = None
    high: float | None = None
    log: bool = False
    step: float | None = None
    choices: tuple[Any, ...] = ()

    def distribution(self) -> Any:
        """The Optuna distribution of this parameter."""
        from optuna.distributions import CategoricalDistribution, FloatDistribution, IntDistribution

        if self.type == "categorical":
            return CategoricalDistribution(self.choices)
        assert self.low is not None and self.high is not None
        if self.type == "int":
            return IntDistribution(int(self.low), int(self.high), log=self.log, step=int(self.step or 1))
        return FloatDistribution(self.low, self.high, log=self.log, step=self.step)

    def suggest(self, trial: Any) -> Any:
        """``trial.suggest_*`` of this parameter."""
        if self.type == "categorical":
            return trial.suggest_categorical(self.name, list(self.choices))
        assert self.low is not None and self.high is not None
        if self.type == "int":
            return trial.suggest_int(self.name, int(self.low), int(self.high), log=self.log, step=int(self.step or 1))
        return trial.suggest_float(self.name, self.low, self.high, log=self.log, step=self.step)

    def as_dict(self) -> dict[str, Any]:
        """JSON-able form (stored in the study: workers must agree on the space)."""
        if self.type == "categorical":
            return {"type": self.type, "choices": list(self.choices)}
        d: dict[str, Any] = {"type": self.type, "low": self.low, "high": self.high, "log": self.log}
        if self.step is not None:
            d["step"] = self.step
        return d


@dataclass
class SweepResult:
    """What :func:`run_sweep` left behind (the study's state when this worker stopped)."""

    study: str
    storage: str
    """the storage URL with its password hidden"""
    n_finished: int
    best_value: float | None
    best_number: int | None
    best_params: dict[str, Any]
    baseline_value: float | None
    files: list[Path] = field(default_factory=list)
    trials_run: int = 0
    """trials this worker evaluated"""


# ---------------------------------------------------------------------------------------------- search spaces
def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"{where} must be a finite number, got {value!r}")
    return float(value)


def _spec(name: str, raw: Any, where: str) -> ParamSpec:
    if not isinstance(raw, dict):
        raise ValueError(f"{where}: must be a mapping {{type: ..., ...}}, got {raw!r}")
    unknown = set(raw) - {"type", "low", "high", "log", "step", "choices"}
    if unknown:
        raise ValueError(f"{where}: unknown keys {sorted(unknown)}")
    kind = raw.get("type")
    if kind == "categorical":
        choices = raw.get("choices")
        if not isinstance(choices, list) or not choices:
            raise ValueError(f"{where}: a categorical parameter needs a non-empty list of choices")
        for c in choices:
            if not (c is None or isinstance(c, bool | int | float | str)):
                raise ValueError(f"{where}: choices must be numbers, strings, booleans or null, got {c!r}")
        return ParamSpec(name, "categorical", choices=tuple(choices))
    if kind not in ("float", "int"):
        raise ValueError(f"{where}: type must be float, int or categorical, got {kind!r}")
    low, high = _number(raw.get("low"), f"{where}.low"), _number(raw.get("high"), f"{where}.high")
    log = raw.get("log", False)
    if not isinstance(log, bool):
        raise ValueError(f"{where}.log must be true or false, got {log!r}")
    step = None if raw.get("step") is None else _number(raw["step"], f"{where}.step")
    if not low < high:
        raise ValueError(f"{where}: need low < high, got {low}, {high}")
    if log and (low <= 0 or step is not None):
        raise ValueError(f"{where}: a log range needs low > 0 and no step")
    if kind == "int" and not (low.is_integer() and high.is_integer() and (step is None or step.is_integer())):
        raise ValueError(f"{where}: an int parameter needs integer low, high and step")
    return ParamSpec(name, kind, low=low, high=high, log=log, step=step)


def load_space(algo: str, path: str | os.PathLike[str] | None = None) -> list[ParamSpec]:
    """The search space of ``algo`` in ``path`` (default :data:`SEARCH_SPACES`); ``ValueError`` naming the problem."""
    p = Path(path) if path is not None else SEARCH_SPACES
    if not p.is_file():
        raise ValueError(f"search-space file {str(p)!r} does not exist")
    try:
        data = yaml.safe_load(p.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ValueError(f"{p}: not valid YAML: {exc}") from exc
    if not isinstance(data, dict) or algo not in data:
        known = ", ".join(sorted(data)) if isinstance(data, dict) else "none"
        raise ValueError(f"{p}: no search space for {algo!r} (spaces: {known})")
    entry = data[algo]
    if not isinstance(entry, dict) or not entry:
        raise ValueError(f"{p}: the space of {algo!r} must be a non-empty mapping of parameters")
    specs = [_spec(str(name), raw, f"{p}: {algo}.{name}") for name, raw in entry.items()]
    if algo == "pid":
        allowed = set(_pid_names())
        bad = [s.name for s in specs if s.name not in allowed]
        if bad:
            raise ValueError(f"{p}: pid parameters must be among {sorted(allowed)}, got {bad}")
    else:
        for s in specs:
            head, _, key = s.name.partition(".")
            if (key and head not in ("env_kwargs", "policy_kwargs")) or not re.fullmatch(r"[A-Za-z_][\w.]*", s.name):
                raise ValueError(
                    f"{p}: {algo}.{s.name}: a name is a hyperparameter key, env_kwargs.<key> or policy_kwargs.<key>"
                )
    return specs


# --------------------------------------------------------------------------------------------------- PID space
def _pid_names() -> list[str]:
    from agents.pid import _SPACE

    return [f"z_{name}" for name, _, _ in _SPACE] + ["log10_kp_i"]


def pid_gains_from(params: dict[str, float]) -> Any:
    """:class:`agents.pid.PIDGains` from sampled tuner coordinates; missing ones stay at the shipped gains."""
    from agents.pid import _gains_of, _x_of, default_gains

    x = _x_of(default_gains())
    for j, name in enumerate(_pid_names()):
        if name in params:
            x[j] = float(params[name])
    return _gains_of(x)


def _pid_baseline(specs: list[ParamSpec]) -> dict[str, Any]:
    from agents.pid import _x_of, default_gains

    x = _x_of(default_gains())
    names = _pid_names()
    return {s.name: float(x[names.index(s.name)]) for s in specs}


# ---------------------------------------------------------------------------------------------------- RL space
def _net_arch_call(text: str) -> ast.Call:
    tree = ast.parse(text.strip(), mode="eval").body
    if not (isinstance(tree, ast.Call) and isinstance(tree.func, ast.Name) and tree.func.id == "dict"):
        raise ValueError(f"policy_kwargs {text!r} must be a 'dict(...)' string")
    return tree


def _set_policy_kwarg(text: str | None, key: str, value_src: str) -> str:
    """``policy_kwargs`` string ``dict(...)`` with keyword ``key`` set to the Python source ``value_src``."""
    call = _net_arch_call(text or "dict()")
    node = ast.parse(value_src, mode="eval").body
    for kw in call.keywords:
        if kw.arg == key:
            kw.value = node
            break
    else:
        call.keywords.append(ast.keyword(arg=key, value=node))
    return ast.unparse(call)


def _net_arch(text: str | None) -> list[int] | None:
    """The hidden widths of a ``policy_kwargs`` string's ``net_arch`` list (None: not a plain list)."""
    if not text:
        return None
    for kw in _net_arch_call(text).keywords:
        if kw.arg == "net_arch":
            try:
                value = ast.literal_eval(kw.value)
            except ValueError:
                return None
            return (
                [int(v) for v in value] if isinstance(value, list) and all(isinstance(v, int) for v in value) else None
            )
    return None


def rl_hyperparams(base: dict[str, Any], params: dict[str, Any]) -> dict[str, Any]:
    """The hyperparameter entry ``base`` with the sampled ``params`` applied (see ``search_spaces.yml``)."""
    hp = dict(base)
    hp["env_kwargs"] = dict(base.get("env_kwargs") or {})
    for name, value in params.items():
        head, _, key = name.partition(".")
        if head == "env_kwargs" and key:
            hp["env_kwargs"][key] = value
        elif head == "policy_kwargs" and key:
            hp["policy_kwargs"] = _set_policy_kwarg(hp.get("policy_kwargs"), key, repr(value))
        elif name == "net_width":
            depth = len(_net_arch(hp.get("policy_kwargs")) or [0, 0])
            hp["policy_kwargs"] = _set_policy_kwarg(hp.get("policy_kwargs"), "net_arch", repr([int(value)] * depth))
        elif name in ("learning_rate", "clip_range") and isinstance(hp.get(name), str):
            hp[name] = f"lin_{value}"  # keep the file's linear schedule, from the sampled start
        else:
            hp[name] = value
    if not hp["env_kwargs"]:
        hp.pop("env_kwargs")
    return hp


def _rl_baseline(specs: list[ParamSpec], base: dict[str, Any]) -> dict[str, Any] | None:
    """The file's value of every parameter of the space (None if one is missing or outside its range)."""
    out: dict[str, Any] = {}
    for s in specs:
        head, _, key = s.name.partition(".")
        value: Any
        if head == "env_kwargs" and key:
            value = (base.get("env_kwargs") or {}).get(key)
        elif head == "policy_kwargs" and key:
            value = None
            text = base.get("policy_kwargs")
            for kw in _net_arch_call(text).keywords if text else []:
                if kw.arg == key:
                    with contextlib.suppress(ValueError):
                        value = ast.literal_eval(kw.value)
        elif s.name == "net_width":
            arch = _net_arch(base.get("policy_kwargs"))
            value = arch[0] if arch and len(set(arch)) == 1 else None
        else:
            value = base.get(s.name)
            if isinstance(value, str) and value.startswith("lin_"):
                with contextlib.suppress(ValueError):
                    value = float(value[4:])
        if value is None:
            return None
        try:
            if not s.distribution()._contains(s.distribution().to_internal_repr(value)):
                return None
        except (ValueError, TypeError):
            return None
        out[s.name] = value
    return out


# ------------------------------------------------------------------------------------------------------ storage
def hide_password(url: str) -> str:
    """``url`` with its password masked (as SQLAlchemy prints it); the text itself if it does not parse."""
    from sqlalchemy.engine import make_url

    try:
        return make_url(url).render_as_string(hide_password=True)
    except Exception:
        return url


def default_storage_url(out: str | os.PathLike[str], study: str) -> str:
    """``sqlite:///OUT/<study>.db`` (a path relative to the working directory stays relative)."""
    return f"sqlite:///{Path(out) / f'{study}.db'}"


def _engine_url_and_kwargs(url: str, create_dirs: bool = False) -> tuple[str, dict[str, Any]]:
    """The URL to hand to SQLAlchemy (a driver chosen for bare ``postgresql://``) and its engine options; with
    ``create_dirs`` the folder of an SQLite file is created."""
    import importlib.util

    from sqlalchemy.engine import make_url

    shown = hide_password(url)
    try:
        u = make_url(url)
    except Exception as exc:
        raise ValueError(f"storage URL {shown!r} is malformed: {exc}") from exc
    backend = u.get_backend_name()
    if backend == "sqlite":
        if not u.database or u.database == ":memory:":
            raise ValueError(f"storage URL {shown!r}: an SQLite storage needs a file (sqlite:///path/to/file.db)")
        if create_dirs:
            Path(u.database).expanduser().parent.mkdir(parents=True, exist_ok=True)
        return url, {"connect_args": {"timeout": 60}}
    if backend == "postgresql":
        if u.drivername == "postgresql" and importlib.util.find_spec("psycopg") is None:
            # SQLAlchemy 2.1's default driver is psycopg 3; psycopg2 (psycopg2-binary) serves as well
            u = u.set(drivername="postgresql+psycopg2")
        return u.render_as_string(hide_password=False), {
            "connect_args": {"connect_timeout": 5},
            "pool_pre_ping": True,
        }
    if backend in ("mysql", "mariadb"):
        return url, {"connect_args": {"connect_timeout": 5}, "pool_pre_ping": True}
    raise ValueError(
        f"storage URL {shown!r}: unsupported database {backend!r} (use sqlite:///file.db, postgresql://... or "
        "mysql://...)"
    )


def _retry_stale(inner: Callable[[Any, Any], None]) -> Callable[[Any, Any], None]:
    """Re-queue a heartbeat-stale trial (``inner``), unless it was only waiting for a slot (it evaluated nothing)."""

    def callback(study: Any, trial: Any) -> None:
        if trial.user_attrs.get("standby") or trial.user_attrs.get("not_needed"):
            return
        inner(study, trial)

    return callback


def open_storage(url: str, heartbeat: int = 60) -> Any:
    """An :class:`optuna.storages.RDBStorage` on ``url`` with heartbeats and retries of stale trials.

    A malformed, unsupported or unreachable URL raises ``ValueError`` naming it (password hidden) within a few
    seconds (connection timeout 5 s). Workers that create the tables of a new database at the same moment are
    retried a few times.
    """
    import optuna
    from optuna.storages import RDBStorage, RetryHeartbeatStaleTrialCallback

    shown = hide_password(url)
    engine_url, kwargs = _engine_url_and_kwargs(url, create_dirs=True)
    import sqlalchemy

    try:  # reachability first, for a clear message (RDBStorage would wrap it in its own words)
        engine = sqlalchemy.create_engine(engine_url, **kwargs)
        with engine.connect():
            pass
        engine.dispose()
    except ModuleNotFoundError as exc:
        pkg = "psycopg2-binary" if "psycopg" in str(exc.name) else str(exc.name or exc)
        raise ValueError(f"storage URL {shown!r} needs the Python package {pkg!r} (pip install {pkg})") from exc
    except Exception as exc:
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ValueError(f"storage URL {shown!r} is not reachable: {msg}") from exc
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        callback = _retry_stale(RetryHeartbeatStaleTrialCallback(max_retry=3))
    last: Exception | None = None
    for attempt in range(5):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                return RDBStorage(
                    engine_url,
                    engine_kwargs=kwargs,
                    heartbeat_interval=heartbeat,
                    grace_period=2 * heartbeat,
                    heartbeat_stale_trial_callback=callback,
                )
        except (sqlalchemy.exc.SQLAlchemyError, optuna.exceptions.StorageInternalError) as exc:
            last = exc  # another worker creating the same tables at this moment
            time.sleep(0.2 + 0.5 * attempt + 0.3 * np.random.default_rng().random())
    raise ValueError(f"storage URL {shown!r}: cannot set up the Optuna tables: {last}")


# ------------------------------------------------------------------------------------------------------ sampler
def _trial_seed(seed: int, number: int) -> int:
    """The seed of trial ``number``'s sampler in a sweep seeded ``seed``."""
    return int(np.random.SeedSequence([seed & 0xFFFFFFFF, number]).generate_state(1)[0])


def trial_seeded_tpe(seed: int, **tpe_kwargs: Any) -> Any:
    """A sampler that samples every trial with its own ``TPESampler(seed=f(seed, trial number), **tpe_kwargs)``
    (see the module docstring, Seeding). The class is made here: Optuna is imported only by a sweep."""
    from optuna.samplers import BaseSampler, TPESampler

    class TrialSeededTPE(BaseSampler):
        """``TPESampler(seed=f(seed, trial number))`` per trial; TPE rebuilds its model from the study anyway."""

        def __init__(self) -> None:
            self.seed = int(seed)
            self._by_trial: dict[int, TPESampler] = {}

        def _for(self, trial: Any) -> TPESampler:
            s = self._by_trial.get(trial.number)
            if s is None:
                s = self._by_trial[trial.number] = TPESampler(seed=_trial_seed(self.seed, trial.number), **tpe_kwargs)
            return s

        def infer_relative_search_space(self, study: Any, trial: Any) -> dict[str, Any]:
            return dict(self._for(trial).infer_relative_search_space(study, trial))

        def sample_relative(self, study: Any, trial: Any, search_space: dict[str, Any]) -> dict[str, Any]:
            return dict(self._for(trial).sample_relative(study, trial, search_space))

        def sample_independent(self, study: Any, trial: Any, param_name: str, param_distribution: Any) -> Any:
            return self._for(trial).sample_independent(study, trial, param_name, param_distribution)

        def before_trial(self, study: Any, trial: Any) -> None:
            self._for(trial).before_trial(study, trial)

        def after_trial(self, study: Any, trial: Any, state: Any, values: Any) -> None:
            s = self._by_trial.pop(trial.number, None)
            if s is not None:
                s.after_trial(study, trial, state, values)

        def reseed_rng(self) -> None:  # the seeds come from the trial numbers
            pass

    return TrialSeededTPE()


# -------------------------------------------------------------------------------------------------- trial slots
class _NotNeeded(Exception):
    """This trial found no free slot: it ends as FAIL without evaluating anything."""


def _claimed(trials: list[Any], me: Any) -> tuple[int, int, int]:
    """``(claimed, done, waiting)`` seen by trial ``me``: slots taken by other trials, of them finished, queued.

    A trial counts against ``me`` if it is finished (COMPLETE, PRUNED), or queued or running with a smaller
    number, or running with a larger number and not in standby; a fresh trial (not a queued one: a retry or the
    baseline) also counts the queued trials, which go first. The trial with the larger number always counts the
    other, so two trials never both take the last slot.
    """
    from optuna.trial import TrialState

    fresh = not ({"failed_trial", "fixed_params"} & set(me.system_attrs))
    claimed = done = waiting = 0
    for t in trials:
        if t.number == me.number:
            continue
        if t.state in (TrialState.COMPLETE, TrialState.PRUNED):
            claimed += 1
            done += 1
        elif t.state == TrialState.WAITING:
            waiting += 1
            claimed += t.number < me.number or fresh
        elif t.state == TrialState.RUNNING:
            claimed += t.number < me.number or not t.user_attrs.get("standby")
    return claimed, done, waiting


def _claim(study: Any, trial: Any, n_trials: int, poll_s: float, log: Callable[[str], None]) -> None:
    """Return when ``trial`` holds one of the study's ``n_trials`` slots; raise :class:`_NotNeeded` if it will
    not (the study is full, or queued trials should go first); wait in standby while running trials might die."""
    from optuna.storages import fail_stale_trials

    standby = False
    while True:
        trials = study.get_trials(deepcopy=False)
        me = next(t for t in trials if t.number == trial.number)
        claimed, done, waiting = _claimed(trials, me)
        if claimed < n_trials:
            if standby:
                trial.set_user_attr("standby", False)
            return
        if done >= n_trials or waiting:
            trial.set_user_attr("not_needed", True)
            if done >= n_trials:
                study.stop()
                raise _NotNeeded(f"{done} trials of the study are finished")
            raise _NotNeeded("queued trials go first")  # this worker asks again and gets one of them
        if not standby:
            standby = True
            trial.set_user_attr("standby", True)
            log(f"trial {trial.number}: waiting for the running trials of other workers ({done} of {n_trials} done)")
        time.sleep(poll_s)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            fail_stale_trials(study)  # a dead worker's trial becomes FAIL and is queued again


class _DropNotNeeded(logging.Filter):
    """Optuna logs every failed trial with its traceback; not the ones that only found no free slot."""

    def __init__(self) -> None:
        super().__init__()
        self.numbers: set[int] = set()

    def filter(self, record: logging.LogRecord) -> bool:
        m = re.match(r"Trial (\d+) failed", record.getMessage())
        return not (m and int(m.group(1)) in self.numbers)


@contextlib.contextmanager
def _optuna_logging(filt: _DropNotNeeded) -> Iterator[None]:
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)  # the per-trial line is ours
    handler = logging.StreamHandler(sys.stderr)
    handler.addFilter(filt)
    handler.setFormatter(logging.Formatter("[optuna %(levelname)s] %(message)s"))
    lib = logging.getLogger("optuna")
    optuna.logging.disable_default_handler()
    lib.addHandler(handler)
    try:
        yield
    finally:
        lib.removeHandler(handler)
        optuna.logging.enable_default_handler()


# ------------------------------------------------------------------------------------------------------- checks
def validate(cfg: SweepConfig) -> tuple[str, list[ParamSpec], dict[str, Any] | None]:
    """Check ``cfg`` before anything runs or is written; returns ``(study name, search space, base
    hyperparameters or None for pid)``. Errors are ``ValueError``."""
    algo = cfg.algo.lower()
    if algo not in ALGOS:
        raise ValueError(f"unknown algorithm {cfg.algo!r} for a sweep; known: {', '.join(ALGOS)}")
    study = cfg.study if cfg.study is not None else f"{algo}_sweep"
    if not _STUDY_NAME.match(study):
        raise ValueError(f"study name {study!r}: use letters, digits, '_', '.', '-' (at most 100)")
    for name in ("trials", "timesteps", "n_conditions", "heartbeat"):
        if getattr(cfg, name) < 1:
            raise ValueError(f"{name} must be >= 1, got {getattr(cfg, name)}")
    if cfg.eval_freq < 0:
        raise ValueError(f"eval_freq must be >= 0, got {cfg.eval_freq}")
    if cfg.gains_out is not None and algo != "pid":
        raise ValueError("--gains-out is for --algo pid")
    space = load_space(algo, cfg.spaces)
    base = None
    if algo != "pid":
        import gymnasium as gym

        import lathe_env  # noqa: F401  (registers the ids)
        from agents.sb3 import read_hyperparams

        try:
            gym.spec(cfg.env)
        except gym.error.Error as exc:
            raise ValueError(f"unknown env {cfg.env!r}: {exc}") from exc
        base = read_hyperparams(algo, cfg.env, cfg.conf_file)
    if cfg.storage is not None:
        _engine_url_and_kwargs(cfg.storage)  # malformed and unsupported URLs fail here, before anything runs
    return study, space, base


def _identity(cfg: SweepConfig, space: list[ParamSpec]) -> dict[str, Any]:
    algo = cfg.algo.lower()
    ident: dict[str, Any] = {
        "algo": algo,
        "seed": cfg.seed,
        "space": {s.name: s.as_dict() for s in space},
    }
    if algo == "pid":
        ident["n_conditions"] = cfg.n_conditions
    else:
        ident.update(env=cfg.env, timesteps=cfg.timesteps, eval_freq=cfg.eval_freq)
    return ident


# ------------------------------------------------------------------------------------------------------ results
def _fmt(v: Any) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def _trial_line(t: Any, best: tuple[float, int] | None, worker: str) -> str:
    state = t.state.name
    value = f" value {t.value:.5g}" if t.value is not None else ""
    took = f" {t.duration.total_seconds():.1f} s" if t.duration is not None else ""
    best_s = f" best {best[0]:.5g} (#{best[1]})" if best is not None else ""
    retry = f" retry of #{t.system_attrs['failed_trial']}" if "failed_trial" in t.system_attrs else ""
    base = " baseline" if t.user_attrs.get("baseline") else ""
    params = " ".join(f"{k}={_fmt(v)}" for k, v in t.params.items())
    return f"trial {t.number} {state}{value}{took}{best_s}{retry}{base} [{worker}] {params}".rstrip()


def _best(study: Any) -> Any:
    from optuna.trial import TrialState

    done = [t for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)) if t.value is not None]
    return min(done, key=lambda t: (t.value, t.number)) if done else None


def _save_png(fig: Any, path: Path) -> None:
    from lathe_env.atomic import atomic_output

    fig.tight_layout()
    atomic_output(path, lambda tmp: fig.savefig(tmp, format="png", dpi=110), suffix=".png")


def _plots(study: Any, out: Path, name: str) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from optuna.visualization import matplotlib as ovm

    written = []
    plots = (
        ("history", ovm.plot_optimization_history, "optimisation history (lower is better)"),
        ("importances", ovm.plot_param_importances, "parameter importances (fANOVA)"),
    )
    for suffix, plot, title in plots:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # optuna.visualization.matplotlib is experimental
            try:
                ax = plot(study)
            except (ValueError, RuntimeError, ZeroDivisionError) as exc:  # too few trials, constant parameters
                print(f"no {suffix} plot yet: {exc}", file=sys.stderr)
                continue
        fig: Any = ax.figure
        for loc in ("left", "right"):
            ax.set_title("", loc=loc)  # Optuna's own titles
        ax.set_title(f"{name}: {title}", fontsize=10)
        path = out / f"{name}_{suffix}.png"
        _save_png(fig, path)
        plt.close(fig)
        written.append(path)
    return written


def _trials_csv(study: Any, path: Path) -> None:
    from lathe_env.atomic import atomic_write

    trials = study.get_trials(deepcopy=False)
    names = list(dict.fromkeys(k for t in trials for k in t.params))
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["number", "state", "value", "duration_s", "retry_of", "baseline", "not_needed", "worker", *names])
    for t in trials:
        w.writerow(
            [
                t.number,
                t.state.name,
                "" if t.value is None else repr(t.value),
                "" if t.duration is None else round(t.duration.total_seconds(), 3),
                t.system_attrs.get("failed_trial", ""),
                int(bool(t.user_attrs.get("baseline"))),
                int(bool(t.user_attrs.get("not_needed"))),
                t.user_attrs.get("worker", ""),
                *(repr(t.params[n]) if n in t.params else "" for n in names),
            ]
        )
    text = buf.getvalue()
    atomic_write(path, text)


def _write_results(
    study: Any, cfg: SweepConfig, name: str, base: dict[str, Any] | None, shown_url: str, command: str
) -> tuple[list[Path], Any, float | None]:
    from lathe_env.atomic import atomic_write

    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    files: list[Path] = []
    best = _best(study)
    baseline = next(
        (t for t in study.get_trials(deepcopy=False) if t.user_attrs.get("baseline") and t.value is not None), None
    )
    baseline_value = None if baseline is None else float(baseline.value)
    _trials_csv(study, out / f"{name}.csv")
    files.append(out / f"{name}.csv")
    if best is None:
        return files, None, baseline_value
    record = {
        "study": name,
        "storage": shown_url,
        "trial": best.number,
        "value": float(best.value),
        "baseline_value": baseline_value,
        "finished_trials": sum(t.state.name in ("COMPLETE", "PRUNED") for t in study.get_trials(deepcopy=False)),
        "seed": cfg.seed,
        "command": command,
    }
    if cfg.algo.lower() == "pid":
        gains = pid_gains_from(best.params)
        extra = {
            "objective": "agents.pid.tune's, negated: -(min(G, 2.5) + 0.5 mean_k min(r_k, 2.5)); lower is better",
            **record,
            "params": dict(best.params),
            "n_conditions": cfg.n_conditions,
        }
        path = out / f"{name}_best.json"
        gains.save(path, extra)
        files.append(path)
        if cfg.gains_out:
            gains.save(cfg.gains_out, extra)
            files.append(Path(cfg.gains_out))
    else:
        assert base is not None
        hp = rl_hyperparams(base, best.params)
        header = "".join(
            f"# {line}\n"
            for line in (
                f"Best trial of the Optuna study {name!r} ({shown_url}): trial {best.number}, held-out score "
                f"{best.value:.5g} (baseline {baseline_value if baseline_value is None else f'{baseline_value:.5g}'}"
                f"; lower is better), {cfg.timesteps} training steps per trial.",
                f"Sampled: {', '.join(f'{k}={_fmt(v)}' for k, v in best.params.items())}.",
                f"Produced by `{command}`; n_timesteps is the base file's full budget.",
                f"Train with: python train.py train --algo {cfg.algo.lower()} --env {cfg.env} --conf-file THIS_FILE",
            )
        )
        text = header + yaml.safe_dump({cfg.env: hp}, sort_keys=False, default_flow_style=None)
        path = out / f"{name}_best.yml"
        atomic_write(path, text)
        files.append(path)
    try:
        files += _plots(study, out, name)
    except ImportError as exc:
        print(f"no plots (matplotlib missing: {exc})", file=sys.stderr)
    return files, best, baseline_value


# ------------------------------------------------------------------------------------------------------- sweep
def _open_study(cfg: SweepConfig, name: str, storage: Any, space: list[ParamSpec]) -> tuple[Any, bool]:
    """Create the study or join it (checking that its objective is this worker's); ``(study, created)``."""
    import optuna

    sampler = trial_seeded_tpe(cfg.seed, constant_liar=True)
    pruner = optuna.pruners.MedianPruner(n_startup_trials=3, n_warmup_steps=max(cfg.timesteps // 3, 1))
    try:
        study = optuna.create_study(
            storage=storage, study_name=name, direction="minimize", sampler=sampler, pruner=pruner
        )
        created = True
    except optuna.exceptions.DuplicatedStudyError:
        study = optuna.load_study(storage=storage, study_name=name, sampler=sampler, pruner=pruner)
        created = False
    if study.direction != optuna.study.StudyDirection.MINIMIZE:
        raise ValueError(f"study {name!r} exists and maximises; a sweep minimises (choose another --study)")
    ident = _identity(cfg, space)
    have = study.user_attrs
    for k, v in ident.items():
        if k not in have:
            study.set_user_attr(k, v)
    have = study.user_attrs
    diff = [k for k in _IDENTITY if k in ident and have.get(k) != ident[k]]
    if diff:
        detail = "; ".join(f"{k}: study {have.get(k)!r}, this worker {ident[k]!r}" for k in diff)
        raise ValueError(f"study {name!r} exists with another objective ({detail}); choose another --study")
    return study, created


def run_sweep(cfg: SweepConfig, command: str = "", log: Callable[[str], None] | None = None) -> SweepResult:
    """Run one worker of the sweep ``cfg`` until the study has ``cfg.trials`` finished trials; write the results.

    Everything in ``cfg`` is checked before the storage is touched; errors are ``ValueError``.
    """
    name, space, base = validate(cfg)
    import optuna
    from optuna.trial import TrialState
    from tqdm.auto import tqdm

    algo = cfg.algo.lower()
    optuna.logging.set_verbosity(optuna.logging.WARNING)  # the per-trial lines are ours
    url = cfg.storage if cfg.storage is not None else default_storage_url(cfg.out, name)
    shown = hide_password(url)
    storage = open_storage(url, cfg.heartbeat)
    study, created = _open_study(cfg, name, storage, space)
    worker = f"{socket.gethostname()}:{os.getpid()}"
    finished = (TrialState.COMPLETE, TrialState.PRUNED)
    n_done = len(study.get_trials(deepcopy=False, states=finished))
    bar = tqdm(total=cfg.trials, initial=min(n_done, cfg.trials), desc=f"sweep {name}", disable=not cfg.progress)
    emit = log if log is not None else (lambda s: tqdm.write(s) if cfg.progress else print(s, flush=True))
    emit(
        f"sweep {name!r} ({algo}) on {shown}: {'created' if created else 'joined'}, {n_done} of {cfg.trials} trials "
        f"finished; worker {worker}"
    )
    if created and cfg.baseline:
        params = _pid_baseline(space) if algo == "pid" else _rl_baseline(space, base or {})
        if params is None:
            emit("no baseline trial: a parameter of the space is missing from the file or outside its range")
        else:
            study.enqueue_trial(params, user_attrs={"baseline": True})

    delay = float(os.environ.get(DELAY_ENV, "0") or 0)
    poll = float(min(5, cfg.heartbeat))
    filt = _DropNotNeeded()
    pid_objective: Any = None
    ran = {"n": 0}
    fails = {"n": 0}

    def objective(trial: optuna.Trial) -> float:
        nonlocal pid_objective
        trial.set_user_attr("worker", worker)
        try:
            _claim(study, trial, cfg.trials, poll, emit)
        except _NotNeeded as exc:
            filt.numbers.add(trial.number)
            emit(f"trial {trial.number} not needed ({exc}) [{worker}]")
            raise
        params = {s.name: s.suggest(trial) for s in space}
        if delay > 0:
            time.sleep(delay)
        ran["n"] += 1
        if algo == "pid":
            if pid_objective is None:
                from agents.pid import TuneObjective

                pid_objective = TuneObjective(cfg.n_conditions, cfg.seed)
            return pid_objective(pid_gains_from(params))
        return _rl_trial(cfg, name, trial, rl_hyperparams(base or {}, params), command)

    def on_trial(st: optuna.Study, t: optuna.trial.FrozenTrial) -> None:
        if t.number in filt.numbers:
            return
        fails["n"] = fails["n"] + 1 if t.state == TrialState.FAIL else 0
        if fails["n"] >= MAX_FAILS:
            st.stop()  # a broken search space or set-up: do not burn trials for ever
        b = _best(st)
        emit(_trial_line(t, (float(b.value), b.number) if b is not None else None, worker))
        bar.n = min(cfg.trials, len(st.get_trials(deepcopy=False, states=finished)))
        bar.refresh()

    catch: tuple[type[Exception], ...] = (_NotNeeded,) if algo == "pid" else (_NotNeeded, ValueError)
    with _optuna_logging(filt):
        study.optimize(
            objective,
            callbacks=[optuna.study.MaxTrialsCallback(cfg.trials, states=finished), on_trial],
            catch=catch,
            gc_after_trial=algo != "pid",
        )
    bar.close()
    if fails["n"] >= MAX_FAILS:
        raise ValueError(f"sweep {name!r}: {MAX_FAILS} trials in a row failed (see the errors above); stopped")
    files, best, baseline_value = _write_results(study, cfg, name, base, shown, command)
    n_done = len(study.get_trials(deepcopy=False, states=finished))
    if best is not None:
        vs = f" (baseline {baseline_value:.5g})" if baseline_value is not None else ""
        emit(f"best of {n_done} finished trials: {best.value:.5g} at trial {best.number}{vs}")
    emit("wrote " + ", ".join(str(f) for f in files))
    return SweepResult(
        study=name,
        storage=shown,
        n_finished=n_done,
        best_value=None if best is None else float(best.value),
        best_number=None if best is None else best.number,
        best_params={} if best is None else dict(best.params),
        baseline_value=baseline_value,
        files=files,
        trials_run=ran["n"],
    )


def _rl_trial(cfg: SweepConfig, name: str, trial: Any, hp: dict[str, Any], command: str) -> float:
    """One training run with the sampled hyperparameters; held-out evaluations go to the pruner."""
    import optuna

    from agents.sb3 import setup_from_hyperparams
    from agents.training import TrainConfig, train

    algo = cfg.algo.lower()
    setup = setup_from_hyperparams(algo, cfg.env, hp)
    setup.n_timesteps = cfg.timesteps
    tcfg = TrainConfig(
        algo=algo,
        env=cfg.env,
        timesteps=cfg.timesteps,
        seed=cfg.seed,
        out=str(Path(cfg.out) / name / f"trial_{trial.number:04d}"),
        eval_freq=cfg.eval_freq,
        checkpoint_freq=0,
        progress=False,
        tensorboard=False,
    )

    def on_eval(step: int, score: float) -> None:
        trial.report(score, step)
        if trial.should_prune():
            raise optuna.TrialPruned(f"held-out score {score:.4g} at step {step}")

    res = train(tcfg, command=f"{command} (trial {trial.number})", on_eval=on_eval, setup=setup)
    return float(res.evaluations[-1]["score"])
