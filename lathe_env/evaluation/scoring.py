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
  tool enters the cut at ``t = 0``), 1 s long, deterministic actions;
* on the realistic rig (``default_protocol(1)``) the grid is run at each tool position of
  :data:`~lathe_env.evaluation.protocol.POSITIONS_V1` (100, 500, 800 mm from the tailstock; the workpiece the
  bar's there), 180 runs, and ``b_floor`` is the smallest passive limit over the speeds and the positions.

Metrics per run (vibration ``v = d - d_eq``, the relative displacement about the static equilibrium):

* ``rms_um``, ``peak_um``: RMS and peak of ``v`` over the second half of the episode [um];
* ``settling_s``: the end of the last 10 ms window whose RMS exceeds 10 % of the largest window RMS of the run
  (the episode length when the vibration never settles) [s];
* ``u_rms_V``: RMS servovalve voltage [V]; ``sat_frac``: fraction of control steps with the hardware at a limit
  (the amplifier, the spool or the relief valve); ``own_sat_frac``: fraction of control steps with the policy's
  action at the end of its own range (action +-1 = the env's ``action_volts``: a policy whose range is smaller
  than the amplifier's, as the shipped SAC's 10 mV, saturates there long before the hardware does);
* ``growth``: exponential growth rate of ``v`` over the second half [1/s] (:func:`lathe_env.stability.
  growth_rate`); ``chatter``: ``growth > 0.1 /s`` with an RMS above 1 um (below that it is the sensor-noise
  floor of a closed loop), or the tool left the cut, or the damage limit ended the run.

Per policy: the mean and standard deviation of each metric over the runs, and the fraction of runs without
chatter.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from lathe_env.envs.config import EnvConfig
from lathe_env.evaluation.metrics import growth_rate, peak, rms, settling_time
from lathe_env.evaluation.protocol import EvalProtocol, default_protocol
from lathe_env.evaluation.rollout import Policy, progress_bar, run_lockstep
from lathe_env.params import TurningParams

__all__ = ["CHATTER_GROWTH", "CHATTER_RMS_UM", "METRICS", "EvalResult", "evaluate"]

#: Growth rate above which a run counts as chatter [1/s] (the default condition grows at about 1.75 /s).
CHATTER_GROWTH = 0.1
#: ... and whose RMS over the second half exceeds this [um]: below it the "growth" is the fit to the
#: sensor-noise floor of a closed loop (about 0.1-0.3 um), not chatter.
CHATTER_RMS_UM = 1.0
#: Metrics of a run, in table order.
METRICS = ("rms_um", "peak_um", "settling_s", "u_rms_V", "sat_frac", "own_sat_frac", "growth")


@dataclass
class EvalResult:
    """Per-run metrics (``runs``: one dict per run with the condition and :data:`METRICS`) of one policy."""

    name: str
    runs: list[dict[str, Any]] = field(default_factory=list)

    def summary(self) -> dict[str, float]:
        """Mean and standard deviation of every metric (``<m>_mean``, ``<m>_std``), ``no_chatter_frac``."""
        out: dict[str, float] = {}
        for m in METRICS:
            vals = np.array([r[m] for r in self.runs], dtype=float)
            out[f"{m}_mean"] = float(np.mean(vals))
            out[f"{m}_std"] = float(np.std(vals))
        out["no_chatter_frac"] = float(np.mean([not r["chatter"] for r in self.runs]))
        out["n_runs"] = float(len(self.runs))
        return out


def _run_metrics(
    v: NDArray[np.float64],
    u: NDArray[np.float64],
    sat: NDArray[np.bool_],
    dt: float,
    own_sat: NDArray[np.bool_] | None = None,
) -> dict[str, Any]:
    """The metrics of one run (module docstring) from its vibration, voltage and saturation records (``sat``:
    the hardware's limits; ``own_sat``: the policy's own action range, none if not given)."""
    n = v.shape[0]
    half = v[n // 2 :]
    settling = settling_time(v, dt, window_s=0.01, fraction=0.1)
    try:
        sigma = float(growth_rate(half**2, dt, window=0.02, skip=0.0))
    except ValueError:
        sigma = float("nan")
    return {
        "rms_um": float(rms(half)) * 1e6,
        "peak_um": float(peak(half)) * 1e6,
        "settling_s": float(settling),
        "u_rms_V": float(rms(u)),
        "sat_frac": float(np.mean(sat)),
        "own_sat_frac": 0.0 if own_sat is None else float(np.mean(own_sat)),
        "growth": sigma,
    }


def evaluate(
    policy: Policy,
    protocol: EvalProtocol | None = None,
    *,
    params: TurningParams | None = None,
    name: str = "policy",
    progress: bool = False,
    env_kwargs: EnvConfig | Mapping[str, Any] | None = None,
    variation: Callable[[TurningParams], TurningParams] | None = None,
) -> EvalResult:
    """Score ``policy`` on every run of ``protocol`` (all runs in one lockstep batch). Deterministic.

    ``variation`` changes each run's machine after the protocol built it (:meth:`EvalProtocol.conditions`): the
    plant errors of a robustness check, the policy unchanged."""
    proto = default_protocol() if protocol is None else protocol
    runs = proto.conditions(params, variation)
    plist = [r["params"] for r in runs]
    bar = progress_bar(progress, max(q.sim.max_steps for q in plist), f"evaluate {name}")
    on_step = (lambda _k: bar.update(1)) if bar else None
    rec = run_lockstep(policy, plist, [r["seed"] for r in runs], {"start": proto.start}, on_step, env_kwargs)
    if bar is not None:
        bar.close()
    dt = runs[0]["params"].sim.dt_control
    result = EvalResult(name=name)
    for e, r in enumerate(runs):
        m = _run_metrics(rec["vibration"][:, e], rec["u"][:, e], rec["sat"][:, e], dt, rec["own_sat"][:, e])
        left_cut = not bool(rec["in_cut"][:, e].all())
        term = bool(rec["terminated"][e])
        growing = math.isfinite(m["growth"]) and m["growth"] > CHATTER_GROWTH and m["rms_um"] > CHATTER_RMS_UM
        chatter = term or left_cut or growing
        result.runs.append(
            {
                "policy": name,
                **{k: r[k] for k in ("position", "rpm", "b_ratio", "b0", "b_lim", "seed") if k in r},
                **m,
                "left_cut": left_cut,
                "terminated": term,
                "chatter": chatter,
            }
        )
    return result
