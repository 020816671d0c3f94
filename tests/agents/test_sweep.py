"""``python train.py sweep``: two worker processes sharing one study on the default local storage (SQLite), bad
input, the result files (PID gains, rl-zoo3 YAML, plots) and the search-space helpers.

The PostgreSQL tests (two workers, a killed worker) are in ``test_sweep_postgres.py`` and use the helpers here.
"""

from __future__ import annotations

import dataclasses
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
import yaml
from conftest import ROOT, load_script

optuna = pytest.importorskip("optuna")

from agents.pid import CascadePID, PIDGains, default_gains  # noqa: E402
from agents.sweep import (  # noqa: E402
    DELAY_ENV,
    SweepConfig,
    load_space,
    pid_gains_from,
    rl_hyperparams,
    run_sweep,
)

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
FINISHED = (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED)


train = load_script("train.py", "train")


# ---------------------------------------------------------------------------------------------------- helpers
def start_worker(
    args: list[str], log: Path, delay_s: float = 0.0, extra_env: dict[str, str] | None = None
) -> subprocess.Popen[bytes]:
    """``python train.py sweep ARGS`` as a separate process (stdout and stderr to ``log``)."""
    env = {k: v for k, v in os.environ.items() if k != DELAY_ENV}
    env.update(extra_env or {})
    if delay_s:
        env[DELAY_ENV] = str(delay_s)
    with log.open("wb") as fh:
        return subprocess.Popen(
            [sys.executable, str(ROOT / "train.py"), "sweep", "--no-progress", *args],
            cwd=ROOT,
            env=env,
            stdout=fh,
            stderr=subprocess.STDOUT,
        )


def wait_all(procs: list[subprocess.Popen[bytes]], logs: list[Path], timeout_s: float) -> None:
    """Wait for every worker; fail with their logs if one fails or they take longer than ``timeout_s``."""
    t_end = time.monotonic() + timeout_s
    try:
        for p in procs:
            p.wait(timeout=max(1.0, t_end - time.monotonic()))
    except subprocess.TimeoutExpired:
        for p in procs:
            p.kill()
        pytest.fail("workers timed out:\n" + "\n".join(log.read_text() for log in logs))
    codes = [p.returncode for p in procs]
    assert codes == [0] * len(procs), "\n".join(log.read_text() for log in logs)


def study_trials(url: str, name: str) -> list[Any]:
    """The trials of study ``name`` in ``url``, read back with Optuna itself (the sweep's driver choice: psycopg2
    for a bare postgresql:// when psycopg 3 is not installed)."""
    from agents.sweep import _engine_url_and_kwargs

    engine_url, kwargs = _engine_url_and_kwargs(url)
    storage = optuna.storages.RDBStorage(engine_url, engine_kwargs=kwargs)
    try:
        return optuna.load_study(study_name=name, storage=storage).get_trials(deepcopy=False)
    finally:
        storage.engine.dispose()


def check_shared_study(trials: list[Any], n: int) -> None:
    """Exactly ``n`` finished trials, numbers unique, no parameter set evaluated twice, failures evaluated
    nothing (they found no free slot) or were killed and retried."""
    finished = [t for t in trials if t.state in FINISHED]
    assert len(finished) == n, [(t.number, t.state.name) for t in trials]
    numbers = [t.number for t in trials]
    assert len(set(numbers)) == len(numbers)
    params = [tuple(sorted(t.params.items())) for t in finished]
    assert len(set(params)) == len(params), "a parameter set was evaluated twice"
    retried = {t.system_attrs.get("failed_trial") for t in trials} - {None}
    for t in trials:
        if t.state == optuna.trial.TrialState.FAIL:
            assert t.user_attrs.get("not_needed") or t.number in retried, (t.number, t.user_attrs)
        assert t.state != optuna.trial.TrialState.RUNNING


def sweep_args(study: str, out: Path, trials: int, *extra: str) -> list[str]:
    return ["--algo", "pid", "--trials", str(trials), "--study", study, "--out", str(out), *extra]


