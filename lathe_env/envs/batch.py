r"""What turns the physics core into environments: observations, sensor noise, reward, termination and infos,
for ``n`` machines at once.

:class:`EnvBatch` is shared by :class:`lathe_env.envs.env.TurningEnv` (``n = 1``) and
:class:`lathe_env.envs.vector_env.TurningVectorEnv` (``n = N``), so the single and the vector environment are the
same code: one :class:`lathe_env.plant.TurningCore` step, then one numba call (:func:`_post_step`) that
shifts the observation histories, adds the sensor noise, and computes the rewards and the end flags of all envs.
The definitions (observation scales, reward, damage limit) are documented on :class:`lathe_env.envs.env.TurningEnv`;
the options are one :class:`lathe_env.envs.config.EnvConfig`.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from lathe_env.envs.config import CONDITION_SCALES, EnvConfig, parse_reset_options
from lathe_env.params import TurningParams
from lathe_env.plant import OUT, TurningCore
from lathe_env.plant.turning import ACC_F, ACC_FD, I_COIL, N_STATES, P_L, X_B, X_CT, X_E, X_V, X_W
from lathe_env.workpiece import DEFAULT_POSITION, bar_at

__all__ = ["ACC_SCALE", "OBS_BOUND", "POS_SCALE", "STEP_INFO_KEYS", "STROKE_SCALE", "VEL_SCALE", "EnvBatch"]

#: Observation scales (value that maps to 1.0). Accelerations: 10 um at 500 Hz is about 100 m/s^2.
ACC_SCALE = 100.0  # m/s^2
POS_SCALE = 1e-5  # m (10 um)
VEL_SCALE = 1e-2  # m/s (10 um at about 160 Hz)
STROKE_SCALE = 1e-3  # m: the eliminator drifts on the oil column whenever the valve is open
PLAY_SCALE = 0.1  # the valve's play state (spool command before the dead band), fraction of rated current
#: Scaled observations are clipped to +-OBS_BOUND so the Box is finite; for the vibration signals that is 1 mm or
#: 1e4 m/s^2, beyond the damage limit.
OBS_BOUND = 100.0

#: Keys of the per-step ``info`` (all envs have all of them at every step).
STEP_INFO_KEYS = (
    "x_w",
    "x_ct",
    "d",
    "vibration",
    "d_eq",
    "F_mp",
    "F_ext",
    "u",
    "i",
    "x_v",
    "P_L",
    "in_cut",
    "cut_fraction",
    "t",
    "action_clipped",
    "spool_saturated",
    "pressure_saturated",
    "at_end_stop",
    "stroke",
    "non_finite",
    "rpm",
    "b0",
    "position",
)
# output columns as module ints (numba reads globals as compile-time constants, not class attributes)
_ACC_W, _MSV, _MAX_ABS_V, _D, _F_MP, _F_EXT = OUT.ACC_W, OUT.MSV, OUT.MAX_ABS_V, OUT.D, OUT.F_MP, OUT.F_EXT
_IN_CUT, _CUT_FRACTION, _SPOOL_SAT, _PRESSURE_SAT = OUT.IN_CUT, OUT.CUT_FRACTION, OUT.SPOOL_SAT, OUT.PRESSURE_SAT
_ACC_MEAS, _STROKE, _AT_END_STOP = OUT.ACC_MEAS, OUT.STROKE, OUT.AT_END_STOP
#: ... as numbers and as flags, in the row order of :func:`_fill_info`
_NUM_INFO = (
    "x_w", "x_ct", "d", "vibration", "d_eq", "F_mp", "F_ext", "u", "i", "x_v", "P_L", "cut_fraction", "t", "rpm", "b0",
    "stroke", "position",
)  # fmt: skip
_FLAG_INFO = ("in_cut", "action_clipped", "spool_saturated", "pressure_saturated", "non_finite", "at_end_stop")
#: The observation kinds of :func:`_post_step`: (version 0, version 1) x (measured, full).
OBS_MEASURED, OBS_FULL, OBS_MEASURED_V1, OBS_FULL_V1 = 0, 1, 2, 3
#: The state of the bar's second mode on the realistic rig's two-mode plant (after its 14 states).
BAR2_Z = N_STATES + 2
#: Sensor channels with noise: acceleration and current (v0); and the stroke (v1).
N_NOISE = (2, 3)
assert sorted(_NUM_INFO + _FLAG_INFO) == sorted(STEP_INFO_KEYS)


@numba.njit(cache=True, inline="always")
def _clip_obs(e: int, obs: NDArray[np.float64], obs32: NDArray[np.float32]) -> None:
    """Write env ``e``'s observation clipped to ``+-OBS_BOUND`` to ``obs32``."""
    for j in range(obs.shape[1]):
        obs32[e, j] = min(max(obs[e, j], -OBS_BOUND), OBS_BOUND)


