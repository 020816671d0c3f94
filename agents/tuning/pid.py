"""Tuning of the cascade PID (:mod:`agents.baselines.pid`): the analytic objectives on training conditions
(rig version 0), the simulated objective of the realistic rig (version 1), the differential-evolution search and
the stability gain against the servovalve's bandwidth (``python train.py tune-pid``, ``valve-sweep``)."""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from agents.baselines.pid import GAINS_FILE, GAINS_FILE_V1, CascadePID, PIDGains, centring_gain, default_gains
from lathe_env import stability
from lathe_env.envs.config import RandomConditions
from lathe_env.evaluation import metrics, run_lockstep
from lathe_env.params import TurningParams, default_params

__all__ = [
    "CAP",
    "GAIN_RPM",
    "TuneObjective",
    "TuneObjectiveV1",
    "score",
    "stability_gain",
    "stability_ratios",
    "training_conditions",
    "tune",
    "tune_v1",
    "valve_sweep",
]


def training_conditions(n: int, seed: int) -> list[TurningParams]:
    """``n`` machines and cutting conditions drawn as ``TurningRandom-v0`` draws them (seeded)."""
    rng = np.random.default_rng(seed)
    rc = RandomConditions()
    return [rc.draw(default_params(), rng)[0] for _ in range(n)]


