"""The benchmark's tables: every run as CSV, the Markdown summary per policy, the spread over training seeds and
the paragraph that describes the protocol and the metrics (``python train.py evaluate``/``benchmark`` print and
write them; any script can build the same tables from :class:`~lathe_env.evaluation.EvalResult` objects)."""

from __future__ import annotations

import csv
import gzip
import io
import math
import os
import re
from collections.abc import Collection, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from lathe_env.evaluation.protocol import EvalProtocol
from lathe_env.evaluation.scoring import CHATTER_GROWTH, CHATTER_RMS_UM, EvalResult
from lathe_env.params import default_params
from lathe_env.plant.rigs import rig_for

__all__ = [
    "PART_METRICS",
    "RUNS_DIGITS",
    "TABLE_METRICS",
    "best_baseline",
    "harm_table",
    "open_runs",
    "part_table",
    "position_table",
    "protocol_text",
    "runs_csv",
    "seed_groups",
    "seed_table",
    "summary_table",
    "write_runs",
]

#: Table columns: metric key of :data:`lathe_env.evaluation.METRICS`, header, decimals.
TABLE_METRICS = (
    ("rms_um", "steady RMS [um]", 2),
    ("rms_quiet_um", "quiet RMS [um]", 2),
    ("peak_um", "steady peak [um]", 2),
    ("u_rms_V", "u_rms [V]", 2),
    ("i_rms_pct", "i_rms [% i_max]", 2),
    ("entry_peak_um", "entry peak [um]", 1),
    ("settling_s", "settling [s]", 3),
    ("sat_frac", "sat hardware", 3),
    ("own_sat_frac", "sat own range", 3),
)


#: Significant digits of a real number in a table of runs: six reproduce every table, verdict and ratio read
#: from them (the tables print three; a chatter verdict or ``b0 / b_lim`` moves in the sixth digit only at
#: 1e-6 of its threshold), and the last digits of a run differ between machines anyway (numba compiles the
#: kernel for the host CPU).
RUNS_DIGITS = 6


def _cell(value: Any) -> Any:
    """A run's value as the table writes it: a real number to :data:`RUNS_DIGITS` significant digits."""
    if isinstance(value, float | np.floating):
        return format(float(value), f".{RUNS_DIGITS}g")
    return value


def runs_csv(runs: Sequence[dict[str, Any]]) -> str:
    """CSV text of ``runs`` (one row per run, every key that occurs as a column, in first-seen order; real
    numbers to :data:`RUNS_DIGITS` significant digits)."""
    keys = list(dict.fromkeys(k for r in runs for k in r))
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=keys, lineterminator="\n")
    writer.writeheader()
    writer.writerows({k: _cell(v) for k, v in r.items()} for r in runs)
    return buf.getvalue()


def write_runs(path: str | os.PathLike[str], runs: Sequence[dict[str, Any]]) -> None:
    """Write :func:`runs_csv` of ``runs`` to ``path`` atomically, gzip-compressed when ``path`` ends in ``.gz``
    (without a time stamp or a file name in the header: the same runs give the same bytes, so a re-run that
    changes nothing leaves a tracked table unchanged)."""
    from lathe_env.atomic import atomic_write

    text = runs_csv(runs).encode("utf-8")
    atomic_write(path, gzip.compress(text, compresslevel=9, mtime=0) if os.fspath(path).endswith(".gz") else text)


def open_runs(path: str | os.PathLike[str]) -> io.TextIOBase:
    """A table of runs opened for reading as text (``csv.DictReader(open_runs(path))``), a ``.gz`` one
    decompressed."""
    if Path(path).suffix == ".gz":
        return io.TextIOWrapper(gzip.open(path, "rb"), encoding="utf-8", newline="")
    return open(path, encoding="utf-8", newline="")  # the caller closes it


def _decimals(mean: float, decimals: int) -> int:
    """``decimals``, more for a small ``mean`` (3 significant digits, at most 6)."""
    if math.isfinite(mean) and 0 < abs(mean) < 1:
        return min(6, max(decimals, 2 - math.floor(math.log10(abs(mean)))))
    return decimals