@numba.njit(cache=True, inline="always")
def _observe_measured(
    e: int,
    obs: NDArray[np.float64],
    x: NDArray[np.float64],
    acc_w: float,
    nz_acc: float,
    nz_cur: float,
    i_scale: float,
    obs32: NDArray[np.float32],
) -> None:
    """Shift env ``e``'s measured history by one step (newest first), put ``(x_w'' + noise) / ACC_SCALE`` and
    ``(i + noise) / i_scale`` in front, and write it clipped to ``obs32``.

    Both histories shift as they are and only the two new values are clipped (the older ones were when they were
    new): the same numbers as clipping the whole history again, and 6 x faster (a clip loop over the row just
    shifted ran at 90 ns per env, measured)."""
    for j in range(obs.shape[1] - 1, 1, -1):
        obs[e, j] = obs[e, j - 2]
        obs32[e, j] = obs32[e, j - 2]
    a = (acc_w + nz_acc) / ACC_SCALE
    c = (x[e, I_COIL] + nz_cur) / i_scale
    obs[e, 0] = a
    obs[e, 1] = c
    obs32[e, 0] = min(max(a, -OBS_BOUND), OBS_BOUND)
    obs32[e, 1] = min(max(c, -OBS_BOUND), OBS_BOUND)


@numba.njit(cache=True, inline="always")
def _observe_measured_v1(
    e: int,
    obs: NDArray[np.float64],
    x: NDArray[np.float64],
    acc: float,
    stroke: float,
    nz_acc: float,
    nz_cur: float,
    nz_stroke: float,
    i_scale: float,
    action: float,
    obs32: NDArray[np.float32],
) -> None:
    """The realistic rig's measured history (newest first, four channels a step): the filtered acceleration,
    the coil current, the stroke (LVDT), each with its noise and scale, and the action just sent (which, with
    latency, has not acted yet: the observation holds what the problem needs to stay Markov)."""
    for j in range(obs.shape[1] - 1, 3, -1):
        obs[e, j] = obs[e, j - 4]
        obs32[e, j] = obs32[e, j - 4]
    obs[e, 0] = (acc + nz_acc) / ACC_SCALE
    obs[e, 1] = (x[e, I_COIL] + nz_cur) / i_scale
    obs[e, 2] = (stroke + nz_stroke) / STROKE_SCALE
    obs[e, 3] = action
    for j in range(4):
        obs32[e, j] = min(max(obs[e, j], -OBS_BOUND), OBS_BOUND)


@numba.njit(cache=True, inline="always")
def _observe_full_v1(
    e: int,
    obs: NDArray[np.float64],
    x: NDArray[np.float64],
    x_eq: NDArray[np.float64],
    full_scale: NDArray[np.float64],
    s_del: float,
    d_eq: float,
    play: float,
    action: float,
    obs32: NDArray[np.float32],
) -> None:
    """The realistic rig's full observation: v0's 13 values, the sensor filter's two states, the valve's play
    state, the bar's second mode at the cut (its share of ``x_w`` about equilibrium and its rate; 0 on a plant
    with one bar mode), then the actions of the last ``history`` steps (newest first); written clipped to
    ``obs32``."""
    n_fixed = N_STATES + 6
    for j in range(obs.shape[1] - 1, n_fixed, -1):
        obs[e, j] = obs[e, j - 1]
    obs[e, n_fixed] = action
    _scaled_state(e, obs, x, x_eq, full_scale, s_del, d_eq)
    obs[e, N_STATES + 1] = x[e, ACC_F] / full_scale[e, N_STATES + 1]
    obs[e, N_STATES + 2] = x[e, ACC_FD] / full_scale[e, N_STATES + 2]
    obs[e, N_STATES + 3] = play / full_scale[e, N_STATES + 3]
    if x.shape[1] > BAR2_Z:  # the plant has the bar's second mode (bar.n_modes = 2)
        obs[e, N_STATES + 4] = (x[e, BAR2_Z] - x_eq[e, BAR2_Z]) / full_scale[e, N_STATES + 4]
        obs[e, N_STATES + 5] = x[e, BAR2_Z + 1] / full_scale[e, N_STATES + 5]
    else:
        obs[e, N_STATES + 4] = 0.0
        obs[e, N_STATES + 5] = 0.0
    _clip_obs(e, obs, obs32)


@numba.njit(cache=True, inline="always")
def _observe_full(
    e: int,
    obs: NDArray[np.float64],
    x: NDArray[np.float64],
    x_eq: NDArray[np.float64],
    full_scale: NDArray[np.float64],
    s_del: float,
    d_eq: float,
    obs32: NDArray[np.float32],
) -> None:
    """Env ``e``'s full observation (:func:`_scaled_state`), written clipped to ``obs32``."""
    _scaled_state(e, obs, x, x_eq, full_scale, s_del, d_eq)
    _clip_obs(e, obs, obs32)


