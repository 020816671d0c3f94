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
  tool enters the cut at ``t = 0``), 1 s long, deterministic actions.

Metrics per run (vibration ``v = d - d_eq``, the relative displacement about the static equilibrium):

* ``rms_um``, ``peak_um``: RMS and peak of ``v`` over the second half of the episode [um];
* ``settling_s``: the end of the last 10 ms window whose RMS exceeds 10 % of the largest window RMS of the run
  (the episode length when the vibration never settles) [s];
* ``u_rms_V``: RMS servovalve voltage [V]; ``sat_frac``: fraction of control steps with the amplifier, the spool
  or the relief valve at its limit;
* ``growth``: exponential growth rate of ``v`` over the second half [1/s] (:func:`lathe_env.stability.
  growth_rate`); ``chatter``: ``growth > 0.1 /s`` with an RMS above 1 um (below that it is the sensor-noise
  floor of a closed loop), or the tool left the cut, or the damage limit ended the run.

Per policy: the mean and standard deviation of each metric over the runs, and the fraction of runs without
chatter.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from lathe_env.params import TurningParams, default_params
from lathe_env.stability import b_lim, growth_rate

__all__ = [
    "METRICS",
    "EvalProtocol",
    "EvalResult",
    "PassivePolicy",
    "Policy",
    "default_protocol",
    "evaluate",
    "record_episode",
]

#: Growth rate above which a run counts as chatter [1/s] (the default condition grows at about 1.75 /s).
CHATTER_GROWTH = 0.1
#: ... and whose RMS over the second half exceeds this [um]: below it the "growth" is the fit to the
#: sensor-noise floor of a closed loop (about 0.1-0.3 um), not chatter.
CHATTER_RMS_UM = 1.0
#: Metrics of a run, in table order.
METRICS = ("rms_um", "peak_um", "settling_s", "u_rms_V", "sat_frac", "growth")


class Policy(Protocol):
    """Stable-Baselines3's policy interface."""

    def predict(
        self,
        observation: NDArray[Any],
        state: Any = None,
        episode_start: NDArray[np.bool_] | None = None,
        deterministic: bool = False,
    ) -> tuple[NDArray[Any], Any]: ...


class PassivePolicy:
    """Valve voltage 0 at every step: the passive holder (the oil column is a closed hydraulic spring)."""

    def predict(
        self,
        observation: NDArray[Any],
        state: Any = None,
        episode_start: NDArray[np.bool_] | None = None,
        deterministic: bool = True,
    ) -> tuple[NDArray[np.float32], Any]:
        obs = np.asarray(observation)
        n = obs.shape[0] if obs.ndim > 1 else 1
        return np.zeros((n, 1), dtype=np.float32), state