class _quiet:
    """Silence Optuna's warnings while a test polls the study."""

    def __enter__(self) -> None:
        self._level = optuna.logging.get_verbosity()
        optuna.logging.set_verbosity(optuna.logging.ERROR)

    def __exit__(self, *exc: object) -> None:
        optuna.logging.set_verbosity(self._level)


def check_killed_worker_is_retried(tmp_path: Path, url: str, name: str, heartbeat: int) -> None:
    """A worker killed (SIGKILL) in the middle of a trial: its trial stays RUNNING until it is stale (no heartbeat
    for ``2 x heartbeat`` s), then ends FAIL, and the next worker re-runs the same parameters once."""
    n = 4
    args = sweep_args(name, tmp_path, n, "--storage", url, "--heartbeat", str(heartbeat))
    n_params = len(load_space("pid"))
    first = start_worker(args, tmp_path / "killed.log", delay_s=30.0)  # every trial sleeps 30 s after sampling
    try:
        t_end = time.monotonic() + 30
        running = []
        while time.monotonic() < t_end and not running:
            time.sleep(0.3)
            with _quiet():
                try:
                    trials = study_trials(url, name)
                except KeyError:  # the study does not exist yet
                    continue
            # Every parameter of the space sampled: the worker writes them one by one, and a kill between two
            # would leave the retry to draw the rest afresh (seen once in CI: 2 of 4 written when polled).
            running = [t for t in trials if t.state == optuna.trial.TrialState.RUNNING and len(t.params) == n_params]
        assert running, (tmp_path / "killed.log").read_text()
        first.send_signal(signal.SIGKILL)  # in the middle of the trial: no chance to clean up
        first.wait(timeout=10)
    finally:
        if first.poll() is None:
            first.kill()
    killed = running[0]
    assert study_trials(url, name)[killed.number].state == optuna.trial.TrialState.RUNNING  # until it is stale

    nxt = start_worker(args, tmp_path / "next.log")
    wait_all([nxt], [tmp_path / "next.log"], timeout_s=60 + 3 * heartbeat)
    trials = study_trials(url, name)
    check_shared_study(trials, n)
    assert trials[killed.number].state == optuna.trial.TrialState.FAIL
    retries = [t for t in trials if t.system_attrs.get("failed_trial") == killed.number]
    assert len(retries) == 1
    assert retries[0].state == optuna.trial.TrialState.COMPLETE
    assert retries[0].params == killed.params  # the same parameters, evaluated once, by the next worker
    assert "retry of #" in (tmp_path / "next.log").read_text()


# ------------------------------------------------------------------------------------------------ two workers
def test_two_workers_share_one_study_on_the_default_storage(tmp_path: Path) -> None:
    logs = [tmp_path / f"worker{k}.log" for k in (1, 2)]
    # --heartbeat 1: the workers poll for free trial slots every second
    args = sweep_args("s", tmp_path, 6, "--heartbeat", "1")
    procs = [start_worker(args, log, delay_s=0.4) for log in logs]
    wait_all(procs, logs, timeout_s=45)

    url = f"sqlite:///{tmp_path / 's.db'}"  # the default storage: <out>/<study>.db
    trials = study_trials(url, "s")
    check_shared_study(trials, 6)
    done = [t for t in trials if t.state in FINISHED]
    assert len({t.user_attrs["worker"] for t in done}) == 2, "both workers ran trials"
    assert sum(bool(t.user_attrs.get("baseline")) for t in trials) == 1  # queued once, by the creator
    text = [log.read_text() for log in logs]
    assert sum(("created, 0 of 6" in s) for s in text) == 1
    for t in done:  # one line per trial in the log of the worker that ran it
        assert sum(f"trial {t.number} COMPLETE value" in s for s in text) == 1

    best = min(done, key=lambda t: t.value)
    gains = PIDGains.load(tmp_path / "s_best.json")
    assert gains == pid_gains_from(best.params)
    assert CascadePID(gains=PIDGains.load(tmp_path / "s_best.json")).gains == gains
    baseline = next(t for t in done if t.user_attrs.get("baseline"))
    assert dataclasses.asdict(pid_gains_from(baseline.params)) == pytest.approx(dataclasses.asdict(default_gains()))
    assert best.value <= baseline.value
    for png in ("s_history.png", "s_importances.png"):
        assert (tmp_path / png).read_bytes()[:8] == PNG_MAGIC
    assert len((tmp_path / "s.csv").read_text().splitlines()) == len(trials) + 1