@numba.njit(cache=True, inline="always")
def _scaled_state(
    e: int,
    obs: NDArray[np.float64],
    x: NDArray[np.float64],
    x_eq: NDArray[np.float64],
    full_scale: NDArray[np.float64],
    s_del: float,
    d_eq: float,
) -> None:
    """The first 13 values of env ``e``'s full observation: the 12 states of the paper's model about the
    equilibrium, the stroke and piston speed relative to the holder, and ``s(t - tau) - d_eq``, each divided by
    ``full_scale``."""
    for j in range(N_STATES):
        obs[e, j] = (x[e, j] - x_eq[e, j]) / full_scale[e, j]
    obs[e, X_E] = (x[e, X_E] - x[e, X_B]) / full_scale[e, X_E]
    obs[e, X_E + 4] = (x[e, X_E + 4] - x[e, X_B + 4]) / full_scale[e, X_E + 4]
    obs[e, N_STATES] = (s_del - d_eq) / full_scale[e, N_STATES]


@numba.njit(cache=True, inline="always")
def _zero_obs(e: int, obs: NDArray[np.float64], obs32: NDArray[np.float32]) -> None:
    """A zero observation for env ``e`` (its state is not finite: nothing true to observe)."""
    for j in range(obs.shape[1]):
        obs[e, j] = 0.0
        obs32[e, j] = 0.0


@numba.njit(cache=True, inline="always")
def _non_finite(e: int, x: NDArray[np.float64], out: NDArray[np.float64]) -> bool:
    """True when a state or an output of env ``e`` is NaN or infinite (the model left its numerical range).

    One sum of them all, tested once: a NaN or an infinity anywhere makes it non-finite (so would a sum past
    1e308, which no state of a lathe reaches), and a branch-free sum costs a few nanoseconds."""
    total = 0.0
    for j in range(x.shape[1]):
        total += x[e, j]
    for j in range(out.shape[1]):
        total += out[e, j]
    return not math.isfinite(total)


@numba.njit(cache=True, inline="always")
def _reward_env(
    e: int,
    bad: bool,
    out: NDArray[np.float64],
    steps: NDArray[np.int64],
    max_steps: NDArray[np.int64],
    a: NDArray[np.float64],
    inv_dref2: float,
    r_cap: float,
    effort_weight: float,
    damage_limit: float,
    log_floor: float,
    reward: NDArray[np.float64],
    terminated: NDArray[np.bool_],
    truncated: NDArray[np.bool_],
) -> None:
    """Reward and end flags of env ``e`` after its step (the terms are documented on ``TurningEnv``); ``bad``: a
    state went non-finite, which ends the episode as the damage limit does (its reward for this and every step
    left), so that no NaN reaches a reward and diverging never pays."""
    if bad:
        r = -r_cap * (max_steps[e] - steps[e] + 1)
        term = True
    else:
        r = -min(out[e, _MSV] * inv_dref2, r_cap) - effort_weight * a[e] * a[e]
        term = out[e, _MAX_ABS_V] > damage_limit
        if term:
            r -= r_cap * (max_steps[e] - steps[e])
    if log_floor > 0.0:
        r = -math.log(log_floor - r)  # reward="log" (r <= 0 always)
    reward[e] = r
    terminated[e] = term
    truncated[e] = steps[e] >= max_steps[e] and not term


@numba.njit(cache=True)
def _set_actions(
    actions: NDArray[np.float64],
    a: NDArray[np.float64],
    clipped: NDArray[np.bool_],
    u_per_action: NDArray[np.float64],
    u_max: NDArray[np.float64],
    u: NDArray[np.float64],
    act: NDArray[np.float64],
) -> int:
    """``clipped`` where ``|actions| > 1``, ``act = clip(actions, -1, 1)``, ``u = act u_per_action`` [V] and ``a = u /
    u_max`` (what the effort term of the reward weighs); the index of the first non-finite action (nothing set),
    or -1."""
    for e in range(a.shape[0]):
        if not math.isfinite(actions[e]):
            return e
    for e in range(a.shape[0]):
        v = actions[e]
        clipped[e] = v > 1.0 or v < -1.0
        v = min(max(v, -1.0), 1.0)
        act[e] = v
        u[e] = v * u_per_action[e]
        a[e] = v if u_per_action[e] == u_max[e] else u[e] / u_max[e]
    return -1