def score(gains: PIDGains, conditions: list[TurningParams], episode_s: float = 0.6, seed: int = 0) -> float:
    """Tuning objective: mean RMS vibration [um] over the second half of an entry episode of each condition."""
    plist = [c.replace(sim=c.sim.replace(episode_s=episode_s)) for c in conditions]
    rec = run_lockstep(CascadePID(conditions[0], gains), plist, [seed + k for k in range(len(plist))])
    v = rec["vibration"]
    rms = np.asarray(metrics.rms(v[v.shape[0] // 2 :])) * 1e6
    rms = np.where(rec["terminated"], 1e4, rms)  # a run that hit the damage limit is as bad as it gets
    return float(np.mean(rms))


# Tuned in "signed log" coordinates z in [-1, 1]: gain = sign(z) 10^(lo + (hi - lo) |z|) (so z near 0 is a gain
# of about 10^lo, effectively off). The signs are left to the tuner: which sign damps depends on the phase of the
# valve at the chatter frequency. kp_i stays below the discrete stability limit of the current loop (about 900 V/A
# at 2 kHz with R = 200 ohm, L = 0.22 H).
_SPACE = (("kp_a", -8.0, -4.0), ("kd_a", -11.0, -7.0), ("ki_a", -5.0, 0.0))
_KP_I = (1.0, 2.8)
#: Stability ratios are capped here in the objective: beyond it the valve, not the gains, limits.
CAP = 2.5


def _signed(z: float, lo: float, hi: float) -> float:
    return math.copysign(10.0 ** (lo + (hi - lo) * abs(z)), z)


#: Spindle speeds over which the stability gain is measured [1/min] (the protocol's range).
GAIN_RPM = tuple(float(x) for x in np.linspace(1200.0, 2000.0, 41))


def stability_gain(gains: PIDGains, params: TurningParams | None = None, df_hz: float = 0.25) -> float:
    """The stability gain: min over 1200-2000 rpm of ``b_lim`` with the PID over the same minimum passive.

    0 when the closed loop is unstable without cutting. Analytic (:func:`lathe_env.stability.lobes`).
    """
    p = default_params() if params is None else params
    rpm = np.array(GAIN_RPM)
    try:
        cl = stability.lobes(p, rpm, controller=CascadePID(p, gains), df_hz=df_hz).b_lim
    except ValueError:
        return 0.0
    return float(np.min(cl) / np.min(stability.lobes(p, rpm, df_hz=df_hz).b_lim))


def stability_ratios(
    gains: PIDGains, conditions: list[TurningParams], floors: NDArray[np.float64], df_hz: float = 0.25
) -> NDArray[np.float64]:
    """``b_lim`` with the PID at each condition's speed over ``floors`` [m] (each machine's passive minimum over
    1200-2000 rpm); 0 where the closed loop is unstable without cutting."""
    out = np.zeros(len(conditions))
    for k, c in enumerate(conditions):
        try:
            b_cl = float(stability.b_lim(c, c.cut.rpm, controller=CascadePID(c, gains), df_hz=df_hz))
        except ValueError:
            continue
        out[k] = b_cl / floors[k]
    return out


def _gains_of(x: NDArray[np.float64]) -> PIDGains:
    """Gains from the tuner's coordinates (``_SPACE`` then log10 ``kp_i``)."""
    vals = {name: _signed(float(x[j]), lo, hi) for j, (name, lo, hi) in enumerate(_SPACE)}
    return PIDGains(**vals, kp_i=10.0 ** float(x[-1]))


def _z_of(g: float, lo: float, hi: float) -> float:
    return math.copysign((math.log10(abs(g)) - lo) / (hi - lo), g)


#: Start of every search: velocity feedback (integral of acceleration) with a little lead, a soft current loop.
_X0 = np.array([_z_of(-1e-5, -8.0, -4.0), _z_of(3e-8, -11.0, -7.0), _z_of(-1e-2, -5.0, 0.0), 2.0])


def _x_of(g: PIDGains) -> NDArray[np.float64]:
    """The tuner's coordinates of ``g`` (inverse of :func:`_gains_of`; a zero gain maps to 0)."""

    def z(v: float, lo: float, hi: float) -> float:
        return float(np.clip(_z_of(v, lo, hi), -1.0, 1.0)) if v != 0 else 0.0

    return np.array([*(z(getattr(g, n), lo, hi) for n, lo, hi in _SPACE), math.log10(g.kp_i)])


def _search(
    objective: Any,
    n_trials: int,
    seed: int,
    desc: str,
    progress: bool,
    x0: NDArray[np.float64] | None = None,
    gains_of: Callable[[NDArray[np.float64]], PIDGains] | None = None,
) -> tuple[PIDGains, float, int]:
    """Differential evolution (scipy, seeded, Sobol start plus ``x0``, default :data:`_X0`) minimising
    ``objective(gains)`` over the tuner's coordinates (``gains_of``, default :func:`_gains_of`, maps them to
    gains); returns the best gains, their objective and the number of evaluations. The progress bar is tqdm's
    (the sb3 extra): a core install tunes without one."""
    import scipy.optimize

    try:
        from tqdm.auto import tqdm  # optional dependency: imported when used
    except ImportError:
        progress = False
    bar = tqdm(total=n_trials, desc=desc) if progress else None
    start = _X0 if x0 is None else x0
    to_gains = _gains_of if gains_of is None else gains_of
    best: dict[str, Any] = {"f": math.inf, "x": start}
    count = {"n": 0}

    def f(x: NDArray[np.float64]) -> float:
        val = float(objective(to_gains(x)))
        count["n"] += 1
        if val < best["f"]:
            best.update(f=val, x=np.array(x))
        if bar is not None:
            bar.update(1)
            bar.set_postfix(best=f"{best['f']:.4f}")
        return val

    bounds = [(-1.0, 1.0)] * len(_SPACE) + [_KP_I]
    popsize = 5
    maxiter = max(1, n_trials // (popsize * len(bounds)) - 1)
    scipy.optimize.differential_evolution(
        f, bounds, seed=seed, popsize=popsize, maxiter=maxiter, tol=1e-4, polish=False, init="sobol", x0=start
    )
    if bar is not None:
        bar.close()
    return to_gains(best["x"]), float(best["f"]), count["n"]


class TuneObjective:
    """The tuning objective (lower is better): ``-(min(G, CAP) + 0.5 mean_k min(r_k, CAP))`` with ``G`` the
    stability gain of the nominal machine (:func:`stability_gain`) and ``r_k`` the stable width of cut of drawn
    machine ``k`` at its drawn speed over that machine's passive floor (:func:`stability_ratios`), on
    ``n_conditions`` training conditions drawn with ``seed`` (:func:`training_conditions`)."""

    def __init__(self, n_conditions: int = 8, seed: int = 0) -> None:
        self.conds = training_conditions(n_conditions, seed)
        rpm = np.array(GAIN_RPM)
        self.floors = np.array([float(np.min(stability.lobes(c, rpm, df_hz=0.25).b_lim)) for c in self.conds])

    def __call__(self, g: PIDGains) -> float:
        gain = stability_gain(g, df_hz=0.5)
        r = stability_ratios(g, self.conds, self.floors, df_hz=0.5) if gain > 0 else np.zeros(len(self.conds))
        return -(min(gain, CAP) + 0.5 * float(np.mean(np.minimum(r, CAP))))


#: The realistic rig's current is (v0's flow gain / v1's) times v0's for the same force: the outer-loop gains are
#: searched about v0's range shifted by this many decades.
_V1_SHIFT = math.log10(default_params(0).hydraulic.K_q / default_params(1).hydraulic.K_q)


class TuneObjectiveV1:
    """The realistic rig's tuning objective (lower is better): the analytic part of v0's objective on the v1 rig's
    linear part (latency and sensor filter included) plus, by simulation, what the analysis cannot see (threshold,
    hysteresis and null bias are nonlinear)::

        f = -(min(G, CAP) + 0.5 mean_k min(r_k, CAP)) + log10(RMS_pid / RMS_passive)

    ``G`` the analytic stability gain of the nominal v1 machine, ``r_k`` the analytic stable width of cut of
    condition ``k`` over its passive floor (:class:`TuneObjective`'s terms); ``RMS`` the geometric mean over the
    conditions of the simulated RMS vibration over the last second of a ``episode_s`` episode from tool entry
    (steady state: a limit cycle that the nonlinear valve builds up slowly is in it; a run that hits the damage
    limit or an end stop counts as 1e4 um). The analytic part keeps the linear loop robustly stable, so that a
    controller does not win the simulated term by sitting in the valve's dead band on a marginally stable loop.
    Conditions: the default one and ``n_conditions - 1`` drawn as ``TurningRandom-v1`` draws them (rpm, modal
    errors, width of cut, null bias within +-2 %)."""

    def __init__(self, n_conditions: int = 6, seed: int = 0, episode_s: float = 2.0) -> None:
        from lathe_env import RANDOM_V1

        rng = np.random.default_rng(seed)
        base = default_params(1)
        draws = [RANDOM_V1.draw(base, rng)[0] for _ in range(n_conditions - 1)]
        self.base = base
        self.conds = [c.replace(sim=c.sim.replace(episode_s=episode_s)) for c in [base, *draws]]
        self.seed = seed
        self.window = round(min(1.0, episode_s / 2) * base.sim.control_hz)
        rpm = np.array(GAIN_RPM)
        # (the analysis sees the valve's linear part: the drawn null bias is not in it)
        self.floors = np.array([float(np.min(stability.lobes(c, rpm, df_hz=0.25).b_lim)) for c in self.conds])
        self.passive_rms = self.simulated_rms(PIDGains(kp_a=0.0, kp_i=0.0))

    def simulated_rms(self, g: PIDGains) -> float:
        """Geometric mean over the conditions of the steady-state RMS vibration [um] (class docstring)."""
        rec = run_lockstep(CascadePID(self.conds[0], g), self.conds, [self.seed + k for k in range(len(self.conds))])
        v = rec["vibration"]
        rms = np.asarray(metrics.rms(v[-self.window :])) * 1e6
        bad = rec["terminated"] | rec["at_end_stop"].any(axis=0)
        rms = np.where(bad, 1e4, np.maximum(rms, 1e-6))
        return float(np.exp(np.mean(np.log(rms))))

    def analytic(self, g: PIDGains) -> tuple[float, NDArray[np.float64]]:
        """``G`` and the ``r_k`` of the class docstring."""
        gain = stability_gain(g, self.base, df_hz=0.5)
        if gain <= 0:
            return 0.0, np.zeros(len(self.conds))
        return gain, stability_ratios(g, self.conds, self.floors, df_hz=0.5)

    def __call__(self, g: PIDGains) -> float:
        gain, r = self.analytic(g)
        lin = min(gain, CAP) + 0.5 * float(np.mean(np.minimum(r, CAP)))
        return -lin + math.log10(self.simulated_rms(g) / self.passive_rms)


def _gains_of_v1(x: NDArray[np.float64]) -> PIDGains:
    """v1 gains from the tuner's coordinates (v0's, the outer loop shifted by :data:`_V1_SHIFT` decades)."""
    vals = {name: _signed(float(x[j]), lo + _V1_SHIFT, hi + _V1_SHIFT) for j, (name, lo, hi) in enumerate(_SPACE)}
    kp_i = 10.0 ** float(x[-1])
    p = default_params(1)
    return PIDGains(**vals, kp_i=kp_i, i_ref_max=p.valve.i_max, kp_s=centring_gain(p, kp_i))


def tune_v1(
    n_trials: int = 200,
    seed: int = 0,
    out: str | os.PathLike[str] = GAINS_FILE_V1,
    progress: bool = True,
    n_conditions: int = 6,
) -> PIDGains:
    """Tune the realistic rig's cascade PID by simulation (:class:`TuneObjectiveV1`: latency, sensor filter,
    threshold, hysteresis and null bias all in the loop), differential evolution started from v0's shipped gains
    scaled to v1's valve; writes the gains atomically to ``out`` with the figures they reach."""
    objective = TuneObjectiveV1(n_conditions, seed)
    g0 = default_gains(0)
    x0 = np.array([*(np.clip(_z_of(getattr(g0, n), lo, hi), -1, 1) for n, lo, hi in _SPACE), math.log10(g0.kp_i)])
    gains, best, n_eval = _search(objective, n_trials, seed, "tune-pid v1", progress, x0=x0, gains_of=_gains_of_v1)
    _, r = objective.analytic(gains)
    gains.save(
        out,
        {
            "objective": "max min(G, 2.5) + 0.5 mean_k min(r_k, 2.5) - log10(RMS_pid / RMS_passive) "
            "(see agents.pid.TuneObjectiveV1)",
            "objective_value": best,
            "stability_gain": stability_gain(gains, objective.base, df_hz=0.05),
            "training_ratio_min": float(r.min()),
            "training_ratio_mean": float(r.mean()),
            "training_rms_um": objective.simulated_rms(gains),
            "training_rms_um_passive": objective.passive_rms,
            "evaluations": n_eval,
            "seed": seed,
            "n_conditions": n_conditions,
            "command": f"python train.py tune-pid --version 1 --trials {n_trials} --seed {seed} --out {out} --force",
        },
    )
    return gains


def tune(
    n_trials: int = 250,
    seed: int = 0,
    out: str | os.PathLike[str] = GAINS_FILE,
    progress: bool = True,
    n_conditions: int = 8,
) -> PIDGains:
    """Tune the gains on ``n_conditions`` training conditions of ``TurningRandom-v0`` and write them to ``out``.

    The objective comes from the analytic closed-loop lobes (exact for the sampled linear loop up to aliasing):
    maximise ``min(G, CAP) + 0.5 mean_k min(r_k, CAP)``, with ``G`` the stability gain of the nominal machine
    (:func:`stability_gain`) and ``r_k`` the stable width of cut of drawn machine ``k`` at its drawn speed over
    that machine's passive floor (:func:`stability_ratios`): a larger stable width of cut is what removes chatter,
    and the drawn machines keep the gains robust to +-10 % modal errors. The simulated RMS vibration on the same
    conditions (:func:`score`) is reported beside it. Differential evolution (:func:`_search`), about
    ``n_trials`` objective evaluations; writes the gains atomically.
    """
    objective = TuneObjective(n_conditions, seed)
    conds, floors = objective.conds, objective.floors
    gains, _, n_eval = _search(objective, n_trials, seed, "tune-pid", progress)
    r = stability_ratios(gains, conds, floors, df_hz=0.5)
    gains.save(
        out,
        {
            "objective": "max min(G, 2.5) + 0.5 mean_k min(r_k, 2.5) (see agents.pid.tune)",
            "stability_gain": stability_gain(gains, df_hz=0.05),
            "training_ratio_min": float(r.min()),
            "training_ratio_mean": float(r.mean()),
            "training_rms_um": score(gains, conds, seed=seed),
            "training_rms_um_passive": score(PIDGains(kp_a=0.0, kp_i=0.0), conds, seed=seed),
            "evaluations": n_eval,
            "seed": seed,
            "n_conditions": n_conditions,
            "command": f"python train.py tune-pid --method de --trials {n_trials} --seed {seed}",
        },
    )
    return gains


def valve_sweep(
    freqs_hz: tuple[float, ...] = (75.0, 100.0, 150.0, 225.0, 300.0, 450.0),
    n_trials: int = 100,
    seed: int = 0,
    progress: bool = True,
) -> list[dict[str, Any]]:
    """The stability gain the cascade PID can reach against the servovalve's bandwidth ``omega_n / 2 pi``.

    For each valve the gains are re-tuned for the stability gain of the nominal machine alone
    (:func:`stability_gain`, :func:`_search` with ``n_trials`` evaluations, started from whichever of the
    shipped gains and the previous valve's best does better on this valve): the valve's phase lag at the chatter
    frequency (about 147 Hz) is what the loop has to work against. Returns one dict per valve. A local search of
    this size finds good gains, not provably the best: read the curve as a lower bound.
    """
    rows: list[dict[str, Any]] = []
    base = default_params()
    for f in freqs_hz:
        p = base.replace(valve=base.valve.replace(omega_n=2 * math.pi * f))

        def objective(g: PIDGains, p: TurningParams = p) -> float:
            return -stability_gain(g, p, df_hz=0.5)

        starts = [default_gains()] + ([rows[-1]["gains"]] if rows else [])
        x0 = _x_of(min(starts, key=objective))
        gains, _, n_eval = _search(objective, n_trials, seed, f"valve {f:g} Hz", progress, x0=x0)
        rows.append(
            {
                "valve_hz": f,
                "stability_gain": stability_gain(gains, p, df_hz=0.1),
                "gains": gains,
                "evaluations": n_eval,
            }
        )
    return rows
