"""The evaluation protocol: one fixed grid of cutting conditions and seeds on which every policy is scored.

Any object with Stable-Baselines3's ``predict(observation, state, episode_start, deterministic)`` is a policy:
an SB3 model, the cascade PID of ``agents.pid``, :class:`PassivePolicy`, or your own. The protocol is part of the
environment's contract, so anyone can score a policy without our agents.

Protocol (:func:`default_protocol`)
-----------------------------------
* spindle speeds 1200, 1400, 1600, 1800, 2000 rpm x widths of cut 0.7, 1.2, 1.6, 2.0 x the passive floor
  ``b_floor`` x seeds 0, 1, 2 (sensor noise): 60 runs. ``b_floor`` = 0.1491 mm is the smallest analytic passive
  limit over 1200-2000 rpm (nominal machine): below it the passive holder is stable at every speed, so 0.7 is
  passive-stable everywhere and 2.0 is twice the passive limit, the same depths at every speed, as a machinist
  chooses them (a depth relative to each speed's own limit would put the grid on the lobes' peaks at some speeds
  and in their troughs at others);
* each run is one episode of ``lathe_env/Turning-v0`` physics at that condition, started with ``"entry"`` (the
  tool enters the cut at ``t = 0``), 3 s long, deterministic actions;
* on the realistic rig (``default_protocol(1)``) the grid is run at each tool position of
  :data:`~lathe_env.evaluation.protocol.POSITIONS_V1` (100, 500, 800 mm from the tailstock; the workpiece the
  bar's there), 180 runs, and ``b_floor`` is the smallest passive limit over the speeds and the positions.

Metrics per run (vibration ``v = d - d_eq``, the relative displacement about the static equilibrium), in
steady state (over the protocol's steady window, the last third of the episode: 1 s of 3 s: long enough for the slowest
baseline, the PID, to settle after tool entry):

* ``rms_um``, ``peak_um``: RMS and peak of ``v`` in the steady window [um];
* ``rms_quiet_um``: the same run's steady RMS without noise [um] (``noise_floor=True``; the quiet twin has no
  sensor noise and, on rig version 2, no random cutting force): the policy's noise floor is ``rms_um`` against it
  (an RMS far above its quiet twin is the noise fed back or the force's forced vibration, not chatter);
* ``u_rms_V``: RMS servovalve voltage [V] and ``i_rms_pct``: RMS coil current [% of the rated ``i_max``], in the
  steady window;
* ``growth``, ``growth_se``: exponential growth rate of ``v`` in the steady window and its standard error [1/s]
  (:func:`lathe_env.evaluation.metrics.growth_fit`, 50 ms windows); ``growth_quiet``, ``growth_quiet_se``: the
  same of the quiet twin;

and of the transient after entry, apart:

* ``entry_peak_um``: peak of ``|v|`` over the whole episode [um];
* ``settling_s``: the end of the last 10 ms window whose RMS exceeds 10 % of the largest window RMS of the run
  (the episode length when the vibration never settles) [s];
* ``sat_frac``: fraction of control steps with the hardware at a limit (the amplifier, the spool or the relief
  valve); ``own_sat_frac``: fraction of control steps with the policy's action at the end of its own range
  (action +-1 = the env's ``action_volts``: a policy whose range is smaller than the amplifier's, as the shipped
  SAC's 10 mV, saturates there long before the hardware does), both over the whole episode;

and of the part, in the steady window (:mod:`lathe_env.evaluation.surface`):

* ``roundness_um``, ``waviness_um``: peak to valley and RMS of each revolution's section about its least-squares
  circle [um]; ``ra_um``, ``rz_um``: the roughness along the axis, the nose's feed marks shifted by the vibration
  the surface keeps [um].

``chatter``: the tool left the cut or the damage limit ended the run, or the vibration is sustained in the
steady window at an RMS above ``CHATTER_RMS_UM`` = 1 um: it grows, or it stays, and does not die out. Chatter is a
self-excited vibration, which noise does not cause: with ``noise_floor`` (the default) it is read from the run's
quiet twin (the same run without sensor noise and without the cutting force's random variation, where nothing
excites the loop but the cut itself). On rig version 2 the force noise drives every stable cut into a forced
vibration of 0.1-2 um; however large, that is not chatter, and its twin without the noise decays. A self-excited
vibration, growing or a sustained limit cycle, lives on in the twin; a finite chatter that the noise kicks a
subcritical cut into (the Kienzle law's onset is subcritical) ends with the tool leaving the cut, which the noisy
run's own ``left_cut`` reads. A run
whose quiet twin is above 1 um in the steady window chatters unless that vibration decays faster than
``CHATTER_GROWTH`` = 0.1 /s with 97.5 % confidence (``growth_quiet + 2 growth_quiet_se < -CHATTER_GROWTH``): what
is left of the entry transient then dies out. A sustained vibration is chatter whether it grows (a linear
instability) or has stopped growing: a saturated actuator bounds chatter in a limit cycle (the realistic rig's
LQG with the holder body 20 % stiffer, 1800 rpm, 2 x the floor, mid-span: 5.8 um RMS, growth 0.013 +- 0.006 /s,
the amplifier at its limit in 40 % of the steps), and a slow instability grows too little in a 1 s window to be
told from a limit cycle (the passive holder with the bar 20 % softer, 1200 rpm, 1.2 x the floor: 2.7 um,
0.069 +- 0.004 /s).
The noisy run's own fit cannot tell chatter from noise: a closed loop's noise floor, lifted above 1 um by sensor
noise x10, scatters from window to window, and its fitted slope was 0.7 +- 0.2 /s over the third second of runs
whose RMS stays flat over 10 s. The 1 um floor: the entry transient starts every run at micrometres, so chatter
is above it in the steady window; what lives below it is a valve's dead-band limit cycle at nanometres (the
realistic rig's LQG at 2000 rpm, 2 x the floor, mid-span: 6 nm, growing at 0.15 /s), not chatter; its growth is in
the ``growth_quiet`` column. Without the quiet twin the same rule reads the noisy run (``rms_um``, ``growth``,
``growth_se``), and a noise floor above 1 um then counts as chatter: it cannot be told from a limit cycle there
(on rig version 2, with its forced vibration, score with the twin).

Per policy: the mean and standard deviation of each metric over the runs, and the fraction of runs without
chatter.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from lathe_env.envs.config import EnvConfig
from lathe_env.evaluation.metrics import growth_fit, peak, rms, settling_time
from lathe_env.evaluation.protocol import EvalProtocol, default_protocol
from lathe_env.evaluation.rollout import Policy, policy_env_config, progress_bar, run_lockstep
from lathe_env.evaluation.surface import surface_metrics
from lathe_env.params import TurningParams

__all__ = [
    "CHATTER_GROWTH",
    "CHATTER_RMS_UM",
    "METRICS",
    "EvalResult",
    "evaluate",
    "is_chatter",
    "without_sensor_noise",
]

#: Decay rate a vibration above ``CHATTER_RMS_UM`` must beat, with 97.5 % confidence, not to count as chatter
#: [1/s] (module docstring; the passive default condition grows at about 1.75 /s, a stable cut's entry transient
#: decays at several /s).
CHATTER_GROWTH = 0.1
#: RMS in the steady window above which a sustained vibration is chatter [um] (module docstring): below it lives a
#: valve's dead-band limit cycle, at nanometres.
CHATTER_RMS_UM = 1.0
#: Metrics of a run, in table order (steady window first, then the transient).
METRICS = (
    "rms_um", "rms_quiet_um", "peak_um", "u_rms_V", "i_rms_pct", "growth", "growth_se", "growth_quiet",
    "growth_quiet_se",
    "entry_peak_um", "settling_s", "sat_frac", "own_sat_frac",
    "roundness_um", "waviness_um", "ra_um", "rz_um",
)  # fmt: skip
#: Windows of the steady growth fit [s] (about 7 chatter periods: each window's RMS scatters little).
GROWTH_WINDOW_S = 0.05


@dataclass
class EvalResult:
    """Per-run metrics (``runs``: one dict per run with the condition and :data:`METRICS`) of one policy."""

    name: str
    runs: list[dict[str, Any]] = field(default_factory=list)

    def summary(self) -> dict[str, float]:
        """Mean and standard deviation of every metric (``<m>_mean``, ``<m>_std``), ``no_chatter_frac``."""
        out: dict[str, float] = {}
        for m in METRICS:
            vals = np.array([r.get(m, math.nan) for r in self.runs], dtype=float)
            out[f"{m}_mean"] = float(np.mean(vals))
            out[f"{m}_std"] = float(np.std(vals))
        out["no_chatter_frac"] = float(np.mean([not r["chatter"] for r in self.runs]))
        out["n_runs"] = float(len(self.runs))
        return out


def _steady_growth(v: NDArray[np.float64], dt: float, steady: int) -> tuple[float, float]:
    """Growth rate and its standard error [1/s] of ``v`` over its last ``steady`` samples (NaN if too short)."""
    try:
        # (a short test episode's window gets 5 fit windows at least)
        g, se = growth_fit(v[-steady:] ** 2, dt, window=min(GROWTH_WINDOW_S, steady * dt / 5), skip=0.0)
    except ValueError:
        return math.nan, math.nan
    return float(g), float(se)


def _run_metrics(
    v: NDArray[np.float64],
    u: NDArray[np.float64],
    i: NDArray[np.float64],
    sat: NDArray[np.bool_],
    dt: float,
    steady: int,
    i_max: float,
    own_sat: NDArray[np.bool_] | None = None,
) -> dict[str, Any]:
    """The metrics of one run (module docstring) from its vibration [m], voltage [V], current [A] and saturation
    records (``sat``: the hardware's limits; ``own_sat``: the policy's own action range, none if not given);
    ``steady``: the samples of the steady window, ``i_max`` [A] the rated current."""
    tail = v[-steady:]
    sigma, sigma_se = _steady_growth(v, dt, steady)
    return {
        "rms_um": float(rms(tail)) * 1e6,
        "peak_um": float(peak(tail)) * 1e6,
        "u_rms_V": float(rms(u[-steady:])),
        "i_rms_pct": 100.0 * float(rms(i[-steady:])) / i_max,
        "growth": sigma,
        "growth_se": sigma_se,
        "entry_peak_um": float(peak(v)) * 1e6,
        "settling_s": float(settling_time(v, dt, window_s=0.01, fraction=0.1)),
        "sat_frac": float(np.mean(sat)),
        "own_sat_frac": 0.0 if own_sat is None else float(np.mean(own_sat)),
    }


def _dies_out(g: float, se: float) -> bool:
    """Growth rate ``g`` +- ``se`` [1/s] below ``-CHATTER_GROWTH`` with 97.5 % confidence: the vibration decays
    (a NaN fit, a window too short to fit, proves nothing and does not)."""
    return math.isfinite(g) and math.isfinite(se) and g + 2.0 * se < -CHATTER_GROWTH


def is_chatter(m: Mapping[str, Any]) -> bool:
    """The chatter rule of the module docstring on one run's metrics (with ``left_cut`` and ``terminated``; the
    quiet twin's ``growth_quiet``, ``growth_quiet_se``, ``rms_quiet_um`` when they are not NaN): the tool left the
    cut or the run ended, or the steady RMS is above ``CHATTER_RMS_UM`` and does not die out."""
    if m["terminated"] or m["left_cut"]:
        return True
    if math.isfinite(float(m.get("rms_quiet_um", math.nan))):
        rms_um, g, se = float(m["rms_quiet_um"]), float(m["growth_quiet"]), float(m["growth_quiet_se"])
    else:
        rms_um, g, se = float(m["rms_um"]), float(m["growth"]), float(m["growth_se"])
    return rms_um > CHATTER_RMS_UM and not _dies_out(g, se)


def without_sensor_noise(p: TurningParams) -> TurningParams:
    """``p`` without sensor noise and without the cutting force's random variation (the quiet twin of a run:
    nothing excites the loop but the cut itself; the material along the bar stays, a property of the part)."""
    quiet = p.replace(sensor=p.sensor.replace(acc_noise=0.0, current_noise=0.0, stroke_noise=0.0))
    if p.cut.force_sigma > 0:
        quiet = quiet.replace(cut=quiet.cut.replace(force_sigma=0.0))
    return quiet


def evaluate(
    policy: Policy,
    protocol: EvalProtocol | None = None,
    *,
    params: TurningParams | None = None,
    name: str = "policy",
    progress: bool = False,
    env_kwargs: EnvConfig | Mapping[str, Any] | None = None,
    variation: Callable[[TurningParams], TurningParams] | None = None,
    noise_floor: bool = True,
) -> EvalResult:
    """Score ``policy`` on every run of ``protocol`` (all runs in one lockstep batch). Deterministic.

    ``variation`` changes each run's machine after the protocol built it (:meth:`EvalProtocol.conditions`): the
    plant errors of a robustness check, the policy unchanged. ``noise_floor``: run every condition a second time
    without sensor noise, for ``rms_quiet_um`` (twice the cost; NaN when off). ``env_kwargs`` default to the
    policy's own env options (its ``env_kwargs``), and ``protocol`` to :func:`default_protocol` of their rig
    version; a caller's other value of one of the policy's options is a ``ValueError``
    (:func:`~lathe_env.evaluation.rollout.policy_env_config`)."""
    cfg = policy_env_config(policy, env_kwargs, "evaluate")
    proto = default_protocol(cfg.version) if protocol is None else protocol
    cfg = policy_env_config(policy, cfg, "evaluate", proto.version if params is None else params.version)
    runs = proto.conditions(params, variation)
    plist = [r["params"] for r in runs]
    seeds = [r["seed"] for r in runs]
    if noise_floor:
        plist = plist + [without_sensor_noise(q) for q in plist]
        seeds = seeds + seeds
    bar = progress_bar(progress, max(q.sim.max_steps for q in plist), f"evaluate {name}")
    on_step = (lambda _k: bar.update(1)) if bar else None
    options: dict[str, Any] = {"start": proto.start}
    if runs and "position" in runs[0]:
        # each run's parameters hold the bar's modes at its position (and its plant error): the env is told where
        # the tool is, so that a scheduled controller and an observed condition see it, without recomputing them
        at = [r["position"] for r in runs]
        options["at_position"] = at + at if noise_floor else at
    rec = run_lockstep(policy, plist, seeds, options, on_step, cfg)
    if bar is not None:
        bar.close()
    p0 = runs[0]["params"]
    dt = p0.sim.dt_control
    steady = max(1, round(proto.steady_window / dt))
    result = EvalResult(name=name)
    for e, r in enumerate(runs):
        m = _run_metrics(
            rec["vibration"][:, e], rec["u"][:, e], rec["i"][:, e], rec["sat"][:, e], dt, steady,
            r["params"].valve.i_max, rec["own_sat"][:, e],
        )  # fmt: skip
        m["rms_quiet_um"] = m["growth_quiet"] = m["growth_quiet_se"] = math.nan
        if noise_floor:
            quiet = rec["vibration"][:, e + len(runs)]
            m["rms_quiet_um"] = float(rms(quiet[-steady:])) * 1e6
            m["growth_quiet"], m["growth_quiet_se"] = _steady_growth(quiet, dt, steady)
        q = r["params"]
        m.update(asdict(surface_metrics(rec["surface"][-steady:, e], dt, q.cut.tau, q.cut.a0, q.cut.r_eps)))
        m["left_cut"] = not bool(rec["in_cut"][:, e].all())
        m["terminated"] = bool(rec["terminated"][e])
        result.runs.append(
            {
                "policy": name,
                **{k: r[k] for k in ("position", "rpm", "b_ratio", "b0", "b_lim", "seed") if k in r},
                **{k: m[k] for k in METRICS},
                "left_cut": m["left_cut"],
                "terminated": m["terminated"],
                "chatter": is_chatter(m),
            }
        )
    return result
