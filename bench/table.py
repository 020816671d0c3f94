"""The table of ``bench/throughput.py``: :class:`Row` and its cell formats, the sizes of a run (:class:`Budget`),
the header lines (date, machine, versions) and :func:`render`, the markdown text that is printed and written."""

from __future__ import annotations

import datetime
import importlib.metadata
import os
import platform
from collections.abc import Sequence
from dataclasses import dataclass

import numba

from lathe_env.plant.core import PARALLEL_MIN_ENVS


@dataclass(frozen=True)
class Row:
    """One line of the table (all cells already formatted)."""

    measurement: str
    ours: str
    reference: str = "-"
    ratio: str = "-"
    target: str = "-"
    status: str = "info"


def fmt_rate(x: float) -> str:
    """A rate with thousands separators (3 significant digits below 100)."""
    return f"{x:,.0f}" if x >= 100 else f"{x:.3g}"


def fmt_ratio(x: float) -> str:
    """A ratio, ``0.312x`` / ``0.00035x`` / ``21.4x`` / ``1,234x``."""
    return f"{x:.3g}x" if x < 10 else (f"{x:.1f}x" if x < 1000 else f"{x:,.0f}x")


def render(header: list[str], rows: list[Row], notes: list[str]) -> str:
    """The header lines, the markdown table of ``rows`` (columns padded) and the notes, as one text."""
    cols = ("measurement", "ours", "reference", "ratio", "target", "")
    cells = [cols] + [(r.measurement, r.ours, r.reference, r.ratio, r.target, r.status) for r in rows]
    w = [max(len(c[i]) for c in cells) for i in range(len(cols))]
    right = (False, True, True, True, False, False)

    def line(c: Sequence[str]) -> str:
        return "| " + " | ".join(s.rjust(w[i]) if right[i] else s.ljust(w[i]) for i, s in enumerate(c)) + " |"

    rule = "|" + "|".join("-" * (w[i] + 1) + ":" if right[i] else "-" * (w[i] + 2) for i in range(len(cols))) + "|"
    table = [line(cells[0]), rule] + [line(c) for c in cells[1:]]
    return "\n".join([*header, "", *table, "", *notes]) + "\n"


@dataclass(frozen=True)
class Budget:
    """Sizes of the measurements (``--quick`` shrinks all of them)."""

    repeats: int
    single_steps: int
    n_resets: int
    vec_env_steps: int  # env-steps per vector measurement (the step count is this / N, clamped to the two below)
    vec_min_steps: int
    vec_max_steps: int
    mem_steps: int
    jitcdde_s: float  # simulated seconds of the jitcdde comparison
    sb3_timesteps: int
    sb3_repeats: int
    accuracy_s: float


def pass_miss(ok: bool) -> str:
    """``"PASS"`` or ``"MISS"``."""
    return "PASS" if ok else "MISS"


def version(dist: str) -> str:
    """Installed version of the distribution ``dist``, or ``"-"``."""
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return "-"


def header_lines(b: Budget, quick: bool) -> list[str]:
    """Date, machine and versions."""
    try:
        affinity = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        affinity = os.cpu_count() or 0
    load = ", ".join(f"{x:.2f}" for x in os.getloadavg()) if hasattr(os, "getloadavg") else "-"
    versions = ", ".join(
        f"{d} {version(d)}"
        for d in ("lathe_env", "numpy", "numba", "gymnasium", "jitcdde", "stable-baselines3", "torch")
    )
    return [
        "# lathe_env throughput" + (" (--quick: smoke test, figures not meaningful)" if quick else ""),
        "",
        f"- date: {datetime.datetime.now().astimezone().isoformat(timespec='seconds')}",
        f"- machine: {platform.machine()}, {os.cpu_count()} CPUs ({affinity} usable), load average {load}",
        f"- numba threads: {numba.get_num_threads()} (from N >= {PARALLEL_MIN_ENVS} the core picks the faster of its "
        "serial and threaded kernels as it runs); "
        f"BLAS threads: OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}",
        f"- python {platform.python_version()}; {versions}",
        f"- medians of {b.repeats} repeat(s) in alternating order (jitcdde: {min(b.repeats, 3)}, "
        f"PPO: {b.sb3_repeats}), after warm-ups; trust the ratios, the machine is shared",
    ]
