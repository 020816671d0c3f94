r"""Where a policy's steady RMS comes from, read from the shipped per-run tables (``*_runs.csv``).

A protocol's score is the mean steady RMS over its runs, ``mean = (1/N) sum_r rms_r`` [um]. Every run has a
passive twin in the same table (the ``passive`` row of the same condition, plant error and seed), so the runs
split in three, and the mean in three parts that add up to it::

    mean = (1/N) sum_{r in S} rms_r  +  (1/N) sum_{r in U} rms_r  +  (1/N) sum_{r in C} rms_r

- ``S``, *passive survives*: the passive twin does not chatter and neither does the policy. There is no vibration
  to suppress but the entry transient's tail (the passive twin's steady RMS: 0.03 um on average over these runs
  of the v1 benchmark, from slow decays near the passive limit), and what the policy shows beyond it is what it
  makes: its sensors' noise fed back and, on the realistic rig, the valve's play (the run's quiet RMS, without
  sensor noise, separates the two).
- ``U``, *held*: the passive twin chatters, the policy does not: the vibration the policy suppresses and what it
  leaves.
- ``C``, *policy chatters*: the chatter rule of :mod:`lathe_env.evaluation.scoring` counts the run.

The *switch bound*: the mean a policy would score if, on every run of ``S``, it were silent wherever silence (the
passive twin's RMS) is the smaller, ``mean - (1/N) sum_{r in S} max(0, rms_r - rms_passive_r)``. Near the
passive limit the entry transient decays slowly and the policy's damping wins; far inside it silence wins. The
switch is an oracle, it knows the run's own plant and outcome, which a real machine does not (it knows its
nominal model): a bound on what any controller gains by engaging only where the cut needs it, not a controller.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from lathe_env.evaluation.tables import _change, open_runs

__all__ = ["RmsSources", "read_runs", "rms_sources", "sources_table"]

#: The columns that name a run (those of them a table has): its protocol grid, plant error, condition and seed.
RUN_KEY = ("grid", "variation", "position", "rpm", "b_ratio", "seed")
#: The columns every table must have.
REQUIRED = ("policy", "rms_um", "rms_quiet_um", "chatter")


@dataclass(frozen=True)
class RmsSources:
    """One policy on one protocol grid (module docstring); RMS figures in um, the parts are contributions to
    ``mean`` (they add up to it); ``quiet_S`` the quiet RMS of the runs of ``S`` as the same contribution
    (summed over ``S``, over all ``n`` runs), comparable with ``part_S``."""

    policy: str
    grid: str
    n: int
    mean: float
    n_S: int
    part_S: float
    quiet_S: float
    n_U: int
    part_U: float
    n_C: int
    part_C: float
    switch_bound: float


def read_runs(paths: Iterable[str | os.PathLike[str]]) -> list[dict[str, str]]:
    """The rows of the per-run CSVs ``paths`` (a table without a ``grid`` column gets its file's stem as the
    grid); ``ValueError`` naming the file and the column if one of :data:`REQUIRED` is missing."""
    rows: list[dict[str, str]] = []
    for path in paths:
        with open_runs(path) as fh:
            reader = csv.DictReader(fh)
            missing = [c for c in REQUIRED if c not in (reader.fieldnames or ())]
            if missing:
                raise ValueError(f"{path}: not a per-run table (no column {', '.join(missing)})")
            grid = os.path.basename(os.fspath(path)).removesuffix(".gz").removesuffix(".csv").removesuffix("_runs")
            for r in reader:
                r.setdefault("grid", grid)
                rows.append(r)
    return rows


def _flag(value: str, what: str) -> bool:
    if value in ("True", "False"):
        return value == "True"
    raise ValueError(f"{what}: chatter must be True or False, got {value!r}")


def _float(value: str, what: str) -> float:
    try:
        x = float(value)
    except ValueError:
        x = math.nan
    if not math.isfinite(x):
        raise ValueError(f"{what}: not a finite number: {value!r}")
    return x


def rms_sources(rows: Sequence[dict[str, str]], reference: str = "passive") -> list[RmsSources]:
    """The parts of every policy's mean steady RMS on every grid of ``rows`` (module docstring), the passive
    twins found by policy name ``reference``; ``ValueError`` if a run has no twin."""

    def key(r: dict[str, str]) -> tuple[str, ...]:
        # (a column a table does not have is the same for all its runs: tables of several files mix)
        return tuple(r.get(c, "") for c in RUN_KEY)

    twins: dict[tuple[str, ...], dict[str, str]] = {}
    for r in rows:
        if r["policy"] == reference:
            if key(r) in twins:
                raise ValueError(f"two {reference!r} runs at {key(r)}: the tables hold the same run twice")
            twins[key(r)] = r
    groups: dict[tuple[str, str], list[dict[str, str]]] = {}
    for r in rows:
        groups.setdefault((r["policy"], r["grid"]), []).append(r)
    out = []
    for (policy, grid), runs in groups.items():
        n = len(runs)
        parts = {"S": 0.0, "U": 0.0, "C": 0.0}
        counts = {"S": 0, "U": 0, "C": 0}
        quiet_S = saved = 0.0
        for r in runs:
            twin = twins.get(key(r))
            if twin is None:
                raise ValueError(
                    f"{policy} on {grid}: no {reference!r} run at "
                    + ", ".join(f"{c}={r[c]}" for c in RUN_KEY[1:] if r.get(c))
                )
            where = f"{policy} on {grid} at {key(r)}"
            rms = _float(r["rms_um"], where)
            if _flag(r["chatter"], where):
                part = "C"
            elif _flag(twin["chatter"], f"{reference} on {grid} at {key(r)}"):
                part = "U"
            else:
                part = "S"
                quiet_S += _float(r["rms_quiet_um"], where)
                saved += max(0.0, rms - _float(twin["rms_um"], where))
            parts[part] += rms / n
            counts[part] += 1
        mean = sum(_float(r["rms_um"], policy) for r in runs) / n
        src = RmsSources(
            policy=policy, grid=grid, n=n, mean=mean, n_S=counts["S"], part_S=parts["S"],
            quiet_S=quiet_S / n, n_U=counts["U"], part_U=parts["U"],
            n_C=counts["C"], part_C=parts["C"], switch_bound=mean - saved / n,
        )  # fmt: skip
        out.append(src)
    return out


def _g(x: float) -> str:
    return "-" if not math.isfinite(x) else f"{x:.3g}"


def sources_table(sources: Sequence[RmsSources], baseline: str | None = None) -> str:
    """A Markdown table of :func:`rms_sources`, one row per policy and grid, grouped by grid; with ``baseline``
    (a policy name) the mean's and the switch bound's change against that policy's mean on the same grid."""
    base = {s.grid: s.mean for s in sources if s.policy == baseline}
    head = (
        "| grid | policy | runs | mean RMS [um] | passive survives: runs, part [um], its quiet part [um] "
        "| held: runs, part [um] | policy chatters: runs, part [um] | switch bound [um] |"
    )
    if base:
        head += f" mean vs {baseline} | switch bound vs {baseline} |"
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for s in sorted(sources, key=lambda s: (s.grid, s.policy)):
        row = (
            f"| {s.grid} | {s.policy} | {s.n} | {_g(s.mean)} | {s.n_S}, {_g(s.part_S)}, {_g(s.quiet_S)} "
            f"| {s.n_U}, {_g(s.part_U)} | {s.n_C}, {_g(s.part_C)} | {_g(s.switch_bound)} |"
        )
        if base:
            b = base.get(s.grid, math.nan)
            row += f" {_change(s.mean / b)} | {_change(s.switch_bound / b)} |"
        lines.append(row)
    return "\n".join(lines) + "\n"
