"""Every figure of the project, drawn with matplotlib on Agg canvases (no pyplot state; install the ``plot`` extra).

The library, the agents and the command line all draw here, so one look is kept: :func:`new_figure` makes a
figure, :func:`save_png` writes it atomically (a reader never sees half a PNG). The figures take results, not
policies: the measures they show (envelope, RMS) come from :mod:`lathe_env.evaluation.metrics`, the same
estimators as the tables.

* :func:`plot_fig8`: the paper's Fig. 8 (vibration, actuator force, cutting force over time) for any traces;
* :func:`plot_bars`: the benchmark's means per policy with their spread;
* :func:`plot_passive_lobes`: the passive lobe diagram with the lobe numbers and the random-condition box;
* :func:`plot_controller_lobes`: passive and controlled analytic lobes, optionally a simulated stability map;
* :func:`plot_valve_sweep`: the stability gain of the PID against the servovalve bandwidth;
* :func:`plot_learning_curve`: the held-out evaluations of a training run;
* :func:`plot_bar_map`: the analytic limit over (position along the bar x speed), passive and controlled;
* :func:`plot_bar_pass`: simulated passes along the bar, their chattering stretches and the analytic limit;
* :func:`plot_controller_response`: linear (or linearised) controllers' frequency responses and the compliance of
  the loop each closes.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from lathe_env.analysis import Lobes
from lathe_env.analysis.along_bar import BarLobes
from lathe_env.atomic import atomic_output
from lathe_env.evaluation import EvalResult, PassResult, StabilityMap
from lathe_env.evaluation.bar_pass import runs_of
from lathe_env.evaluation.metrics import envelope, rms
from lathe_env.params import TurningParams

__all__ = [
    "POLICY_COLORS",
    "fig8_label",
    "new_figure",
    "plot_bar_map",
    "plot_bar_pass",
    "plot_bars",
    "plot_controller_lobes",
    "plot_controller_response",
    "plot_fig8",
    "plot_learning_curve",
    "plot_passive_lobes",
    "plot_valve_sweep",
    "policy_colors",
    "save_png",
]

#: Resolution of every saved figure [dots per inch].
DPI = 110

#: Colours of the named policies (others cycle through the tab palette).
POLICY_COLORS = {"passive": "tab:red", "pid": "tab:blue"}
#: the tableau colours first, then darker ones: a v1 benchmark draws up to a dozen policies, all distinct
_CYCLE = (
    "tab:green", "tab:purple", "tab:orange", "tab:brown", "tab:pink", "tab:olive", "tab:cyan", "tab:gray",
    "black", "darkgoldenrod", "navy", "darkred", "lime", "teal", "magenta", "sienna",
)  # fmt: skip

#: A trace of :func:`plot_fig8`: a name and its time records (``t`` [s], ``vibration`` [m], ``F_ext``, ``F_mp``
#: [N], optionally ``terminated``), as :func:`lathe_env.evaluation.record_episode` returns them.
Trace = tuple[str, Mapping[str, Any]]


def new_figure(width: float, height: float, dpi: int = DPI) -> Any:
    """A matplotlib ``Figure`` of ``width`` x ``height`` inches on its own Agg canvas.

    matplotlib is imported here, not at module level, because it is an optional extra: ``import lathe_env``
    and the environments must not need it.
    """
    try:
        # heavy optional dependency: imported when used
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ImportError("figures need matplotlib: pip install 'lathe_env[plot]'") from exc
    fig = Figure(figsize=(width, height), dpi=dpi)
    FigureCanvasAgg(fig)
    return fig


def save_png(fig: Any, path: str | os.PathLike[str], *, tight: bool = True) -> None:
    """Write ``fig`` to ``path`` as PNG, atomically (:func:`lathe_env.atomic.atomic_output`)."""
    if tight:
        fig.tight_layout()
    atomic_output(path, lambda tmp: fig.savefig(tmp, format="png", dpi=fig.dpi), suffix=".png")


def policy_colors(names: Sequence[str]) -> list[str]:
    """A colour per policy: fixed for passive and pid, cycling for the others."""
    out, k = [], 0
    for name in names:
        if name in POLICY_COLORS:
            out.append(POLICY_COLORS[name])
        else:
            out.append(_CYCLE[k % len(_CYCLE)])
            k += 1
    return out


# ---------------------------------------------------------------------------------------------------- Fig. 8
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
) -> None:
    """The paper's Fig. 8: d - d_eq [um], F_ext [N] and F_mp [N] over time, one line per trace, with the 10 ms
    envelope of the vibration on a log scale (where exponential growth and decay are straight lines) as an inset
    of the top panel.

    ``labels``: the legend entries (default :func:`fig8_label`); ``colors``: one per trace (default
    :func:`policy_colors` of the names). The benchmark draws passive, PID and the best trained policy at one
    condition; the demo draws the passive holder at two widths of cut.
    """
    names = [name for name, _ in traces]
    legend = list(labels) if labels is not None else [fig8_label(name, rec) for name, rec in traces]
    cols = list(colors) if colors is not None else policy_colors(names)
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
def plot_bars(results: Sequence[EvalResult], path: str | os.PathLike[str], title: str) -> None:
    """Bar chart per policy: mean steady RMS and peak vibration, steady RMS voltage (the steady window of the
    protocol) and chatter-free runs, error bars = std."""
    names = [r.name for r in results]
    colors = policy_colors(names)
    # (label, unit, value of a run, top of the range, log scale): the vibrations and the voltage span decades
    # between the passive holder and a good controller, so they are drawn on log axes
    panels: list[tuple[str, str, Callable[[dict[str, Any]], float], float | None, bool]] = [
        ("steady RMS vibration", "[µm], log scale", lambda r: float(r["rms_um"]), None, True),
        ("steady peak vibration", "[µm], log scale", lambda r: float(r["peak_um"]), None, True),
        ("steady RMS servovalve voltage", "[V], log scale", lambda r: float(r["u_rms_V"]), None, True),
        ("chatter-free runs", "[%]", lambda r: 0.0 if r["chatter"] else 100.0, 100.0, False),
    ]
    fig = new_figure(max(10.0, 2.0 * (0.65 * len(results) + 1.2)), 7.0)
    axes = fig.subplots(2, 2)
    x = np.arange(len(results))
    for ax, (label, unit, get, top, log) in zip(axes.flat, panels, strict=True):
        vals = [np.array([get(run) for run in res.runs], dtype=float) for res in results]
        mean = np.array([float(np.mean(v)) for v in vals])
        std = np.array([float(np.std(v)) for v in vals])
        lower = np.minimum(std, mean)  # the quantities are >= 0: clip the bars at the physical range
        upper = std if top is None else np.minimum(std, top - mean)
        positive = mean[mean > 0]
        log = log and positive.size > 0
        if log:
            lower = np.minimum(std, 0.9 * mean)  # a log axis has no 0: the lower bar stops at a tenth of the mean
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
            ax.set_xticklabels(names, rotation=30, ha="right", rotation_mode="anchor")
        else:
            ax.set_xticklabels(names)
        ax.grid(alpha=0.3, axis="y")
    fig.suptitle(title, fontsize=10)
    save_png(fig, path)


# ----------------------------------------------------------------------------------------------------- lobes
def plot_passive_lobes(
    lb: Lobes,
    p: TurningParams,
    limit: float,
    path: str | os.PathLike[str],
    *,
    random_rpm: tuple[float, float] = (1200.0, 2000.0),
    random_b_ratio: tuple[float, float] = (0.5, 2.0),
) -> None:
    """Lobe diagram: passive ``b_lim`` [mm] over ``lb.rpm``, stable region shaded, the lobe numbers K, the
    default condition of ``p`` (``limit``: ``b_lim`` at its speed [m]) and the box of ``TurningRandom-v0``'s
    draws (``random_rpm``, ``b0 = random_b_ratio x b_lim``)."""
    rpm, bl = lb.rpm, lb.b_lim * 1e3
    finite = np.isfinite(bl)
    rpm_lo, rpm_hi = float(rpm[0]), float(rpm[-1])
    fig = new_figure(9.0, 5.6)
    ax = fig.add_subplot(1, 1, 1)
    in_box = (rpm >= random_rpm[0]) & (rpm <= random_rpm[1]) & finite
    y_top = 1.12 * max(float(np.max(bl[finite])), random_b_ratio[1] * float(np.max(bl[in_box])))
    y_top = max(y_top, 1.3 * p.cut.b0 * 1e3)
    bl_draw = np.where(finite, bl, y_top)
    ax.fill_between(rpm, 0.0, bl_draw, color="tab:green", alpha=0.18, lw=0, label="stable (passive)")
    ax.plot(rpm, bl_draw, color="tab:green", lw=1.6, label="passive limit $b_{lim}$ (analytic)")
    # lobe numbers K (whole chatter waves per revolution) at the minimum of each lobe
    for K in np.unique(lb.lobe[lb.lobe >= 0]):
        sel = np.flatnonzero(lb.lobe == K)
        if len(sel) < 8:
            continue
        i = sel[int(np.argmin(bl[sel]))]
        ax.text(rpm[i], 0.25 * bl[i], f"K={K}", ha="center", va="center", fontsize=8, color="darkgreen")
    # TurningRandom-v0 draws: rpm 1200-2000, b0 = 0.5-2 x b_lim of the drawn machine (here the nominal one)
    r_box, b_box = rpm[in_box], bl[in_box]
    lo_r, hi_r = random_b_ratio
    xs = np.concatenate([r_box, r_box[::-1], r_box[:1]])
    ys = np.concatenate([lo_r * b_box, hi_r * b_box[::-1], lo_r * b_box[:1]])
    box_label = (
        f"TurningRandom-v0 draws: {random_rpm[0]:.0f}-{random_rpm[1]:.0f} rpm,\n"
        f"$b_0$ = {lo_r:g}-{hi_r:g} x $b_{{lim}}$ (nominal machine)"
    )
    ax.plot(xs, ys, color="tab:purple", ls="--", lw=1.2, label=box_label)
    b_min = float(np.min(bl[in_box]))
    ax.axhline(b_min, color="grey", ls=":", lw=1.0)
    ax.text(
        rpm_hi - 8.0,
        0.96 * b_min,
        f"min $b_{{lim}}$ over {random_rpm[0]:.0f}-{random_rpm[1]:.0f} rpm: {b_min:.3f} mm",
        ha="right",
        va="top",
        fontsize=8,
        color="dimgrey",
    )
    b0_mm = p.cut.b0 * 1e3
    ax.plot([p.cut.rpm], [b0_mm], "o", color="tab:red", ms=7, zorder=5, label="Turning-v0 default")
    ax.annotate(
        f"default: {p.cut.rpm:.0f} rpm, $b_0$ = {b0_mm:.4f} mm\n= {p.cut.b0 / limit:.2f} x $b_{{lim}}$"
        f" ({limit * 1e3:.4f} mm)",
        xy=(p.cut.rpm, b0_mm),
        xytext=(rpm_lo + 0.02 * (rpm_hi - rpm_lo), 0.86 * y_top),
        fontsize=9,
        color="tab:red",
        bbox={"boxstyle": "round", "fc": "white", "ec": "tab:red", "alpha": 0.9},
        arrowprops={"arrowstyle": "->", "color": "tab:red", "lw": 1.0},
    )
    ax.set_xlim(rpm_lo, rpm_hi)
    ax.set_ylim(0.0, y_top)
    ax.set_xlabel("spindle speed [rpm]")
    ax.set_ylabel("width (depth) of cut $b_0$ [mm]")
    ax.set_title(
        f"Passive stability lobes (valve closed), $k_s$ = {p.cut.k_s / 1e6:.0f} N/mm$^2$; "
        "K = chatter waves per revolution",
        fontsize=10,
    )
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8, framealpha=0.95)
    save_png(fig, path)


def plot_controller_lobes(
    p: TurningParams,
    passive: Lobes,
    controlled: Lobes,
    path: str | os.PathLike[str],
    *,
    title: str,
    controller_label: str,
    band: tuple[float, float] = (1200.0, 2000.0),
    smap: StabilityMap | None = None,
    map_name: str = "",
) -> None:
    """Analytic lobes of the passive holder and of a linear controller on the same speeds, the speed ``band`` of
    the stability gain shaded, the default condition of ``p``; with ``smap``, the simulated stability map of the
    policy ``map_name`` (stable points, chatter points, its boundary) on top."""
    rpm = passive.rpm
    fig = new_figure(9.0, 5.0)
    ax = fig.subplots()
    ax.plot(rpm, passive.b_lim * 1e3, color="C3", lw=1.6, label="passive (valve closed)")
    ax.plot(rpm, controlled.b_lim * 1e3, color="C0", lw=1.6, label=controller_label)
    ax.fill_between(rpm, 0, controlled.b_lim * 1e3, color="C0", alpha=0.12)
    ax.fill_between(rpm, 0, passive.b_lim * 1e3, color="C3", alpha=0.12)
    band_label = f"{band[0]:.0f}-{band[1]:.0f} rpm: where the stability gain is taken"
    ax.axvspan(*band, color="0.5", alpha=0.06, lw=0, label=band_label)
    ax.plot(p.cut.rpm, p.cut.b0 * 1e3, "ko", ms=5, label="Turning-v0 default")
    ax.set_xlabel("spindle speed [rpm]")
    ax.set_ylabel("width (depth) of cut $b_0$ [mm]")
    ax.set_ylim(0, 1.15 * float(np.max(np.concatenate([passive.b_lim, controlled.b_lim])) * 1e3))
    ax.set_title(title, fontsize=10)
    if smap is not None:
        R, B = np.meshgrid(smap.rpm, smap.b0 * 1e3)
        ok = smap.stable
        ax.scatter(R[ok], B[ok], s=6, marker="o", color="0.3", label=f"{map_name}: simulated stable")
        ax.scatter(R[~ok], B[~ok], s=8, marker="x", color="C1", label=f"{map_name}: simulated chatter")
        ax.set_ylim(0, max(ax.get_ylim()[1], 1.05 * float(np.max(smap.b0)) * 1e3))
        ax.plot(smap.rpm, smap.boundary() * 1e3, color="C2", lw=1.4, label=f"{map_name}: simulated boundary")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", fontsize=9)
    save_png(fig, path, tight=False)


def plot_valve_sweep(
    valve_hz: Sequence[float],
    gain: Sequence[float],
    path: str | os.PathLike[str],
    *,
    chatter_hz: float = 147.0,
    default_valve_hz: float = 150.0,
) -> None:
    """The stability gain (min b_lim with the PID over the passive one) against the valve natural frequency."""
    fig = new_figure(6.5, 4.0)
    ax = fig.subplots()
    ax.plot(valve_hz, gain, "o-", color="C0")
    ax.axhline(1.0, color="0.5", lw=0.8, ls="--")
    ax.axvline(chatter_hz, color="C3", lw=0.8, ls=":", label=f"chatter frequency ({chatter_hz:g} Hz)")
    ax.axvline(default_valve_hz, color="0.3", lw=0.8, ls="-.", label=f"default valve ({default_valve_hz:g} Hz)")
    ax.set_xlabel("servovalve natural frequency $\\omega_n / 2\\pi$ [Hz]")
    ax.set_ylabel("stability gain (min b_lim PID / passive)")
    ax.set_title("Stability gain of the cascade PID, re-tuned for each valve (lower bounds)", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    save_png(fig, path, tight=False)


# -------------------------------------------------------------------------------------------------- training
def plot_learning_curve(
    rows: Sequence[Mapping[str, float]], path: str | os.PathLike[str], title: str, selected: float | None = None
) -> None:
    """Held-out RMS vibration and chatter-free fraction against training steps (rows of ``evaluations.csv``:
    ``step``, ``rms_um``, ``no_chatter``); ``selected``: the step of the model kept (a vertical line)."""
    from matplotlib.ticker import FuncFormatter

    fig = new_figure(6.4, 3.6)
    ax = fig.subplots()
    steps = np.array([r["step"] for r in rows])
    rms = np.array([max(r["rms_um"], 1e-3) for r in rows])
    ax.plot(steps, rms, "o-", color="C0", label="RMS vibration")
    # A log axis only where the curve spans a decade: inside one, matplotlib labels minor ticks with
    # mantissa-and-exponent strings that run into each other (a curve that stays at the passive level).
    if rms.size and rms.max() > 10.0 * rms.min():
        ax.set_yscale("log")
    ax.set_xlabel("training steps")
    # steps in thousands: six-digit tick labels of a 200k-step run run into each other
    ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _pos: f"{x / 1e3:g}k"))
    ax.set_ylabel("held-out RMS vibration [um]", color="C0")
    ax2 = ax.twinx()
    ax2.plot(steps, [100 * r["no_chatter"] for r in rows], "s--", color="C3", label="no chatter")
    ax2.set_ylabel("runs without chatter [%]", color="C3")
    ax2.set_ylim(-5, 105)
    if selected is not None:
        ax.axvline(selected, color="0.3", lw=1.0, ls=":", label=f"model kept: step {selected:.0f}")
        ax.legend(fontsize=8, loc="best")  # not over the curve's own points
    ax.set_title(title, fontsize=9)
    ax.grid(True, alpha=0.3)
    save_png(fig, path)


# ------------------------------------------------------------------------------------------------ along the bar
def _short(name: str) -> str:
    """A policy's name as a legend writes it (``pid`` -> ``PID``)."""
    return "PID" if name == "pid" else name


