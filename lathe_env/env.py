"""Gymnasium environment: suppress chatter in turning a slender bar with a hydraulic active holder."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Literal, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from lathe_env.dynamics import I_COIL, N_STATES, OUT, P_L, X_B, X_CT, X_E, X_V, X_W, TurningCore
from lathe_env.params import TurningParams, default_params

__all__ = ["RandomConditions", "TurningEnv"]

#: Observation scales (value that maps to 1.0). Accelerations: 10 um at 500 Hz is about 100 m/s^2.
ACC_SCALE = 100.0  # m/s^2
POS_SCALE = 1e-5  # m (10 um)
VEL_SCALE = 1e-2  # m/s (10 um at about 160 Hz)
STROKE_SCALE = 1e-3  # m: the eliminator drifts on the oil column whenever the valve is open
#: Scaled observations are clipped to +-OBS_BOUND so the Box is finite; for the vibration signals that is 1 mm or
#: 1e4 m/s^2, beyond the damage limit.
OBS_BOUND = 100.0

ObsMode = Literal["measured", "full"]
StartMode = Literal["entry", "steady"]


@dataclass(frozen=True)
class RandomConditions:
    """What :class:`TurningEnv` draws at each reset when randomised (``lathe_env/TurningRandom-v0``).

    ``rpm`` uniform in ``rpm_range`` [1/min]; each mass, damping and stiffness of ``params.mech`` scaled by an
    independent uniform factor in ``1 +- modal_spread``; then the width of cut ``b0 = r * b_lim`` with ``r``
    uniform in ``b_ratio_range`` and ``b_lim`` the analytic passive limit of the drawn machine at the drawn speed.
    """

    rpm_range: tuple[float, float] = (1200.0, 2000.0)
    b_ratio_range: tuple[float, float] = (0.5, 2.0)
    modal_spread: float = 0.1

    def __post_init__(self) -> None:
        lo, hi = self.rpm_range
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi):
            raise ValueError(f"randomize.rpm_range must satisfy 0 < lo <= hi, got {self.rpm_range}")
        lo, hi = self.b_ratio_range
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo <= hi):
            raise ValueError(f"randomize.b_ratio_range must satisfy 0 <= lo <= hi, got {self.b_ratio_range}")
        if not (0 <= self.modal_spread < 1):
            raise ValueError(f"randomize.modal_spread must be in [0, 1), got {self.modal_spread}")

    def draw(self, base: TurningParams, rng: np.random.Generator) -> tuple[TurningParams, dict[str, float]]:
        """A new parameter set drawn from ``rng`` around ``base``, and the drawn condition."""
        from lathe_env.stability import b_lim

        rpm = float(rng.uniform(*self.rpm_range))
        mech = base.mech
        changes = {}
        for f in dataclasses.fields(mech):
            changes[f.name] = getattr(mech, f.name) * float(rng.uniform(1 - self.modal_spread, 1 + self.modal_spread))
        p = base.replace(mech=mech.replace(**changes), cut=base.cut.replace(rpm=rpm))
        limit = float(b_lim(p, rpm, df_hz=0.1))  # 2e-4 relative, 3 ms
        ratio = float(rng.uniform(*self.b_ratio_range))
        p = p.replace(cut=p.cut.replace(b0=ratio * limit))
        return p, {"rpm": rpm, "b0": ratio * limit, "b_lim": limit, "b_ratio": ratio}


class TurningEnv(gym.Env[NDArray[np.float32], NDArray[np.float32]]):
    r"""Active suppression of regenerative chatter in turning a slender workpiece.

    ## Description
    A steel bar (40 mm x 1000 mm, between chuck and tailstock) is turned; the regenerative cutting force
    ``F_mp = b0 k_s max(0, a0 - d(t) + s(t - tau))`` (paper eq. 14, ``d = x_w - x_ct``, ``tau = 60/rpm``) feeds
    the bar's vibration back into the chip thickness and, beyond the stability limit ``b_lim``, makes it grow
    (chatter). A hydraulic active holder supports the bar: a servovalve (coil ``L i' + R i = u``, second-order
    spool) drives a cylinder whose oil column pushes an eliminator mass against the holder,
    ``F_ext = A_p P_L``. The agent sets the servovalve voltage ``u``. The 12-state model, its numerics and the
    symmetric-stiffness correction of the paper's eq. 2 are documented in :mod:`lathe_env.dynamics`.

    ## Action Space
    ``Box(-1, 1, (1,), float32)``: the servovalve voltage as a fraction of ``params.valve.u_max`` (10 V), held
    over the control period. NaN or inf raise ``ValueError``; finite values outside [-1, 1] are clipped (the
    amplifier saturates) and ``info["action_clipped"]`` says so.

    ## Observation Space
    ``obs="measured"`` (default): what the paper's controller measures, the workpiece acceleration and the coil
    current, now and at the ``history - 1`` previous control steps (newest first), with sensor noise
    ``params.sensor``; shape ``(2 * history,)``, float32:

    | Num | Observation                                   | Min  | Max | Unit                      |
    |-----|-----------------------------------------------|------|-----|---------------------------|
    | 2j  | workpiece acceleration x_w'' j steps ago      | -100 | 100 | 100 m/s^2                 |
    | 2j+1| coil current i j steps ago                    | -100 | 100 | u_max / R (0.05 A)        |

    ``obs="full"``: the state about the static equilibrium of steady cutting, shape ``(13,)``:

    | Num | Observation                        | Min  | Max | Unit        |
    |-----|------------------------------------|------|-----|-------------|
    | 0-2 | x_ct, x_w, x_b - equilibrium       | -100 | 100 | 10 um       |
    | 3   | x_e - x_b (cylinder stroke)        | -100 | 100 | 1 mm        |
    | 4-6 | v_ct, v_w, v_b                     | -100 | 100 | 1 cm/s      |
    | 7   | v_e - v_b (piston speed)           | -100 | 100 | K_q / A_p   |
    | 8   | load pressure P_L                  | -100 | 100 | P_s         |
    | 9   | coil current i                     | -100 | 100 | u_max / R   |
    | 10  | spool position x_v                 | -100 | 100 | full stroke |
    | 11  | spool velocity x_v'                | -100 | 100 | omega_n     |
    | 12  | surface of the last pass s(t - tau) - d_eq | -100 | 100 | 10 um |

    Values are clipped to the bounds. The eliminator has no spring to ground, so an open valve moves it at up to
    ``K_q / A_p`` (1 m/s): its stroke and speed are scaled by 1 mm and that speed.

    ## Rewards
    Per control step, with ``e = d - d_eq`` the relative vibration about the static equilibrium
    ``d_eq = G(0) b0 k_s a0`` and the mean over the sub-steps ``<.>``::

        r = -<e^2> / d_ref^2 - effort_weight * (u / u_max)^2

    (``d_ref`` = 10 um, ``effort_weight`` = 0.01 by default). On termination the step also receives
    ``-(d_damage / d_ref)^2`` for every control step left in the episode, so ending early never pays.

    ## Starting State
    ``reset(options={"start": "entry" | "steady", "perturbation": metres})``. ``"entry"`` (default): at rest,
    undeflected, the tool enters the cut at ``t = 0`` with the full chip ``a0`` (the paper's Fig. 8).
    ``"steady"``: the static equilibrium of steady cutting with the workpiece displaced by ``perturbation``
    (default 1 um) and a surface history consistent with it (the last revolution was cut there, so the chip is
    ``a0`` at ``t = 0``); the structure then vibrates about the equilibrium.

    ## Episode End
    Terminated when ``|e|`` exceeds ``damage_limit`` (default 0.25 mm, 2.5 chip thicknesses) in any sub-step.
    Truncated after ``params.sim.episode_s`` (1 s, 2000 steps at 2 kHz). The voltage, spool and pressure
    limits saturate as on a real rig and never end an episode; ``info`` reports them.

    ## Info
    At every step, SI units: ``x_w, x_ct, d, F_mp, F_ext, u, i, x_v, P_L, in_cut, t``, and ``vibration``
    (``d - d_eq``), ``d_eq``, ``cut_fraction`` (of the sub-steps), ``action_clipped``, ``spool_saturated``,
    ``pressure_saturated``, ``rpm``, ``b0``. ``reset`` also returns ``b_lim`` (the passive limit at this speed,
    when randomised) and ``b_ratio``.

    ## Arguments
    ``params`` (:class:`TurningParams`, default :func:`lathe_env.default_params`), ``obs``, ``history`` (4),
    ``d_ref`` (1e-5 m), ``effort_weight`` (0.01), ``damage_limit`` (2.5e-4 m), ``randomize``
    (:class:`RandomConditions` or ``None``), ``render_mode`` (``"rgb_array"`` or ``None``), ``render_revs``
    (revolutions shown, 3).

    ## Vectorized environment
    The physics is batch-first (:class:`lathe_env.dynamics.TurningCore`, state ``(n_envs, 12)``); this env is the
    batch of one.

    ## Version History
    * v0: initial release.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}  # noqa: RUF012 (Gymnasium convention)

    def __init__(
        self,
        params: TurningParams | None = None,
        *,
        obs: ObsMode = "measured",
        history: int = 4,
        d_ref: float = 1e-5,
        effort_weight: float = 0.01,
        damage_limit: float = 2.5e-4,
        randomize: RandomConditions | None = None,
        render_mode: str | None = None,
        render_revs: float = 3.0,
    ) -> None:
        self.base_params = default_params() if params is None else params
        if not isinstance(self.base_params, TurningParams):
            raise ValueError(f"params must be a TurningParams, got {type(self.base_params).__name__}")
        if obs not in ("measured", "full"):
            raise ValueError(f"obs must be 'measured' or 'full', got {obs!r}")
        if isinstance(history, bool) or not isinstance(history, int | np.integer) or history < 1:
            raise ValueError(f"history must be a whole number >= 1, got {history!r}")
        for name, val in (("d_ref", d_ref), ("damage_limit", damage_limit), ("render_revs", render_revs)):
            if not (math.isfinite(val) and val > 0):
                raise ValueError(f"{name} must be finite and > 0, got {val!r}")
        if not (math.isfinite(effort_weight) and effort_weight >= 0):
            raise ValueError(f"effort_weight must be finite and >= 0, got {effort_weight!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.obs_mode: ObsMode = obs
        self.history = int(history)
        self.d_ref = float(d_ref)
        self.effort_weight = float(effort_weight)
        self.damage_limit = float(damage_limit)
        self.randomize = randomize
        self.render_mode = render_mode
        self.render_revs = float(render_revs)
        self.params = self.base_params
        self.core = TurningCore(1, self.params)
        self._u = np.zeros(1)
        n_obs = 2 * self.history if obs == "measured" else N_STATES + 1
        self._obs = np.zeros(n_obs)
        self.action_space = spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
        self.observation_space = spaces.Box(-OBS_BOUND, OBS_BOUND, (n_obs,), dtype=np.float32)
        self._condition: dict[str, float] = {}
        self._set_scales()
        self._steps = 0
        self._trace: NDArray[np.float64] = np.zeros((0, 4))

    # ----------------------------------------------------------------- helpers
    def _set_scales(self) -> None:
        p = self.params
        self._i_scale = p.valve.u_max / p.valve.R
        self._r_cap = (self.damage_limit / self.d_ref) ** 2
        self._max_steps = p.sim.max_steps
        self._d_eq = float(self.core.d_eq(0))
        self._x_eq = self.core.x_eq[0].copy()
        s = np.empty(N_STATES + 1)
        s[0:4] = POS_SCALE
        s[3] = STROKE_SCALE
        s[4:8] = VEL_SCALE
        s[7] = p.hydraulic.K_q / p.hydraulic.A_p
        s[8] = p.hydraulic.P_s
        s[9] = self._i_scale
        s[10] = 1.0
        s[11] = p.valve.omega_n
        s[12] = POS_SCALE
        self._full_scale = s

    def _noise_block(self) -> None:
        """Sensor noise for the whole episode, drawn once at reset (cheaper than per step, same statistics)."""
        sp = self.params.sensor
        n = self._max_steps + 1
        self._noise = np.zeros((n, 2))
        if sp.acc_noise > 0 or sp.current_noise > 0:
            self._noise = self.np_random.normal(size=(n, 2)) * np.array([sp.acc_noise, sp.current_noise])

    def _observe(self, acc_w: float) -> NDArray[np.float32]:
        x = self.core.x[0]
        if self.obs_mode == "measured":
            o = self._obs
            o[2:] = o[:-2]  # shift the history by one step (numpy handles the overlap)
            nz = self._noise[min(self._steps, self._max_steps)]
            o[0] = (acc_w + nz[0]) / ACC_SCALE
            o[1] = (x[I_COIL] + nz[1]) / self._i_scale
        else:
            o = self._obs
            o[:N_STATES] = x - self._x_eq
            o[X_E] = x[X_E] - x[X_B]
            o[X_E + 4] = x[X_E + 4] - x[X_B + 4]
            o[N_STATES] = self.core.delayed_surface()[0] - self._d_eq
            o /= self._full_scale
        return np.clip(o, -OBS_BOUND, OBS_BOUND).astype(np.float32)

    def _info(self, out: NDArray[np.float64], u: float, clipped: bool) -> dict[str, Any]:
        x = self.core.x[0]
        return {
            "x_w": float(x[X_W]),
            "x_ct": float(x[X_CT]),
            "d": float(out[OUT.D]),
            "vibration": float(out[OUT.D]) - self._d_eq,
            "d_eq": self._d_eq,
            "F_mp": float(out[OUT.F_MP]),
            "F_ext": float(out[OUT.F_EXT]),
            "u": u,
            "i": float(x[I_COIL]),
            "x_v": float(x[X_V]),
            "P_L": float(x[P_L]),
            "in_cut": bool(out[OUT.IN_CUT] > 0.0),
            "cut_fraction": float(out[OUT.CUT_FRACTION]),
            "t": float(self.core.t[0]),
            "action_clipped": clipped,
            "spool_saturated": bool(out[OUT.SPOOL_SAT] > 0.0),
            "pressure_saturated": bool(out[OUT.PRESSURE_SAT] > 0.0),
            "rpm": self.params.cut.rpm,
            "b0": self.params.cut.b0,
        }

    # --------------------------------------------------------------------- API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        options = {} if options is None else dict(options)
        unknown = set(options) - {"start", "perturbation"}
        if unknown:
            raise ValueError(f"unknown reset options {sorted(unknown)}; known: 'start', 'perturbation'")
        start = options.get("start", "entry")
        if start not in ("entry", "steady"):
            raise ValueError(f"options['start'] must be 'entry' or 'steady', got {start!r}")
        perturbation = float(options.get("perturbation", 1e-6 if start == "steady" else 0.0))
        if not math.isfinite(perturbation):
            raise ValueError(f"options['perturbation'] must be finite, got {perturbation!r}")
        if self.randomize is not None:
            self.params, self._condition = self.randomize.draw(self.base_params, self.np_random)
            self.core.set_params(0, self.params)
        else:
            self._condition = {"rpm": self.params.cut.rpm, "b0": self.params.cut.b0}
        self._set_scales()
        self.core.reset(0, start, perturbation)
        self._steps = 0
        self._noise_block()
        self._obs[:] = 0.0
        x = self.core.x[0]
        # acceleration at t = 0 from the model (the cutting force of the entry acts at once)
        acc_w = float(self.core.workpiece_acceleration()[0])
        if self.obs_mode == "measured":
            for _ in range(self.history):  # fill the history with the initial measurement
                obs = self._observe(acc_w)
        else:
            obs = self._observe(acc_w)
        d = float(x[X_W] - x[X_CT])
        if self.render_mode is not None:
            self._trace = np.full((self._max_steps + 1, 4), np.nan)
            self._trace[0] = (0.0, d - self._d_eq, self.core.F[0], 0.0)
        info = {"d_eq": self._d_eq, "d": d, "vibration": d - self._d_eq, "t": 0.0, **self._condition}
        return obs, info

    def step(self, action: Any) -> tuple[NDArray[np.float32], SupportsFloat, bool, bool, dict[str, Any]]:
        a = np.asarray(action, dtype=np.float64)
        if a.size != 1:
            raise ValueError(f"action must have exactly one element (shape (1,)), got shape {a.shape}")
        val = float(a.reshape(-1)[0])
        if not math.isfinite(val):
            raise ValueError(f"action must be finite, got {val!r}")
        clipped = val > 1.0 or val < -1.0
        if clipped:
            val = 1.0 if val > 1.0 else -1.0
        u = val * self.params.valve.u_max
        self._u[0] = u
        out = self.core.step(self._u)[0]
        self._steps += 1
        obs = self._observe(float(out[OUT.ACC_W]))
        reward = -min(out[OUT.MSV] / self.d_ref**2, self._r_cap) - self.effort_weight * val * val
        terminated = bool(out[OUT.MAX_ABS_V] > self.damage_limit)
        truncated = self._steps >= self._max_steps and not terminated
        if terminated:
            reward -= self._r_cap * (self._max_steps - self._steps)
        if self.render_mode is not None and self._steps < self._trace.shape[0]:
            self._trace[self._steps] = (
                self.core.t[0],
                out[OUT.D] - self._d_eq,
                out[OUT.F_MP],
                out[OUT.F_EXT],
            )
        return obs, float(reward), terminated, truncated, self._info(out, u, clipped)

    def render(self) -> NDArray[np.uint8] | None:
        """``rgb_array``: the last ``render_revs`` revolutions of d - d_eq [um], F_mp and F_ext [N]."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' to gym.make")
            return None
        from lathe_env.render import render_traces

        n = max(1, self._steps + 1)
        keep = max(2, math.ceil(self.render_revs * self.params.cut.tau * self.params.sim.control_hz))
        tr = self._trace[max(0, n - keep) : n]
        return render_traces(tr, title=f"{self.params.cut.rpm:.0f} rpm, b0 = {self.params.cut.b0 * 1e3:.3f} mm")
