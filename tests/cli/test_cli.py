"""The command line (:mod:`lathe_env.cli`) through its real entry point ``main([...])`` on the reduced protocol,
into temporary folders; the documented ``python train.py`` shim and the ``lathe-env`` console script; the tables of
:mod:`lathe_env.evaluation.tables`."""

from __future__ import annotations

import csv
import importlib
import json
import subprocess
import sys
import tomllib
from pathlib import Path
from typing import Any

import pytest
from conftest import load_script

from lathe_env.cli import main
from lathe_env.cli.common import REDUCED_PROTOCOL
from lathe_env.evaluation import METRICS, EvalResult, PassivePolicy, evaluate
from lathe_env.evaluation.tables import TABLE_METRICS, protocol_text, runs_csv, seed_groups, seed_table, summary_table

ROOT = Path(__file__).resolve().parents[2]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
BENCH_FILES = {"benchmark.md", "benchmark_runs.csv", "fig8.png", "benchmark_bars.png"}
DEMO_FILES = {"lobes_passive.png", "fig8_passive.png", "summary.md"}


def read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def table_rows(md: str) -> dict[str, list[str]]:
    """The rows of the Markdown tables in ``md`` by their first cell."""
    rows = {}
    for line in md.splitlines():
        if line.startswith("| ") and not line.startswith("|---"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            rows[cells[0]] = cells[1:]
    return rows


# -------------------------------------------------------------------------------------------------- evaluate
def test_evaluate_passive_writes_csv(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["evaluate", "--policy", "passive", "--reduced", "--out", str(tmp_path)]) == 0
    assert {p.name for p in tmp_path.iterdir()} == {"eval_passive.csv"}  # no temporary file left behind
    rows = read_csv(tmp_path / "eval_passive.csv")
    assert len(rows) == 4  # 2 speeds x 2 widths of cut x 1 seed
    expected = evaluate(PassivePolicy(), REDUCED_PROTOCOL, name="passive").runs
    assert list(rows[0]) == list(expected[0])  # every key of EvalResult.runs, in order
    assert {"policy", "rpm", "b_ratio", "b0", "b_lim", "seed", *METRICS, "chatter"} <= set(rows[0])
    for row, run in zip(rows, expected, strict=True):
        assert row["policy"] == "passive"
        for key in ("rpm", "b0", *METRICS):
            assert float(row[key]) == run[key]  # written at full precision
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


def test_missing_model_file_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    missing = tmp_path / "ppo_missing.zip"
    assert main(["evaluate", "--policy", str(missing), "--reduced", "--out", str(tmp_path)]) == 2
    assert "ppo_missing.zip" in capsys.readouterr().err


def test_missing_required_option_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["evaluate"])
    assert exc.value.code == 2
    assert "--policy" in capsys.readouterr().err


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
    assert "no model record (ppo_test.json)" in capsys.readouterr().err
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


