"""Linear (or linearised) controllers side by side: their frequency responses and the compliance of the loop
each closes (:func:`plot_controller_response`)."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from lathe_env.figures.canvas import new_figure, policy_colors, save_png

__all__ = ["plot_controller_response"]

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
    palette: Mapping[str, str] | None = None,
) -> None:
    """Linear controllers side by side: per input, the magnitude and phase of ``C_m(j omega)`` (voltage per unit
    of input, with the sample-and-hold; ``responses[name][input]`` complex arrays over ``f_hz``), and the relative
    compliance ``|D/F|`` of the loop each closes (``compliance[name]``, with ``"passive"``), [um/N]. Gains more
    than 1e4 below a panel's largest are cut off, and their phases (below 1e-3 of it) not drawn. ``palette``: fixed
    colours by name (the others cycle)."""
    f = np.asarray(f_hz, dtype=float)
    inputs = [k for k in _INPUT_UNITS if any(k in r for r in responses.values())]
    names = list(dict.fromkeys([*compliance, *responses]))
    colors = dict(zip(names, policy_colors(names, palette), strict=True))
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
