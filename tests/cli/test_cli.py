"""The command line (:mod:`lathe_env.cli`) through its real entry point ``main([...])`` on the reduced protocol,
into temporary folders: ``evaluate``, the policy names it takes, the documented ``python train.py`` shim and the
``lathe-env`` console script, the manners every command shares. The benchmark and the other commands:
``test_benchmark.py``, ``test_commands.py``."""

from __future__ import annotations

import importlib
import json
import math
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from conftest import load_script, read_csv, table_rows

from lathe_env.cli import main
from lathe_env.cli.common import REDUCED_PROTOCOL
from lathe_env.evaluation import METRICS, PassivePolicy, evaluate

ROOT = Path(__file__).resolve().parents[2]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
DEMO_FILES = {"lobes_passive.png", "fig8_passive.png", "summary.md"}


# -------------------------------------------------------------------------------------------------- evaluate
def test_evaluate_passive_writes_csv(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["evaluate", "--policy", "passive", "--reduced", "--version", "0", "--out", str(tmp_path)]) == 0
    assert {p.name for p in tmp_path.iterdir()} == {"eval_passive.csv"}  # no temporary file left behind
    rows = read_csv(tmp_path / "eval_passive.csv")
    assert len(rows) == 4  # 2 speeds x 2 widths of cut x 1 seed
    expected = evaluate(PassivePolicy(), REDUCED_PROTOCOL, name="passive").runs
    assert list(rows[0]) == list(expected[0])  # every key of EvalResult.runs, in order
    assert {"policy", "rpm", "b_ratio", "b0", "b_lim", "seed", *METRICS, "chatter"} <= set(rows[0])
    for row, run in zip(rows, expected, strict=True):
        assert row["policy"] == "passive"
        for key in ("rpm", "b0", *METRICS):
            # written to 6 significant digits (NaN where a 0.3 s run has too few revolutions for the roughness)
            assert float(row[key]) == float(f"{run[key]:.6g}") or (math.isnan(float(row[key])) and math.isnan(run[key]))
        assert row["chatter"] == str(run["chatter"])
    out = capsys.readouterr().out
    assert "| passive | 4 |" in out
    assert "eval_passive.csv" in out


def test_evaluate_is_deterministic(tmp_path: Path) -> None:
    for k in (1, 2):
        assert main(["evaluate", "--policy", "passive", "--reduced", "--out", str(tmp_path / f"r{k}")]) == 0
    a, b = (read_csv(tmp_path / f"r{k}" / "eval_passive.csv") for k in (1, 2))
    assert a == b
    assert (tmp_path / "r1" / "eval_passive.csv").read_bytes() == (tmp_path / "r2" / "eval_passive.csv").read_bytes()


