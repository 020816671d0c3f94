"""The project's main job on the defaults: passive stability lobes and passive chatter runs of ``Turning-v0``.

Run as ``python -m lathe_env.demo --out results`` (needs the ``plot`` extra, matplotlib). It

* prints the default cutting condition and the analytic passive stability limit ``b_lim`` there;
* computes the analytic passive lobes over 1000-2500 rpm and draws them to ``OUT/lobes_passive.png``;
* runs ``gym.make("lathe_env/Turning-v0")`` with the valve voltage held at 0 (the passive holder, no
  controller) at the default condition (1.3 x ``b_lim``, chatters) and at 0.8 x ``b_lim`` (stable), for the
  default episode of 1 s and for 2 s so that the growth of chatter is visible, and draws the 2 s runs in the
  style of the paper's Fig. 8 (displacement, actuator force, cutting force) to ``OUT/fig8_passive.png``;
* writes a table of the runs and the analytic figures to ``OUT/summary.md`` and prints it.

Until a controller exists, this is the reference every controller will be compared with.
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

import lathe_env  # noqa: F401  (registers the environments)
from lathe_env.atomic import atomic_output, atomic_write
from lathe_env.params import TurningParams, default_params
from lathe_env.stability import Lobes, b_lim, lobes

__all__ = ["Run", "main", "plot_fig8", "plot_lobes", "run_passive", "summary_markdown"]

FloatArray = NDArray[np.float64]

#: Spindle speeds of the lobe diagram [1/min].
RPM_PLOT = (1000.0, 2500.0)
N_RPM_PLOT = 601
#: Spindle speeds drawn by ``TurningRandom-v0`` (:class:`lathe_env.RandomConditions`) [1/min].
RPM_RANDOM = (1200.0, 2000.0)
B_RATIO_RANDOM = (0.5, 2.0)
#: Width of cut of the stable comparison run, as a fraction of b_lim at the default speed.
STABLE_RATIO = 0.8
#: Length of the long runs [s].
LONG_EPISODE_S = 2.0


@dataclass(frozen=True)
class Run:
    """One episode with the valve voltage held at 0, as recorded from ``info`` at every step (SI units)."""

    label: str
    b0: float  #: width of cut [m]
    b_ratio: float  #: b0 / b_lim at the run's speed
    t: FloatArray  #: time at the end of each control step [s]
    vibration: FloatArray  #: d - d_eq [m]
    F_ext: FloatArray  #: actuator force A_p P_L [N]
    F_mp: FloatArray  #: cutting force [N]
    cut_fraction: FloatArray  #: fraction of the sub-steps of each control step in cut
    episode_return: float  #: sum of the rewards
    terminated: bool
    truncated: bool

    def second_half(self) -> FloatArray:
        """The vibration over the second half of the recorded episode [m]."""
        return self.vibration[len(self.vibration) // 2 :]

    def rms_um(self) -> float:
        """RMS of the vibration over the second half of the episode [um]."""
        v = self.second_half()
        return 1e6 * float(np.sqrt(np.mean(v * v)))

    def peak_um(self) -> float:
        """Peak |vibration| over the second half of the episode [um]."""
        return 1e6 * float(np.max(np.abs(self.second_half())))

    def growth_rate(self, window_s: float = 0.02) -> float:
        """Exponential growth rate of the vibration envelope over the second half [1/s] (< 0: decays).

        Least-squares slope of the log of the peak ``|vibration|`` in consecutive windows of ``window_s``.
        """
        half = len(self.t) // 2
        t, v = self.t[half:], np.abs(self.vibration[half:])
        dt = float(self.t[1] - self.t[0]) if len(self.t) > 1 else 1.0
        n = max(2, round(window_s / dt))
        m = len(v) // n
        if m < 2:
            return math.nan
        peaks = v[: m * n].reshape(m, n).max(axis=1)
        tc = t[: m * n].reshape(m, n).mean(axis=1)
        slope = np.polyfit(tc, np.log(np.maximum(peaks, 1e-300)), 1)[0]
        return float(slope)

    def dominant_hz(self) -> float:
        """Frequency of the largest spectral peak of the vibration over the second half [Hz] (Hann window)."""
        v = self.second_half()
        if len(v) < 8:
            return math.nan
        dt = float(self.t[1] - self.t[0])
        n_fft = max(1 << 16, len(v))  # zero-padded: the peak is read to about 0.03 Hz, not 1/T
        spec = np.abs(np.fft.rfft((v - v.mean()) * np.hanning(len(v)), n_fft))
        freqs = np.fft.rfftfreq(n_fft, dt)
        return float(freqs[1 + int(np.argmax(spec[1:]))])


def run_passive(
    label: str,
    params: TurningParams | None = None,
    *,
    b_lim_here: float,
    options: dict[str, Any] | None = None,
    seed: int = 0,
) -> Run:
    """One episode of ``lathe_env/Turning-v0`` (with ``params`` if given) with action 0 at every step.

    ``b_lim_here`` [m] is the passive limit at the run's speed, for the ratio recorded in the result.
    """
    kwargs: dict[str, Any] = {} if params is None else {"params": params}
    env = gym.make("lathe_env/Turning-v0", **kwargs)
    _, info = env.reset(seed=seed, options=options)
    action = np.zeros(1, np.float32)
    cols: dict[str, list[float]] = {k: [] for k in ("t", "vibration", "F_ext", "F_mp", "cut_fraction")}
    terminated = truncated = False
    b0 = float(info["b0"])
    ret = 0.0
    while not (terminated or truncated):
        _, reward, terminated, truncated, info = env.step(action)
        ret += float(reward)
        for k, col in cols.items():
            col.append(float(info[k]))
    env.close()
    arrays = {k: np.asarray(v, dtype=np.float64) for k, v in cols.items()}
    return Run(
        label=label,
        b0=b0,
        b_ratio=b0 / b_lim_here,
        t=arrays["t"],
        vibration=arrays["vibration"],
        F_ext=arrays["F_ext"],
        F_mp=arrays["F_mp"],
        cut_fraction=arrays["cut_fraction"],
        episode_return=ret,
        terminated=bool(terminated),
        truncated=bool(truncated),
    )


def _new_figure(width: float, height: float) -> Any:
    """A matplotlib ``Figure`` on an Agg canvas (no pyplot, no global backend state)."""
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ImportError("the demo needs matplotlib: pip install 'lathe_env[plot]'") from exc
    fig = Figure(figsize=(width, height), dpi=110)
    FigureCanvasAgg(fig)
    return fig


def plot_lobes(lb: Lobes, p: TurningParams, limit: float, path: Path) -> None:
    """Lobe diagram: passive ``b_lim`` [mm] over rpm, stable region shaded, default condition and random box.

    ``limit`` is ``b_lim`` at the default speed [m].
    """
    rpm, bl = lb.rpm, lb.b_lim * 1e3
    finite = np.isfinite(bl)
    fig = _new_figure(9.0, 5.6)
    ax = fig.add_subplot(1, 1, 1)
    in_box = (rpm >= RPM_RANDOM[0]) & (rpm <= RPM_RANDOM[1]) & finite
    y_top = 1.12 * max(float(np.max(bl[finite])), B_RATIO_RANDOM[1] * float(np.max(bl[in_box])))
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
    xs = np.concatenate([r_box, r_box[::-1], r_box[:1]])
    ys = np.concatenate([B_RATIO_RANDOM[0] * b_box, B_RATIO_RANDOM[1] * b_box[::-1], B_RATIO_RANDOM[0] * b_box[:1]])
    ax.plot(
        xs,
        ys,
        color="tab:purple",
        ls="--",
        lw=1.2,
        label="TurningRandom-v0 draws: 1200-2000 rpm,\n$b_0$ = 0.5-2 x $b_{lim}$ (nominal machine)",
    )
    b_min = float(np.min(bl[in_box]))
    ax.axhline(b_min, color="grey", ls=":", lw=1.0)
    ax.text(
        RPM_PLOT[1] - 8.0,
        0.96 * b_min,
        f"min $b_{{lim}}$ over 1200-2000 rpm: {b_min:.3f} mm",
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
        xytext=(1030.0, 0.86 * y_top),
        fontsize=9,
        color="tab:red",
        bbox={"boxstyle": "round", "fc": "white", "ec": "tab:red", "alpha": 0.9},
        arrowprops={"arrowstyle": "->", "color": "tab:red", "lw": 1.0},
    )
    ax.set_xlim(*RPM_PLOT)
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
    fig.tight_layout()
    atomic_output(path, lambda tmp: fig.savefig(tmp, format="png"), suffix=".png")


def _envelope(run: Run, window_s: float = 0.01) -> tuple[FloatArray, FloatArray]:
    """Peak ``|d - d_eq|`` [m] in consecutive windows of ``window_s``, and the window centres [s]."""
    dt = float(run.t[1] - run.t[0])
    n = max(1, round(window_s / dt))
    m = len(run.t) // n
    peaks = np.abs(run.vibration[: m * n]).reshape(m, n).max(axis=1)
    return run.t[: m * n].reshape(m, n).mean(axis=1), peaks


def plot_fig8(chatter: Run, stable: Run, path: Path) -> None:
    """Three stacked panels on one time axis (the paper's Fig. 8): d - d_eq [um], F_ext [N], F_mp [N].

    The top panel carries an inset with the vibration envelope on a log scale, where exponential growth and
    decay are straight lines.
    """
    fig = _new_figure(9.0, 8.0)
    axes = fig.subplots(3, 1, sharex=True)
    styles = ((chatter, "tab:red"), (stable, "tab:blue"))
    for run, color in styles:
        lab = f"{run.label}: $b_0$ = {run.b0 * 1e3:.4f} mm = {run.b_ratio:.2f} x $b_{{lim}}$"
        axes[0].plot(run.t, run.vibration * 1e6, color=color, lw=0.6, label=lab)
        axes[1].plot(run.t, run.F_ext, color=color, lw=0.6)
        axes[2].plot(run.t, run.F_mp, color=color, lw=0.6)
    axes[0].set_ylabel("workpiece rel. to tool\n$d - d_{eq}$ [µm]")
    axes[1].set_ylabel("actuator force\n$F_{ext} = A_p P_L$ [N]")
    axes[2].set_ylabel("cutting force\n$F_{mp}$ [N]")
    axes[2].set_xlabel("time since the tool entered the cut, t [s]")
    axes[0].legend(loc="lower left", fontsize=8, framealpha=0.95)
    axes[0].set_title("Passive holder (valve voltage 0, oil column closed); tool enters the cut at t = 0", fontsize=10)
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[2].set_xlim(0.0, float(max(chatter.t[-1], stable.t[-1])))
    ins = axes[0].inset_axes((0.09, 0.6, 0.33, 0.36))
    for run, color in styles:
        tc, pk = _envelope(run)
        ins.semilogy(tc, pk * 1e6, color=color, lw=1.0)
    ins.text(
        0.5,
        0.95,
        "10 ms envelope [µm], log scale",
        transform=ins.transAxes,
        ha="center",
        va="top",
        fontsize=7,
    )
    lo, hi = ins.get_ylim()
    ins.set_ylim(lo, hi * 10.0)  # headroom for the caption
    ins.set_xticks([0.0, 0.5, 1.0, 1.5, 2.0])
    ins.set_xticklabels([])
    ins.tick_params(labelsize=7)
    ins.grid(alpha=0.3, which="both")
    fig.align_ylabels(axes)
    fig.tight_layout()
    atomic_output(path, lambda tmp: fig.savefig(tmp, format="png"), suffix=".png")


def summary_markdown(runs: list[Run], p: TurningParams, limit: float, lb_box: Lobes) -> str:
    """The Markdown summary: a table of the runs and the analytic figures."""
    fin = np.isfinite(lb_box.b_lim)
    i_min = int(np.argmin(np.where(fin, lb_box.b_lim, np.inf)))
    lines = [
        "| run | b0 [mm] | b0/b_lim | RMS 2nd half [um] | peak 2nd half [um] | growth [1/s] | f_dom [Hz] "
        "| return | time in cut | terminated? |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for r in runs:
        end = f"yes, at {r.t[-1]:.3f} s" if r.terminated else f"no (truncated at {r.t[-1]:.2f} s)"
        lines.append(
            f"| {r.label} | {r.b0 * 1e3:.4f} | {r.b_ratio:.2f} | {r.rms_um():.3f} | {r.peak_um():.3f} "
            f"| {r.growth_rate():+.2f} | {r.dominant_hz():.1f} | {r.episode_return:.1f} "
            f"| {100 * float(np.mean(r.cut_fraction)):.1f} % | {end} |"
        )
    lb_here = lobes(p, p.cut.rpm)
    lines += [
        "",
        "Vibration = d - d_eq (workpiece relative to tool, about the static equilibrium of steady cutting), "
        "valve voltage 0 at every step, start 'entry', seed 0. growth: slope of the log of the 20 ms "
        "envelope over the second half; f_dom: largest spectral peak over the second half; return: sum of "
        "the env's rewards over the episode.",
        "",
        "| analytic (passive, valve closed) | value |",
        "|---|---|",
        f"| b_lim at the default {p.cut.rpm:.0f} rpm | {limit * 1e3:.4f} mm "
        f"(chatter at {lb_here.f_chatter[0]:.1f} Hz, lobe K = {lb_here.lobe[0]}) |",
        f"| default b0 / b_lim | {p.cut.b0 / limit:.3f} |",
        f"| min b_lim over {RPM_RANDOM[0]:.0f}-{RPM_RANDOM[1]:.0f} rpm "
        f"| {lb_box.b_lim[i_min] * 1e3:.4f} mm at {lb_box.rpm[i_min]:.1f} rpm "
        f"({lb_box.f_chatter[i_min]:.1f} Hz, K = {lb_box.lobe[i_min]}) |",
        f"| default b0 / min b_lim | {p.cut.b0 / lb_box.b_lim[i_min]:.3f} |",
    ]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Compute, run, plot and summarise (see the module docstring); return 0."""
    ap = argparse.ArgumentParser(
        prog="python -m lathe_env.demo",
        description="Passive stability lobes and passive chatter runs of lathe_env/Turning-v0.",
    )
    ap.add_argument("--out", default="results", help="output directory (default: results)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()

    p = default_params()
    limit = float(b_lim(p, p.cut.rpm))
    print(f"default cutting condition: {p.cut.rpm:.0f} rpm, b0 = {p.cut.b0 * 1e3:.4f} mm")
    print(
        f"analytic passive limit b_lim({p.cut.rpm:.0f} rpm) = {limit * 1e3:.4f} mm, b0/b_lim = {p.cut.b0 / limit:.3f}"
    )

    lb = lobes(p, np.linspace(*RPM_PLOT, N_RPM_PLOT))
    lb_box = lobes(p, np.linspace(*RPM_RANDOM, 1601))
    plot_lobes(lb, p, limit, out / "lobes_passive.png")

    p_stable = p.replace(cut=p.cut.replace(b0=STABLE_RATIO * limit))
    long = p.sim.replace(episode_s=LONG_EPISODE_S)
    entry = {"start": "entry"}
    runs = [
        run_passive("default (Turning-v0)", b_lim_here=limit),
        run_passive(f"stable {STABLE_RATIO} x b_lim", p_stable, b_lim_here=limit),
        run_passive(f"default, {LONG_EPISODE_S:.1f} s", p.replace(sim=long), b_lim_here=limit, options=entry),
        run_passive(
            f"stable {STABLE_RATIO} x b_lim, {LONG_EPISODE_S:.1f} s",
            p_stable.replace(sim=long),
            b_lim_here=limit,
            options=entry,
        ),
    ]
    plot_fig8(runs[2], runs[3], out / "fig8_passive.png")

    md = summary_markdown(runs, p, limit, lb_box)
    atomic_write(out / "summary.md", "# Passive reference (no controller)\n\n" + md)
    print()
    print(md)
    print(f"results in {out.resolve()}/: lobes_passive.png, fig8_passive.png, summary.md")
    print(f"({time.perf_counter() - t0:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