def _fmt_pm(mean: float, std: float, decimals: int) -> str:
    """``mean ± std`` with ``decimals`` decimals, more for a small mean (:func:`_decimals`)."""
    d = _decimals(mean, decimals)
    return f"{mean:.{d}f} ± {std:.{d}f}"


def _change(ratio: float) -> str:
    """A ratio of means as a change in percent, or as a factor when it is more than ten times (``x2030``): a
    four-digit percentage reads worse than the factor it is."""
    if not math.isfinite(ratio):
        return "n/a"
    if ratio > 100.0:
        return f"x{ratio:.0f}"
    return f"x{ratio:.3g}" if ratio > 10.0 else f"{100.0 * (ratio - 1.0):+.1f} %"


def summary_table(results: Sequence[EvalResult], reference: EvalResult | Sequence[EvalResult] | None = None) -> str:
    """Markdown table, one row per policy: mean ± std of :data:`TABLE_METRICS`, chatter-free runs [%] and, for
    each ``reference``, the change of the mean RMS against it [%] (column ``RMS vs <reference name>``)."""
    refs = [] if reference is None else [reference] if isinstance(reference, EvalResult) else list(reference)
    heads = ["policy", "runs", *(h for _, h, _ in TABLE_METRICS), "no chatter", *(f"RMS vs {r.name}" for r in refs)]
    lines = ["| " + " | ".join(heads) + " |", "|---|" + "---:|" * (len(heads) - 1)]
    ref_rms = [r.summary()["rms_um_mean"] for r in refs]
    for res in results:
        s = res.summary()
        cells = [res.name, f"{int(s['n_runs'])}"]
        cells += [_fmt_pm(s[f"{k}_mean"], s[f"{k}_std"], d) for k, _, d in TABLE_METRICS]
        cells.append(f"{100.0 * s['no_chatter_frac']:.1f} %")
        for ref, rr in zip(refs, ref_rms, strict=True):
            if res is ref:
                cells.append("reference")
            elif rr > 0:
                cells.append(_change(s["rms_um_mean"] / rr))
            else:
                cells.append("n/a")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


#: The part's columns of :func:`part_table`: (metric, heading, decimals).
PART_METRICS = (
    ("roundness_um", "roundness [um]", 2),
    ("ra_um", "Ra [um]", 3),
    ("rz_um", "Rz [um]", 2),
    ("i_rms_pct", "i_rms [% i_max]", 1),
)


def part_table(results: Sequence[EvalResult]) -> str:
    """Markdown table of what a machinist sees, one row per policy: the median and the 90th percentile over the
    runs of each of :data:`PART_METRICS` (robust to the few chattering runs whose hundreds of micrometres would
    decide a mean), and the chatter-free runs [%]. NaN values (too short a window) are left out."""
    heads = ["policy", *(f"{h}: median, p90" for _, h, _ in PART_METRICS), "no chatter"]
    lines = ["| " + " | ".join(heads) + " |", "|---|" + "---:|" * (len(heads) - 1)]
    for res in results:
        cells = [res.name]
        for key, _, d in PART_METRICS:
            vals = np.array([r.get(key, math.nan) for r in res.runs], dtype=float)
            vals = vals[np.isfinite(vals)]
            cells.append(f"{np.median(vals):.{d}f}, {np.percentile(vals, 90):.{d}f}" if vals.size else "n/a")
        cells.append(f"{100.0 * res.summary()['no_chatter_frac']:.1f} %")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def harm_table(results: Sequence[EvalResult], passive: EvalResult) -> str:
    """Markdown list of every run in which a policy chatters and the passive holder, in the same condition and
    seed, does not ("do no harm"); empty when there is none."""
    key = ("position", "rpm", "b_ratio", "seed")
    calm = {tuple(r.get(k) for k in key) for r in passive.runs if not r["chatter"]}
    lines = []
    for res in results:
        if res is passive:
            continue
        for r in res.runs:
            if r["chatter"] and tuple(r.get(k) for k in key) in calm:
                where = f"{1e3 * float(r['position']):g} mm, " if "position" in r else ""
                lines.append(
                    f"- {res.name}: {where}{r['rpm']:g} rpm, {r['b_ratio']:g} x the floor, seed {r['seed']} "
                    f"(steady RMS {r['rms_um']:.3g} um, quiet twin {r['rms_quiet_um']:.3g} um)"
                )
    return "\n".join(lines) + ("\n" if lines else "")


