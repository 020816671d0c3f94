"""Trial slots and sampling: every trial claims one of the study's slots before it evaluates anything
(:func:`_claim`; a trial left without one ends as FAIL, ``not_needed``, and :class:`_DropNotNeeded` keeps
Optuna's log quiet about it), and samples with its own seeded TPE (:func:`trial_seeded_tpe`)."""

from __future__ import annotations

import contextlib
import logging
import re
import sys
import time
import warnings
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np


def _trial_seed(seed: int, number: int) -> int:
    """The seed of trial ``number``'s sampler in a sweep seeded ``seed``."""
    return int(np.random.SeedSequence([seed & 0xFFFFFFFF, number]).generate_state(1)[0])


def trial_seeded_tpe(seed: int, **tpe_kwargs: Any) -> Any:
    """A sampler that samples every trial with its own ``TPESampler(seed=f(seed, trial number), **tpe_kwargs)``
    (see :mod:`agents.sweep`, Seeding). The class is made here: Optuna is imported only by a sweep."""
    # heavy optional dependency: imported when used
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
    from optuna.trial import TrialState  # heavy optional dependency: imported when used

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
    from optuna.storages import fail_stale_trials  # heavy optional dependency: imported when used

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
    import optuna  # heavy optional dependency: imported when used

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
