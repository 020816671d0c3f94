"""Every figure of the project, drawn with matplotlib on Agg canvases (no pyplot state; install the ``plot`` extra).

The library, the agents and the command line all draw here, so one look is kept: :func:`new_figure` makes a
figure, :func:`save_png` writes it atomically (a reader never sees half a PNG).
"""

from __future__ import annotations

import os
from typing import Any

from lathe_env.atomic import atomic_output

__all__ = ["new_figure", "save_png"]

#: Resolution of every saved figure [dots per inch].
DPI = 110


def new_figure(width: float, height: float, dpi: int = DPI) -> Any:
    """A matplotlib ``Figure`` of ``width`` x ``height`` inches on its own Agg canvas.

    matplotlib is imported here, not at module level, because it is an optional extra: ``import lathe_env``
    and the environments must not need it.
    """
    try:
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
