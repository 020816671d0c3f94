"""The figures' common ground: a figure on its own Agg canvas (:func:`new_figure`), its atomic PNG
(:func:`save_png`), and how policies are told apart (:func:`policy_colors`, :func:`legend_name`).

The figures know no policy by name: a caller that wants fixed colours or legend names for some policies (the
command line passes the baselines' of :mod:`agents.baselines.registry`) passes them as ``palette`` and
``legend``."""

from __future__ import annotations

import io
import os
from collections.abc import Mapping, Sequence
from typing import Any

from lathe_env.atomic import atomic_write

__all__ = ["DPI", "legend_name", "new_figure", "policy_colors", "save_png"]

#: Resolution of every saved figure [dots per inch].
DPI = 110

#: the tableau colours first, then darker ones: a v1 benchmark draws up to a dozen policies, all distinct
_CYCLE = (
    "tab:green", "tab:purple", "tab:orange", "tab:brown", "tab:pink", "tab:olive", "tab:cyan", "tab:gray",
    "black", "darkgoldenrod", "navy", "darkred", "lime", "teal", "magenta", "sienna",
)  # fmt: skip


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
    """Write ``fig`` to ``path`` as a PNG of 256 colours, atomically (:func:`lathe_env.atomic.atomic_write`).

    Line plots have a few dozen colours and their anti-aliased edges: an adaptive palette of 256 (Pillow's
    octree, no dithering) looks the same and the file is about a third of the full-colour one (measured on the
    shipped figures: 4.7 MB of PNG became 1.5 MB), which keeps the repository light as figures are re-run."""
    if tight:
        fig.tight_layout()
    from PIL import Image  # matplotlib's own dependency, so there whenever a figure is

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=fig.dpi)
    buf.seek(0)
    image = Image.open(buf).convert("RGB").quantize(256, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE)
    out = io.BytesIO()
    image.save(out, format="PNG", optimize=True)
    atomic_write(path, out.getvalue())


def policy_colors(names: Sequence[str], palette: Mapping[str, str] | None = None) -> list[str]:
    """A colour per policy: ``palette``'s for the names it has, cycling for the others."""
    fixed = palette or {}
    out, k = [], 0
    for name in names:
        if name in fixed:
            out.append(fixed[name])
        else:
            out.append(_CYCLE[k % len(_CYCLE)])
            k += 1
    return out


def legend_name(name: str, legend: Mapping[str, str] | None = None) -> str:
    """A policy's name as a legend writes it: ``legend``'s entry for it (``pid`` -> ``PID``), else the name."""
    return (legend or {}).get(name, name)
