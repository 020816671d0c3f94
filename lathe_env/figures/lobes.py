"""Lobe diagrams: the passive lobes with their numbers and the random-condition box
(:func:`plot_passive_lobes`), passive and controlled analytic lobes with an optional simulated stability map
(:func:`plot_controller_lobes`), the PID's stability gain against the servovalve's bandwidth
(:func:`plot_valve_sweep`)."""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

from lathe_env.analysis import Lobes
from lathe_env.evaluation import StabilityMap
from lathe_env.figures.canvas import new_figure, save_png
from lathe_env.params import TurningParams

__all__ = ["plot_controller_lobes", "plot_passive_lobes", "plot_valve_sweep"]


def _slope_label(p: TurningParams) -> str:
    """The name of the cut's small-signal slope in a title: ``k_s`` of the linear law, the Kienzle tangent."""
    return "$k_s$" if p.cut.force_law == "linear" else "Kienzle tangent $k_t$"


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
        f"Passive stability lobes (valve closed), {_slope_label(p)} = {p.cut.k_t / 1e6:.0f} N/mm$^2$; "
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