@pytest.mark.parametrize("bad", ["bogus", "PPO", "passive2"])
def test_unknown_policy_exits_2(bad: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc: int | str | None
    try:
        rc = main(["evaluate", "--policy", bad, "--reduced", "--out", str(tmp_path)])
    except SystemExit as exc:  # argparse style is accepted too
        rc = exc.code
    assert rc == 2
    err = capsys.readouterr().err
    assert repr(bad) in err or bad in err
    assert "error" in err
    assert not any(tmp_path.iterdir())


def test_the_policy_names_come_from_the_registry(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A baseline added to the registry is a --policy name of the commands, listed when a name is unknown, and
    scored by the benchmark beside the others; the default names are the registry's."""
    from agents.baselines import registry
    from lathe_env.cli.benchmark import policies_to_score
    from lathe_env.cli.common import load_policy

    assert [load_policy(name).name for name in registry.baseline_names()] == ["passive", "pid", "lqg"]
    zero = registry.Baseline(
        "zero", "practical", "voltage 0 under another name", lambda p: PassivePolicy(), lambda pol: "voltage 0",
        compared=False, residual_base=False,
    )  # fmt: skip
    monkeypatch.setattr(registry, "BASELINES", {**registry.BASELINES, "zero": zero})
    lp = load_policy("zero")
    assert (lp.name, lp.description) == ("zero", "voltage 0")
    assert [lp.name for lp in policies_to_score(tmp_path / "no-models")] == ["passive", "pid", "lqg", "zero"]
    assert main(["evaluate", "--policy", "zer0", "--reduced", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "'passive', 'pid', 'lqg', 'zero'" in err and "\n" not in err.strip()


def test_missing_model_file_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    missing = tmp_path / "ppo_missing.zip"
    assert main(["evaluate", "--policy", str(missing), "--reduced", "--out", str(tmp_path)]) == 2
    assert "ppo_missing.zip" in capsys.readouterr().err


def test_missing_required_option_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["evaluate"])
    assert exc.value.code == 2
    assert "--policy" in capsys.readouterr().err


@pytest.mark.parametrize("argv", [["evaluate", "--policy", "passive", "--env-kw", "{}"], ["evaluate", "--pol", "pid"]])
def test_abbreviated_options_are_refused(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    """An option is spelled out: `--env-kw` is not an abbreviation of `--env-kwargs` (`--env` is an option of
    its own, as in rl-zoo3), nor `--pol` of `--policy`."""
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "unrecognized arguments" in err or "required" in err, err


def test_help_shows_the_field_docstrings(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["benchmark", "--help"])
    assert exc.value.code == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "folder searched (recursively) for SB3 model .zip files" in out
    assert "(default: results)" in out
    with pytest.raises(SystemExit):
        main(["evaluate", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "'passive' (valve voltage 0)" in out


def test_sb3_model_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    gym = pytest.importorskip("gymnasium")
    sb3 = pytest.importorskip("stable_baselines3")
    model = sb3.PPO("MlpPolicy", gym.make("lathe_env/Turning-v0"), n_steps=64, batch_size=32, seed=0)
    model.learn(total_timesteps=64)
    path = tmp_path / "ppo_test.zip"
    model.save(path)
    out = tmp_path / "out"
    # a bare SB3 file does not say which env options it was trained with: exit 2, nothing written
    assert main(["evaluate", "--policy", str(path), "--reduced", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "no record ppo_test.json" in err and "--env" in err  # the line names the flag to pass
    assert not out.exists()
    # with a record of its env (here the options of Turning-v0, the env it was trained on) it is scored
    record = json.dumps({"env_id": "lathe_env/Turning-v0", "env_kwargs": {}})
    path.with_suffix(".json").write_text(record)
    assert main(["evaluate", "--policy", str(path), "--reduced", "--out", str(out)]) == 0
    rows = read_csv(out / "eval_ppo_test.csv")
    assert len(rows) == 4
    assert {r["policy"] for r in rows} == {"ppo_test"}
    # without an algorithm prefix (in the file name or the record) the loader tries PPO, SAC, TD3 in turn
    anon = tmp_path / "mymodel.zip"
    anon.write_bytes(path.read_bytes())
    anon.with_suffix(".json").write_text(record)
    assert main(["evaluate", "--policy", str(anon), "--reduced", "--out", str(out)]) == 0
    assert read_csv(out / "eval_mymodel.csv") == [{**r, "policy": "mymodel"} for r in rows]


# ------------------------------------------------------------------------------------------------------ demo
def test_demo_through_train_py(tmp_path: Path) -> None:
    """``python train.py demo --out OUT`` (the Makefile's command): the two figures and the summary."""
    proc = subprocess.run(
        [sys.executable, "train.py", "demo", "--out", str(tmp_path)], cwd=ROOT, capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert {p.name for p in tmp_path.iterdir()} == DEMO_FILES  # and no temporary file left behind
    for name in ("lobes_passive.png", "fig8_passive.png"):
        data = (tmp_path / name).read_bytes()
        assert data[:8] == PNG_MAGIC, name
        assert len(data) > 10_000, name
    md = (tmp_path / "summary.md").read_text(encoding="utf-8")
    rows = table_rows(md)
    assert {"default (Turning-v0)", "stable 0.8 x b_lim", "default, 2.0 s", "stable 0.8 x b_lim, 2.0 s"} <= set(rows)
    growth = {k: float(rows[k][4]) for k in ("default, 2.0 s", "stable 0.8 x b_lim, 2.0 s")}
    assert growth["default, 2.0 s"] > 0 > growth["stable 0.8 x b_lim, 2.0 s"]  # 1.3 x b_lim chatters, 0.8 decays
    assert 140.0 < float(rows["default, 2.0 s"][5]) < 155.0  # the chatter frequency, near the 147 Hz mode
    assert md.split("\n\n", 1)[1] in proc.stdout  # printed as written (without the title)


# ------------------------------------------------------------------------------------------ entry points
def test_console_script_entry_runs_help(capsys: pytest.CaptureFixture[str]) -> None:
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]["scripts"]
    module, _, attr = scripts["lathe-env"].partition(":")
    entry = getattr(importlib.import_module(module), attr)
    assert entry is main
    with pytest.raises(SystemExit) as exc:
        entry(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for command in ("evaluate", "benchmark", "train", "tune-pid", "lobes", "valve-sweep", "sweep", "demo"):
        assert command in out


def test_train_py_is_the_cli() -> None:
    """The shim re-exports ``main`` (the other tests load it as a module) and only runs it as a script."""
    assert load_script("train.py", "train").main is main


def test_help_imports_no_heavy_dependency() -> None:
    code = (
        "import sys\n"
        "from lathe_env.cli import build_parser\n"
        "build_parser().format_help()\n"
        "print(sorted(m for m in ('torch', 'stable_baselines3', 'optuna', 'matplotlib', 'sqlalchemy')"
        " if m in sys.modules))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    assert proc.stdout.strip() == "[]"


def test_an_unwritable_output_is_one_line_naming_the_path(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # a read-only or full disk used to give a raw OSError traceback
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    out = blocker / "results"
    assert main(["evaluate", "--policy", "passive", "--reduced", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    last = err.strip().splitlines()[-1]  # (the progress bar writes above it)
    assert str(blocker) in last and "error:" in last and "Not a directory" in last and "Traceback" not in err


# ------------------------------------------------------------------------------------------------ CLI manners
def test_whole_numbers_accept_exponents_and_refuse_fractions() -> None:
    from lathe_env.cli import build_parser

    ns = build_parser().parse_args(["train", "--timesteps", "1e4", "--seed", "2_000"])
    assert (ns.timesteps, ns.seed) == (10_000, 2000)
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args(["train", "--timesteps", "1.5e0"])
    assert exc.value.code == 2


def test_choices_are_shown_in_help(capsys: pytest.CaptureFixture[str]) -> None:
    from lathe_env.cli import build_parser

    cases = (
        (["train", "--help"], "{ppo,sac,td3,a2c,recurrentppo,tqc,crossq}"),
        (["train", "--help"], "{sb3,sbx}"),
        (["train", "--help"], "{rms,machinist}"),
        (["sweep", "--help"], "{sac,td3,ppo,recurrentppo,pid}"),
        (["tune-pid", "--help"], "{optuna,de}"),
    )
    for argv, shown in cases:
        with pytest.raises(SystemExit):
            build_parser().parse_args(argv)
        assert shown in capsys.readouterr().out


def test_progress_bars_only_on_a_terminal() -> None:
    from lathe_env.cli.common import show_progress

    assert show_progress(None) is sys.stderr.isatty()  # under pytest: not a terminal, so no bar in the log
    assert show_progress(True) and not show_progress(False)


def test_your_own_policy_is_scored_beside_passive_pid_and_lqg(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # module:attr: a hand-written controller (here the valve held shut, so it must score exactly as passive)
    (tmp_path / "my_controller.py").write_text(
        "import numpy as np\n\n"
        "class Shut:\n"
        "    def predict(self, observation, state=None, episode_start=None, deterministic=True):\n"
        "        return np.zeros((np.asarray(observation).shape[0], 1), np.float32), state\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    out = tmp_path / "out"
    assert main(["evaluate", "--policy", "my_controller:Shut", "--reduced", "--out", str(out)]) == 0
    rows = table_rows(capsys.readouterr().out)
    assert {"passive", "pid", "lqg", "Shut"} <= set(rows)
    assert rows["Shut"][1:3] == rows["passive"][1:3]  # RMS and peak: the same runs
    assert rows["passive"][-2] == "reference"
    assert rows["lqg"][-1] == "reference"  # the better baseline on these runs (lower steady RMS)
    assert (out / "eval_Shut.csv").is_file()


@pytest.mark.parametrize(
    ("spec", "message"),
    [("no_such_module_xyz:P", "cannot import"), ("json:NoSuchThing", "has no attribute"), ("math:pi", "not a class")],
)
def test_bad_module_policies_are_one_line(spec: str, message: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["evaluate", "--policy", spec, "--reduced", "--out", "/nonexistent/never-written"]) == 2
    assert message in capsys.readouterr().err


def test_evaluate_writes_to_runs_by_default() -> None:
    from lathe_env.cli.evaluate import EvaluateArgs

    assert EvaluateArgs(policy="pid").out == "runs/evaluate"  # not the tracked results/ folder


def test_a_bare_model_scores_with_its_env_options_given(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    src = ROOT / "models" / "sac_TurningRandom-v0_seed0.zip"
    bare = tmp_path / src.name
    bare.write_bytes(src.read_bytes())
    kwargs = json.loads(src.with_suffix(".json").read_text())["env_kwargs"]
    args = ["evaluate", "--policy", str(bare), "--reduced", "--out", str(tmp_path / "out")]
    assert main(args) == 2
    assert "--env-kwargs" in capsys.readouterr().err  # the line says what to pass
    # --env-kwargs alone is on the recommended rig (v2), where this v0 model's observations do not fit
    assert main([*args, "--env-kwargs", json.dumps(kwargs)]) == 2
    assert "rig version 2" in capsys.readouterr().err
    assert main([*args, "--env", "lathe_env/Turning-v0", "--env-kwargs", json.dumps(kwargs)]) == 0
    err = capsys.readouterr().err
    assert "warning:" in err and "--vecnormalize" in err  # a bare model may have been trained normalised
    assert main([*args, "--env-kwargs", "{history: 3}"]) == 2
    assert "--env-kwargs: not JSON" in capsys.readouterr().err


def test_evaluate_on_v1(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("agents.pid")
    assert main(["evaluate", "--policy", "pid", "--version", "1", "--reduced", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    # the reduced protocol at two positions along the bar on v1: 8 runs, and the table by position
    assert "CascadePID(default_params(1))" in out and "| passive | 8 |" in out
    assert "| policy | 100 mm: RMS [um], no chatter | 500 mm: RMS [um], no chatter |" in out
    # a policy's own version wins; a contradicting --version is refused in one line
    spec = ["--policy", "lathe_env.evaluation:PassivePolicy", "--env-kwargs", '{"version": 1}', "--version", "0"]
    assert main(["evaluate", *spec, "--reduced", "--out", str(tmp_path)]) == 2
    assert "--env-kwargs asks for rig version 1, --version 0" in capsys.readouterr().err
    assert main(["evaluate", "--policy", "pid", "--version", "4", "--reduced", "--out", str(tmp_path)]) == 2


def test_scoring_a_model_runs_torch_on_one_thread_unless_told(monkeypatch: pytest.MonkeyPatch) -> None:
    """torch's default threads fight the simulation's for the cores: a command that loads a model sets one thread,
    or what LATHE_ENV_TORCH_THREADS (else OMP_NUM_THREADS) says; a bad value is one line naming the variable."""
    import torch

    from lathe_env.cli.common import CLIError, load_policy, set_torch_threads

    before = torch.get_num_threads()
    try:
        monkeypatch.delenv("LATHE_ENV_TORCH_THREADS", raising=False)
        monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
        torch.set_num_threads(2)
        load_policy(str(ROOT / "models" / "sac_TurningRandom-v0_seed0.zip"))
        assert torch.get_num_threads() == 1
        monkeypatch.setenv("LATHE_ENV_TORCH_THREADS", "2")
        assert set_torch_threads() == 2 and torch.get_num_threads() == 2
        monkeypatch.setenv("LATHE_ENV_TORCH_THREADS", "two")
        with pytest.raises(CLIError, match="LATHE_ENV_TORCH_THREADS"):
            set_torch_threads()
    finally:
        torch.set_num_threads(before)


def test_a_command_runs_blas_on_one_thread_unless_told(monkeypatch: pytest.MonkeyPatch) -> None:
    """numpy's BLAS threads fight numba's for the cores: every command sets one, or what OPENBLAS_NUM_THREADS
    (else OMP_NUM_THREADS) says, read back from the BLAS library itself; a bad value is one line naming it."""
    from threadpoolctl import threadpool_info, threadpool_limits

    from lathe_env.cli.common import CLIError, limit_blas_threads

    def blas_threads() -> set[int]:
        return {i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"}

    with threadpool_limits(limits=None):  # restores the threads this process had
        monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
        monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
        threadpool_limits(limits=2, user_api="blas")
        assert limit_blas_threads() == 1 and blas_threads() == {1}
        monkeypatch.setenv("OMP_NUM_THREADS", "2")
        assert limit_blas_threads() == 2 and blas_threads() == {2}
        monkeypatch.setenv("OPENBLAS_NUM_THREADS", "0")
        with pytest.raises(CLIError, match="OPENBLAS_NUM_THREADS"):
            limit_blas_threads()


def test_your_own_policy_may_say_what_it_observes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """A module:attr policy with its own ``env_kwargs`` is scored with them (no flag needed); a flag that asks for
    other observations is refused in one line."""
    (tmp_path / "own_kw.py").write_text(
        "import numpy as np\n\n"
        "class Hist8:\n"
        "    env_kwargs = {'version': 2, 'history': 8}\n\n"
        "    def predict(self, observation, state=None, episode_start=None, deterministic=True):\n"
        "        assert observation.shape[1] == 32, observation.shape  # 4 channels x 8 steps\n"
        "        return np.zeros((observation.shape[0], 1), np.float32), state\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    args = ["evaluate", "--policy", "own_kw:Hist8", "--reduced", "--out", str(tmp_path / "out")]
    assert main(args) == 0
    assert "scoring Hist8 on rig version 2" in capsys.readouterr().out
    assert main([*args, "--env-kwargs", '{"history": 4}']) == 2
    assert "history = 4 contradicts the policy's own history = 8" in capsys.readouterr().err