@numba.njit(cache=True)
def _post_step(
    kind: int,
    obs: NDArray[np.float64],
    x: NDArray[np.float64],
    x_eq: NDArray[np.float64],
    out: NDArray[np.float64],
    noise: NDArray[np.float64],
    steps: NDArray[np.int64],
    max_steps: NDArray[np.int64],
    i_scale: NDArray[np.float64],
    full_scale: NDArray[np.float64],
    s_del: NDArray[np.float64],
    d_eq: NDArray[np.float64],
    a: NDArray[np.float64],
    act: NDArray[np.float64],
    play: NDArray[np.float64],
    inv_dref2: float,
    r_cap: float,
    effort_weight: float,
    damage_limit: float,
    log_floor: float,
    obs32: NDArray[np.float32],
    reward: NDArray[np.float64],
    terminated: NDArray[np.bool_],
    truncated: NDArray[np.bool_],
    non_finite: NDArray[np.bool_],
) -> None:
    """After a core step: observations, rewards and end flags of every env (see ``TurningEnv`` for the terms).

    An env whose state went non-finite gets ``non_finite[e]``, a zero observation and the damage-limit ending,
    in a second pass over the envs: folded into the first loop, the test slowed it from 12 to 85 ns per env
    (measured), and one loop per observation kind keeps the first pass at its speed.
    """
    if kind == OBS_MEASURED:
        for e in range(x.shape[0]):
            steps[e] += 1
            row = min(steps[e], max_steps[e])
            _observe_measured(e, obs, x, out[e, _ACC_W], noise[row, e, 0], noise[row, e, 1], i_scale[e], obs32)
            _reward_env(
                e, False, out, steps, max_steps, a, inv_dref2, r_cap, effort_weight, damage_limit, log_floor,
                reward, terminated, truncated,
            )  # fmt: skip
    elif kind == OBS_MEASURED_V1:
        for e in range(x.shape[0]):
            steps[e] += 1
            row = min(steps[e], max_steps[e])
            _observe_measured_v1(
                e, obs, x, out[e, _ACC_MEAS], out[e, _STROKE], noise[row, e, 0], noise[row, e, 1], noise[row, e, 2],
                i_scale[e], act[e], obs32,
            )  # fmt: skip
            _reward_env(
                e, False, out, steps, max_steps, a, inv_dref2, r_cap, effort_weight, damage_limit, log_floor,
                reward, terminated, truncated,
            )  # fmt: skip
    elif kind == OBS_FULL_V1:
        for e in range(x.shape[0]):
            steps[e] += 1
            _observe_full_v1(e, obs, x, x_eq, full_scale, s_del[e], d_eq[e], play[e], act[e], obs32)
            _reward_env(
                e, False, out, steps, max_steps, a, inv_dref2, r_cap, effort_weight, damage_limit, log_floor,
                reward, terminated, truncated,
            )  # fmt: skip
    else:
        for e in range(x.shape[0]):
            steps[e] += 1
            _observe_full(e, obs, x, x_eq, full_scale, s_del[e], d_eq[e], obs32)
            _reward_env(
                e, False, out, steps, max_steps, a, inv_dref2, r_cap, effort_weight, damage_limit, log_floor,
                reward, terminated, truncated,
            )  # fmt: skip
    for e in range(x.shape[0]):
        bad = _non_finite(e, x, out)
        non_finite[e] = bad
        if bad:
            _zero_obs(e, obs, obs32)
            _reward_env(
                e, True, out, steps, max_steps, a, inv_dref2, r_cap, effort_weight, damage_limit, log_floor,
                reward, terminated, truncated,
            )  # fmt: skip


