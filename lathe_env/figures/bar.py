"""Stability along the bar: the analytic limit over (position x speed), passive and controlled
(:func:`plot_bar_map`), and simulated passes with their chattering stretches (:func:`plot_bar_pass`)."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from lathe_env.analysis.along_bar import BarLobes
from lathe_env.evaluation import PassResult
from lathe_env.evaluation.bar_pass import runs_of
from lathe_env.figures.canvas import legend_name, new_figure, policy_colors, save_png

__all__ = ["plot_bar_map", "plot_bar_pass"]


def plot_bar_map(
    maps: Sequence[tuple[str, BarLobes]],
    path: str | os.PathLike[str],
    *,
    b0: float,
    title: str,
    labels: Sequence[str] | None = None,
    speeds: Sequence[float] = (),
    palette: Mapping[str, str] | None = None,
    legend: Mapping[str, str] | None = None,
) -> None:
    """Stability along the bar: one heat map per ``(name, BarLobes)`` side by side (x = position [mm from the
    tailstock], y = spindle speed [rpm], colour = ``b_lim`` [mm] on one shared log scale, the contour
    ``b_lim = b0`` [m]: at ``b0`` the cut chatters inside it), and below them the whole-bar limit
    (:attr:`BarLobes.whole_bar`) of each against the speed, its limit at mid-span dashed, ``speeds`` marked.
    ``maps`` are named as policies (colours of :func:`~lathe_env.figures.canvas.policy_colors` with ``palette``,
    legend names of :func:`~lathe_env.figures.canvas.legend_name` with ``legend``); ``labels``: the maps' titles
    (default the legend names)."""
    from matplotlib.colors import LogNorm
    from matplotlib.ticker import FixedLocator, NullLocator

    fig = new_figure(12.0, 9.0)
    fig.set_layout_engine("constrained")
    gs = fig.add_gridspec(2, len(maps), height_ratios=(1.3, 1.0))
    b0_mm = b0 * 1e3
    finite = np.concatenate([bl.b_lim[np.isfinite(bl.b_lim)] for _, bl in maps]) * 1e3
    vmin, vmax = float(np.min(finite)), float(np.max(finite))
    norm = LogNorm(vmin=vmin, vmax=vmax)
    colors = policy_colors([name for name, _ in maps], palette)
    titles = list(labels) if labels is not None else [legend_name(name, legend) for name, _ in maps]
    heat_axes: list[Any] = []
    mesh = None
    for k, ((_, bl), label) in enumerate(zip(maps, titles, strict=True)):
        ax = fig.add_subplot(gs[0, k], sharey=heat_axes[0] if heat_axes else None)
        heat_axes.append(ax)
        x_mm = bl.positions * 1e3
        mesh = ax.pcolormesh(x_mm, bl.rpm, np.ma.masked_invalid(bl.b_lim.T * 1e3), norm=norm, cmap="viridis")
        field = np.where(np.isfinite(bl.b_lim), bl.b_lim * 1e3, 10.0 * vmax).T  # no crossing: far above b0
        if float(np.min(field)) < b0_mm < float(np.max(field)):
            ax.contour(x_mm, bl.rpm, field, levels=[b0_mm], colors="white", linewidths=1.6)
        ax.set_title(
            f"{label}\nwhite line: $b_{{lim}}$ = $b_0$ = {b0_mm:.3g} mm (deeper cuts chatter inside)", fontsize=9
        )
        ax.set_xlabel("tool position along the bar [mm from the tailstock]")
        ax.set_xlim(float(x_mm[0]), float(x_mm[-1]))
        if k == 0:
            ax.set_ylabel("spindle speed [rpm]")
        else:
            ax.tick_params(labelleft=False)
    cbar = fig.colorbar(mesh, ax=heat_axes, shrink=0.95, pad=0.015, aspect=30)
    ticks = [t for t in (0.1, 0.15, 0.2, 0.3, 0.4, 0.5, 0.7, 1.0, 1.5, 2.0, 3.0, 5.0) if vmin <= t <= vmax]
    cbar.ax.yaxis.set_major_locator(FixedLocator(ticks))
    cbar.ax.yaxis.set_minor_locator(NullLocator())
    cbar.ax.set_yticklabels([f"{t:g}" for t in ticks])
    cbar.set_label("stable depth of cut $b_{lim}$ [mm], log scale")
    ax = fig.add_subplot(gs[1, :])
    for k, (name, bl) in enumerate(maps):
        mid = int(np.argmin(np.abs(bl.positions - 0.5)))
        ax.plot(
            bl.rpm,
            bl.whole_bar * 1e3,
            color=colors[k],
            lw=1.8,
            label=f"{legend_name(name, legend)}: whole bar (min over x)",
        )
        mid_label = f"{legend_name(name, legend)}: at {bl.positions[mid] * 1e3:.0f} mm only (mid-span)"
        ax.plot(bl.rpm, bl.b_lim[mid] * 1e3, color=colors[k], lw=1.0, ls="--", label=mid_label)
    ax.axhline(b0_mm, color="0.3", lw=1.0, ls=":", label=f"$b_0$ = {b0_mm:.3g} mm")
    for r in speeds:
        ax.axvline(r, color="0.6", lw=0.7, ls="-.", zorder=0)
    ax.set_xlim(float(maps[0][1].rpm[0]), float(maps[0][1].rpm[-1]))
    mids = [bl.b_lim[int(np.argmin(np.abs(bl.positions - 0.5)))] for _, bl in maps]
    top = max(float(np.max(m[np.isfinite(m)], initial=0.0)) for m in mids) * 1e3
    ax.set_ylim(0.0, 1.35 * max(top, b0_mm))
    ax.set_xlabel("spindle speed [rpm]" + (" (dash-dotted: the speeds of the report's table)" if speeds else ""))
    ax.set_ylabel("stable depth of cut $b_{lim}$ [mm]")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper center", fontsize=8, ncol=3, framealpha=0.95)
    fig.suptitle(title, fontsize=10)
    save_png(fig, path, tight=False)


def plot_bar_pass(
    passes: Sequence[tuple[str, PassResult]],
    limits: Sequence[tuple[np.ndarray, np.ndarray]],
    path: str | os.PathLike[str],
    *,
    title: str,
    chatter_rms_um: float | None = None,
    palette: Mapping[str, str] | None = None,
    legend: Mapping[str, str] | None = None,
) -> None:
    """One simulated pass per ``(name, PassResult)`` along the bar: the vibration RMS per window [um, log scale]
    with the chattering windows shaded (top), and the analytic limit along the bar at the pass's speed against
    the pass's depth (bottom; ``limits``: ``(positions [m], b_lim [m])`` per pass, in their order).
    ``chatter_rms_um``: the RMS above which a window chatters, drawn as a line; ``palette``, ``legend``: fixed
    colours and legend names by policy name (as :func:`plot_bar_map`)."""
    names = [name for name, _ in passes]
    colors = policy_colors(names, palette)
    fig = new_figure(11.0, 7.5)
    top, bottom = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": (1.4, 1.0)})
    n = len(passes)
    band = 0.04  # height of a policy's band of chattering windows, fraction of the panel
    for k, (name, res) in enumerate(passes):
        x_mm = res.positions * 1e3
        label = f"{legend_name(name, legend)}: {100 * res.chatter_free_fraction:.1f} % of the pass chatter-free"
        top.semilogy(x_mm, res.rms_um, color=colors[k], lw=1.0, label=label)
        for a, b in runs_of(res.chatter):
            lo_mm, hi_mm = res.edges[a] * 1e3, res.edges[b] * 1e3
            top.axvspan(lo_mm, hi_mm, color=colors[k], alpha=0.08, lw=0)
            top.axvspan(lo_mm, hi_mm, ymin=1 - (k + 1) * band, ymax=1 - k * band, color=colors[k], alpha=0.85, lw=0)
    if chatter_rms_um is not None:
        top.axhline(chatter_rms_um, color="0.3", lw=0.9, ls=":", label=f"chatter floor ({chatter_rms_um:g} µm RMS)")
    lo_y, hi_y = top.get_ylim()
    decades = np.log10(hi_y / lo_y)
    top.set_ylim(lo_y, hi_y * 10 ** (0.35 * decades))  # room above the traces for the bands and the legend
    top.set_ylabel("vibration RMS per 2 mm window [µm]")
    top.legend(loc="upper left", bbox_to_anchor=(0.0, 1.0 - n * band - 0.01), fontsize=8, framealpha=0.95)
    top.text(
        0.995,
        0.99 - n * band,
        "coloured bands at the top, light shading: each policy's chattering windows\n"
        "each piece of the pass starts from steady cutting; a gap: the piece stopped at the damage limit",
        transform=top.transAxes,
        ha="right",
        va="top",
        fontsize=8,
        color="0.3",
    )
    top.grid(alpha=0.3, which="major")
    if passes:
        b0_mm, rpm = passes[0][1].b0 * 1e3, passes[0][1].rpm
        for k, ((name, _), (x, bl)) in enumerate(zip(passes, limits, strict=True)):
            x_mm, b_mm = np.asarray(x) * 1e3, np.asarray(bl) * 1e3
            bottom.plot(
                x_mm,
                b_mm,
                "o-",
                ms=3,
                color=colors[k],
                lw=1.4,
                label=f"{legend_name(name, legend)}: analytic $b_{{lim}}$",
            )
            below = b_mm < b0_mm
            bottom.fill_between(x_mm, b_mm, b0_mm, where=below, interpolate=True, color=colors[k], alpha=0.18, lw=0)
        bottom.axhline(b0_mm, color="0.2", lw=1.2, ls="--", label=f"depth of the pass $b_0$ = {b0_mm:.3g} mm")
        bottom.set_title(f"analytic stable depth along the bar at {rpm:.0f} rpm (shaded: below $b_0$)", fontsize=9)
        res = passes[0][1]
        bottom.set_xlim(res.edges[0] * 1e3, res.edges[-1] * 1e3)
    from matplotlib.ticker import FixedLocator, FuncFormatter, NullFormatter

    bottom.set_yscale("log")
    lo_b, hi_b = bottom.get_ylim()
    bottom.yaxis.set_major_locator(
        FixedLocator([t for t in (0.05, 0.1, 0.15, 0.2, 0.3, 0.5, 0.7, 1.0, 1.5, 2.0, 3.0) if lo_b <= t <= hi_b])
    )
    bottom.yaxis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:g}"))
    bottom.yaxis.set_minor_formatter(NullFormatter())
    bottom.set_ylabel("$b_{lim}$ [mm], log scale")
    bottom.set_xlabel("tool position along the bar [mm from the tailstock]")
    bottom.legend(loc="upper center", fontsize=8, framealpha=0.95)
    bottom.grid(alpha=0.3, which="both")
    fig.suptitle(title, fontsize=10)
    save_png(fig, path)
