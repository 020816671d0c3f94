"""Drawing of time traces (matplotlib, Agg backend; install the ``plot`` extra)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["render_traces"]


def render_traces(trace: NDArray[np.float64], title: str = "") -> NDArray[np.uint8]:
    """An RGB image (H, W, 3) of ``trace`` rows ``(t [s], d - d_eq [m], F_mp [N], F_ext [N])``.

    Three stacked panels on a shared time axis: relative vibration in micrometres, cutting force and actuator
    force in newtons.
    """
    try:
        import matplotlib

        matplotlib.use("Agg", force=False)
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ImportError("rendering needs matplotlib: pip install 'lathe_env[plot]'") from exc
    fig = Figure(figsize=(6.4, 4.8), dpi=80)
    canvas = FigureCanvasAgg(fig)
    axes = fig.subplots(3, 1, sharex=True)
    t = trace[:, 0] * 1e3
    axes[0].plot(t, trace[:, 1] * 1e6, color="C0", lw=1)
    axes[0].set_ylabel("d - d_eq [um]")
    axes[1].plot(t, trace[:, 2], color="C3", lw=1)
    axes[1].set_ylabel("F_mp [N]")
    axes[2].plot(t, trace[:, 3], color="C2", lw=1)
    axes[2].set_ylabel("F_ext [N]")
    axes[2].set_xlabel("t [ms]")
    for ax in axes:
        ax.grid(alpha=0.3)
    if title:
        axes[0].set_title(title, fontsize=10)
    fig.tight_layout()
    canvas.draw()
    img = np.asarray(canvas.buffer_rgba())[..., :3]
    return np.ascontiguousarray(img)