def plot_bar_map(
    maps: Sequence[tuple[str, BarLobes]],
    path: str | os.PathLike[str],
    *,
    b0: float,
    title: str,
    labels: Sequence[str] | None = None,
    speeds: Sequence[float] = (),
) -> None:
    """Stability along the bar: one heat map per ``(name, BarLobes)`` side by side (x = position [mm from the
    tailstock], y = spindle speed [rpm], colour = ``b_lim`` [mm] on one shared log scale, the contour
    ``b_lim = b0`` [m]: at ``b0`` the cut chatters inside it), and below them the whole-bar limit
    (:attr:`BarLobes.whole_bar`) of each against the speed, its limit at mid-span dashed, ``speeds`` marked.
    ``maps`` are named as policies (colours of :func:`policy_colors`); ``labels``: the maps' titles (default the
    names)."""
    from matplotlib.colors import LogNorm
    from matplotlib.ticker import FixedLocator, NullLocator

    fig = new_figure(12.0, 9.0)
    fig.set_layout_engine("constrained")
    gs = fig.add_gridspec(2, len(maps), height_ratios=(1.3, 1.0))
    b0_mm = b0 * 1e3
    finite = np.concatenate([bl.b_lim[np.isfinite(bl.b_lim)] for _, bl in maps]) * 1e3
    vmin, vmax = float(np.min(finite)), float(np.max(finite))
    norm = LogNorm(vmin=vmin, vmax=vmax)
    colors = policy_colors([name for name, _ in maps])
    titles = list(labels) if labels is not None else [_short(name) for name, _ in maps]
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
        ax.plot(bl.rpm, bl.whole_bar * 1e3, color=colors[k], lw=1.8, label=f"{_short(name)}: whole bar (min over x)")
        mid_label = f"{_short(name)}: at {bl.positions[mid] * 1e3:.0f} mm only (mid-span)"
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
) -> None:
    """One simulated pass per ``(name, PassResult)`` along the bar: the vibration RMS per window [um, log scale]
    with the chattering windows shaded (top), and the analytic limit along the bar at the pass's speed against
    the pass's depth (bottom; ``limits``: ``(positions [m], b_lim [m])`` per pass, in their order).
    ``chatter_rms_um``: the RMS above which a window chatters, drawn as a line."""
    names = [name for name, _ in passes]
    colors = policy_colors(names)
    fig = new_figure(11.0, 7.5)
    top, bottom = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": (1.4, 1.0)})
    n = len(passes)
    band = 0.04  # height of a policy's band of chattering windows, fraction of the panel
    for k, (name, res) in enumerate(passes):
        x_mm = res.positions * 1e3
        label = f"{_short(name)}: {100 * res.chatter_free_fraction:.1f} % of the pass chatter-free"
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
            bottom.plot(x_mm, b_mm, "o-", ms=3, color=colors[k], lw=1.4, label=f"{_short(name)}: analytic $b_{{lim}}$")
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


