"""Gymnasium environment: suppress chatter in turning a slender bar with a hydraulic active holder."""

from __future__ import annotations

import math
import sys
import warnings
from types import FrameType
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from lathe_env.envs.batch import ACC_SCALE, OBS_BOUND, POS_SCALE, STROKE_SCALE, VEL_SCALE, EnvBatch
from lathe_env.envs.config import EnvConfig, RandomConditions
from lathe_env.envs.render import TraceRenderer
from lathe_env.envs.task import as_real_actions
from lathe_env.params import TurningParams, default_params
from lathe_env.plant import OUT, TurningCore

__all__ = ["ACC_SCALE", "OBS_BOUND", "POS_SCALE", "STROKE_SCALE", "VEL_SCALE", "RandomConditions", "TurningEnv"]


class TurningEnv(gym.Env[NDArray[np.float32], NDArray[np.float32]]):
    r"""Active suppression of regenerative chatter in turning a slender workpiece.

    ## Description
    Two rigs (``version``): ``lathe_env/Turning-v1`` (recommended), the realistic rig: a micro servovalve sized
    for micrometre vibration (0.108 L/min no-load; the action range maps to its rated current) with threshold
    (dead band), hysteresis and, in ``TurningRandom-v1``, a null bias drawn per episode; cylinder end stops
    (``info["stroke"]``, ``info["at_end_stop"]``) with an LVDT on the stroke; the accelerometer's anti-aliasing
    filter; one control period of latency (the command of step k acts during step k + 1). ``lathe_env/Turning-v0``:
    the paper's idealised rig (an ideal valve 300 x larger, no stops, no filter, no latency), kept unchanged so
    that its results reproduce. Parameters: :func:`lathe_env.default_params` ``(version=0 | 1)``.

    A steel bar (40 mm x 1000 mm, between chuck and tailstock) is turned; the regenerative cutting force
    ``F_mp = b0 k_s max(0, a0 - d(t) + s(t - tau))`` (paper eq. 14, ``d = x_w - x_ct``, ``tau = 60/rpm``) feeds
    the bar's vibration back into the chip thickness and, beyond the stability limit ``b_lim``, makes it grow
    (chatter). A hydraulic active holder supports the bar: a servovalve (coil ``L i' + R i = u``, second-order
    spool) drives a cylinder whose oil column pushes an eliminator mass against the holder,
    ``F_ext = A_p P_L``. The agent sets the servovalve voltage ``u``. The 12-state model, its numerics and the
    symmetric-stiffness correction of the paper's eq. 2 are documented in :mod:`lathe_env.plant.turning`.

    ## Action Space
    ``Box(-1, 1, (1,), float32)``: the servovalve voltage as a fraction of ``action_volts`` (default
    ``params.valve.u_max``: 3 V = R i_max on v1, 10 V on v0), held over the control period (and, with
    ``params.sim.latency_steps = L``, applied L periods after it was sent). NaN or inf raise ``ValueError``; finite
    values outside [-1, 1] are clipped (the amplifier saturates) and ``info["action_clipped"]`` says so. A smaller
    ``action_volts`` is the amplifier's gain setting: on v0 the valve's flow gain is so large that millivolts
    suppress chatter, and a learning agent explores better on a range that fits the task.

    ## Observation Space
    ``obs="measured"`` (default): what the paper's controller measures, the workpiece acceleration and the coil
    current, now and at the ``history - 1`` previous control steps (newest first), with sensor noise
    ``params.sensor``; shape ``(2 * history,)``, float32:

    | Num | Observation                                   | Min  | Max | Unit                      |
    |-----|-----------------------------------------------|------|-----|---------------------------|
    | 2j  | workpiece acceleration x_w'' j steps ago      | -100 | 100 | 100 m/s^2                 |
    | 2j+1| coil current i j steps ago                    | -100 | 100 | u_max / R (0.05 A)        |

    On **v1** each step of the history has four channels, shape ``(4 * history,)`` (``history`` must be at least
    ``sim.latency_steps``, so that the commands not yet applied are in the observation and the problem stays
    Markov):

    | Num  | Observation                                           | Min  | Max | Unit                   |
    |------|-------------------------------------------------------|------|-----|------------------------|
    | 4j   | filtered workpiece acceleration j steps ago           | -100 | 100 | 100 m/s^2              |
    | 4j+1 | coil current i j steps ago                            | -100 | 100 | u_max / R (= i_max)    |
    | 4j+2 | eliminator stroke x_e - x_b (LVDT) j steps ago        | -100 | 100 | 1 mm                   |
    | 4j+3 | the action sent j steps ago                           | -1   | 1   | action                 |

    ``obs="full"``: the state about the static equilibrium of steady cutting, shape ``(13,)`` on v0 and
    ``(18 + history,)`` on v1 (the 13 below; the sensor filter's output and rate, 100 m/s^2 and that at the
    filter's corner; the valve's play state, 0.1 of rated current; the bar's second mode at the cut, its share of
    ``x_w`` about equilibrium and its rate, 10 um and 1 cm/s, 0 with ``bar.n_modes = 1``; the actions of the last
    ``history`` steps, newest first):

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

    ``observe_condition=True`` appends the programmed cutting condition to either observation, three entries
    after those above: the spindle speed [1000 rpm], the width of cut [0.1 mm] and the tool's position along the
    bar [bar lengths from the tailstock end; it moves with a traverse]. These are the values the CNC program sets
    (and the gain-scheduled LQG is given), not the true plant: a drawn modal error or valve bias stays hidden.

    Values are clipped to the bounds. The eliminator has no spring to ground, so an open valve moves it at up to
    ``K_q / A_p`` (1 m/s): its stroke and speed are scaled by 1 mm and that speed.

    ## Rewards
    Per control step, with ``e = d - d_eq`` the relative vibration about the static equilibrium
    ``d_eq = G(0) F0`` (``F0 = b0 k_s a0``; :attr:`~lathe_env.params.CutParams.F0`) and the mean over the
    sub-steps ``<.>``::

        r = -<e^2> / d_ref^2 - effort_weight * (u / u_max)^2

    (``d_ref`` = 10 um, ``effort_weight`` = 0.01 by default). On termination the step also receives
    ``-(d_damage / d_ref)^2`` for every control step left in the episode, so ending early never pays.

    ``reward="log"`` gives ``-ln(log_floor - r)`` instead (``log_floor`` = 1e-4, i.e. 0.1 um): the same order
    of preference, but a return that measures the decay rate of the vibration at every amplitude. The quadratic
    reward spans nine decades between a quiet cut and chatter at the damage limit, so that, normalised for
    learning, chattering episodes drown every difference between good controllers.

    ``reward="pass"`` (``lathe_env/TurningPass-v2``, one whole pass) pays the metal the step removes when the
    cut it leaves is acceptable: ``r = V (1[<e^2> <= d_ref^2] - effort_weight (u / u_max)^2)`` with ``V = pi D n
    a0 b0 dt`` [cm^3] (the bar's diameter, the speed [1/s], feed, depth, control period), so the return of a
    pass is the volume it cut with a vibration RMS within ``d_ref``, less the effort; on termination the step also
    receives ``-effort_weight V`` for every step left.

    ## Starting State
    ``reset(options={"start": "entry" | "steady", "perturbation": metres})``; without the option, the ``start``
    argument of the env decides (so that autoresets of vector envs can start steady too). ``"entry"`` (default):
    at rest, undeflected, the tool enters the cut at ``t = 0`` with the full chip ``a0`` (the paper's Fig. 8).
    ``"steady"``: the static equilibrium of steady cutting with the workpiece displaced by ``perturbation``
    (default 1 um) and a surface history consistent with it (the last revolution was cut there, so the chip is
    ``a0`` at ``t = 0``); the structure then vibrates about the equilibrium.

    ``reset(options={"position": metres})`` puts the tool at that position along the bar, in metres from the
    tailstock end (the env option ``position`` is the default of resets without it): the workpiece's ``m_w``,
    ``k_ws``, ``h_ws`` are those of ``params.bar`` there (:func:`lathe_env.workpiece.bar_at`, the bar's first
    mode reduced to the cutting point: stiff near the supports, soft mid-span). Without a position the env runs
    the parameters' own workpiece values; the defaults are the bar's at mid-span,
    :data:`lathe_env.workpiece.DEFAULT_POSITION` = 0.5 m, within 0.2 %. ``TurningRandom-v1`` draws the position
    over the bar's working length (``params.bar.working_range``) at every reset. ``reset(options={"at_position":
    metres})`` is for parameters that already hold the bar's modes at a position (``bar_at`` applied, perhaps a
    plant error after it: the evaluation protocols' runs): the env reports and observes that position, what the
    machine knows, and leaves the parameters as they are.

    ``traverse=True`` moves the tool along the bar during the episode at the real feed, ``cut.a0`` [m/rev] x
    ``rpm / 60`` (2.5 mm/s at the defaults), toward the chuck, from the reset's position (default: the start of
    the working length); the episode is truncated where the working length ends (a whole 0.9 m pass is 360 s:
    set ``params.sim.episode_s``, or simulate it in segments with :func:`lathe_env.evaluation.simulate_pass`).
    The plant is the bar's at the centre of the ``traverse_bin`` (1 mm) the tool is in, one cached
    discretisation per bin; the state carries over a bin change and the static equilibrium moves with it (by
    under 0.05 um per 1 mm bin at the default cut, which a decaying vibration sees as a small kick; chatter growth
    matches frozen-position runs within 0.1 %, tested).

    ## Episode End
    Terminated when ``|e|`` exceeds ``damage_limit`` (default 0.25 mm, 2.5 chip thicknesses) in any sub-step, or
    the moment a state is no longer finite (``info["non_finite"]``; the observation is then zeros and the reward
    that of the damage limit, so no NaN reaches an observation or a reward).
    Truncated after ``params.sim.episode_s`` (1 s, 2000 steps at 2 kHz); every registered id also has
    ``max_episode_steps`` = 2000 (Gymnasium's ``TimeLimit``): a longer episode needs ``gym.make(id, params=p,
    max_episode_steps=p.sim.max_steps)`` (the env warns at its first reset when a shorter ``TimeLimit`` wraps
    it). The voltage, spool and pressure limits saturate as on a real rig and never end an episode; ``info``
    reports them.

    ## Info
    At every step, SI units: ``x_w, x_ct, d, F_mp, F_ext, u, i, x_v, P_L, in_cut, t``, and ``vibration``
    (``d - d_eq``), ``d_eq``, ``cut_fraction`` (of the sub-steps), ``action_clipped``, ``spool_saturated``,
    ``pressure_saturated``, ``stroke`` (``x_e - x_b``, m), ``at_end_stop`` (the eliminator touched a cylinder end
    stop in the step; always False on v0), ``non_finite``, ``rpm``, ``b0``, ``position`` (m from the tailstock
    end; ``DEFAULT_POSITION`` when the episode runs the parameters' own workpiece values), ``surface`` (the
    height the tool leaves on the part, m: ``min(d, s(t - tau) + a0)``, read by
    :mod:`lathe_env.evaluation.surface` for roundness and roughness). ``u`` is the voltage applied to the valve in
    the step (with latency, an earlier command). ``reset`` on ``TurningRandom-v1`` also returns the drawn
    ``null_bias``; on version 2 with a material varying along the bar, ``kc_factor`` (the bar's ``kc1.1`` where
    the episode starts, over the nominal). ``reset`` also returns ``b_lim`` (the passive limit at
    this speed, when randomised) and ``b_ratio``.

    ## Arguments
    ``params`` (:class:`TurningParams`, default ``lathe_env.default_params(version)``; its version must be the
    env's ``version``, 0, 1 or 2, which the registered ids set); the env options as one
    ``config`` (:class:`lathe_env.envs.config.EnvConfig`) and/or as keywords on top of it: ``obs``, ``history``
    (4), ``d_ref`` (1e-5 m), ``effort_weight`` (0.01), ``damage_limit`` (2.5e-4 m), ``action_volts`` (V of
    action 1, default ``None``: ``params.valve.u_max``), ``start`` (``"entry"``: the start of resets without
    options), ``reward`` (``"quadratic"``, ``"log"`` or ``"pass"``), ``log_floor`` (1e-4), ``randomize``
    (:class:`RandomConditions` or ``None``), ``position`` (m from the tailstock end, or ``None``), ``traverse``
    (``False``), ``traverse_bin`` (1e-3 m); unknown
    keywords raise ``ValueError``. Display: ``render_mode`` (``"rgb_array"`` or ``None``), ``render_revs``
    (revolutions shown, 3).

    ## Vectorized environment
    The physics is batch-first (:class:`lathe_env.plant.TurningCore`, state ``(n_envs, 12)``); this env is the
    batch of one.

    ## Version History
    * v1: the realistic rig (above); the recommended environment.
    * v0: initial release, the paper's idealised rig; unchanged.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}  # noqa: RUF012 (Gymnasium convention)

    def __init__(
        self,
        params: TurningParams | None = None,
        *,
        config: EnvConfig | None = None,
        render_mode: str | None = None,
        render_revs: float = 3.0,
        **options: Any,
    ) -> None:
        if not (math.isfinite(render_revs) and render_revs > 0):
            raise ValueError(f"render_revs must be finite and > 0, got {render_revs!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        cfg = EnvConfig.from_kwargs(config, **options)
        base = default_params(cfg.version) if params is None else params
        if not isinstance(base, TurningParams):
            raise ValueError(f"params must be a TurningParams, got {type(base).__name__}")
        # All the env logic lives in the batch (shared with TurningVectorEnv); this env is its batch of one.
        self._batch = EnvBatch([base], cfg)
        self.config = cfg
        self.base_params = base
        self.render_mode = render_mode
        self.render_revs = float(render_revs)
        self._a = np.zeros(1)
        n_obs = self._batch.n_obs
        self.action_space = spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
        self.observation_space = spaces.Box(-OBS_BOUND, OBS_BOUND, (n_obs,), dtype=np.float32)
        self._trace: NDArray[np.float64] = np.zeros((0, 4))
        self._checked_limit = False  # the registered TimeLimit against the episode, at the first reset
        self._renderer: TraceRenderer | None = None  # one per episode (made at its first frame)

    @property
    def params(self) -> TurningParams:
        """The parameters of the current episode (drawn at reset when randomised)."""
        return self._batch.params[0]

    @property
    def core(self) -> TurningCore:
        """The physics core (a batch of one)."""
        return self._batch.core

    # --------------------------------------------------------------------- API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        obs, info = self._batch.reset(0, self.np_random, options)
        if not self._checked_limit:
            self._checked_limit = True
            self._warn_if_time_limit_is_shorter()
        if self.render_mode is not None:
            self._trace = np.full((self.params.sim.max_steps + 1, 4), np.nan)
            self._renderer = None
            self._trace[0] = (0.0, info["vibration"], self.core.F[0], 0.0)
        return obs, info

    def _warn_if_time_limit_is_shorter(self) -> None:
        """Warn when a ``TimeLimit`` wrapper (``gym.make`` adds one: every id registers ``max_episode_steps``)
        will end this env's episodes before the env does.

        An env cannot see its wrappers, but the first ``reset`` is called through them: the wrapper's frame is on
        the stack a few levels up. Found there, its limit is the one really applied (the registered one, or what
        was passed to ``gym.make``), so the warning is exact; a reset called some other way is not checked.
        """
        frame: FrameType | None = sys._getframe(2)
        for _ in range(16):  # TimeLimit -> OrderEnforcing -> PassiveEnvChecker -> this env, and a few spare
            if frame is None:
                return
            wrapper = frame.f_locals.get("self")
            if isinstance(wrapper, gym.wrappers.TimeLimit):
                limit = int(wrapper._max_episode_steps)
                own = int(self._batch.max_steps[0])
                if limit < own:
                    name = self.spec.id if self.spec is not None else "this env"
                    warnings.warn(
                        f"{name}: a TimeLimit of max_episode_steps={limit} ends this env's episode of {own} control "
                        f"steps (params.sim.episode_s = {self.params.sim.episode_s:g} s) early; pass "
                        f"gym.make(..., max_episode_steps={own}) to run it whole",
                        stacklevel=3,
                    )
                return
            frame = frame.f_back

    def step(self, action: Any) -> tuple[NDArray[np.float32], SupportsFloat, bool, bool, dict[str, Any]]:
        a = np.asarray(as_real_actions(action), dtype=np.float64)
        if a.size != 1:
            raise ValueError(f"action must have exactly one element (shape (1,)), got shape {a.shape}")
        val = float(a.reshape(-1)[0])
        if not math.isfinite(val):
            raise ValueError(f"action must be finite, got {val!r}")
        b = self._batch
        self._a[0] = val
        b.set_actions(self._a)
        out = b.step()
        steps = int(b.steps[0])
        if self.render_mode is not None and steps < self._trace.shape[0]:
            self._trace[steps] = (self.core.t[0], out[0, OUT.D] - b.d_eq[0], out[0, OUT.F_MP], out[0, OUT.F_EXT])
        return b.obs32[0].copy(), float(b.reward[0]), bool(b.terminated[0]), bool(b.truncated[0]), b.info(0, out)

    def render(self) -> NDArray[np.uint8] | None:
        """``rgb_array``: the last ``render_revs`` revolutions of d - d_eq [um], F_mp and F_ext [N]."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' to gym.make")
            return None
        n = max(1, int(self._batch.steps[0]) + 1)
        keep = max(2, math.ceil(self.render_revs * self.params.cut.tau * self.params.sim.control_hz))
        tr = self._trace[max(0, n - keep) : n]
        if self._renderer is None:
            title = f"{self.params.cut.rpm:.0f} rpm, b0 = {self.params.cut.b0 * 1e3:.3f} mm"
            self._renderer = TraceRenderer(title, (keep - 1) * self.params.sim.dt_control)
        return self._renderer.frame(tr)
