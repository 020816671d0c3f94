r"""Optuna sweeps of RL hyperparameters and PID gains, on one machine or many (``python train.py sweep``).

One study lives in an Optuna storage; every worker is the same command pointed at it and they share its trials::

    python train.py sweep --algo pid --trials 50 --study pid1                 # one machine: SQLite under runs/
    python train.py sweep --algo sac --trials 40 --study sac1 \
        --storage postgresql://user:pw@db-host:5432/optuna                   # on every machine: one study

Objective
    ``pid``: the gains are scored with :func:`agents.pid.tune`'s objective (analytic stability gain of the nominal
    machine and stable-width ratios on ``n_conditions`` drawn training conditions, capped; negated, so lower is
    better), in the tuner's coordinates (:func:`agents.tuning.pid._gains_of`). RL (``sac``, ``td3``, ``ppo``,
    ``recurrentppo``): one :func:`agents.training.train` run of ``timesteps`` steps on ``--env`` with the sampled
    hyperparameters (the algorithm's entry of ``agents/hyperparams/<algo>.yml`` with the sampled keys replaced),
    scored by the held-out evaluation (:func:`agents.training.held_out_score`: RMS plus the chatter penalty, lower
    is better). Every held-out evaluation during training is reported to the trial, and Optuna's median pruner
    stops trials that do worse than the median of earlier ones at the same step.

Search spaces
    ``agents/hyperparams/search_spaces.yml`` (beside the hyperparameter files; its header explains the format);
    ``search_spaces_v1.yml`` for the realistic rig (``--env lathe_env/TurningRandom-v1``).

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
order of the trial numbers (:func:`agents.sweep.claims._claim`). A trial that finds no free slot ends at once as
FAIL with the user attribute ``not_needed`` (it evaluated nothing), or, while other workers' trials still run and
might die, waits for them in ``standby``. FAIL trials never count.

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

Modules
    :mod:`~agents.sweep.config` (the configuration and its checks), :mod:`~agents.sweep.space` (search spaces,
    sampled values to gains and hyperparameters), :mod:`~agents.sweep.storage` (storage URLs, heartbeats),
    :mod:`~agents.sweep.claims` (trial slots, the trial-seeded sampler), :mod:`~agents.sweep.report` (log lines,
    result files), :mod:`~agents.sweep.run` (:func:`run_sweep`, the RL trial). Optuna, SQLAlchemy, matplotlib and
    the training stack are imported by the functions that use them, so that ``import agents.sweep`` stays light.
"""

from agents.sweep.claims import trial_seeded_tpe
from agents.sweep.config import ALGOS, SweepConfig, SweepResult
from agents.sweep.config import validate as validate
from agents.sweep.run import DELAY_ENV as DELAY_ENV
from agents.sweep.run import MAX_FAILS as MAX_FAILS
from agents.sweep.run import run_sweep
from agents.sweep.space import SEARCH_SPACES, ParamSpec, load_space
from agents.sweep.space import _pid_baseline as _pid_baseline
from agents.sweep.space import _rl_baseline as _rl_baseline
from agents.sweep.space import pid_gains_from as pid_gains_from
from agents.sweep.space import rl_hyperparams as rl_hyperparams
from agents.sweep.storage import _engine_url_and_kwargs as _engine_url_and_kwargs
from agents.sweep.storage import default_storage_url, open_storage
from agents.sweep.storage import hide_password as hide_password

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
