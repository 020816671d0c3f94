"""Smoke test of bench/throughput.py: one quick run writes one well-formed table (timings are never asserted)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from conftest import load_script

import lathe_env


def _number(cell: str) -> float:
    """A numeric cell of the table ("84,425", "0.495x", "5.99e-08") as a float."""
    return float(cell.replace(",", "").removesuffix("x"))


@pytest.fixture(scope="module")
def table(tmp_path_factory: pytest.TempPathFactory) -> tuple[str, dict[str, list[str]], Path]:
    out = tmp_path_factory.mktemp("bench") / "x.md"
    bench = load_script("bench/throughput.py", "bench_throughput")
    assert bench.main(["--quick", "--skip-sb3", "--skip-jitcdde", "--out", str(out)]) == 0
    text = out.read_text(encoding="utf-8")
    lines = [ln for ln in text.splitlines() if ln.startswith("|")]
    rows = {}
    for ln in lines[2:]:  # after the column names and the rule
        cells = [c.strip() for c in ln.strip("|").split("|")]
        assert len(cells) == 6, ln
        assert cells[0] not in rows, f"duplicate row {cells[0]!r}"
        rows[cells[0]] = cells[1:]
    assert [c.strip() for c in lines[0].strip("|").split("|")][:5] == [
        "measurement",
        "ours",
        "reference",
        "ratio",
        "target",
    ]
    return text, rows, out


def _find(rows: dict[str, list[str]], *parts: str) -> list[str]:
    hits = [v for k, v in rows.items() if all(p in k for p in parts)]
    assert len(hits) == 1, (parts, list(rows))
    return hits[0]


def test_header_and_single_file(table) -> None:
    text, _, out = table
    assert "numba threads:" in text and "date:" in text
    assert text.count("| measurement") == 1  # one table
    assert list(out.parent.iterdir()) == [out]  # the temporary file was renamed, not left behind


@pytest.mark.parametrize(
    ("parts", "has_target"),
    [
        (("single env steps/s", "vs CartPole-v1"), True),
        (("reset [ms]",), False),
        (("vector env-steps/s", "N=1,", "vs CartPole"), False),
        (("vector env-steps/s", "N=16,", "vs CartPole"), False),
        (("vector env-steps/s", "N=256,", "on 1 thread vs CartPole"), True),
        (("vector env-steps/s", "N=256,", "all threads (automatic kernel choice) vs CartPole"), False),
        (("vector env-steps/s", "N=256,", "what the other threads add"), False),
        (("vector env-steps/s", "N=256,", "every core busy", "vs serial kernel"), True),
        (("vector env-steps/s", "N=1024,", "vs CartPole"), False),
        (("rel. L2 error", "steady"), True),
        (("rel. L2 error", "entry"), True),
    ],
)
def test_rows_with_reference(table, parts: tuple[str, ...], has_target: bool) -> None:
    _, rows, _ = table
    ours, ref, ratio, target, status = _find(rows, *parts)
    o, r, q = _number(ours), _number(ref), _number(ratio)
    assert all(math.isfinite(v) and v > 0 for v in (o, r, q))
    assert q == pytest.approx(o / r, rel=0.02)  # the ratio is ours / reference (to the printed digits)
    if has_target:
        assert target != "-" and status in ("PASS", "MISS")
    else:
        assert status == "info"


@pytest.mark.parametrize("parts", [("single env steps/s", "absolute"), ("vector env-steps/s", "N=256,", "absolute")])
def test_absolute_targets(table, parts: tuple[str, ...]) -> None:
    _, rows, _ = table
    ours, _, _, target, status = _find(rows, *parts)
    assert _number(ours) > 0 and target.startswith(">= ") and status in ("PASS", "MISS")
    assert _number(target.removeprefix(">= ")) > 0


@pytest.mark.parametrize("n", [1, 16, 256, 1024])
def test_vector_rows_at_each_n(table, n: int) -> None:
    _, rows, _ = table
    sim = _find(rows, "lathe s per wall s", f"N={n},")
    assert _number(sim[0]) > 0
    mem = _find(rows, "peak memory per env", f"N={n},")
    assert _number(mem[0]) > 0 and _number(mem[1]) > 0
    # the lathe seconds are those of the env as it runs by default (all threads, the automatic kernel choice)
    parts = ("all threads", "vs CartPole") if n == 256 else ("vs CartPole",)
    rate = _number(_find(rows, "vector env-steps/s", f"N={n},", *parts)[0])
    dt = lathe_env.default_params().sim.dt_control
    assert _number(sim[0]) == pytest.approx(rate * dt, rel=0.02)  # env-steps/s x the control period


def test_skipped_sections_say_so(table) -> None:
    _, rows, _ = table
    assert _find(rows, "jitcdde")[-1] == "skipped (--skip-jitcdde)"
    assert _find(rows, "PPO")[-1] == "skipped (--skip-sb3)"
