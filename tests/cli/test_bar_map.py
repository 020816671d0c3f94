"""``python train.py bar-map`` on a tiny grid: its files, its report's tables, and its one-line errors."""

from __future__ import annotations

from pathlib import Path

import pytest

from lathe_env.cli import main

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
#: 5 positions x 3 speeds (plus the table's two); the pass, where asked, in 90 pieces of 10 mm at 2500 rpm (2.4 s
#: of cutting each: fewer pieces are longer, so slower)
TINY = ["--positions", "5", "--n-rpm", "3", "--speeds", "1500,2000"]


def test_bar_map_without_the_pass(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bar-map", "--out", str(tmp_path), *TINY, "--no-pass"]) == 0
    assert {p.name for p in tmp_path.iterdir()} == {"bar_map.png", "bar_map.md"}  # no temporary file left
    assert (tmp_path / "bar_map.png").read_bytes()[:8] == PNG_MAGIC
    md = (tmp_path / "bar_map.md").read_text(encoding="utf-8")
    assert "`python train.py bar-map --out" in md  # the command line that made it
    header = "| position [mm] | passive 1500 rpm | passive 2000 rpm | PID 1500 rpm | PID 2000 rpm |"
    assert header in md
    rows = [line for line in md.splitlines() if line.startswith("| ") and line.split("|")[1].strip().isdigit()]
    first = [line.split("|")[1].strip() for line in rows]
    assert first[:7] == ["50", "100", "200", "300", "500", "700", "900"]  # the b_lim table at the 7 positions
    for row in rows[:7]:  # 500 mm is on the 5-point grid, the others are solved where they are
        cells = [float(c) for c in row.strip().strip("|").split("|")[1:]]
        assert len(cells) == 4 and all(0.1 < c < 1.5 for c in cells)
    assert "## Whole-bar limit" in md and "| 1500 |" in md
    assert "single_mode_error" in md and "| 900 | -71.3 |" in md  # the single-mode error table
    assert "--no-pass" in md
    out = capsys.readouterr().out
    assert header in out  # the tables are printed too


def test_bar_map_with_a_pass(tmp_path: Path) -> None:
    # on the idealised rig (its single-mode bar), which does not change with the realistic rig's workpiece model
    args = ["bar-map", "--out", str(tmp_path), "--version", "0", *TINY, "--segments", "90", "--pass-rpm", "2500"]
    assert main(args) == 0
    assert {p.name for p in tmp_path.iterdir()} == {"bar_map.png", "bar_pass.png", "bar_map.md"}
    for name in ("bar_map.png", "bar_pass.png"):
        assert (tmp_path / name).read_bytes()[:8] == PNG_MAGIC
    md = (tmp_path / "bar_map.md").read_text(encoding="utf-8")
    assert "## A simulated pass at b0 = 0.3 mm, 2500 rpm" in md
    assert md.count("chatter-free, chatter starts") == 2  # PassResult.summary() of passive and PID
    assert "(90 segments," in md
    assert "# Stability along the bar (Turning-v0)" in md


@pytest.mark.parametrize(
    ("option", "value", "message"),
    [
        ("--positions", "1", "--positions must be a whole number >= 2, got 1"),
        ("--b0-mm", "-1", "--b0-mm must be a depth of cut in (0, 10] mm, got -1.0"),
        ("--n-rpm", "1", "--n-rpm must be a whole number >= 2, got 1"),
        ("--rpm-min", "3000", "need 0 < --rpm-min < --rpm-max, got 3000.0, 2500.0"),
        ("--speeds", "1500,fast", "--speeds must be comma-separated spindle speeds [1/min], got '1500,fast'"),
        ("--pass-rpm", "0", "--pass-rpm must be a spindle speed in (0, 10000] 1/min, got 0.0"),
        ("--segments", "0", "--segments must be a whole number in [1, 450]"),
        ("--version", "3", "--version must be one of 0, 1, 2, got 3"),
    ],
)
def test_bad_options_are_one_line(
    option: str, value: str, message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["bar-map", "--out", str(tmp_path), option, value]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert err.startswith("python train.py bar-map: error: ") and message in err
    assert not any(tmp_path.iterdir())  # refused before anything is computed or written