# ------------------------------------------------------------------------------------------------- benchmark
@pytest.fixture(scope="module")
def bench(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    root = tmp_path_factory.mktemp("bench")
    models = root / "models"
    models.mkdir()
    out = root / "out"
    rc = main(["benchmark", "--reduced", "--out", str(out), "--models", str(models)])
    return {"rc": rc, "out": out}


def test_benchmark_writes_its_files(bench: dict[str, Any]) -> None:
    out: Path = bench["out"]
    assert bench["rc"] == 0
    assert {p.name for p in out.iterdir()} == BENCH_FILES  # and no temporary file left behind
    for name in ("fig8.png", "benchmark_bars.png"):
        data = (out / name).read_bytes()
        assert data[:8] == PNG_MAGIC, name
        assert len(data) > 10_000, name


def test_benchmark_table_and_runs(bench: dict[str, Any]) -> None:
    out: Path = bench["out"]
    md = (out / "benchmark.md").read_text(encoding="utf-8")
    rows = table_rows(md)
    assert "passive" in rows
    assert rows["passive"][0] == "4"  # runs
    assert rows["passive"][-2] == "reference"  # RMS vs passive, then RMS vs the best baseline
    assert "python train.py benchmark --reduced" in md  # the command that produced it
    assert "1300, 1900 rpm" in md and "0.3 s" in md  # the protocol
    runs = read_csv(out / "benchmark_runs.csv")
    assert sum(r["policy"] == "passive" for r in runs) == 4
    assert len(runs) == 4 * len({r["policy"] for r in runs})

    pytest.importorskip("agents.pid")
    assert "pid" in rows
    assert rows["pid"][0] == "4"
    assert rows["pid"][-2].endswith("%")
    assert sum(r["policy"] == "pid" for r in runs) == 4
    # the LQG is scored too, and the better of the two baselines (lower mean steady RMS) is the last reference
    assert "lqg" in rows and sum(r["policy"] == "lqg" for r in runs) == 4
    rms = {name: float(rows[name][2].split(" ± ")[0]) for name in ("pid", "lqg")}
    best = min(rms, key=lambda k: rms[k])
    assert rows[best][-1] == "reference"
    assert f"RMS vs {best}" in md


def test_tune_pid_calls_the_tuner(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pid = pytest.importorskip("agents.pid")
    calls: list[dict[str, Any]] = []

    def fake_tune(**kwargs: Any) -> Any:
        calls.append(kwargs)
        return pid.PIDGains()

    monkeypatch.setattr(pid, "tune", fake_tune)
    out = tmp_path / "gains.json"
    assert main(["tune-pid", "--method", "de", "--trials", "7", "--seed", "3", "--out", str(out)]) == 0
    assert calls == [{"n_trials": 7, "seed": 3, "out": str(out), "progress": False}]  # no terminal under pytest: no bar
    printed = capsys.readouterr().out
    for name in pid.PIDGains.__dataclass_fields__:
        assert f"| {name} |" in printed


def test_tune_pid_is_a_sweep_by_default(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pid = pytest.importorskip("agents.pid")
    sweep = pytest.importorskip("agents.sweep")
    seen: list[Any] = []

    def fake_run_sweep(cfg: Any, command: str = "") -> Any:
        seen.append(cfg)
        pid.PIDGains().save(cfg.gains_out, {})
        return None

    monkeypatch.setattr(sweep, "run_sweep", fake_run_sweep)
    out = tmp_path / "gains.json"
    assert main(["tune-pid", "--trials", "5", "--seed", "2", "--out", str(out)]) == 0
    (cfg,) = seen
    assert (cfg.algo, cfg.trials, cfg.seed, cfg.gains_out, cfg.study) == ("pid", 5, 2, str(out), "tune-pid_seed2")
    assert "| kp_a |" in capsys.readouterr().out
    assert main(["tune-pid", "--method", "newton"]) == 2
    assert main(["tune-pid", "--method", "de", "--storage", "sqlite:///x.db"]) == 2


def test_lobes_writes_diagram_and_gain(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["lobes", "--out", str(tmp_path), "--n-rpm", "41"])
    assert code == 0
    assert (tmp_path / "lobes_pid.png").read_bytes()[:8] == PNG_MAGIC
    out = capsys.readouterr().out
    gain = float(out.split("stability gain (min over 1200-2000 rpm, PID / passive):")[1].split()[0])
    assert gain > 1.5  # the goal for the tuned PID
    rows = table_rows(out)
    assert float(rows["1600"][1]) > float(rows["1600"][0])  # PID limit above the passive one there


def test_lobes_rejects_bad_range(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["lobes", "--out", str(tmp_path), "--rpm-min", "2000", "--rpm-max", "1000"]) == 2
    assert "rpm-min" in capsys.readouterr().err


def test_valve_sweep_runs_and_reports(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["valve-sweep", "--out", str(tmp_path), "--freqs", "150,300", "--trials", "2"])
    assert code == 0
    assert (tmp_path / "valve_sweep.png").read_bytes()[:8] == PNG_MAGIC
    rows = table_rows((tmp_path / "valve_sweep.md").read_text())
    assert {"150", "300"} <= set(rows)
    assert all(float(rows[f][0]) > 0 for f in ("150", "300"))


@pytest.mark.parametrize("freqs", ["abc", "-5", ""])
def test_valve_sweep_rejects_bad_freqs(freqs: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["valve-sweep", "--out", str(tmp_path), "--freqs", freqs]) == 2
    assert "--freqs" in capsys.readouterr().err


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


# ---------------------------------------------------------------------------------------------------- tables
def fake_result(name: str, rms_um: list[float], chatter: list[bool]) -> EvalResult:
    """An EvalResult with the given RMS and chatter flags; the other metrics 0.5 (mean) ± 0 (std)."""
    runs = [
        {"policy": name, "rpm": 1500.0, **{m: 0.5 for m in METRICS}, "rms_um": r, "chatter": c}
        for r, c in zip(rms_um, chatter, strict=True)
    ]
    return EvalResult(name, runs)


def test_summary_table_header_and_numbers() -> None:
    passive = fake_result("passive", [2.0, 4.0], [True, True])
    pid = fake_result("pid", [0.3, 0.9], [False, True])
    md = summary_table([passive, pid], reference=passive)
    header = md.splitlines()[0]
    assert header == "| " + " | ".join(["policy", "runs", *(h for _, h, _ in TABLE_METRICS)]) + (
        " | no chatter | RMS vs passive |"
    )
    rows = table_rows(md)
    assert rows["passive"][0] == "2" and rows["passive"][-1] == "reference"
    assert rows["passive"][1] == "3.00 ± 1.00"  # mean ± std of 2 and 4, 2 decimals
    assert rows["pid"][1] == f"{0.6:.3f} ± {0.3:.3f}"  # below 1: three significant digits
    assert rows["pid"][-2] == "50.0 %"  # one of two runs without chatter
    assert rows["pid"][-1] == f"{100 * (0.6 / 3.0 - 1):+.1f} %"  # -80.0 %
    # the reference column is named after the reference
    assert summary_table([passive, pid], reference=pid).splitlines()[0].endswith("| RMS vs pid |")
    assert "RMS vs" not in summary_table([pid])


def test_seed_table_groups_the_training_seeds() -> None:
    pid = fake_result("pid", [0.5, 0.5], [False, False])
    seeds = [fake_result(f"sac_X_seed{k}", [r, r], [False, False]) for k, r in enumerate((0.1, 0.3))]
    assert list(seed_groups([pid, *seeds])) == ["sac_X"]
    md = seed_table([pid, *seeds], pid)
    assert md.splitlines()[0].startswith("| policy | seeds | RMS [um] |") and "RMS vs pid" in md
    row = table_rows(md)["sac_X"]
    assert row[0] == "2"
    assert row[1] == f"{0.2:.3f} ± {0.1:.3f}"  # mean and std over the seeds of the seeds' mean RMS
    assert row[4] == f"{100 * (0.2 / 0.5 - 1):+.1f} %"
    # nanometre-level models keep 3 significant digits (a residual on the LQG: 0.003 ± 0.000 says nothing)
    small = [fake_result(f"td3_Y_seed{k}", [r, r], [False, False]) for k, r in enumerate((0.0027, 0.0029))]
    row = table_rows(seed_table([pid, *small], pid))["td3_Y"]
    assert row[1] == "0.00280 ± 0.00010"


def test_runs_csv_keeps_every_key_in_order() -> None:
    res = fake_result("passive", [1.0, 2.0], [True, False])
    lines = runs_csv(res.runs).splitlines()
    assert lines[0].split(",") == list(res.runs[0])
    assert len(lines) == 3
    assert list(csv.DictReader(lines))[1]["rms_um"] == "2.0"  # full precision (repr of the float)


def test_protocol_text_describes_the_grid() -> None:
    text = protocol_text(REDUCED_PROTOCOL, reduced=True)
    assert "the same 4 runs" in text and "1300, 1900 rpm" in text and "0.3 s" in text
    assert "reduced protocol" in text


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
        (["train", "--help"], "{ppo,sac,td3,a2c,recurrentppo}"),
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
    assert main([*args, "--env-kwargs", json.dumps(kwargs)]) == 0
    assert main([*args, "--env-kwargs", "{history: 3}"]) == 2
    assert "--env-kwargs: not JSON" in capsys.readouterr().err


def test_tune_pid_never_replaces_a_gains_file_without_force(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    shipped = tmp_path / "pid_gains.json"
    shipped.write_text('{"kept": true}')
    assert main(["tune-pid", "--method", "de", "--trials", "1", "--out", str(shipped)]) == 2
    assert "pass --force" in capsys.readouterr().err and shipped.read_text() == '{"kept": true}'


# ---------------------------------------------------------------------------------------- the realistic rig
def test_benchmark_on_v1_scores_the_v1_pid_and_skips_v0_models(tmp_path: Path) -> None:
    pytest.importorskip("agents.pid")
    models = tmp_path / "models"
    models.mkdir()
    out = tmp_path / "out"
    assert main(["benchmark", "--version", "1", "--reduced", "--out", str(out), "--models", str(models)]) == 0
    md = (out / "benchmark.md").read_text(encoding="utf-8")
    assert md.startswith("# Benchmark: active chatter suppression on lathe_env/Turning-v1")
    assert "`lathe_env/Turning-v1` physics" in md and "one control period of latency" in md
    assert "agents/pid_gains_v1.json" in md and "CascadePID(default_params(1))" in md
    rows = table_rows(md.split("**Along the bar**")[0])  # the summary table (the table by position follows)
    assert "| policy | 100 mm: RMS [um], no chatter | 500 mm: RMS [um], no chatter |" in md
    assert set(rows) >= {"passive", "pid"}
    # the v1 PID works: less vibration than the passive holder on the same runs
    assert float(rows["pid"][1].split()[0]) < float(rows["passive"][1].split()[0])


def test_benchmark_refuses_an_unknown_version(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["benchmark", "--version", "3", "--reduced", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "--version must be 0 or 1, got 3" in err and len(err.strip().splitlines()) == 1
    assert not any(tmp_path.iterdir())


def test_rig_report_writes_the_hardware_levels(tmp_path: Path) -> None:
    pytest.importorskip("agents.pid")
    args = ["rig-report", "--out", str(tmp_path), "--seconds", "0.2", "--bias-seconds", "0.2"]
    assert main(args) == 0
    md = (tmp_path / "rig_report.md").read_text(encoding="utf-8")
    for heading in ("Hardware levels", "null bias", "Analytic stability gain", "What each nonideality costs"):
        assert heading in md
    rows = table_rows(md)
    assert "v1" in rows and "all (Turning-v1 default)" in rows
    assert main(["rig-report", "--out", str(tmp_path), "--seconds", "0"]) == 2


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
    assert "was made for rig version 1" in capsys.readouterr().err
    assert main(["evaluate", "--policy", "pid", "--version", "4", "--reduced", "--out", str(tmp_path)]) == 2


def test_robustness_runs_every_policy_on_every_variation_and_the_held_out_grid(tmp_path: Path) -> None:
    """``robustness --reduced``: one row per policy (passive, pid, lqg: no models in an empty folder), one column per
    plant error, the held-out grid's table, and every run in the CSV tagged by grid and variation."""
    from lathe_env.evaluation import ROBUSTNESS_V0

    models = tmp_path / "models"
    models.mkdir()
    out = tmp_path / "out"
    assert main(["robustness", "--reduced", "--out", str(out), "--models", str(models)]) == 0
    assert {p.name for p in out.iterdir()} == {"robustness.md", "robustness_runs.csv"}
    md = (out / "robustness.md").read_text(encoding="utf-8")
    for v in ROBUSTNESS_V0:
        assert (
            f"| {v.name} "
            in md.splitlines()[
                md.splitlines().index(next(x for x in md.splitlines() if x.startswith("| policy | nominal")))
            ]
        )
    # the stability gain per start and its worst, one row per policy
    gain_rows = [x for x in md.splitlines() if x.startswith("| passive |") or x.startswith("| lqg |")][:2]
    assert "| policy | 1 um kick | 10 um kick | 50 um kick | from entry | worst |" in md
    worst = [float(c.strip().lstrip(">= ")) for c in (r.split("|")[-2] for r in gain_rows)]
    assert worst[0] < worst[1]  # the passive holder's gain is below the LQG's
    runs = read_csv(out / "robustness_runs.csv")
    assert {r["policy"] for r in runs} == {"passive", "pid", "lqg"}
    rob = [r for r in runs if r["grid"] == "robustness"]
    assert len(rob) == 3 * 4 * len(ROBUSTNESS_V0)
    held = [r for r in runs if r["grid"] == "held-out"]
    assert held and all(not 1200.0 <= float(r["rpm"]) <= 2000.0 for r in held)


def test_tune_lqg_never_replaces_a_weights_file_without_force(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    shipped = tmp_path / "lqg_weights.json"
    shipped.write_text('{"kept": true}')
    assert main(["tune-lqg", "--out", str(shipped)]) == 2
    assert "pass --force" in capsys.readouterr().err and shipped.read_text() == '{"kept": true}'


def test_changes_read_as_percentages_and_large_ones_as_factors() -> None:
    from lathe_env.evaluation.tables import _change

    assert _change(0.2) == "-80.0 %" and _change(3.5) == "+250.0 %"
    assert _change(15.04) == "x15" and _change(2243.4) == "x2243"
    assert _change(float("nan")) == "n/a"


def test_response_draws_every_controller_and_reports_what_it_cannot_linearise(tmp_path: Path) -> None:
    """``response``: the PID and the LQG as their own laws, a model as its tangent law (the shipped v0 SAC), a
    model without an equilibrium (the shipped PPO holds a limit cycle) listed, not drawn; the LQG's analytic gain
    above the PID's (as the simulated gains of robustness.md)."""
    pytest.importorskip("agents.pid")
    root = Path(__file__).resolve().parents[2]
    models = tmp_path / "models"
    models.mkdir()
    for stem in ("sac_TurningRandom-v0_seed0", "ppo_TurningRandom-v0_seed0"):
        for ext in (".zip", ".json"):
            (models / f"{stem}{ext}").write_bytes((root / "models" / f"{stem}{ext}").read_bytes())
    out = tmp_path / "out"
    assert main(["response", "--version", "0", "--out", str(out), "--models", str(models)]) == 0
    md = (out / "response.md").read_text(encoding="utf-8")
    rows = table_rows(md)
    assert {"passive", "pid", "lqg", "sac_TurningRandom-v0_seed0"} <= set(rows)
    gain = {name: float(rows[name][-1]) for name in ("passive", "pid", "lqg", "sac_TurningRandom-v0_seed0")}
    assert gain["passive"] == 1.0 and 1.5 < gain["pid"] < gain["lqg"]
    assert gain["sac_TurningRandom-v0_seed0"] > 1.5
    # the LQG's current gain is ~1e-9 V/mA, rounding noise whose digits vary by host: no phase printed for it
    assert rows["lqg"][2] == "< 1e-06" and rows["pid"][2].endswith(" deg")
    assert "ppo_TurningRandom-v0_seed0: still vibrating" in md
    assert (out / "response.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_response_reports_a_tangent_law_that_cannot_hold_the_eliminator(tmp_path: Path) -> None:
    """The shipped TD3 v1 seed 0 damps in simulation, but its tangent law at the noise-free cut has a real pole
    at 1 + 9.4e-6 per step without cutting (a ~53 s divergence that 30 s runs with sensor noise do not show,
    docs/benchmark.md): no analytic limit exists, and the row says so (a traceback before). A residual model on
    the LQG is drawn as the LQG's law plus its network's tangent: seed 0 reads the coil current, which the LQG
    does not, and its analytic gain is the LQG's within 10 % (3.23 against 3.10 at the stop that shipped it)."""
    pytest.importorskip("agents.pid")
    root = Path(__file__).resolve().parents[2]
    models = tmp_path / "models"
    (models / "residual_lqg").mkdir(parents=True)
    for ext in (".zip", ".json"):
        for name in (f"td3_TurningRandom-v1_seed0{ext}", f"residual_lqg/td3_TurningRandom-v1_seed0{ext}"):
            (models / name).write_bytes((root / "models" / name).read_bytes())
    out = tmp_path / "out"
    assert main(["response", "--version", "1", "--out", str(out), "--models", str(models)]) == 0
    rows = table_rows((out / "response.md").read_text(encoding="utf-8"))
    row = rows["td3_TurningRandom-v1_seed0"]
    assert row[-2].startswith("the closed loop is unstable without cutting") and row[-1] == "-"
    res, lqg = rows["residual_lqg/td3_TurningRandom-v1_seed0"], rows["lqg"]
    assert res[0].startswith("LQG + the network's tangent law")
    assert lqg[2] == "< 1e-06" and float(res[2].split()[0]) > 1e-3  # V/mA from the coil current at the peak
    assert abs(float(res[-1]) / float(lqg[-1]) - 1) < 0.1


def test_models_in_a_subfolder_are_named_by_their_path(tmp_path: Path) -> None:
    """Two set-ups of one algorithm and seed (a model at the top and one under a subfolder, same stem) get
    distinct names in the benchmark: the subfolder's by its relative path, whichever sorts first."""
    from lathe_env.cli.benchmark import policies_to_score

    src = Path(__file__).resolve().parents[2] / "models" / "sac_TurningRandom-v0_seed0"
    for folder in (tmp_path, tmp_path / "condition"):
        folder.mkdir(exist_ok=True)
        for suffix in (".zip", ".json"):
            (folder / src.name).with_suffix(suffix).write_bytes(src.with_suffix(suffix).read_bytes())
    names = [lp.name for lp in policies_to_score(tmp_path, version=0)]
    assert names[-2:] == ["condition/sac_TurningRandom-v0_seed0", "sac_TurningRandom-v0_seed0"], names
