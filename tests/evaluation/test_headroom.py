"""Where the steady RMS comes from (:mod:`lathe_env.evaluation.headroom`): a hand-computed table, the identities
on every shipped per-run table (the parts add up to the mean, a run's passive twin is the run of the same
condition, plant error and seed), clear errors, and ``python train.py headroom``."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest

from lathe_env.cli import main
from lathe_env.evaluation.headroom import read_runs, rms_sources, sources_table

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = {
    "v0": [ROOT / "results" / "benchmark_runs.csv.gz", ROOT / "results" / "robustness_runs.csv.gz"],
    "v1": [ROOT / "results" / "v1" / "benchmark_runs.csv.gz", ROOT / "results" / "v1" / "robustness_runs.csv.gz"],
}
FIELDS = ("variation", "policy", "rpm", "b_ratio", "seed", "rms_um", "rms_quiet_um", "chatter")


def _write(path: Path, rows: list[tuple[str, str, float, float, bool]]) -> Path:
    """A per-run table of (variation, policy, rpm, rms_um, chatter) rows (quiet RMS = RMS / 10)."""
    with open(path, "w", encoding="utf-8", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(FIELDS)
        for var, pol, rpm, rms, chat in rows:
            w.writerow([var, pol, rpm, 1.2, 0, rms, rms / 10, chat])
    return path


def test_hand_computed_parts(tmp_path: Path) -> None:
    """Passive 0.1 (survives), 5.0 (chatters), 0.2 (survives, under a plant error of the same rpm); the policy
    0.3, 0.4, 7.0 (chatters): S = {run 1}, U = {run 2}, C = {run 3}; switch bound: silent on run 1 saves 0.2."""
    path = _write(
        tmp_path / "bench_runs.csv",
        [
            ("", "passive", 1200, 0.1, False), ("", "passive", 1400, 5.0, True),
            ("k +20 %", "passive", 1200, 0.2, False),
            ("", "ctl", 1200, 0.3, False), ("", "ctl", 1400, 0.4, False), ("k +20 %", "ctl", 1200, 7.0, True),
        ],
    )  # fmt: skip
    (ctl,) = [s for s in rms_sources(read_runs([path])) if s.policy == "ctl"]
    assert ctl.grid == "bench" and ctl.n == 3 and (ctl.n_S, ctl.n_U, ctl.n_C) == (1, 1, 1)
    assert ctl.mean == pytest.approx(7.7 / 3)
    assert (ctl.part_S, ctl.part_U, ctl.part_C) == pytest.approx((0.1, 0.4 / 3, 7.0 / 3))
    assert ctl.quiet_S == pytest.approx(0.03 / 3)
    assert ctl.switch_bound == pytest.approx((7.7 - 0.2) / 3)


def test_silence_that_costs_is_not_counted(tmp_path: Path) -> None:
    """Where the passive twin's slow entry transient is larger than the policy's RMS, the switch keeps the
    policy: the bound is never above the mean."""
    path = _write(tmp_path / "b.csv", [("", "passive", 1200, 0.5, False), ("", "ctl", 1200, 0.01, False)])
    (ctl,) = [s for s in rms_sources(read_runs([path])) if s.policy == "ctl"]
    assert ctl.switch_bound == pytest.approx(ctl.mean) == pytest.approx(0.01)


@pytest.mark.parametrize("version", ["v0", "v1"])
def test_identities_on_the_shipped_tables(version: str) -> None:
    """Every policy on every grid of the shipped tables: the three parts add up to the mean, the counts to the
    runs, the chatter count is the table's; the passive machine is its own twin (nothing held, no switch)."""
    rows = read_runs(SHIPPED[version])
    sources = rms_sources(rows)
    grids = {s.grid for s in sources}
    assert grids == {"benchmark", "held-out", "robustness"}
    for s in sources:
        runs = [r for r in rows if r["policy"] == s.policy and r["grid"] == s.grid]
        assert s.n == len(runs) == s.n_S + s.n_U + s.n_C
        assert s.part_S + s.part_U + s.part_C == pytest.approx(s.mean, rel=1e-12)
        assert s.n_C == sum(r["chatter"] == "True" for r in runs)
        assert s.switch_bound <= s.mean * (1 + 1e-12)
        if s.policy == "passive":
            assert s.n_U == 0 and s.switch_bound == pytest.approx(s.mean, rel=1e-12)
    # the passive machine's chatter runs on each grid are the runs every controller either holds or chatters in
    passive = {s.grid: s.n_C for s in sources if s.policy == "passive"}
    for s in sources:
        assert s.n_S + s.n_C >= s.n - passive[s.grid]


def test_errors_name_what_is_wrong(tmp_path: Path) -> None:
    """No passive twin, a file that is not a per-run table, a chatter flag that is not a flag."""
    lone = _write(tmp_path / "lone.csv", [("", "ctl", 1200, 0.3, False)])
    with pytest.raises(ValueError, match=r"ctl on lone: no 'passive' run at rpm=1200"):
        rms_sources(read_runs([lone]))
    other = tmp_path / "other.csv"
    other.write_text("a,b\n1,2\n", encoding="utf-8")
    with pytest.raises(ValueError, match=r"other.csv: not a per-run table \(no column policy"):
        read_runs([other])
    bad = _write(tmp_path / "bad.csv", [("", "passive", 1200, 0.1, False), ("", "ctl", 1200, 0.3, False)])
    bad.write_text(bad.read_text(encoding="utf-8").replace("False", "maybe"), encoding="utf-8")
    with pytest.raises(ValueError, match=r"chatter must be True or False, got 'maybe'"):
        rms_sources(read_runs([bad]))
    twice = _write(tmp_path / "twice.csv", [("", "passive", 1200, 0.1, False)])
    with pytest.raises(ValueError, match="two 'passive' runs at"):
        rms_sources(read_runs([twice, twice]))
    nan = _write(tmp_path / "nan.csv", [("", "passive", 1200, math.nan, False), ("", "ctl", 1200, 0.3, False)])
    with pytest.raises(ValueError, match="not a finite number"):
        rms_sources(read_runs([nan]))


def test_table_has_a_row_per_policy_and_grid() -> None:
    sources = rms_sources(read_runs(SHIPPED["v1"]))
    table = sources_table(sources, baseline="lqg")
    lines = table.strip().splitlines()
    assert len(lines) == 2 + len(sources)
    assert "switch bound vs lqg" in lines[0]
    (lqg_bench,) = [ln for ln in lines if ln.startswith("| benchmark | lqg |")]
    assert "+0.0 %" in lqg_bench


def test_cli_writes_the_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = _write(tmp_path / "b_runs.csv", [("", "passive", 1200, 0.1, False), ("", "ctl", 1200, 0.3, False)])
    out = tmp_path / "h" / "headroom.md"
    assert main(["headroom", "--runs", str(path), "--baseline", "ctl", "--out", str(out)]) == 0
    text = out.read_text(encoding="utf-8")
    assert text.startswith("# Where the steady RMS comes from") and "| b | ctl | 1 |" in text
    assert main(["headroom", "--runs", str(path), "--baseline", "lqg", "--out", str(out)]) == 2
    assert "--baseline 'lqg' is not a policy of the tables" in capsys.readouterr().err
    assert main(["headroom", "--runs", str(tmp_path / "missing.csv"), "--out", str(out)]) == 2
    assert "missing.csv" in capsys.readouterr().err
