"""``python train.py sweep`` against a real PostgreSQL server: two workers share one study, and a worker killed in
the middle of a trial leaves the study consistent (its trial ends FAIL after the heartbeat grace period and is
retried with the same parameters by the next worker, which finishes the study).

The server's URL comes from ``LATHE_ENV_TEST_POSTGRES`` (``.ci/run`` starts one with ``ci/postgres.sh``); without
it the tests are skipped, except in CI (``CI=true``), where they fail.
"""

from __future__ import annotations

import os
import uuid
from pathlib import Path

import pytest

optuna = pytest.importorskip("optuna")

from test_sweep import (  # noqa: E402  (the helpers of the SQLite tests)
    FINISHED,
    check_killed_worker_is_retried,
    check_shared_study,
    start_worker,
    study_trials,
    sweep_args,
    wait_all,
)

URL = os.environ.get("LATHE_ENV_TEST_POSTGRES", "")
if not URL:
    if os.environ.get("CI"):
        pytest.fail("CI must set LATHE_ENV_TEST_POSTGRES (source ci/postgres.sh; start_postgres)", pytrace=False)
    pytest.skip("LATHE_ENV_TEST_POSTGRES is not set (a PostgreSQL URL; see ci/postgres.sh)", allow_module_level=True)


def _study() -> str:
    return f"t_{uuid.uuid4().hex[:12]}"  # the database outlives the test: a new study every time


def test_two_workers_share_one_study_on_postgres(tmp_path: Path) -> None:
    name = _study()
    logs = [tmp_path / f"worker{k}.log" for k in (1, 2)]
    args = sweep_args(name, tmp_path, 6, "--storage", URL, "--heartbeat", "1")
    procs = [start_worker(args, log, delay_s=0.4) for log in logs]
    wait_all(procs, logs, timeout_s=60)
    trials = study_trials(URL, name)
    check_shared_study(trials, 6)
    assert len({t.user_attrs["worker"] for t in trials if t.state in FINISHED}) == 2, "both workers ran trials"
    assert (tmp_path / f"{name}_best.json").is_file()


def test_killed_worker_trial_fails_and_is_retried(tmp_path: Path) -> None:
    check_killed_worker_is_retried(tmp_path, URL, _study(), heartbeat=1)