#: Two processes pop queued trials at the same instant; each prints the numbers it got.
_POP_QUEUED = """
import sys, time, warnings
warnings.simplefilter("ignore")
import optuna
from agents.sweep.storage import open_storage
optuna.logging.set_verbosity(optuna.logging.ERROR)
study = optuna.load_study(study_name="q", storage=open_storage(sys.argv[1]))
while time.time() < float(sys.argv[2]):
    pass
print(" ".join(str(study.ask().number) for _ in range(int(sys.argv[3]))))
"""


def test_two_workers_never_pop_the_same_queued_trial_on_sqlite(tmp_path: Path) -> None:
    """The race behind "Cannot tell a COMPLETE trial": without write-locking transactions on SQLite, two workers
    that ask at once both read a queued trial as WAITING and both run it (the unpatched storage gave 2-7 shared
    trials out of 40 in each of three runs of this set-up)."""
    from agents.sweep.storage import open_storage

    url = f"sqlite:///{tmp_path / 'q.db'}"
    study = optuna.create_study(storage=open_storage(url), study_name="q")
    n = 20
    for k in range(2 * n):
        study.enqueue_trial({"x": float(k)})
    start = time.time() + 4.0  # both interpreters are up and spinning by then
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", _POP_QUEUED, url, repr(start), str(n)],
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
        )
        for _ in range(2)
    ]
    got = []
    for p in procs:
        out, err = p.communicate(timeout=60)
        assert p.returncode == 0, err.decode()
        got.append([int(v) for v in out.split()])
    assert not set(got[0]) & set(got[1]), got
    assert sorted(got[0] + got[1]) == list(range(2 * n))
    waiting = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.WAITING,))
    assert waiting == []


#: Set to 1 to run the killed-worker check with the default 60 s heartbeat too (about 2.5 minutes).
LONG_ENV = "LATHE_ENV_TEST_LONG"


@pytest.mark.parametrize(
    "heartbeat",
    [
        1,
        pytest.param(
            SweepConfig.heartbeat,
            marks=[
                pytest.mark.slow,
                pytest.mark.skipif(not os.environ.get(LONG_ENV), reason=f"about 150 s; set {LONG_ENV}=1 to run"),
            ],
        ),
    ],
)
def test_killed_worker_trial_is_retried_on_sqlite(tmp_path: Path, heartbeat: int) -> None:
    check_killed_worker_is_retried(tmp_path, f"sqlite:///{tmp_path / 'k.db'}", "k", heartbeat)


