"""``python train.py demo``: the project's main job on the defaults, passive stability lobes and passive chatter
runs of ``Turning-v0`` (needs the ``plot`` extra, matplotlib). It

* prints the default cutting condition and the analytic passive stability limit ``b_lim`` there;
* computes the analytic passive lobes over 1000-2500 rpm and draws them to ``OUT/lobes_passive.png``;
* runs ``gym.make("lathe_env/Turning-v0")`` with the valve voltage held at 0 (the passive holder, no
  controller) at the default condition (1.3 x ``b_lim``, chatters) and at 0.8 x ``b_lim`` (stable), for the
  default episode of 1 s and for 2 s so that the growth of chatter is visible, and draws the 2 s runs in the
  style of the paper's Fig. 8 (displacement, actuator force, cutting force) to ``OUT/fig8_passive.png``;
* writes a table of the runs and the analytic figures to ``OUT/summary.md`` and prints it.

This is the reference every controller is compared with.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

import lathe_env  # noqa: F401  (registers the environments)
from lathe_env.atomic import atomic_write
from lathe_env.cli.common import require_plotting
from lathe_env.evaluation.metrics import dominant_frequency, growth_rate, peak, rms
from lathe_env.figures import plot_fig8, plot_passive_lobes
from lathe_env.params import TurningParams, default_params
from lathe_env.stability import Lobes, b_lim, lobes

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
#: Window of the growth-rate fit [s] and zero-padded FFT length of the dominant frequency.
GROWTH_WINDOW_S = 0.02
N_FFT = 1 << 16


@dataclass
class DemoArgs:
    """Passive stability lobes and passive chatter runs of lathe_env/Turning-v0 (lobes_passive.png,
    fig8_passive.png, summary.md)."""

    out: str = "results"
    """output folder"""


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

    @property
    def dt(self) -> float:
        """Control period [s]."""
        return float(self.t[1] - self.t[0])

    def second_half(self) -> FloatArray:
        """The vibration over the second half of the recorded episode [m]."""
        return self.vibration[len(self.vibration) // 2 :]

    def rms_um(self) -> float:
        """RMS of the vibration over the second half of the episode [um]."""
        return 1e6 * float(rms(self.second_half()))

    def peak_um(self) -> float:
        """Peak |vibration| over the second half of the episode [um]."""
        return 1e6 * float(peak(self.second_half()))

    def growth_rate(self) -> float:
        """Exponential growth rate of the vibration over the second half [1/s] (< 0: decays): the RMS over
        windows of 20 ms fitted by ``exp(sigma t)`` (:func:`lathe_env.evaluation.metrics.growth_rate`)."""
        skip = (len(self.vibration) // 2) * self.dt
        return float(growth_rate(self.vibration**2, self.dt, window=GROWTH_WINDOW_S, skip=skip))

    def dominant_hz(self) -> float:
        """Frequency of the largest spectral peak of the vibration over the second half [Hz], zero-padded."""
        return float(dominant_frequency(self.second_half(), self.dt, n_fft=N_FFT))

    def record(self) -> dict[str, Any]:
        """The time records as :func:`lathe_env.figures.plot_fig8` takes them."""
        return {"t": self.t, "vibration": self.vibration, "F_ext": self.F_ext, "F_mp": self.F_mp}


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
    # the registered TimeLimit is the default episode's; a longer run needs its own
    steps = (default_params() if params is None else params).sim.max_steps
    env = gym.make("lathe_env/Turning-v0", max_episode_steps=steps, **kwargs)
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


def summary_markdown(runs: Sequence[Run], p: TurningParams, limit: float, lb_box: Lobes) -> str:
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
        "valve voltage 0 at every step, start 'entry', seed 0. growth: slope of the log of the RMS over 20 ms "
        "windows in the second half; f_dom: largest spectral peak over the second half; return: sum of "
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


def run(cfg: DemoArgs, argv: Sequence[str]) -> int:
    """Compute, run, plot and summarise (see the module docstring)."""
    require_plotting("demo")
    out = Path(cfg.out)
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
    plot_passive_lobes(lb, p, limit, out / "lobes_passive.png", random_rpm=RPM_RANDOM, random_b_ratio=B_RATIO_RANDOM)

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
    chatter, stable = runs[2], runs[3]
    plot_fig8(
        [(r.label, r.record()) for r in (chatter, stable)],
        out / "fig8_passive.png",
        title="Passive holder (valve voltage 0, oil column closed); tool enters the cut at t = 0",
        labels=[f"{r.label}: $b_0$ = {r.b0 * 1e3:.4f} mm = {r.b_ratio:.2f} x $b_{{lim}}$" for r in (chatter, stable)],
        colors=["tab:red", "tab:blue"],
    )

    md = summary_markdown(runs, p, limit, lb_box)
    atomic_write(out / "summary.md", "# Passive reference (no controller)\n\n" + md)
    print()
    print(md)
    print(f"results in {out.resolve()}/: lobes_passive.png, fig8_passive.png, summary.md")
    print(f"({time.perf_counter() - t0:.1f} s)")
    return 0
