"""The benchmark's figures: the paper's Fig. 8 for any traces (:func:`plot_fig8`) and the means per policy with
their spread (:func:`plot_bars`)."""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from lathe_env.evaluation import EvalResult
from lathe_env.evaluation.metrics import envelope, rms
from lathe_env.evaluation.tables import seed_groups
from lathe_env.figures.canvas import new_figure, policy_colors, save_png

__all__ = ["Trace", "bar_groups", "fig8_label", "plot_bars", "plot_fig8"]

#: A trace of :func:`plot_fig8`: a name and its time records (``t`` [s], ``vibration`` [m], ``F_ext``, ``F_mp``
#: [N], optionally ``terminated``), as :func:`lathe_env.evaluation.record_episode` returns them.
Trace = tuple[str, Mapping[str, Any]]


def fig8_label(name: str, rec: Mapping[str, Any]) -> str:
    """The legend entry of a policy's trace: its name, the RMS of the second half, where the damage limit hit."""
    v = np.asarray(rec["vibration"], dtype=float)
    label = f"{name}: RMS of the 2nd half {1e6 * float(rms(v[len(v) // 2 :])):.2f} µm"
    if bool(np.asarray(rec.get("terminated", False)).any()):
        label += f", damage limit at {float(rec['t'][-1]):.3f} s"
    return label


def plot_fig8(
    traces: Sequence[Trace],
    path: str | os.PathLike[str],
    *,
    title: str,
    labels: Sequence[str] | None = None,
    colors: Sequence[str] | None = None,
    palette: Mapping[str, str] | None = None,
) -> None:
    """The paper's Fig. 8: d - d_eq [um], F_ext [N] and F_mp [N] over time, one line per trace, with the 10 ms
    envelope of the vibration on a log scale (where exponential growth and decay are straight lines) as an inset
    of the top panel.

    ``labels``: the legend entries (default :func:`fig8_label`); ``colors``: one per trace (default
    :func:`~lathe_env.figures.canvas.policy_colors` of the names with ``palette``, fixed colours by name). The
    benchmark draws passive, PID, LQG and the best trained policy at one condition; the demo draws the passive
    holder at two widths of cut.
    """
    names = [name for name, _ in traces]
    legend = list(labels) if labels is not None else [fig8_label(name, rec) for name, rec in traces]
    cols = list(colors) if colors is not None else policy_colors(names, palette)
    fig = new_figure(9.0, 8.6)
    axes = fig.subplots(3, 1, sharex=True, gridspec_kw={"height_ratios": (1.5, 1.0, 1.0)})
    t_end = max(float(rec["t"][-1]) for _, rec in traces)
    handles: list[Any] = [None] * len(traces)
    panels = ((axes[0], "vibration", 1e6), (axes[1], "F_ext", 1.0), (axes[2], "F_mp", 1.0))
    for ax, key, scale in panels:
        # the trace with the largest swing first, so that a small one stays visible on top of it
        order = sorted(range(len(traces)), key=lambda i: -float(np.ptp(traces[i][1][key])))
        for z, i in enumerate(order):
            rec = traces[i][1]
            (line,) = ax.plot(rec["t"], np.asarray(rec[key]) * scale, color=cols[i], lw=0.6, zorder=2 + z)
            if key == "vibration":
                handles[i] = line
    axes[0].set_ylabel("workpiece rel. to tool\n$d - d_{eq}$ [µm]")
    axes[1].set_ylabel("actuator force\n$F_{ext} = A_p P_L$ [N]")
    axes[2].set_ylabel("cutting force\n$F_{mp}$ [N]")
    axes[2].set_xlabel("time since the tool entered the cut, t [s]")
    axes[0].legend(
        # at most two entries a row: four long entries in one row would squeeze the axes to fit them
        handles,
        legend,
        loc="lower center",
        bbox_to_anchor=(0.5, 1.0),
        ncol=min(len(traces), 3 if len(traces) == 3 else 2),
        fontsize=8,
        frameon=False,
    )
    fig.suptitle(title, fontsize=10)
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[2].set_xlim(0.0, t_end)
    # inset over t in [0.09, 0.42] t_end, upper 40 % of the panel: raise the top so the traces stay below it
    box = (0.09, 0.58, 0.33, 0.38)
    amp = max(float(np.max(np.abs(rec["vibration"]))) for _, rec in traces) * 1e6 * 1.05
    under = 0.0
    for _, rec in traces:
        t = np.asarray(rec["t"])
        sel = (t >= box[0] * t_end) & (t <= (box[0] + box[2]) * t_end)
        if sel.any():
            under = max(under, float(np.max(np.asarray(rec["vibration"])[sel])) * 1e6)
    y_lo = -amp
    y_hi = max(amp, y_lo + (under - y_lo) / (box[1] - 0.03))
    axes[0].set_ylim(y_lo, y_hi)
    ins = axes[0].inset_axes(box)
    for i, (_, rec) in enumerate(traces):
        tc, pk = envelope(rec["t"], rec["vibration"], window_s=0.01)
        ins.semilogy(tc, np.maximum(pk, 1e-12) * 1e6, color=cols[i], lw=1.0)
    ins.text(0.5, 0.95, "10 ms envelope [µm], log scale", transform=ins.transAxes, ha="center", va="top", fontsize=7)
    lo, hi = ins.get_ylim()
    ins.set_ylim(lo, hi * 10.0)  # headroom for the caption
    ins.set_xlim(0.0, t_end)
    ins.set_xticklabels([])
    ins.tick_params(labelsize=7)
    ins.grid(alpha=0.3, which="both")
    fig.align_ylabels(axes)
    save_png(fig, path)


