"""One worker of a sweep: :func:`run_sweep` opens or joins the study (:func:`_open_study`), runs trials until the
study has enough, and writes the results; :func:`_rl_trial` is one training run of an RL trial."""

from __future__ import annotations

import os
import socket
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from agents.sweep.claims import _claim, _DropNotNeeded, _NotNeeded, _optuna_logging, trial_seeded_tpe
from agents.sweep.config import _IDENTITY, SweepConfig, SweepResult, _identity, validate
from agents.sweep.report import _best, _trial_line, _write_results
from agents.sweep.space import ParamSpec, _pid_baseline, _rl_baseline, pid_gains_from, rl_hyperparams
from agents.sweep.storage import default_storage_url, hide_password, open_storage

if TYPE_CHECKING:
    import optuna

#: Test hook: seconds every trial sleeps after sampling (so that a test can kill a worker mid-trial).
DELAY_ENV = "LATHE_ENV_SWEEP_TRIAL_DELAY_S"
#: A worker stops after this many failed trials in a row.
MAX_FAILS = 5


def _open_study(cfg: SweepConfig, name: str, storage: Any, space: list[ParamSpec]) -> tuple[Any, bool]:
    """Create the study or join it (checking that its objective is this worker's); ``(study, created)``."""
    import optuna  # heavy optional dependency: imported when used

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

    def check(have: dict[str, Any], present_only: bool) -> None:
        diff = [k for k in _IDENTITY if k in ident and (k in have or not present_only) and have.get(k) != ident[k]]
        if diff:
            detail = "; ".join(f"{k}: study {have.get(k)!r}, this worker {ident[k]!r}" for k in diff)
            raise ValueError(f"study {name!r} exists with another objective ({detail}); choose another --study")

    # what the study says already is checked before anything is written: a rejected worker writes nothing
    have = study.user_attrs
    check(have, present_only=True)
    for k, v in ident.items():
        if k not in have:
            study.set_user_attr(k, v)
    check(study.user_attrs, present_only=False)  # again: another worker may have written in between
    return study, created


def run_sweep(cfg: SweepConfig, command: str = "", log: Callable[[str], None] | None = None) -> SweepResult:
    """Run one worker of the sweep ``cfg`` until the study has ``cfg.trials`` finished trials; write the results.

    Everything in ``cfg`` is checked before the storage is touched; errors are ``ValueError``.
    """
    name, space, base = validate(cfg)
    # heavy optional dependencies: imported when used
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
    show = sys.stderr.isatty() if cfg.progress is None else cfg.progress
    bar = tqdm(total=cfg.trials, initial=min(n_done, cfg.trials), desc=f"sweep {name}", disable=not show)
    emit = log if log is not None else (lambda s: tqdm.write(s) if show else print(s, flush=True))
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
                from agents.tuning.pid import TuneObjective  # loads lathe_env (numba): imported when used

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
    # heavy optional dependencies (optuna; SB3 and torch through agents.training): imported when used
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
