"""train.py through its real entry point ``main([...])`` on the reduced protocol, into temporary folders."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import pytest
from conftest import load_script

from lathe_env.evaluation import METRICS, PassivePolicy, evaluate

ROOT = Path(__file__).resolve().parents[1]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
BENCH_FILES = {"benchmark.md", "benchmark_runs.csv", "fig8.png", "benchmark_bars.png"}


train = load_script("train.py", "train")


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
    assert train.main(["evaluate", "--policy", "passive", "--reduced", "--out", str(tmp_path)]) == 0
    assert {p.name for p in tmp_path.iterdir()} == {"eval_passive.csv"}  # no temporary file left behind
    rows = read_csv(tmp_path / "eval_passive.csv")
    assert len(rows) == 4  # 2 speeds x 2 widths of cut x 1 seed
    expected = evaluate(PassivePolicy(), train.REDUCED_PROTOCOL, name="passive").runs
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
        assert train.main(["evaluate", "--policy", "passive", "--reduced", "--out", str(tmp_path / f"r{k}")]) == 0
    a, b = (read_csv(tmp_path / f"r{k}" / "eval_passive.csv") for k in (1, 2))
    assert a == b
    assert (tmp_path / "r1" / "eval_passive.csv").read_bytes() == (tmp_path / "r2" / "eval_passive.csv").read_bytes()


@pytest.mark.parametrize("bad", ["bogus", "PPO", "passive2"])
def test_unknown_policy_exits_2(bad: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    try:
        rc = train.main(["evaluate", "--policy", bad, "--reduced", "--out", str(tmp_path)])
    except SystemExit as exc:  # argparse style is accepted too
        rc = exc.code
    assert rc == 2
    err = capsys.readouterr().err
    assert repr(bad) in err or bad in err
    assert "error" in err
    assert not any(tmp_path.iterdir())


def test_missing_model_file_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    missing = tmp_path / "ppo_missing.zip"
    assert train.main(["evaluate", "--policy", str(missing), "--reduced", "--out", str(tmp_path)]) == 2
    assert "ppo_missing.zip" in capsys.readouterr().err


def test_missing_required_option_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        train.main(["evaluate"])
    assert exc.value.code == 2
    assert "--policy" in capsys.readouterr().err


def test_help_shows_the_field_docstrings(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        train.main(["benchmark", "--help"])
    assert exc.value.code == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "folder searched (recursively) for SB3 model .zip files" in out
    assert "(default: results)" in out
    with pytest.raises(SystemExit):
        train.main(["evaluate", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "'passive' (valve voltage 0)" in out


def test_sb3_model_file(tmp_path: Path) -> None:
    gym = pytest.importorskip("gymnasium")
    sb3 = pytest.importorskip("stable_baselines3")
    model = sb3.PPO("MlpPolicy", gym.make("lathe_env/Turning-v0"), n_steps=64, batch_size=32, seed=0)
    model.learn(total_timesteps=64)
    path = tmp_path / "ppo_test.zip"
    model.save(path)
    out = tmp_path / "out"
    assert train.main(["evaluate", "--policy", str(path), "--reduced", "--out", str(out)]) == 0
    rows = read_csv(out / "eval_ppo_test.csv")
    assert len(rows) == 4
    assert {r["policy"] for r in rows} == {"ppo_test"}
    # without an algorithm prefix the loader tries PPO, SAC, TD3 in turn
    anon = tmp_path / "mymodel.zip"
    anon.write_bytes(path.read_bytes())
    assert train.main(["evaluate", "--policy", str(anon), "--reduced", "--out", str(out)]) == 0
    assert read_csv(out / "eval_mymodel.csv") == [{**r, "policy": "mymodel"} for r in rows]


# ------------------------------------------------------------------------------------------------- benchmark
@pytest.fixture(scope="module")
def bench(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    root = tmp_path_factory.mktemp("bench")
    models = root / "models"
    models.mkdir()
    out = root / "out"
    rc = train.main(["benchmark", "--reduced", "--out", str(out), "--models", str(models)])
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
    assert rows["passive"][-1] == "reference"
    assert "python train.py benchmark --reduced" in md  # the command that produced it
    assert "1300, 1900 rpm" in md and "0.3 s" in md  # the protocol
    runs = read_csv(out / "benchmark_runs.csv")
    assert sum(r["policy"] == "passive" for r in runs) == 4
    assert len(runs) == 4 * len({r["policy"] for r in runs})

    pytest.importorskip("agents.pid")
    assert "pid" in rows
    assert rows["pid"][0] == "4"
    assert rows["pid"][-1].endswith("%")
    assert sum(r["policy"] == "pid" for r in runs) == 4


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
    assert train.main(["tune-pid", "--method", "de", "--trials", "7", "--seed", "3", "--out", str(out)]) == 0
    assert calls == [{"n_trials": 7, "seed": 3, "out": str(out), "progress": True}]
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
    assert train.main(["tune-pid", "--trials", "5", "--seed", "2", "--out", str(out)]) == 0
    (cfg,) = seen
    assert (cfg.algo, cfg.trials, cfg.seed, cfg.gains_out, cfg.study) == ("pid", 5, 2, str(out), "tune-pid_seed2")
    assert "| kp_a |" in capsys.readouterr().out
    assert train.main(["tune-pid", "--method", "newton"]) == 2
    assert train.main(["tune-pid", "--method", "de", "--storage", "sqlite:///x.db"]) == 2


def test_lobes_writes_diagram_and_gain(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = train.main(["lobes", "--out", str(tmp_path), "--n-rpm", "41"])
    assert code == 0
    assert (tmp_path / "lobes_pid.png").read_bytes()[:8] == PNG_MAGIC
    out = capsys.readouterr().out
    gain = float(out.split("stability gain (min over 1200-2000 rpm, PID / passive):")[1].split()[0])
    assert gain > 1.5  # the goal for the tuned PID
    rows = table_rows(out)
    assert float(rows["1600"][1]) > float(rows["1600"][0])  # PID limit above the passive one there


def test_lobes_rejects_bad_range(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert train.main(["lobes", "--out", str(tmp_path), "--rpm-min", "2000", "--rpm-max", "1000"]) == 2
    assert "rpm-min" in capsys.readouterr().err


def test_valve_sweep_runs_and_reports(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = train.main(["valve-sweep", "--out", str(tmp_path), "--freqs", "150,300", "--trials", "2"])
    assert code == 0
    assert (tmp_path / "valve_sweep.png").read_bytes()[:8] == PNG_MAGIC
    rows = table_rows((tmp_path / "valve_sweep.md").read_text())
    assert {"150", "300"} <= set(rows)
    assert all(float(rows[f][0]) > 0 for f in ("150", "300"))


@pytest.mark.parametrize("freqs", ["abc", "-5", ""])
def test_valve_sweep_rejects_bad_freqs(freqs: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert train.main(["valve-sweep", "--out", str(tmp_path), "--freqs", freqs]) == 2
    assert "--freqs" in capsys.readouterr().err