@dataclass(frozen=True)
class EvalProtocol:
    """A grid of cutting conditions and seeds; ``b_ratios`` are multiples of the passive floor (module doc)."""

    rpm_grid: tuple[float, ...] = (1200.0, 1400.0, 1600.0, 1800.0, 2000.0)
    b_ratios: tuple[float, ...] = (0.7, 1.2, 1.6, 2.0)
    seeds: tuple[int, ...] = (0, 1, 2)
    episode_s: float = 1.0
    start: str = "entry"

    def __post_init__(self) -> None:
        if not self.rpm_grid or any(not (math.isfinite(r) and r > 0) for r in self.rpm_grid):
            raise ValueError(f"rpm_grid must be non-empty, finite and > 0, got {self.rpm_grid}")
        if not self.b_ratios or any(not (math.isfinite(b) and b >= 0) for b in self.b_ratios):
            raise ValueError(f"b_ratios must be non-empty, finite and >= 0, got {self.b_ratios}")
        if not self.seeds:
            raise ValueError("seeds must be non-empty")
        if not (math.isfinite(self.episode_s) and self.episode_s > 0):
            raise ValueError(f"episode_s must be finite and > 0, got {self.episode_s}")
        if self.start not in ("entry", "steady"):
            raise ValueError(f"start must be 'entry' or 'steady', got {self.start!r}")

    def floor(self, params: TurningParams | None = None) -> float:
        """``b_floor`` [m]: the smallest passive limit between the grid's lowest and highest speed."""
        base = default_params() if params is None else params
        lo, hi = min(self.rpm_grid), max(self.rpm_grid)
        return float(np.min(b_lim(base, np.linspace(lo, hi, 401)))) if hi > lo else float(b_lim(base, lo))

    def conditions(self, params: TurningParams | None = None) -> list[dict[str, Any]]:
        """Every run of the grid: ``rpm``, ``b_ratio``, ``b0 = b_ratio * b_floor`` [m], ``b_lim`` (the passive
        limit at that speed) [m], ``seed`` and its ``params``."""
        base = default_params() if params is None else params
        floor = self.floor(base)
        runs = []
        for rpm in self.rpm_grid:
            limit = float(b_lim(base, rpm))
            for ratio in self.b_ratios:
                p = base.replace(
                    cut=base.cut.replace(rpm=rpm, b0=ratio * floor),
                    sim=base.sim.replace(episode_s=self.episode_s),
                )
                for seed in self.seeds:
                    runs.append(
                        {"rpm": rpm, "b_ratio": ratio, "b0": ratio * floor, "b_lim": limit, "seed": seed, "params": p}
                    )
        return runs


def default_protocol() -> EvalProtocol:
    """The published protocol (module docstring): 5 speeds x 4 widths of cut x 3 seeds, 1 s from entry."""
    return EvalProtocol()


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


