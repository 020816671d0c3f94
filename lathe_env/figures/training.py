"""A training run's figure: its held-out evaluations against the training steps (:func:`plot_learning_curve`)."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence

import numpy as np

from lathe_env.figures.canvas import new_figure, save_png

__all__ = ["plot_learning_curve"]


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