def best_baseline(results: Sequence[EvalResult], names: Collection[str]) -> EvalResult | None:
    """Of the results named as a baseline in ``names`` (the caller's: the command line passes the compared
    baselines of ``agents.baselines.registry``, the PID and the LQG), the one with the lower mean steady RMS: what
    a learned controller is measured against; None when no result is one of them."""
    baselines = [r for r in results if r.name in names]
    return min(baselines, key=lambda r: r.summary()["rms_um_mean"]) if baselines else None


def position_table(results: Sequence[EvalResult]) -> str:
    """Markdown table, one row per policy and one column per tool position along the bar of the runs (their
    ``position`` key): the mean RMS [um] and the chatter-free runs [%] there. Empty without positions."""
    positions = sorted({float(r["position"]) for res in results for r in res.runs if "position" in r})
    if not positions:
        return ""
    heads = ["policy", *(f"{1e3 * x:g} mm: RMS [um], no chatter" for x in positions)]
    lines = ["| " + " | ".join(heads) + " |", "|---|" + "---:|" * len(positions)]
    for res in results:
        cells = [res.name]
        for x in positions:
            at = [r for r in res.runs if r.get("position") == x]
            rms = float(np.mean([r["rms_um"] for r in at]))
            ok = 100.0 * float(np.mean([not r["chatter"] for r in at]))
            cells.append(f"{rms:.3g}, {ok:.0f} %")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


_SEED_SUFFIX = re.compile(r"_seed\d+$")


def seed_groups(results: Sequence[EvalResult]) -> dict[str, list[EvalResult]]:
    """Results of trained models grouped by name without ``_seed<S>`` (``sac_TurningRandom-v0``: its seeds)."""
    groups: dict[str, list[EvalResult]] = {}
    for res in results:
        if _SEED_SUFFIX.search(res.name):
            groups.setdefault(_SEED_SUFFIX.sub("", res.name), []).append(res)
    return groups


def seed_table(results: Sequence[EvalResult], reference: EvalResult) -> str:
    """Markdown table, one row per trained algorithm: mean and spread (std) over its training seeds of the mean
    RMS, the mean u_rms and the chatter-free fraction, and the changes against ``reference`` (the PID)."""
    ref = reference.summary()
    ref_rms = f"{ref['rms_um_mean']:.{_decimals(ref['rms_um_mean'], 3)}f}"
    lines = [
        f"| policy | seeds | RMS [um] | u_rms [V] | no chatter | RMS vs {reference.name} | u_rms vs {reference.name} |",
        "|---|---:|---:|---:|---:|---:|---:|",
        f"| {reference.name} | - | {ref_rms} | {ref['u_rms_V_mean']:.5f} | "
        f"{100 * ref['no_chatter_frac']:.1f} % | reference | reference |",
    ]
    for name, group in seed_groups(results).items():
        s = [g.summary() for g in group]
        rms = np.array([x["rms_um_mean"] for x in s])
        u = np.array([x["u_rms_V_mean"] for x in s])
        ok = np.array([x["no_chatter_frac"] for x in s])
        lines.append(
            f"| {name} | {len(group)} | {_fmt_pm(rms.mean(), rms.std(), 3)} | {u.mean():.5f} ± {u.std():.5f} | "
            f"{100 * ok.mean():.1f} ± {100 * ok.std():.1f} % | {_change(rms.mean() / ref['rms_um_mean'])} | "
            f"{_change(u.mean() / ref['u_rms_V_mean'])} |"
        )
    return "\n".join(lines) + "\n"


def _fmt_list(values: Sequence[float], fmt: str = "g") -> str:
    return ", ".join(format(v, fmt) for v in values)


