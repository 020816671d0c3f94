"""``rgb_array`` frames of the env: the last revolutions of the vibration and the two forces (matplotlib on an Agg
canvas, imported when the first frame is drawn: install the ``plot`` extra).

A :class:`TraceRenderer` keeps one figure per episode. Its axes stay fixed while the episode runs: time relative to
now over a window of fixed length, and y-limits on a 1-2-5 scale that only grow (so a recorded video does not
jitter); the axes are drawn once and each frame redraws only the three lines onto the saved background (blitting).
A frame costs about 2.5 ms against 100 ms when the whole figure was drawn anew for every frame (measured).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["TraceRenderer", "nice_limit"]

#: Panels: label, scale from SI to the plotted unit, colour.
_PANELS = (("d - d_eq [um]", 1e6, "C0"), ("F_mp [N]", 1.0, "C3"), ("F_ext [N]", 1.0, "C2"))


def nice_limit(value: float) -> float:
    """The smallest of 1, 2, 5 x 10^k at or above ``|value|`` (and at least 1e-3): a y-limit that changes rarely."""
    v = max(abs(value), 1e-3)
    k = math.floor(math.log10(v))
    for m in (1.0, 2.0, 5.0, 10.0):
        if m * 10.0**k >= v * (1 - 1e-12):
            return m * 10.0**k
    return 10.0 ** (k + 1)  # pragma: no cover - the loop ends at 10 x 10^k >= v


class TraceRenderer:
    """Frames of one episode: ``frame(trace)`` with rows ``(t [s], d - d_eq [m], F_mp [N], F_ext [N])``."""

    def __init__(self, title: str, window_s: float) -> None:
        try:
            import matplotlib

            matplotlib.use("Agg", force=False)
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure
        except ImportError as exc:  # pragma: no cover - depends on the install
            raise ImportError("rendering needs matplotlib: pip install 'lathe_env[plot]'") from exc
        self.fig = Figure(figsize=(6.4, 4.8), dpi=80)
        self.canvas = FigureCanvasAgg(self.fig)
        self.axes = self.fig.subplots(3, 1, sharex=True)
        self.window_ms = 1e3 * window_s
        self.lines: list[Any] = []
        for ax, (label, _, color) in zip(self.axes, _PANELS, strict=True):
            (line,) = ax.plot([], [], color=color, lw=1, animated=True)
            self.lines.append(line)
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
        self.axes[-1].set_xlim(-self.window_ms, 0.0)
        self.axes[-1].set_xlabel("t - now [ms]")
        if title:
            self.axes[0].set_title(title, fontsize=10)
        self.fig.tight_layout()
        self._limits = [0.0, 0.0, 0.0]
        self._background: list[Any] | None = None

    def _set_limits(self, values: list[NDArray[np.float64]]) -> None:
        """Grow a panel's y-limits (1-2-5 steps) when its values leave them; the background is then redrawn."""
        for k, (ax, v) in enumerate(zip(self.axes, values, strict=True)):
            finite = v[np.isfinite(v)]
            need = nice_limit(float(np.max(np.abs(finite)))) if finite.size else 1.0
            if need > self._limits[k]:
                self._limits[k] = need
                lo = 0.0 if k == 1 and (finite.size == 0 or float(np.min(finite)) >= 0.0) else -need
                ax.set_ylim(lo, need)  # the cutting force is >= 0: its panel starts at 0
                self._background = None

    def frame(self, trace: NDArray[np.float64]) -> NDArray[np.uint8]:
        """The RGB image (H, W, 3) of ``trace`` (the window ends at its last row)."""
        t_ms = (trace[:, 0] - trace[-1, 0]) * 1e3
        values = [trace[:, 1 + k] * scale for k, (_, scale, _) in enumerate(_PANELS)]
        self._set_limits(values)
        if self._background is None:
            for line in self.lines:
                line.set_data([], [])
            self.canvas.draw()
            self._background = [self.canvas.copy_from_bbox(ax.bbox) for ax in self.axes]
        for ax, line, bg, v in zip(self.axes, self.lines, self._background, values, strict=True):
            self.canvas.restore_region(bg)
            line.set_data(t_ms, v)
            ax.draw_artist(line)
        return np.ascontiguousarray(np.asarray(self.canvas.buffer_rgba())[..., :3])