def _run_metrics(v: NDArray[np.float64], u: NDArray[np.float64], sat: NDArray[np.bool_], dt: float) -> dict[str, Any]:
    n = v.shape[0]
    half = v[n // 2 :]
    w = max(1, round(0.01 / dt))
    nw = n // w
    win = np.sqrt(np.mean(v[: nw * w].reshape(nw, w) ** 2, axis=1)) if nw else np.sqrt(np.mean(v**2, keepdims=True))
    above = np.flatnonzero(win > 0.1 * win.max()) if win.max() > 0 else np.array([], dtype=int)
    settling = n * dt if above.size == 0 or above[-1] == win.size - 1 else (above[-1] + 1) * w * dt
    try:
        sigma = float(growth_rate(half**2, dt, window=0.02, skip=0.0))
    except ValueError:
        sigma = float("nan")
    return {
        "rms_um": float(np.sqrt(np.mean(half**2)) * 1e6),
        "peak_um": float(np.max(np.abs(half)) * 1e6),
        "settling_s": float(settling),
        "u_rms_V": float(np.sqrt(np.mean(u**2))),
        "sat_frac": float(np.mean(sat)),
        "growth": sigma,
    }


def run_lockstep(
    policy: Policy,
    params: Sequence[TurningParams],
    seeds: Sequence[int],
    options: dict[str, Any] | None = None,
    on_step: Callable[[int], None] | None = None,
    env_kwargs: dict[str, Any] | None = None,
) -> dict[str, NDArray[Any]]:
    """One episode of each parameter set (seeded ``seeds``), all in one
    :class:`lathe_env.vector_env.TurningVectorEnv` with the TurningEnv options ``env_kwargs``, so that
    ``policy.predict`` sees the batch of observations and the physics advances in one call per step.

    Returns arrays ``(n_steps, n_envs)``: ``vibration`` [m], ``u`` [V], ``sat`` (any limit active), ``in_cut``,
    ``F_mp`` and ``F_ext`` [N], ``t`` [s], and ``terminated`` (n_envs,). ``n_steps`` is the longest episode of
    the batch; a run that ends early holds all its last values to the end (the vector env's autoreset steps
    after it are discarded), so a run's record does not depend on which other runs share its batch.
    """
    from lathe_env.vector_env import TurningVectorEnv

    plist = list(params)
    n = len(plist)
    venv = TurningVectorEnv(n, plist, **(env_kwargs or {}))
    obs, _ = venv.reset(seed=[int(s) for s in seeds], options=options)
    n_steps = max(q.sim.max_steps for q in plist)
    u_lim = np.array([q.valve.u_max for q in plist]) * (1.0 - 1e-9)
    keys = ("vibration", "u", "F_mp", "F_ext", "t")
    rec: dict[str, NDArray[Any]] = {k: np.zeros((n_steps, n)) for k in keys}
    rec["sat"] = np.zeros((n_steps, n), dtype=bool)
    rec["in_cut"] = np.ones((n_steps, n), dtype=bool)
    done = np.zeros(n, dtype=bool)
    terminated = np.zeros(n, dtype=bool)
    state: Any = None
    episode_start = np.ones(n, dtype=bool)
    for k in range(n_steps):
        actions, state = policy.predict(obs, state=state, episode_start=episode_start, deterministic=True)
        episode_start[:] = False
        obs, _, term, trunc, info = venv.step(np.asarray(actions, dtype=np.float32).reshape(n, -1))
        step = {key: info[key] for key in keys}
        step["sat"] = (np.abs(info["u"]) >= u_lim) | info["spool_saturated"] | info["pressure_saturated"]
        step["in_cut"] = info["in_cut"]
        for key, val in step.items():
            rec[key][k] = np.where(done, rec[key][k - 1], val) if k else val
        terminated |= ~done & term
        done |= term | trunc
        if on_step is not None:
            on_step(k)
        if done.all():
            for key in rec:
                rec[key][k + 1 :] = rec[key][k]
            break
    return {**rec, "terminated": terminated}


def evaluate(
    policy: Policy,
    protocol: EvalProtocol | None = None,
    *,
    params: TurningParams | None = None,
    name: str = "policy",
    progress: bool = False,
    env_kwargs: dict[str, Any] | None = None,
) -> EvalResult:
    """Score ``policy`` on every run of ``protocol`` (all runs in one lockstep batch). Deterministic."""
    proto = default_protocol() if protocol is None else protocol
    runs = proto.conditions(params)
    plist = [r["params"] for r in runs]
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=max(q.sim.max_steps for q in plist), desc=f"evaluate {name}", unit="step")
    on_step = (lambda _k: bar.update(1)) if bar else None
    rec = run_lockstep(policy, plist, [r["seed"] for r in runs], {"start": proto.start}, on_step, env_kwargs)
    if bar is not None:
        bar.close()
    dt = runs[0]["params"].sim.dt_control
    result = EvalResult(name=name)
    for e, r in enumerate(runs):
        m = _run_metrics(rec["vibration"][:, e], rec["u"][:, e], rec["sat"][:, e], dt)
        left_cut = not bool(rec["in_cut"][:, e].all())
        term = bool(rec["terminated"][e])
        growing = math.isfinite(m["growth"]) and m["growth"] > CHATTER_GROWTH and m["rms_um"] > CHATTER_RMS_UM
        chatter = term or left_cut or growing
        result.runs.append(
            {
                "policy": name,
                **{k: r[k] for k in ("rpm", "b_ratio", "b0", "b_lim", "seed")},
                **m,
                "left_cut": left_cut,
                "terminated": term,
                "chatter": chatter,
            }
        )
    return result


def record_episode(
    policy: Policy, params: TurningParams, seed: int = 0, start: str = "entry", **env_kwargs: Any
) -> dict[str, NDArray[Any]]:
    """Time traces of one episode (``t``, ``vibration``, ``u``, ``F_mp``, ``F_ext``, ...) for plots."""
    rec = run_lockstep(policy, [params], [seed], {"start": start}, env_kwargs=env_kwargs)
    return {k: v[:, 0] if v.ndim == 2 else v for k, v in rec.items()}
