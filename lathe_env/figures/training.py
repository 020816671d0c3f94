"""A training run's figure: its held-out evaluations against the training steps (:func:`plot_learning_curve`)."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from lathe_env.figures.canvas import new_figure, save_png

__all__ = ["plot_learning_curve"]


def plot_learning_curve(
    rows: Sequence[Mapping[str, float]], path: str | os.PathLike[str], title: str, selected: float | None = None
) -> None:
    """Held-out RMS vibration and chatter-free fraction against training steps (rows of ``evaluations.csv``:
    ``step``, ``rms_um``, ``no_chatter``); ``selected``: the step of the model kept (a vertical line). Rows of a
    run selected by the machinist's score (``mrr``, ``i_rms_mA``, ``feasible``: :mod:`agents.pass_selection`) get
    a second panel: the selection set's removal rate (filled where every constraint held, hollow where one broke)
    and the coil current at the common depth."""
    from matplotlib.ticker import FuncFormatter

    machinist = bool(rows) and all(np.isfinite(r.get("mrr", np.nan)) for r in rows)
    fig = new_figure(6.4, 6.0 if machinist else 3.6)
    axes = fig.subplots(2, 1, sharex=True) if machinist else [fig.subplots()]
    ax = axes[0]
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
    if machinist:
        _selection_panel(axes[1], rows, steps, selected)
    save_png(fig, path)


def _selection_panel(ax: Any, rows: Sequence[Mapping[str, float]], steps: NDArray[Any], selected: float | None) -> None:
    """The machinist's selection score of each evaluation: removal rate [cm^3/min] and coil current [mA]."""
    mrr = np.array([r["mrr"] for r in rows])
    ok = np.array([r.get("feasible", 0.0) > 0.5 for r in rows])
    ax.plot(steps, mrr, "-", color="C2")
    if ok.any():  # no legend entry for a kind of point the run has none of
        ax.plot(steps[ok], mrr[ok], "o", color="C2", label="removal rate, constraints kept")
    if (~ok).any():
        ax.plot(steps[~ok], mrr[~ok], "o", mfc="none", color="C2", label="removal rate, a constraint broken")
    ax.set_ylabel("selection set's MRR [cm^3/min]", color="C2")
    ax.set_xlabel("training steps")
    ax2 = ax.twinx()
    current = np.array([r.get("i_rms_mA", np.nan) for r in rows])
    ax2.plot(steps, current, "^--", color="C1", label="coil current")
    ax2.set_ylabel("coil current RMS [mA]", color="C1")
    top = np.nanmax(current) if np.isfinite(current).any() else 0.0
    ax2.set_ylim(0.0, 1.15 * top if top > 0 else 1.0)  # a current at its maximum off the frame's edge
    if selected is not None:
        ax.axvline(selected, color="0.3", lw=1.0, ls=":")
    ax.legend(fontsize=8, loc="best")
    ax.grid(True, alpha=0.3)
