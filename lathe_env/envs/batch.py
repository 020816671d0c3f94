r"""What turns the physics core into environments, for ``n`` machines at once: :class:`EnvBatch` steps the core
and then, in one numba call (:func:`_post_step`), observes (:mod:`lathe_env.envs.observe`), scores
(:mod:`lathe_env.envs.task`) and ends the episodes of all envs; resets go through the scenario
(:mod:`lathe_env.envs.scenario`) and infos through :mod:`lathe_env.envs.info`.

:class:`EnvBatch` is shared by :class:`lathe_env.envs.env.TurningEnv` (``n = 1``) and
:class:`lathe_env.envs.vector_env.TurningVectorEnv` (``n = N``), so the single and the vector environment are the
same code. What the env observes is the rig's (:class:`lathe_env.plant.rig.Rig`: its channels and state columns);
the definitions (observation scales, reward, damage limit) are documented on :class:`lathe_env.envs.env.TurningEnv`;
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
from lathe_env.envs.info import ENV_FLAGS, ENV_VALUES, STEP_INFO_KEYS, InfoPlan
from lathe_env.envs.observe import Observer, observe_full, observe_measured
from lathe_env.envs.scenario import Scenario
from lathe_env.envs.task import REWARDS, TaskScalars, non_finite, reward_env, set_actions
from lathe_env.params import TurningParams
from lathe_env.plant import OUT, TurningCore
from lathe_env.plant.kernel import compile_kernel
from lathe_env.plant.rig import ACC_SCALE, OBS_BOUND, PLAY_SCALE, POS_SCALE, STROKE_SCALE, VEL_SCALE
from lathe_env.plant.rigs import rig_for

__all__ = [
    "ACC_SCALE",
    "OBS_BOUND",
    "PLAY_SCALE",
    "POS_SCALE",
    "STEP_INFO_KEYS",
    "STROKE_SCALE",
    "VEL_SCALE",
    "EnvBatch",
]

# the output columns the task reads, as module ints (numba reads globals as compile-time constants)
_MSV, _MAX_ABS_V = OUT.MSV, OUT.MAX_ABS_V


@numba.njit(cache=True)
def _post_step(
    measured: bool,
    state: tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]],
    per_env: tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]],
    observation: tuple[NDArray[np.float64], NDArray[np.float32], NDArray[np.float64]],
    channels: tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]],
    columns: tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64], NDArray[np.float64], bool],
    task: tuple[Any, ...],
) -> None:
    """After a core step: observations, rewards and end flags of every env (see ``TurningEnv`` for the terms).

    ``state`` is the core's ``(x, x_eq, out, play)``; ``per_env`` the batch's ``(act, s_del, d_eq, a)`` (the
    action sent, the delayed surface, the static displacement, the effort's ``u / u_max``); ``observation`` the
    ``(obs, obs32, noise)`` arrays; ``channels`` and ``columns`` the rig's measured channels and full columns as
    :class:`~lathe_env.envs.observe.Observer` resolved them; ``task`` the ``(steps, max_steps, scalars, reward,
    terminated, truncated, non_finite)`` of :mod:`lathe_env.envs.task`.

    An env whose state went non-finite gets ``non_finite[e]``, a zero observation and the damage-limit ending,
    in a second pass over the envs: folded into the first loop, the test slowed it from 12 to 85 ns per env
    (measured).
    """
    x, x_eq, out, play = state
    act, s_del, d_eq, a = per_env
    obs, obs32, noise = observation
    src, idx, noise_col, ch_scale = channels
    kind, col_a, col_b, full_scale, action_history = columns
    steps, max_steps, scalars, reward, terminated, truncated, bad_state = task
    # one loop per layout: a branch between the two observers inside one loop ran it 9 x slower (measured)
    if measured:
        for e in range(x.shape[0]):
            steps[e] += 1
            row = min(steps[e], max_steps[e])
            observe_measured(e, obs, obs32, x, out, act[e], src, idx, noise_col, ch_scale, noise, row)
            reward_env(
                e, False, out[e, _MSV], out[e, _MAX_ABS_V], steps, max_steps, a, scalars, reward, terminated, truncated
            )
    else:
        observe_full(obs, obs32, x, x_eq, s_del, d_eq, play, act, kind, col_a, col_b, full_scale, action_history)
        for e in range(x.shape[0]):
            steps[e] += 1
            reward_env(
                e, False, out[e, _MSV], out[e, _MAX_ABS_V], steps, max_steps, a, scalars, reward, terminated, truncated
            )
    for e in range(x.shape[0]):
        bad = non_finite(e, x, out)
        bad_state[e] = bad
        if bad:
            for j in range(obs.shape[1]):  # nothing true to observe
                obs[e, j] = 0.0
                obs32[e, j] = 0.0
            reward_env(
                e, True, out[e, _MSV], out[e, _MAX_ABS_V], steps, max_steps, a, scalars, reward, terminated,
                truncated,
            )  # fmt: skip


class EnvBatch:
    """``n`` environments on one :class:`TurningCore`: resets, one batched step, and their infos.

    ``params`` is one :class:`TurningParams` per env (the base of the draw when ``config.randomize`` is set);
    ``config`` the env options (:class:`~lathe_env.envs.config.EnvConfig`). Random draws (the cutting
    condition and the sensor noise) come from the generator passed to :meth:`reset`, so an env's episode depends
    only on its own generator, whatever batch it runs in. ``rig`` is the parameters' rig
    (:func:`lathe_env.plant.rigs.rig_for`): its channels and columns are what the envs observe.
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
        self.rig = rig_for(plist[0])
        #: the longest episode any env may run [control steps] (``None``: each its parameters' own; the vector
        #: env's ``max_episode_steps``); an episode cut by it is reported once with a warning
        self.step_cap = step_cap
        self._warned_cap = False
        self.core = TurningCore(n, plist)
        self.n_obs = cfg.n_obs
        # the kernels write the signals (the first cfg.n_signals columns, float64 and their float32 copy); the
        # programmed condition, when observed, sits after them in obs32 and is written by _observe_condition
        self.obs = np.zeros((n, cfg.n_signals))
        self.obs32 = np.zeros((n, self.n_obs), dtype=np.float32)
        self.observer = Observer(self.rig, self.core.plant, plist[0], cfg.obs, n)
        self.steps = np.zeros(n, dtype=np.int64)
        self.max_steps = np.array([q.sim.max_steps for q in plist], dtype=np.int64)
        # sensor noise of every step of the episode, (step, env, channel): step-major, so that a step reads one
        # contiguous row (env-major it was a cache miss per env and step, 40 ns of a 50 ns post-step). A reset draws
        # its env's column into _pending_noise and the next step writes all pending columns at once (a column
        # written alone touches a cache line per step of the episode: 95 us per env)
        self.noise = np.zeros((int(self.max_steps.max()) + 1, n, self.observer.n_noise))
        self._pending_noise: dict[int, NDArray[np.float64]] = {}
        # the per-env values the infos read (lathe_env.envs.info.ENV_VALUES), rows of one block that the batched
        # info reads in one call: the static displacement of steady cutting [m], the programmed speed [rpm] and
        # width of cut [m], the tool's position [m from the tailstock end]
        self._values = np.zeros((len(ENV_VALUES), n))
        self.d_eq, self.rpm, self.b0, self.position = self._values
        self.scenario = Scenario(plist, cfg, self.core, self.d_eq, self.position)
        self.bar_len = self.scenario.bar_len  # [m]
        self.a = np.zeros(n)
        self.u_per_action = np.zeros(n)  # [V] the voltage of action 1.0
        self.u = np.zeros(n)
        self.act = np.zeros(n)  # the action clipped to [-1, 1]
        # the flags the infos read (lathe_env.envs.info.ENV_FLAGS), rows of one block: the action was clipped,
        # the last step left the numerical range (which ends the episode)
        self._flags = np.zeros((len(ENV_FLAGS), n), dtype=bool)
        self.clipped, self.non_finite = self._flags
        self.reward = np.zeros(n)
        #: the metal a control step removes, pi D n a0 b0 dt [cm^3] (the ``pass`` reward's unit)
        self.volume = np.zeros(n)
        self._pays_volume = cfg.reward == "pass"
        self.terminated = np.zeros(n, dtype=bool)
        self.truncated = np.zeros(n, dtype=bool)
        self._s_del = np.zeros(n)
        self.task = TaskScalars(
            inv_dref2=1.0 / cfg.d_ref**2,
            r_cap=(cfg.damage_limit / cfg.d_ref) ** 2,
            effort_weight=cfg.effort_weight,
            damage_limit=cfg.damage_limit,
            log_floor=cfg.log_floor,
            reward=REWARDS[cfg.reward],
        )
        self._task_scalars = self.task.as_array()
        self._info = InfoPlan(self.core.plant, plist[0])
        self._post: Any = None  # _post_step compiled for this batch's argument types (on the first step)
        # its arguments: this batch's and its core's arrays, fixed but for the noise block, which a reset may
        # replace (then rebuilt); built once, not per step (0.3 us of an 8 us single-env step)
        self._post_arguments: tuple[Any, ...] | None = None
        for e in range(n):
            self._set_scales(e)

    @property
    def params(self) -> list[TurningParams]:
        """Each env's parameters of the current episode (the scenario's)."""
        return self.scenario.params

    @property
    def base_params(self) -> list[TurningParams]:
        """Each env's base parameters (the draw's base when randomised)."""
        return self.scenario.base_params

    @property
    def conditions(self) -> list[dict[str, float]]:
        """Each env's condition of the current episode, as its reset info reports it."""
        return self.scenario.conditions

    def _set_scales(self, e: int) -> None:
        """Env ``e``'s per-episode values from its parameters: the action's voltage, the episode length, the
        equilibrium, the programmed condition and the observation scales."""
        p = self.params[e]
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
        # [m] x [1/s] x [m] x [m] x [s] = m^3, x 1e6 cm^3/m^3
        self.volume[e] = math.pi * p.bar.d * (p.cut.rpm / 60.0) * p.cut.a0 * p.cut.b0 * p.sim.dt_control * 1e6
        self.observer.set_scales(e, p)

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
        self.scenario.start(e, rng, position, at_position)
        self._set_scales(e)
        self._observe_condition(e)
        core = self.core
        if self.rig.cutting_process:
            core.seed_force_noise(e, int(rng.integers(2**63)))  # the episode's cutting-force noise
        core.reset(e, start, perturbation)
        self.steps[e] = 0
        self.non_finite[e] = False
        m = int(self.max_steps[e]) + 1
        if m > self.noise.shape[0]:
            grow = np.zeros((m - self.noise.shape[0], self.n, self.observer.n_noise))
            self.noise = np.concatenate([self.noise, grow], axis=0)
            self._post_arguments = None
        draws = self.observer.draw_noise(self.params[e], rng, m)
        self._pending_noise[e] = draws
        self.obs[e] = 0.0
        self.act[e] = 0.0
        ob = self.observer
        if ob.measured:
            # the history filled with the first measurement (the cutting force of the entry acts at once)
            probes = [core.probe(name, e) if name else 0.0 for name in ob.probe_names]
            ob.reset_measured(e, self.obs, self.obs32, core.x, probes, self.config.history, draws[0])
        else:
            # the observer on env e's rows (the play state and the action history start at 0)
            row = slice(e, e + 1)
            observe_full(
                self.obs[row],
                self.obs32[row],
                core.x[row],
                core.x_eq[row],
                np.array([core.delayed_surface(e)]),
                self.d_eq[row],
                np.zeros(1),
                np.zeros(1),
                ob.kind,
                ob.col_a,
                ob.col_b,
                ob.full_scale[row],
                ob.action_history,
            )
        dp, dm = core.plant.d_states
        d = float(core.x[e, dp] - core.x[e, dm])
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
        bad = set_actions(actions, self.a, self.clipped, self.u_per_action, self.core.u_max, self.u, self.act)
        if bad >= 0:
            raise ValueError(f"actions must be finite, got {float(actions[bad])!r} for env {bad}")

    def _post_args(self) -> tuple[Any, ...]:
        """The arguments of :func:`_post_step` (this batch's arrays, and the noise block of now)."""
        core, ob = self.core, self.observer
        return (
            ob.measured,
            (core.x, core.x_eq, core.out, core.play),
            (self.act, self._s_del, self.d_eq, self.a),
            (self.obs, self.obs32, self.noise),
            (ob.src, ob.idx, ob.noise_col, ob.channel_scale),
            (ob.kind, ob.col_a, ob.col_b, ob.full_scale, ob.action_history),
            (
                self.steps, self.max_steps, self._task_scalars, self.reward, self.terminated, self.truncated,
                self.non_finite,
            ),
        )  # fmt: skip

    def step(self) -> NDArray[np.float64]:
        """Advance every env one control step with the voltages of :meth:`set_actions`; returns the core's
        output (n, ``OUT.N``); observations, rewards and flags are in ``obs32``, ``reward``, ``terminated``,
        ``truncated``."""
        if self._pending_noise:
            self._flush_noise()
        core = self.core
        cfg = self.config
        if cfg.traverse:
            self.scenario.advance(self.steps)
            if cfg.observe_condition:  # the programmed position moves with the tool
                self.obs32[:, cfg.n_signals + 2] = self.position / self.bar_len
        out = core.step(self.u)
        if not self.observer.measured:
            self._s_del[:] = core.delayed_surface()
        args = self._post_arguments
        if args is None:
            args = self._post_arguments = self._post_args()
        if self._post is None:
            # compiled for these exact argument types: the entry point skips numba's typing of the nested
            # tuples on every call (lathe_env.plant.kernel.compile_kernel)
            self._post = compile_kernel(_post_step, args)
        self._post(*args)
        if self._pays_volume:
            self.reward *= self.volume
        if cfg.traverse:
            # the pass ends where the working length does (the position after this step)
            self.truncated |= ~self.terminated & self.scenario.pass_ended()
        return out

    def info(self, e: int, out: NDArray[np.float64]) -> dict[str, Any]:
        """The step info of env ``e`` (Python scalars, SI units; keys :data:`STEP_INFO_KEYS`)."""
        core = self.core
        values = self._values[:, e].tolist()  # (lathe_env.envs.info.ENV_VALUES)
        flags = [bool(self.clipped[e]), bool(self.non_finite[e])]
        return self._info.one(core.x[e].tolist(), out[e].tolist(), values, [float(core.u[e]), float(core.t[e])], flags)

    def batched_info(self, out: NDArray[np.float64]) -> dict[str, NDArray[Any]]:
        """The step infos of all envs as arrays ``(n,)`` keyed as :meth:`info` (Gymnasium's batched info, without
        the masks)."""
        core = self.core
        return self._info.batch(core.x, out, self._values, self._flags, core.u, core.t)
