"""``python train.py benchmark`` and ``robustness`` through ``main([...])`` on the reduced protocol, and the tables
of :mod:`lathe_env.evaluation.tables` they write."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import pytest
from conftest import read_csv, table_rows

from lathe_env.cli import main
from lathe_env.cli.common import REDUCED_PROTOCOL
from lathe_env.evaluation import METRICS, EvalResult
from lathe_env.evaluation.tables import TABLE_METRICS, protocol_text, runs_csv, seed_groups, seed_table, summary_table

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
BENCH_FILES = {"benchmark.md", "benchmark_runs.csv.gz", "fig8.png", "benchmark_bars.png"}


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
    runs = read_csv(out / "benchmark_runs.csv.gz")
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
    assert list(csv.DictReader(lines))[1]["rms_um"] == "2"  # a real number to 6 significant digits
    res.runs[0]["rms_um"] = 1 / 3
    assert next(iter(csv.DictReader(runs_csv(res.runs).splitlines())))["rms_um"] == "0.333333"


def test_protocol_text_describes_the_grid() -> None:
    text = protocol_text(REDUCED_PROTOCOL, reduced=True)
    assert "the same 4 runs" in text and "1300, 1900 rpm" in text and "0.3 s" in text
    assert "reduced protocol" in text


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
    assert "--version must be one of 0, 1, 2, got 3" in err and len(err.strip().splitlines()) == 1
    assert not any(tmp_path.iterdir())


def test_robustness_runs_every_policy_on_every_variation_and_the_held_out_grid(tmp_path: Path) -> None:
    """``robustness --reduced``: one row per policy (passive, pid, lqg: no models in an empty folder), one column per
    plant error, the held-out grid's table, and every run in the CSV tagged by grid and variation."""
    from lathe_env.evaluation import ROBUSTNESS_V0

    models = tmp_path / "models"
    models.mkdir()
    out = tmp_path / "out"
    assert main(["robustness", "--reduced", "--out", str(out), "--models", str(models)]) == 0
    assert {p.name for p in out.iterdir()} == {"robustness.md", "robustness_runs.csv.gz"}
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
    runs = read_csv(out / "robustness_runs.csv.gz")
    assert {r["policy"] for r in runs} == {"passive", "pid", "lqg"}
    rob = [r for r in runs if r["grid"] == "robustness"]
    assert len(rob) == 3 * 4 * len(ROBUSTNESS_V0)
    held = [r for r in runs if r["grid"] == "held-out"]
    assert held and all(not 1200.0 <= float(r["rpm"]) <= 2000.0 for r in held)


def test_changes_read_as_percentages_and_large_ones_as_factors() -> None:
    from lathe_env.evaluation.tables import _change

    assert _change(0.2) == "-80.0 %" and _change(3.5) == "+250.0 %"
    assert _change(15.04) == "x15" and _change(2243.4) == "x2243"
    assert _change(float("nan")) == "n/a"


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