def test_a_joining_worker_with_another_objective_is_rejected(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import optuna

    assert train.main(["sweep", *sweep_args("s", tmp_path, 1, "--no-progress", "--no-baseline")]) == 0
    url = f"sqlite:///{tmp_path / 's.db'}"
    before = dict(optuna.load_study(study_name="s", storage=url).user_attrs)
    code = train.main(["sweep", *sweep_args("s", tmp_path, 2, "--no-progress", "--seed", "1")])
    assert code == 2
    assert "another objective" in capsys.readouterr().err
    # a worker of an RL algorithm brings keys the PID study does not have: rejected, it writes none of them
    code = train.main(["sweep", "--algo", "sac", "--trials", "2", "--study", "s", "--out", str(tmp_path)])
    assert code == 2 and "another objective" in capsys.readouterr().err
    assert dict(optuna.load_study(study_name="s", storage=url).user_attrs) == before


# -------------------------------------------------------------------------------------------------- bad input
def test_unknown_algo_exits_2_and_writes_nothing(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    assert train.main(["sweep", "--algo", "dqn", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "dqn" in err and "pid" in err
    assert not out.exists()


@pytest.mark.parametrize(
    ("url", "what"),
    [
        ("foo://", "unsupported"),
        ("not a url", "malformed"),
        ("sqlite://", "needs a file"),
        ("postgresql://nobody@127.0.0.1:1/x", "not reachable|needs the Python package"),
    ],
)
def test_bad_storage_url_exits_2_naming_it(
    url: str, what: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    t0 = time.perf_counter()
    assert train.main(["sweep", "--algo", "pid", "--storage", url, "--out", str(out), "--no-progress"]) == 2
    assert time.perf_counter() - t0 < 10  # fails fast, never hangs
    err = capsys.readouterr().err
    assert repr(url) in err and re.search(what, err), err
    assert not out.exists()


def test_password_is_hidden_in_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    url = "postgresql://me:secret@127.0.0.1:1/x"
    assert train.main(["sweep", "--algo", "pid", "--storage", url, "--out", str(tmp_path), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "secret" not in err and "postgresql://me:***@127.0.0.1:1/x" in err


@pytest.mark.parametrize(
    ("entry", "message"),
    [
        ({"z_kp_a": {"type": "float", "low": 1.0, "high": 0.0}}, "low < high"),
        ({"z_kp_a": {"type": "normal", "low": 0.0, "high": 1.0}}, "type must be"),
        ({"kp_a": {"type": "float", "low": 0.0, "high": 1.0}}, "must be among"),
        ({"z_kp_a": {"type": "float", "low": 0.0, "high": 1.0, "log": True}}, "low > 0"),
        ({"z_kp_a": {"type": "categorical", "choices": []}}, "non-empty list"),
    ],
)
def test_bad_search_space_is_rejected(entry: dict[str, Any], message: str, tmp_path: Path) -> None:
    path = tmp_path / "spaces.yml"
    path.write_text(yaml.safe_dump({"pid": entry}))
    with pytest.raises(ValueError, match=message):
        load_space("pid", path)
    with pytest.raises(ValueError, match="no search space for 'td3'"):
        load_space("td3", path)


# ------------------------------------------------------------------------------------------------ the spaces
def test_shipped_spaces_load_and_contain_the_current_settings() -> None:
    from agents.sb3 import read_hyperparams
    from agents.sweep import _pid_baseline, _rl_baseline

    for algo in ("sac", "td3", "ppo", "recurrentppo"):
        space = load_space(algo)
        base = _rl_baseline(space, read_hyperparams(algo, "lathe_env/TurningRandom-v0"))
        assert base is not None, algo  # --baseline queues the file's values
        v1 = load_space(algo, ROOT / "agents" / "hyperparams" / "search_spaces_v1.yml")
        assert _rl_baseline(v1, read_hyperparams(algo, "lathe_env/TurningRandom-v1")) is not None, algo
    pid = _pid_baseline(load_space("pid"))
    assert dataclasses.asdict(pid_gains_from(pid)) == pytest.approx(dataclasses.asdict(default_gains()))


def test_rl_hyperparams_apply_sampled_values() -> None:
    from agents.sb3 import setup_from_hyperparams

    base = {
        "learning_rate": "lin_3e-4",
        "gamma": 0.99,
        "env_kwargs": {"history": 16},
        "policy_kwargs": "dict(net_arch=[64, 64], log_std_init=-1.0)",
    }
    hp = rl_hyperparams(
        base,
        {"learning_rate": 1e-3, "gamma": 0.95, "net_width": 32, "env_kwargs.effort_weight": 10.0,
         "policy_kwargs.log_std_init": -2.0},
    )  # fmt: skip
    assert hp["learning_rate"] == "lin_0.001" and hp["gamma"] == 0.95
    assert hp["env_kwargs"] == {"history": 16, "effort_weight": 10.0}
    assert hp["policy_kwargs"] == "dict(net_arch=[32, 32], log_std_init=-2.0)"
    assert base["env_kwargs"] == {"history": 16}  # the base entry is not changed
    setup = setup_from_hyperparams("ppo", "lathe_env/TurningRandom-v0", hp)
    assert setup.algo_kwargs["policy_kwargs"] == {"net_arch": [32, 32], "log_std_init": -2.0}


# ------------------------------------------------------------------------------------------------ an RL sweep
@pytest.mark.parametrize(("algo", "policy"), [("ppo", "MlpPolicy"), ("recurrentppo", "MlpLstmPolicy")])
def test_tiny_ppo_sweep_writes_a_loadable_hyperparameter_file(tmp_path: Path, algo: str, policy: str) -> None:
    pytest.importorskip("stable_baselines3")
    if algo == "recurrentppo":
        pytest.importorskip("sb3_contrib")
    from agents.sb3 import read_hyperparams, setup_from_hyperparams

    env_id = "lathe_env/TurningRandom-v0"
    conf = tmp_path / f"{algo}_tiny.yml"
    conf.write_text(
        yaml.safe_dump(
            {
                env_id: {
                    "n_envs": 2,
                    "n_timesteps": 100000,
                    "policy": policy,
                    "normalize": "dict(norm_obs=True, norm_reward=True)",
                    "env_kwargs": {"action_volts": 0.05},
                    "n_steps": 32,
                    "batch_size": 32,
                    "n_epochs": 1,
                    "learning_rate": "lin_3e-4",
                    "policy_kwargs": "dict(net_arch=[16, 16])",
                }
            }
        )
    )
    spaces = tmp_path / "spaces.yml"
    spaces.write_text(
        yaml.safe_dump(
            {
                algo: {
                    "learning_rate": {"type": "float", "low": 1e-4, "high": 1e-3, "log": True},
                    "net_width": {"type": "categorical", "choices": [8, 16]},
                }
            }
        )
    )
    cfg = SweepConfig(
        algo=algo, trials=2, study="p", out=str(tmp_path), timesteps=64, eval_freq=32, conf_file=str(conf),
        spaces=str(spaces), progress=False, heartbeat=1,
    )  # fmt: skip
    lines: list[str] = []
    res = run_sweep(cfg, command="test", log=lines.append)
    assert res.n_finished == 2 and res.trials_run == 2
    assert res.baseline_value is not None  # trial 0: the file's values
    trials = study_trials(f"sqlite:///{tmp_path / 'p.db'}", "p")
    assert all(t.intermediate_values for t in trials)  # held-out evaluations were reported to the pruner
    assert (tmp_path / "p" / "trial_0000").is_dir()
    hp = read_hyperparams(algo, env_id, tmp_path / "p_best.yml")
    assert hp["n_timesteps"] == 100000  # the file's budget, not the trial's
    setup = setup_from_hyperparams(algo, env_id, hp)
    assert setup.algo_kwargs["policy_kwargs"]["net_arch"] == [res.best_params["net_width"]] * 2
    assert setup.algo_kwargs["learning_rate"](1.0) == pytest.approx(res.best_params["learning_rate"])
    assert sum(line.startswith("trial ") for line in lines) == 2


def test_pid_objective_is_the_tuners(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The sweep scores gains exactly as agents.pid.tune does (its objective is caught from its _search call)."""
    import agents.tuning.pid as pid

    caught: dict[str, Any] = {}

    def fake_search(objective: Any, n_trials: int, seed: int, *args: Any, **kwargs: Any) -> Any:
        caught["objective"] = objective
        return default_gains(), 0.0, 0

    monkeypatch.setattr(pid, "_search", fake_search)
    monkeypatch.setattr(pid, "score", lambda *args, **kwargs: 0.0)  # the simulated report: not needed here
    pid.tune(n_trials=1, seed=3, out=tmp_path / "gains.json", progress=False, n_conditions=2)
    ours = pid.TuneObjective(n_conditions=2, seed=3)
    for gains in (default_gains(), pid_gains_from({"z_kp_a": 0.1, "log10_kp_i": 1.6})):
        assert ours(gains) == caught["objective"](gains)
