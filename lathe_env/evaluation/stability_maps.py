"""Simulated stability maps: the closed loop of any policy on a grid of widths of cut and spindle speeds.

The third route to the stability boundary (beside the frequency domain and the semi-discretisation of
:mod:`lathe_env.analysis`), the only one that holds for nonlinear policies (neural networks): every grid point
is simulated, all at once in one vector env, and classified by the growth rate of its vibration.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lathe_env.analysis.frequency import b_lim
from lathe_env.envs.config import EnvConfig
from lathe_env.evaluation.metrics import dominant_frequency, growth_rate, rms
from lathe_env.evaluation.rollout import Policy, policy_env_config, progress_bar, run_lockstep
from lathe_env.params import TurningParams
from lathe_env.plant import OUT, simulate

__all__ = [
    "GAIN_AMPLITUDES",
    "StabilityGain",
    "StabilityMap",
    "simulated_growth_rate",
    "stability_gain",
    "stability_map",
]

FloatArray = NDArray[np.float64]


def simulated_growth_rate(params: list[TurningParams], duration: float = 4.0, perturbation: float = 1e-6) -> FloatArray:
    """Growth rate [1/s] of the passive vibration of each parameter set, from the simulator (one batch run).

    Each machine starts in the steady cutting equilibrium with the workpiece displaced by ``perturbation`` [m],
    small against the chip so that the tool stays in the cut and the linear theory applies.
    """
    out = simulate(params, duration, start="steady", perturbation=perturbation)
    return growth_rate(out[:, :, OUT.MSV], params[0].sim.dt_control)


@dataclass(frozen=True)
class StabilityMap:
    """Simulated stability of a policy on a grid: arrays ``(len(b_grid), len(rpm_grid))``.

    ``growth`` [1/s]: exponential growth rate of the vibration over the second half (seed-averaged);
    ``left_cut``: the tool left the cut in some seed; ``f_dominant`` [Hz]: the largest spectral peak of the
    vibration; ``stable``: the tool never left the cut, and ``growth < 0``, or the vibration has decayed to the
    round-off floor (below 1e-6 of the initial perturbation, where a fitted growth rate means nothing), or it
    ends smaller than it started (RMS of the last eighth against that of the first 50 ms: a valve's dead band or
    hysteresis leaves a small limit cycle, not a decay).
    """

    rpm: FloatArray
    b0: FloatArray
    growth: FloatArray
    left_cut: NDArray[np.bool_]
    f_dominant: FloatArray
    stable: NDArray[np.bool_]

    def boundary(self) -> FloatArray:
        """Per speed, the largest ``b0`` below which every grid point is stable (linear interpolation of the
        growth rate to its zero between the last stable and the first unstable point where it changes sign there,
        else their midpoint; always between the two) [m]; NaN if none."""
        out = np.full(self.rpm.shape, np.nan)
        for j in range(self.rpm.size):
            bad = np.flatnonzero(~self.stable[:, j])
            if bad.size == 0 or bad[0] == 0:
                continue
            i = bad[0]
            g0, g1 = self.growth[i - 1, j], self.growth[i, j]
            # the growth rate's zero only where it changes sign between the two points; a point stable by
            # settling (a small limit cycle, growth about zero either sign) locates no zero: the midpoint. (The
            # old test g1 > g0 extrapolated from two positive or two negative rates, to a negative boundary.)
            a = g0 / (g0 - g1) if (g0 < 0.0 < g1 and not self.left_cut[i, j]) else 0.5
            out[j] = self.b0[i - 1] + a * (self.b0[i] - self.b0[i - 1])
        return out


def stability_map(
    policy: Policy,
    params: TurningParams,
    rpm_grid: ArrayLike,
    b_grid: ArrayLike,
    *,
    seeds: tuple[int, ...] = (0,),
    duration: float = 2.0,
    perturbation: float = 1e-6,
    sensor_noise: bool = False,
    progress: bool = False,
    env_kwargs: EnvConfig | Mapping[str, Any] | None = None,
    start: str = "steady",
) -> StabilityMap:
    """Run ``policy`` (anything with SB3's ``predict``) on every (b0, rpm) of the grid at once and classify.

    Each point starts in the steady cutting equilibrium with the workpiece displaced by ``perturbation`` [m]
    (the linear regime, so that the growth rate measures the stability of the loop) and runs ``duration`` s;
    the growth rate is fitted over the second half (:func:`growth_rate`). Sensor noise is off by default: with
    it, a stable closed loop settles on a noise floor whose fitted growth is about zero, which blurs the
    classification near the boundary; pass ``sensor_noise=True`` to map the loop as the sensors see it.
    ``env_kwargs`` are the TurningEnv options the policy needs, by default the policy's own (its
    ``env_kwargs``: a trained model's observation history, say); a caller's other value of one of those is a
    ``ValueError`` (:func:`~lathe_env.evaluation.rollout.policy_env_config`).
    ``start="entry"``: every point starts at tool entry instead (at rest, the full chip at ``t = 0``: the
    transient a policy meets first on a real cut; ``perturbation`` is then unused).
    """
    cfg = policy_env_config(policy, env_kwargs, "stability_map", params.version)
    if start not in ("steady", "entry"):
        raise ValueError(f"start must be 'steady' or 'entry', got {start!r}")
    rpm = np.atleast_1d(np.asarray(rpm_grid, dtype=float))
    bs = np.atleast_1d(np.asarray(b_grid, dtype=float))
    if rpm.size == 0 or bs.size == 0 or not seeds:
        raise ValueError("rpm_grid, b_grid and seeds must be non-empty")
    base = params.replace(sim=params.sim.replace(episode_s=duration))
    if not sensor_noise:
        base = base.replace(sensor=base.sensor.replace(acc_noise=0.0, current_noise=0.0))
    points = [(i, j, s) for i in range(bs.size) for j in range(rpm.size) for s in seeds]
    plist = [base.replace(cut=base.cut.replace(rpm=float(rpm[j]), b0=float(bs[i]))) for i, j, _ in points]
    bar = progress_bar(progress, base.sim.max_steps, f"stability map {bs.size} x {rpm.size}")
    rec = run_lockstep(
        policy,
        plist,
        [s for _, _, s in points],
        {"start": "steady", "perturbation": perturbation} if start == "steady" else {"start": "entry"},
        (lambda _k: bar.update(1)) if bar else None,
        cfg,
    )
    if bar is not None:
        bar.close()
    dt = base.sim.dt_control
    v = rec["vibration"]
    half = v[v.shape[0] // 2 :]
    sigma = growth_rate(v**2, dt, window=0.02, skip=duration / 2)
    f_dom = np.asarray(dominant_frequency(half, dt))
    left = ~rec["in_cut"].all(axis=0) | rec["terminated"]
    # the vibration is d - d_eq with d_eq ~ 1e-5 m: a decayed run reaches the round-off floor (~1e-20 m), where
    # its "growth" fit is about zero; such a run is stable
    # (from entry the reference is the entry transient's own size: the RMS of the run's first 50 ms)
    early = np.asarray(rms(v[: max(1, round(0.05 / dt))]))
    ref = abs(perturbation) if start == "steady" else early
    late = np.asarray(rms(half[-max(1, half.shape[0] // 4) :]))
    decayed = late < 1e-6 * ref
    # A loop with a dead band or hysteresis (the realistic valve) does not decay to zero: it settles on a small
    # limit cycle whose fitted growth is about zero, either sign. It is stable if it ends smaller than it started
    # (chatter only grows); for a linear loop this is the sign of the growth rate again.
    shrunk = late < early
    shape = (bs.size, rpm.size, len(seeds))
    growth = np.asarray(sigma).reshape(shape).mean(axis=2)
    left_cut = np.asarray(left.reshape(shape).any(axis=2), dtype=bool)
    gone = decayed.reshape(shape).all(axis=2)
    settled = shrunk.reshape(shape).all(axis=2)
    f_dominant = f_dom.reshape(shape)[:, :, 0]
    stable = ((growth < 0) | gone | settled) & ~left_cut
    return StabilityMap(rpm=rpm, b0=bs, growth=growth, left_cut=left_cut, f_dominant=f_dominant, stable=stable)


#: The starts of :func:`stability_gain`: kicks of 1, 10 and 50 um from steady cutting (and tool entry).
GAIN_AMPLITUDES = (1e-6, 1e-5, 5e-5)


@dataclass(frozen=True)
class StabilityGain:
    """The simulated stability gain of a policy for each start (:func:`stability_gain`).

    ``rpm`` (n_rpm,) [1/min]; ``passive`` (n_rpm,) the analytic passive limit [m]; ``boundary`` maps each start
    (a kick amplitude [m], or ``"entry"``) to the policy's simulated boundary per speed [m] (NaN where the first
    depth of the grid already chatters); ``by_start`` maps each start to its gain, the smallest boundary over the
    speeds divided by the smallest passive limit over them; ``worst`` is the smallest of those gains.
    """

    rpm: FloatArray
    passive: FloatArray
    boundary: dict[float | str, FloatArray]
    by_start: dict[float | str, float]

    @property
    def worst(self) -> float:
        """The gain that holds from every start: the minimum of :attr:`by_start`."""
        return min(self.by_start.values())

    def summary(self) -> str:
        """One line: the gain per start and the worst case."""
        parts = [f"{k if isinstance(k, str) else f'{k * 1e6:g} um'}: {g:.2f}" for k, g in self.by_start.items()]
        return f"stability gain {', '.join(parts)}; worst {self.worst:.2f}"


def stability_gain(
    policy: Policy,
    params: TurningParams,
    rpm_grid: ArrayLike,
    amplitudes: tuple[float, ...] = GAIN_AMPLITUDES,
    include_entry: bool = True,
    *,
    b_grid: ArrayLike | None = None,
    duration: float = 2.0,
    seeds: tuple[int, ...] = (0,),
    sensor_noise: bool = False,
    env_kwargs: EnvConfig | Mapping[str, Any] | None = None,
) -> StabilityGain:
    """The stability gain of ``policy`` over ``rpm_grid`` from every start a user meets.

    A linear controller's stable region does not depend on how the vibration starts; a nonlinear one's (a
    network, anything that saturates or has a dead band) does, so the boundary is simulated
    (:func:`stability_map`) from steady cutting kicked by each of ``amplitudes`` [m] and, with
    ``include_entry``, from tool entry. Gain of a start: ``min_rpm boundary / min_rpm b_lim_passive`` (the
    passive limit is analytic: the passive machine is linear). ``b_grid`` [m] (default 25 depths from 0.5 to 6 x
    the smallest passive limit, geometric) must span the boundary: a boundary at its last depth means "at least".
    ``env_kwargs`` default to the policy's own env options (its ``env_kwargs``); a caller's other value of one of
    them is a ``ValueError`` (:func:`~lathe_env.evaluation.rollout.policy_env_config`).
    """
    cfg = policy_env_config(policy, env_kwargs, "stability_gain", params.version)
    rpm = np.atleast_1d(np.asarray(rpm_grid, dtype=float))
    if rpm.size == 0:
        raise ValueError("rpm_grid must be non-empty")
    if any(not (math.isfinite(a) and a > 0) for a in amplitudes):
        raise ValueError(f"amplitudes must be finite and > 0 [m], got {amplitudes}")
    if not amplitudes and not include_entry:
        raise ValueError("no start: give amplitudes or include_entry=True")
    passive = np.asarray(b_lim(params, rpm), dtype=float).reshape(rpm.shape)
    floor = float(np.min(passive))
    bs = np.geomspace(0.5 * floor, 6.0 * floor, 25) if b_grid is None else np.asarray(b_grid, dtype=float)
    starts: list[float | str] = [float(a) for a in amplitudes] + (["entry"] if include_entry else [])
    boundary: dict[float | str, FloatArray] = {}
    gains: dict[float | str, float] = {}
    for st in starts:
        m = stability_map(
            policy,
            params,
            rpm,
            bs,
            seeds=seeds,
            duration=duration,
            perturbation=st if isinstance(st, float) else 0.0,
            sensor_noise=sensor_noise,
            env_kwargs=cfg,
            start="entry" if st == "entry" else "steady",
        )
        bnd = m.boundary()
        # every depth of the grid stable at a speed: the boundary is beyond it (counted as the last depth)
        all_stable = m.stable.all(axis=0)
        bnd = np.where(all_stable, bs[-1], bnd)
        boundary[st] = bnd
        gains[st] = float(np.min(np.nan_to_num(bnd, nan=0.0)) / floor)  # NaN: chatter at the first depth
    return StabilityGain(rpm=rpm, passive=passive, boundary=boundary, by_start=gains)