# ------------------------------------------------------------------------------------------------------ bars
def bar_groups(results: Sequence[EvalResult]) -> list[tuple[str, list[EvalResult]]]:
    """The bars of :func:`plot_bars`: a policy alone, or the training seeds of one set-up together (the names
    without ``_seed<S>``, :func:`lathe_env.evaluation.tables.seed_groups`), in the order of first appearance."""
    seeded = seed_groups(results)
    member = {id(r): key for key, group in seeded.items() for r in group}
    bars: list[tuple[str, list[EvalResult]]] = []
    seen: set[str] = set()
    for res in results:
        key = member.get(id(res))
        if key is None:
            bars.append((res.name, [res]))
        elif key not in seen:
            seen.add(key)
            n = len(seeded[key])
            bars.append((f"{key} ({n} seed{'s' if n > 1 else ''})", seeded[key]))
    return bars


def plot_bars(
    results: Sequence[EvalResult],
    path: str | os.PathLike[str],
    title: str,
    *,
    palette: Mapping[str, str] | None = None,
) -> None:
    """Bar chart per policy: mean steady RMS and peak vibration, steady RMS voltage (the steady window of the
    protocol) and chatter-free runs. A policy alone: its mean over the runs, error bars = std; the training seeds
    of one set-up (:func:`bar_groups`): one bar, the median of the seeds' means, error bars = their range, so a
    benchmark of many models stays readable. ``palette``: fixed colours by policy name (the others cycle)."""
    bars = bar_groups(results)
    names = [name for name, _ in bars]
    colors = policy_colors(names, palette)
    # (label, unit, value of a run, top of the range, log scale): the vibrations and the voltage span decades
    # between the passive holder and a good controller, so they are drawn on log axes
    panels: list[tuple[str, str, Callable[[dict[str, Any]], float], float | None, bool]] = [
        ("steady RMS vibration", "[µm], log scale", lambda r: float(r["rms_um"]), None, True),
        ("steady peak vibration", "[µm], log scale", lambda r: float(r["peak_um"]), None, True),
        ("steady RMS servovalve voltage", "[V], log scale", lambda r: float(r["u_rms_V"]), None, True),
        ("chatter-free runs", "[%]", lambda r: 0.0 if r["chatter"] else 100.0, 100.0, False),
    ]
    fig = new_figure(max(10.0, 2.0 * (0.65 * len(bars) + 1.2)), 7.5)
    axes = fig.subplots(2, 2)
    x = np.arange(len(bars))
    for ax, (label, unit, get, top, log) in zip(axes.flat, panels, strict=True):
        mean, lower, upper = (np.empty(len(bars)) for _ in range(3))
        for k, (_, group) in enumerate(bars):
            per = [np.array([get(run) for run in res.runs], dtype=float) for res in group]
            if len(group) == 1:
                mean[k] = float(np.mean(per[0]))
                lower[k] = upper[k] = float(np.std(per[0]))
            else:
                means = np.array([float(np.mean(v)) for v in per])
                mean[k] = float(np.median(means))
                lower[k], upper[k] = mean[k] - float(means.min()), float(means.max()) - mean[k]
        lower = np.minimum(lower, mean)  # the quantities are >= 0: clip the bars at the physical range
        if top is not None:
            upper = np.minimum(upper, top - mean)
        positive = mean[mean > 0]
        log = log and positive.size > 0
        if log:
            lower = np.minimum(lower, 0.9 * mean)  # a log axis has no 0: the lower bar stops at a tenth of the mean
            floor = float(np.min(positive)) / 5.0
            ax.set_yscale("log")
        ax.bar(x, mean, color=colors, alpha=0.85, yerr=np.vstack([lower, upper]), capsize=5, ecolor="black")
        y_max = float(np.max(mean + upper)) if len(mean) else 1.0
        if log:
            for xi, m, up in zip(x, mean, upper, strict=True):
                # a zero (the passive holder's voltage) has no bar on a log axis: its value is written at the floor
                y_text = (m + up) * 1.15 if m > 0 else floor * 1.3
                ax.text(xi, y_text, f"{m:.3g}", ha="center", va="bottom", fontsize=8)
            ax.set_ylim(floor, y_max * 3.0)
        else:
            y_max = top * 1.12 if top is not None else (y_max * 1.15 if y_max > 0 else 1.0)
            for xi, m, up in zip(x, mean, upper, strict=True):
                ax.text(xi, m + up + 0.015 * y_max, f"{m:.3g}", ha="center", va="bottom", fontsize=8)
            ax.set_ylim(0.0, y_max)
        ax.set_title(label, fontsize=10)
        ax.set_ylabel(unit)
        ax.set_xticks(x)
        if len(names) > 3:
            ax.set_xticklabels(names, rotation=30, ha="right", rotation_mode="anchor", fontsize=8)
        else:
            ax.set_xticklabels(names)
        ax.grid(alpha=0.3, axis="y")
    grouped = any(len(group) > 1 for _, group in bars)
    note = "\nthe training seeds of one set-up: the median of their means, error bars their range" if grouped else ""
    fig.suptitle(title + note, fontsize=10)
    save_png(fig, path)