class EnvBatch:
    """``n`` environments on one :class:`TurningCore`: resets, one batched step, and their infos.

    ``params`` is one :class:`TurningParams` per env (the base of the draw when ``config.randomize`` is set);
    ``config`` the env options (:class:`~lathe_env.envs.config.EnvConfig`). Random draws (the cutting
    condition and the sensor noise) come from the generator passed to :meth:`reset`, so an env's episode depends
    only on its own generator, whatever batch it runs in.
    """

    def __init__(
        self, params: Sequence[TurningParams], config: EnvConfig | None = None, step_cap: int | None = None
    ) -> None:
        plist = list(params)
        if not plist:
            raise ValueError("need at least one parameter set")
        cfg = EnvConfig() if config is None else config
        if not isinstance(cfg, EnvConfig):
            raise ValueError(f"config must be an EnvConfig, got {type(cfg).__name__}")
        cfg.check_params(plist)
        n = len(plist)
        self.n = n
        self.config = cfg
        #: the longest episode any env may run [control steps] (``None``: each its parameters' own; the vector
        #: env's ``max_episode_steps``); an episode cut by it is reported once with a warning
        self.step_cap = step_cap
        self._warned_cap = False
        self.base_params = plist
        self.params = list(plist)
        self.r_cap = (cfg.damage_limit / cfg.d_ref) ** 2
        self.core = TurningCore(n, plist)
        self.n_obs = cfg.n_obs
        # the kernels write the signals (the first cfg.n_signals columns, float64 and their float32 copy); the
        # programmed condition, when observed, sits after them in obs32 and is written by _observe_condition
        self.obs = np.zeros((n, cfg.n_signals))
        self.obs32 = np.zeros((n, self.n_obs), dtype=np.float32)
        self.steps = np.zeros(n, dtype=np.int64)
        self.max_steps = np.array([q.sim.max_steps for q in plist], dtype=np.int64)
        # sensor noise of every step of the episode, (env, step, channel): env-major, so that a reset writes one
        # contiguous block (step-major, the reset of an env wrote 2001 cache lines: 95 us instead of 10)
        # sensor noise of every step of the episode, (step, env, channel): step-major, so that a step reads one
        # contiguous row (env-major it was a cache miss per env and step, 40 ns of a 50 ns post-step). A reset draws
        # its env's column into _pending_noise and the next step writes all pending columns at once (a column
        # written alone touches a cache line per step of the episode: 95 us per env)
        self.n_noise = N_NOISE[cfg.version]
        self.obs_kind = {("measured", 0): OBS_MEASURED, ("full", 0): OBS_FULL, ("measured", 1): OBS_MEASURED_V1}.get(
            (cfg.obs, cfg.version), OBS_FULL_V1
        )
        self.noise = np.zeros((int(self.max_steps.max()) + 1, n, self.n_noise))
        self._pending_noise: dict[int, NDArray[np.float64]] = {}
        self.i_scale = np.zeros(n)
        self.full_scale = np.zeros((n, N_STATES + 6))
        self.d_eq = np.zeros(n)
        self.rpm = np.zeros(n)
        self.b0 = np.zeros(n)
        #: the tool's position along the bar [m from the tailstock end] (:data:`DEFAULT_POSITION` when the
        #: episode runs the parameters' own workpiece values, which by default are the bar's there)
        self.position = np.full(n, DEFAULT_POSITION)
        self.bar_len = np.array([q.bar.L for q in plist])  # [m]
        # a traverse (config.traverse): the feed [m per control step], the end of the pass [m], the bin the plant
        # is of, and what each bin's plant is made from
        self.feed = np.zeros(n)
        self.pass_end = np.full(n, np.inf)
        self._bin = np.full(n, -1, dtype=np.int64)
        self._traverse_base: list[TurningParams] = list(plist)
        self._traverse_factor: list[tuple[float, float, float]] = [(1.0, 1.0, 1.0)] * n
        self.conditions: list[dict[str, float]] = [{} for _ in range(n)]
        self.a = np.zeros(n)
        self.u_per_action = np.zeros(n)  # [V] the voltage of action 1.0
        self.u = np.zeros(n)
        self.act = np.zeros(n)  # the action clipped to [-1, 1]
        self.clipped = np.zeros(n, dtype=bool)
        self.reward = np.zeros(n)
        self.terminated = np.zeros(n, dtype=bool)
        self.non_finite = np.zeros(n, dtype=bool)  # the last step left the numerical range (ends the episode)
        self.truncated = np.zeros(n, dtype=bool)
        self._s_del = np.zeros(n)
        for e in range(n):
            self._set_scales(e)

    def _set_scales(self, e: int) -> None:
        p = self.params[e]
        self.i_scale[e] = p.valve.u_max / p.valve.R
        av = self.config.action_volts
        self.u_per_action[e] = p.valve.u_max if av is None else av
        self.max_steps[e] = p.sim.max_steps
        if self.step_cap is not None and self.step_cap < p.sim.max_steps:
            self.max_steps[e] = self.step_cap
            if not self._warned_cap:
                self._warned_cap = True
                warnings.warn(
                    f"max_episode_steps = {self.step_cap} cuts episodes of {p.sim.max_steps} control steps "
                    f"(params.sim.episode_s = {p.sim.episode_s:g} s); pass max_episode_steps={p.sim.max_steps} to "
                    "make the whole episode run",
                    stacklevel=4,
                )
        self.d_eq[e] = float(self.core.d_eq(e))
        self.rpm[e] = p.cut.rpm
        self.b0[e] = p.cut.b0
        s = self.full_scale[e]
        s[0:4] = POS_SCALE
        s[3] = STROKE_SCALE
        s[4:8] = VEL_SCALE
        s[7] = p.hydraulic.K_q / p.hydraulic.A_p
        s[8] = p.hydraulic.P_s
        s[9] = self.i_scale[e]
        s[10] = 1.0
        s[11] = p.valve.omega_n
        s[12] = POS_SCALE
        s[13] = ACC_SCALE  # v1: the sensor filter's output, its rate, the valve's play state
        s[14] = ACC_SCALE * 2.0 * math.pi * max(p.sensor.aa_cutoff_hz, 1.0)
        s[15] = PLAY_SCALE
        s[16] = POS_SCALE  # v1: the bar's second mode at the cut and its rate
        s[17] = VEL_SCALE

    def reset(
        self, e: int, rng: np.random.Generator, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Start env ``e`` afresh (drawing its condition from ``rng`` when randomised); its observation and info.

        The sensor noise of the whole episode is drawn here, once, from ``rng`` (cheaper than per step, same
        statistics). Options: ``start`` (``"entry"`` or ``"steady"``; default the batch's ``start``),
        ``perturbation`` [m] and ``position`` [m from the tailstock end; default the config's]: the workpiece is then
        the bar's there (:func:`lathe_env.workpiece.bar_at`) and, with ``config.traverse``, the tool moves on from it.
        ``at_position`` [m]: the parameters already hold the bar's modes at that position (an evaluation run's,
        a plant error perhaps applied to them): reported in ``info`` and observed, the parameters unchanged.
        """
        start, perturbation, position, at_position = parse_reset_options(options, self.config.start)
        if at_position is not None:
            # a run whose parameters already hold the bar's modes at a position (an evaluation protocol's run,
            # perhaps with a plant error on them): the env reports and observes the position and leaves the
            # parameters as they are (``position`` would recompute the modes and undo the error)
            if self.config.traverse or self.config.randomize is not None:
                raise ValueError(
                    "options['at_position'] is for fixed parameters that hold the bar's modes there: not with "
                    "a traverse or a randomised env"
                )
            self.base_params[e].bar.check_position(at_position, "options['at_position']")
        elif position is None:  # (the env's own position is a default; a run that says where it is wins)
            position = self.config.position
        base = self.base_params[e]
        if position is None and self.config.traverse:
            position = base.bar.working_range[0]  # a pass starts at the tailstock end of the working length
        if position is not None:
            base.bar.check_position(position, "options['position']")
        if self.config.randomize is not None:
            self.params[e], self.conditions[e] = self.config.randomize.draw(base, rng, position)
            self.core.set_params(e, self.params[e])
        else:
            p = base if position is None else bar_at(base, position)
            if p is not self.params[e]:
                self.params[e] = p
                self.core.set_params(e, p)
            self.conditions[e] = {"rpm": p.cut.rpm, "b0": p.cut.b0}
            if position is not None:
                self.conditions[e]["position"] = position
            elif at_position is not None:
                self.conditions[e]["position"] = at_position
        # without a position, the parameters' own workpiece values: the defaults are the bar's at DEFAULT_POSITION
        self.position[e] = self.conditions[e].get("position", DEFAULT_POSITION)
        if self.config.traverse:
            self._start_traverse(e)
        self._set_scales(e)
        self._observe_condition(e)
        self.core.reset(e, start, perturbation)
        self.steps[e] = 0
        self.non_finite[e] = False
        sp = self.params[e].sensor
        m = int(self.max_steps[e]) + 1
        nn = self.n_noise
        if m > self.noise.shape[0]:
            self.noise = np.concatenate([self.noise, np.zeros((m - self.noise.shape[0], self.n, nn))], axis=0)
        sigma = np.array([sp.acc_noise, sp.current_noise, sp.stroke_noise][:nn])
        draws = rng.normal(size=(m, nn)) * sigma if np.any(sigma > 0) else np.zeros((m, nn))
        self._pending_noise[e] = draws
        self.obs[e] = 0.0
        self.act[e] = 0.0
        # acceleration at t = 0 from the model (the cutting force of the entry acts at once)
        acc = self.core.probe("a_meas", e)
        s_del = float(self.core.delayed_surface(e))
        core = self.core
        kind = self.obs_kind
        if kind in (OBS_MEASURED, OBS_MEASURED_V1):
            for _ in range(self.config.history):  # fill the history with the initial measurement
                if kind == OBS_MEASURED:
                    _observe_measured(e, self.obs, core.x, acc, draws[0, 0], draws[0, 1], self.i_scale[e], self.obs32)
                else:
                    _observe_measured_v1(
                        e, self.obs, core.x, acc, core.probe("stroke", e), draws[0, 0], draws[0, 1], draws[0, 2],
                        self.i_scale[e], 0.0, self.obs32,
                    )  # fmt: skip
        elif kind == OBS_FULL:
            _observe_full(e, self.obs, core.x, core.x_eq, self.full_scale, s_del, float(self.d_eq[e]), self.obs32)
        else:
            _observe_full_v1(
                e, self.obs, core.x, core.x_eq, self.full_scale, s_del, float(self.d_eq[e]), 0.0, 0.0, self.obs32
            )
        x = core.x[e]
        d = float(x[X_W] - x[X_CT])
        d_eq = float(self.d_eq[e])
        info = {"d_eq": d_eq, "d": d, "vibration": d - d_eq, "t": 0.0, **self.conditions[e]}
        info["position"] = float(self.position[e])
        return self.obs32[e].copy(), info

    def _observe_condition(self, e: int) -> None:
        """Write env ``e``'s programmed condition after its signals (``config.observe_condition``): the spindle
        speed / 1000 rpm, the width of cut / 0.1 mm and the tool's position / ``bar.L``. The programmed values,
        not the true plant: a drawn modal error or valve bias stays hidden, as from a scheduled controller."""
        if not self.config.observe_condition:
            return
        p = self.params[e]
        k = self.config.n_signals
        self.obs32[e, k] = p.cut.rpm / CONDITION_SCALES[0]
        self.obs32[e, k + 1] = p.cut.b0 / CONDITION_SCALES[1]
        self.obs32[e, k + 2] = self.position[e] / self.bar_len[e]

    def _start_traverse(self, e: int) -> None:
        """Set up env ``e``'s traverse from its reset position: the feed per control step, the end of the pass, and
        the plant of the position's bin.

        The bins' plants are ``bar_at(p, bin centre)`` of the episode's parameters ``p`` with the episode's own
        factors on ``m_w``, ``k_ws``, ``h_ws`` kept (a randomised episode's modal spread: 1 otherwise).
        """
        p = self.params[e]
        x0 = float(self.position[e])
        ref = bar_at(p, x0).mech
        m = p.mech
        self._traverse_base[e] = p
        self._traverse_factor[e] = (m.m_w / ref.m_w, m.k_ws / ref.k_ws, m.h_ws / ref.h_ws)
        self.feed[e] = p.cut.a0 * p.cut.rpm / 60.0 * p.sim.dt_control  # [m per control step]
        self.pass_end[e] = p.bar.working_range[1]
        self._enter_bin(e, math.floor(x0 / self.config.traverse_bin))

    def _enter_bin(self, e: int, j: int) -> None:
        """Give env ``e`` the plant of position bin ``j`` (the tool moved into it)."""
        w = self.config.traverse_bin
        self._bin[e] = j
        p = self._traverse_base[e]
        centre = min(max((j + 0.5) * w, w * 1e-3), p.bar.L - w * 1e-3)  # a bin on a support: just inside it
        at = bar_at(p, centre)
        f = self._traverse_factor[e]
        mech = at.mech.replace(m_w=at.mech.m_w * f[0], k_ws=at.mech.k_ws * f[1], h_ws=at.mech.h_ws * f[2])
        q = at.replace(mech=mech)
        self.params[e] = q
        self.core.set_params(e, q)  # the state is physical: it carries over; the equilibrium is the new plant's
        self.d_eq[e] = float(self.core.d_eq(e))

    def _flush_noise(self) -> None:
        """Write the noise columns drawn by the resets since the last step, those of one length at once."""
        by_len: dict[int, list[int]] = {}
        for e, draws in self._pending_noise.items():
            by_len.setdefault(draws.shape[0], []).append(e)
        for m, idx in by_len.items():
            self.noise[:m, idx] = np.stack([self._pending_noise[e] for e in idx], axis=1)
        self._pending_noise.clear()

    def set_actions(self, actions: NDArray[np.float64]) -> None:
        """Validate the normalised actions ``(n,)`` (finite; clipped to [-1, 1]) and set the voltages."""
        bad = _set_actions(actions, self.a, self.clipped, self.u_per_action, self.core.u_max, self.u, self.act)
        if bad >= 0:
            raise ValueError(f"actions must be finite, got {float(actions[bad])!r} for env {bad}")

    def step(self) -> NDArray[np.float64]:
        """Advance every env one control step with the voltages of :meth:`set_actions`; returns the core's
        output (n, ``OUT.N``); observations, rewards and flags are in ``obs32``, ``reward``, ``terminated``,
        ``truncated``."""
        if self._pending_noise:
            self._flush_noise()
        core = self.core
        cfg = self.config
        if cfg.traverse:
            # the tool's position at the start of this step decides the plant of the step
            moving = self.steps > 0
            self.position[moving] += self.feed[moving]
            bins = np.floor(self.position / cfg.traverse_bin).astype(np.int64)
            for e in np.flatnonzero(bins != self._bin).tolist():
                self._enter_bin(e, int(bins[e]))
            if cfg.observe_condition:  # the programmed position moves with the tool
                self.obs32[:, cfg.n_signals + 2] = self.position / self.bar_len
        out = core.step(self.u)
        if self.obs_kind in (OBS_FULL, OBS_FULL_V1):
            self._s_del[:] = core.delayed_surface()
        _post_step(
            self.obs_kind,
            self.obs,
            core.x,
            core.x_eq,
            out,
            self.noise,
            self.steps,
            self.max_steps,
            self.i_scale,
            self.full_scale,
            self._s_del,
            self.d_eq,
            self.a,
            self.act,
            core.play,
            1.0 / cfg.d_ref**2,
            self.r_cap,
            cfg.effort_weight,
            cfg.damage_limit,
            cfg.log_floor if cfg.reward == "log" else 0.0,
            self.obs32,
            self.reward,
            self.terminated,
            self.truncated,
            self.non_finite,
        )
        if cfg.traverse:
            # the pass ends where the working length does (the position after this step)
            self.truncated |= ~self.terminated & (self.position + self.feed >= self.pass_end)
        return out

    def info(self, e: int, out: NDArray[np.float64]) -> dict[str, Any]:
        """The step info of env ``e`` (Python scalars, SI units)."""
        x = self.core.x[e]
        o = out[e]
        d_eq = float(self.d_eq[e])
        return {
            "x_w": float(x[X_W]),
            "x_ct": float(x[X_CT]),
            "d": float(o[OUT.D]),
            "vibration": float(o[OUT.D]) - d_eq,
            "d_eq": d_eq,
            "F_mp": float(o[OUT.F_MP]),
            "F_ext": float(o[OUT.F_EXT]),
            "u": float(self.core.u[e]),  # the voltage applied (with latency, an earlier command)
            "i": float(x[I_COIL]),
            "x_v": float(x[X_V]),
            "P_L": float(x[P_L]),
            "in_cut": bool(o[OUT.IN_CUT] > 0.0),
            "cut_fraction": float(o[OUT.CUT_FRACTION]),
            "t": float(self.core.t[e]),
            "action_clipped": bool(self.clipped[e]),
            "spool_saturated": bool(o[OUT.SPOOL_SAT] > 0.0),
            "pressure_saturated": bool(o[OUT.PRESSURE_SAT] > 0.0),
            "at_end_stop": bool(o[OUT.AT_END_STOP] > 0.0),
            "stroke": float(o[OUT.STROKE]),
            "non_finite": bool(self.non_finite[e]),
            "rpm": float(self.rpm[e]),
            "b0": float(self.b0[e]),
            "position": float(self.position[e]),
        }

    def batched_info(self, out: NDArray[np.float64]) -> dict[str, NDArray[Any]]:
        """The step infos of all envs as arrays ``(n,)`` keyed as :meth:`info` (Gymnasium's batched info, without
        the masks). One numba call fills them all, numbers and flags (building 19 arrays one by one costs more
        than the physics step of a few hundred envs); each key gets a row of one fresh block."""
        num = np.empty((len(_NUM_INFO), self.n))
        flag = np.empty((len(_FLAG_INFO), self.n), dtype=np.bool_)
        _fill_info(
            self.core.x, out, self.d_eq, self.core.u, self.core.t, self.clipped, self.non_finite, self.rpm, self.b0,
            self.position, num,
            flag,
        )  # fmt: skip
        info = dict(zip(_NUM_INFO, num, strict=True))
        info.update(zip(_FLAG_INFO, flag, strict=True))
        return info


@numba.njit(cache=True)
def _fill_info(
    x: NDArray[np.float64],
    out: NDArray[np.float64],
    d_eq: NDArray[np.float64],
    u: NDArray[np.float64],
    t: NDArray[np.float64],
    clipped: NDArray[np.bool_],
    non_finite: NDArray[np.bool_],
    rpm: NDArray[np.float64],
    b0: NDArray[np.float64],
    position: NDArray[np.float64],
    num: NDArray[np.float64],
    flag: NDArray[np.bool_],
) -> None:
    """Rows of ``num`` in the order of ``_NUM_INFO``, of ``flag`` in the order of ``_FLAG_INFO``."""
    for e in range(x.shape[0]):
        num[0, e] = x[e, X_W]
        num[1, e] = x[e, X_CT]
        num[2, e] = out[e, _D]
        num[3, e] = out[e, _D] - d_eq[e]
        num[4, e] = d_eq[e]
        num[5, e] = out[e, _F_MP]
        num[6, e] = out[e, _F_EXT]
        num[7, e] = u[e]
        num[8, e] = x[e, I_COIL]
        num[9, e] = x[e, X_V]
        num[10, e] = x[e, P_L]
        num[11, e] = out[e, _CUT_FRACTION]
        num[12, e] = t[e]
        num[13, e] = rpm[e]
        num[14, e] = b0[e]
        num[15, e] = out[e, _STROKE]
        num[16, e] = position[e]
        flag[0, e] = out[e, _IN_CUT] > 0.0
        flag[1, e] = clipped[e]
        flag[2, e] = out[e, _SPOOL_SAT] > 0.0
        flag[3, e] = out[e, _PRESSURE_SAT] > 0.0
        flag[4, e] = non_finite[e]
        flag[5, e] = out[e, _AT_END_STOP] > 0.0