def protocol_text(proto: EvalProtocol, reduced: bool) -> str:
    """Markdown paragraph describing ``proto`` and the metrics of the table (``reduced``: it is the reduced
    protocol of ``--reduced``, for tests only)."""
    n_runs = proto.n_runs
    p = default_params(proto.version)
    n_steps = round(proto.episode_s * p.sim.control_hz)
    which = "the reduced protocol of `--reduced`, for tests only" if reduced else "the default protocol"
    lo, hi = min(proto.rpm_grid), max(proto.rpm_grid)
    depth = (
        f"the passive floor b_floor = {proto.floor(p) * 1e3:.4f} mm (the smallest analytic passive limit over "
        f"{lo:g}-{hi:g} rpm"
        + (
            f" and the positions, nominal machine: the same depths at every speed and position) x tool positions "
            f"{_fmt_list([1e3 * x for x in proto.positions])} mm from the tailstock (the workpiece the bar's "
            "there, `lathe_env.workpiece.bar_at`)"
            if proto.positions
            else ", nominal machine: the same depths at every speed)"
        )
    )
    if rig_for(proto.version).cutting_process:
        seeds_what = "the cutting force's noise, the bar's material and the sensor noise"
        quiet_what = "sensor noise and force noise"
        no_cause = "the sensor and the force noise (a forced vibration, however large) do not"
    else:
        seeds_what = "sensor noise only: the passive runs do not depend on the seed"
        quiet_what = "sensor noise"
        no_cause = "sensor noise does not"
    return (
        f"**Protocol** ({which}; `lathe_env.evaluation`): every policy runs the same {n_runs} runs: spindle "
        f"speeds {_fmt_list(proto.rpm_grid)} rpm x widths of cut b0 = {_fmt_list(proto.b_ratios)} x {depth} x "
        f"seeds {_fmt_list(proto.seeds)} ({seeds_what}). "
        "Each run is one episode of "
        f"`lathe_env/Turning-v{proto.version}` physics at that condition, {proto.episode_s:g} s ({n_steps} control "
        f"steps at {p.sim.control_hz:g} Hz), started with `{proto.start!r}`"
        + (" (the tool enters the cut at t = 0)" if proto.start == "entry" else "")
        + ", deterministic actions, the measured observation ("
        + rig_for(proto.version).observation_summary
        + ").\n\n"
        "**Metrics** per run, with v = d - d_eq the vibration of the workpiece relative to the tool about the "
        "static equilibrium of steady cutting; the table gives mean ± std over the runs:\n\n"
        f"- in steady state, over the last {proto.steady_window:g} s of each run: steady RMS, steady peak: RMS and "
        f"peak |v| [um] (`rms_um`, `peak_um`); quiet RMS: the same run's steady RMS without {quiet_what}, the "
        "policy's noise floor is the steady RMS against it [um] (`rms_quiet_um`); u_rms, i_rms: RMS servovalve "
        "voltage [V] and coil current [% of the rated current] (`u_rms_V`, `i_rms_pct`);\n"
        "- of the transient after entry, over the whole run: entry peak: the largest |v| [um] (`entry_peak_um`); "
        "settling: end of the last 10 ms window whose RMS exceeds 10 % of the largest window RMS of the run, "
        "the episode length if the vibration never settles [s] (`settling_s`); sat hardware: fraction of control "
        "steps with the voltage at the amplifier limit, the spool at its end stop or the relief valve open "
        "(`sat_frac`); sat own range: fraction of control steps with the policy's action at the end of its own "
        "range, action +-1 = the env's `action_volts` (`own_sat_frac`);\n"
        f"- no chatter: runs without chatter [%]; chatter = the tool left the cut, or the damage limit ended the "
        f"run, or the quiet twin's vibration is sustained in the steady window at an RMS above {CHATTER_RMS_UM:g} "
        f"um: growing or steady, not decaying faster than {CHATTER_GROWTH:g} 1/s with 97.5 % confidence (a "
        f"saturated limit cycle is chatter too; {no_cause} cause chatter, and below 1 um lives a "
        "dead-band limit cycle);\n"
        "- RMS vs passive, RMS vs the best baseline: change of the mean steady RMS against the passive holder and "
        "against the model-based or PID baseline with the lower mean steady RMS [%].\n"
    )
