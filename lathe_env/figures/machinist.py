"""The machinist's benchmark in one figure: the chatter-free removal rate of a whole pass against the spindle
speed, one curve per holder, the nominal lobes' speed and each holder's best speed marked
(:func:`plot_mrr_speed`)."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence

import numpy as np

from lathe_env.analysis.along_bar import lobes_along_bar
from lathe_env.evaluation.machinist import MachinistResult
from lathe_env.evaluation.productivity import material_removal_rate
from lathe_env.figures.canvas import new_figure, policy_colors, save_png

__all__ = ["plot_mrr_speed"]


def plot_mrr_speed(
    res: MachinistResult,
    path: str | os.PathLike[str],
    *,
    names: Mapping[str, str] | None = None,
    order: Sequence[str] = (),
    palette: Mapping[str, str] | None = None,
) -> None:
    """MRR [cm^3/min] of the deepest chatter-free pass against speed [rpm] for every holder with a curve (the
    nominal plant), the passive holder's analytic whole-bar limit as a thin line (the oracle check of the
    simulation), the speed-selection point and each holder's best speed as markers. ``names``: legend names;
    ``order``: the order of the curves (others after)."""
    p, cfg = res.params, res.config
    shown = [n for n in order if n in res.scores and n not in ("speed selection", "lqg oracle")]
    shown += [n for n in res.scores if n not in shown and n not in ("speed selection", "lqg oracle")]
    colors = dict(zip(shown, policy_colors(shown, palette), strict=True))
    fig = new_figure(8.0, 4.6)
    ax = fig.add_subplot(1, 1, 1)
    grid = np.arange(min(cfg.speeds), max(cfg.speeds) + 0.5 * cfg.lobe_step, cfg.lobe_step)
    x0, x1 = p.bar.working_range
    whole = lobes_along_bar(p, np.linspace(x0, x1, 41), grid).whole_bar
    ax.plot(grid, [material_removal_rate(p, b, r) for b, r in zip(whole, grid, strict=True)], color="0.6", lw=0.8,
            label="passive, analytic whole-bar limit")  # fmt: skip
    for n in shown:
        s = res.scores[n]
        r = [lim.rpm for lim in s.curve]
        m = [lim.mrr for lim in s.curve]
        label = (names or {}).get(n, n)
        ax.plot(r, m, "o-", ms=3.5, lw=1.4, color=colors[n], label=label)
        ax.plot([s.best.rpm], [s.best.mrr], "*", ms=12, color=colors[n], mec="k", mew=0.5)
    sel = res.scores.get("speed selection")
    if sel is not None:
        ax.plot([sel.best.rpm], [sel.best.mrr], "D", ms=7, mfc="none", mec="k", mew=1.2,
                label=f"speed selection ({sel.best.rpm:.0f} rpm, nominal lobes)")  # fmt: skip
    ax.axvline(cfg.programmed_rpm, color="0.3", ls=":", lw=1)
    lo_y, hi_y = ax.get_ylim()
    ax.text(cfg.programmed_rpm, lo_y + 0.02 * (hi_y - lo_y), " programmed speed", va="bottom", fontsize=8,
            color="0.3")  # fmt: skip
    ax.set_xlabel("spindle speed [rpm]")
    ax.set_ylabel("chatter-free MRR, whole pass [cm$^3$/min]")
    ax.set_title(
        f"Turning-v{p.version}: deepest chatter-free pass over {x0 * 1e3:.0f}-{x1 * 1e3:.0f} mm "
        f"(stars: each holder's best speed)", fontsize=10,
    )  # fmt: skip
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    save_png(fig, path)