# ------------------------------------------------------------------------------------------ controller responses
#: Units of a controller input's response in :func:`plot_controller_response`: (label, factor from SI).
_INPUT_UNITS = {
    "a_w": ("acceleration $a_w$ [V/(m/s$^2$)]", 1.0),
    "a_meas": ("filtered acceleration $a_{meas}$ [V/(m/s$^2$)]", 1.0),
    "i": ("coil current $i$ [V/mA]", 1e-3),
    "stroke": ("stroke $s$ [V/mm]", 1e-3),
}


def plot_controller_response(
    f_hz: Sequence[float] | np.ndarray[Any, Any],
    responses: Mapping[str, Mapping[str, Any]],
    compliance: Mapping[str, Any],
    path: str | os.PathLike[str],
    *,
    title: str,
    chatter_hz: float | None = None,
) -> None:
    """Linear controllers side by side: per input, the magnitude and phase of ``C_m(j omega)`` (voltage per unit
    of input, with the sample-and-hold; ``responses[name][input]`` complex arrays over ``f_hz``), and the relative
    compliance ``|D/F|`` of the loop each closes (``compliance[name]``, with ``"passive"``), [um/N]. Gains more
    than 1e4 below a panel's largest are cut off, and their phases (below 1e-3 of it) not drawn."""
    f = np.asarray(f_hz, dtype=float)
    inputs = [k for k in _INPUT_UNITS if any(k in r for r in responses.values())]
    names = list(dict.fromkeys([*compliance, *responses]))
    colors = dict(zip(names, policy_colors(names), strict=True))
    fig = new_figure(13.0, 3.2 * len(inputs) + 0.8)
    axes = fig.subplots(len(inputs), 3, squeeze=False)
    for row, key in enumerate(inputs):
        label, k = _INPUT_UNITS[key]
        mag, ph = axes[row, 0], axes[row, 1]
        top = max(float(np.max(np.abs(r[key]))) * k for r in responses.values() if key in r)
        for name, resp in responses.items():
            if key not in resp:
                continue
            c = np.asarray(resp[key]) * k
            mag.loglog(f, np.maximum(np.abs(c), 1e-12), color=colors[name], lw=1.3, label=name)
            # a phase where the gain is 1000x below the panel's largest says nothing about the loop: not drawn
            phase = np.where(np.abs(c) > 1e-3 * top, np.degrees(np.angle(c)), np.nan)
            ph.semilogx(f, phase, color=colors[name], lw=1.1, label=name)
        mag.set_ylim(max(mag.get_ylim()[0], 1e-4 * top), None)
        mag.set_ylabel(f"|C| from {label}", fontsize=8)
        ph.set_ylabel("phase of C [deg]", fontsize=8)
        ph.set_ylim(-185, 185)
        ph.set_yticks([-180, -90, 0, 90, 180])
        for ax in (mag, ph):
            ax.grid(True, which="both", alpha=0.25)
            if chatter_hz is not None:
                ax.axvline(chatter_hz, color="0.4", lw=0.8, ls=":")
        if row == len(inputs) - 1:
            mag.set_xlabel("frequency [Hz]")
            ph.set_xlabel("frequency [Hz]")
    ax = axes[0, 2]
    for name, g in compliance.items():
        ax.loglog(f, np.abs(np.asarray(g)) * 1e6, color=colors[name], lw=1.4, label=name)
    if chatter_hz is not None:
        ax.axvline(chatter_hz, color="0.4", lw=0.8, ls=":", label=f"passive peak {chatter_hz:.0f} Hz")
    ax.set_ylabel("closed-loop compliance |D/F| [um/N]", fontsize=8)
    ax.set_xlabel("frequency [Hz]")
    ax.grid(True, which="both", alpha=0.25)
    for r in range(1, len(inputs)):
        axes[r, 2].set_axis_off()
    # one legend for every panel, in the empty column below the compliance (with a dozen controllers a legend on
    # a panel covers its curves)
    from matplotlib.lines import Line2D  # optional dependency, imported where figures are drawn

    handles = [Line2D([], [], color=colors[n], lw=1.4, label=n) for n in names]
    if chatter_hz is not None:
        handles.append(Line2D([], [], color="0.4", lw=0.8, ls=":", label=f"passive peak {chatter_hz:.0f} Hz"))
    where = axes[1, 2] if len(inputs) > 1 else ax
    where.legend(handles=handles, fontsize=8, loc="upper left", frameon=len(inputs) == 1)
    fig.suptitle(title, fontsize=10)
    save_png(fig, path)
