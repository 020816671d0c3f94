"""The commands around the baselines through ``main([...])``: ``tune-pid``, ``lobes``, ``valve-sweep``,
``rig-report``, ``tune-lqg`` and ``response``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from conftest import table_rows

from lathe_env.cli import main

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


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


def test_tune_pid_never_replaces_a_gains_file_without_force(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    shipped = tmp_path / "pid_gains.json"
    shipped.write_text('{"kept": true}')
    assert main(["tune-pid", "--method", "de", "--trials", "1", "--out", str(shipped)]) == 2
    assert "pass --force" in capsys.readouterr().err and shipped.read_text() == '{"kept": true}'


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


def test_tune_lqg_never_replaces_a_weights_file_without_force(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    shipped = tmp_path / "lqg_weights.json"
    shipped.write_text('{"kept": true}')
    assert main(["tune-lqg", "--out", str(shipped)]) == 2
    assert "pass --force" in capsys.readouterr().err and shipped.read_text() == '{"kept": true}'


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
