"""Rollouts: any policy with Stable-Baselines3's ``predict`` on many lathes at once, recorded step by step.

A policy is any object with ``predict(observation, state, episode_start, deterministic)``: an SB3 model, the
cascade PID of ``agents.pid``, :class:`PassivePolicy`, or your own. :func:`run_lockstep` runs one episode of
each of many parameter sets in one :class:`~lathe_env.envs.vector_env.TurningVectorEnv`, so the policy sees
the batch of observations and the physics advances in one call per step.

A policy that carries its env options (an ``env_kwargs`` mapping, as a loaded SB3 model does:
``agents.policy_files.SB3Policy``) is run with them by every function that takes a policy
(:func:`policy_env_config`): the caller's ``env_kwargs`` only add what the policy leaves open.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from lathe_env.envs.config import EnvConfig
from lathe_env.envs.vector_env import TurningVectorEnv
from lathe_env.params import TurningParams

__all__ = [
    "RUN_OPTIONS",
    "EnvOptionConflict",
    "PassivePolicy",
    "Policy",
    "PolicyBatch",
    "policy_env_config",
    "progress_bar",
    "record_episode",
    "run_lockstep",
]

#: The env options that describe the run, not the policy: what a reset draws and where it starts
#: (``randomize``, ``start``, ``position``, ``traverse``, ``traverse_bin``), when it ends (``damage_limit``) and
#: its reward, which no rollout reads (``reward``, ``d_ref``, ``effort_weight``, ``log_floor``). A policy's own
#: value of one is the default, and a caller may set another; every other option (``obs``, ``history``,
#: ``version``, ``observe_condition``, ``action_volts``: what the policy observes and what its action means) is
#: the policy's, and a caller's other value of it is refused (:func:`policy_env_config`).
RUN_OPTIONS = frozenset(
    {"randomize", "start", "position", "traverse", "traverse_bin", "damage_limit", "reward", "d_ref",
     "effort_weight", "log_floor"}
)  # fmt: skip


def progress_bar(show: bool, total: int, desc: str) -> Any:
    """A tqdm bar of ``total`` steps when ``show`` and tqdm is installed (the sb3 extra has it); otherwise
    ``None``: a core install evaluates without a bar rather than failing on the import."""
    if not show:
        return None
    try:
        from tqdm.auto import tqdm  # optional dependency: imported when a bar is asked for
    except ImportError:
        return None
    return tqdm(total=total, desc=desc, unit="step")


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


class PolicyBatch:
    """Several policies side by side on one batch of envs: policy ``j`` acts on the ``sizes[j]`` envs after those
    of the policies before it. Their observations are split, each predicts on its own slice with its own memory,
    and the actions are joined, so a benchmark of many controllers advances the physics in one call per step (the
    Python cost of a step is paid once, not once per controller). A policy with a ``schedule`` method is told its
    envs' conditions. The policies must run on the same env options (:func:`policy_env_config`; the caller
    checks: :func:`lathe_env.evaluation.bar_pass.simulate_passes`)."""

    def __init__(self, policies: Sequence[Policy], sizes: Sequence[int]) -> None:
        if len(policies) != len(sizes) or not policies or any(int(n) < 1 for n in sizes):
            raise ValueError("PolicyBatch: one size >= 1 per policy, and at least one policy")
        self.policies = list(policies)
        scheduled = [id(q) for q in self.policies if callable(getattr(q, "schedule", None))]
        if len(scheduled) != len(set(scheduled)):
            # its schedule would be the last slice's for all of them (simulate_passes groups a policy's passes)
            raise ValueError("PolicyBatch: a scheduled policy (with a schedule method) can act on one slice only")
        self.sizes = [int(n) for n in sizes]
        self.edges = np.concatenate([[0], np.cumsum(self.sizes)])
        # the first policy's env options are the batch's (all must agree)
        self.env_kwargs = getattr(self.policies[0], "env_kwargs", None)

    def _slices(self) -> list[slice]:
        return [slice(int(a), int(b)) for a, b in zip(self.edges[:-1], self.edges[1:], strict=True)]

    def schedule(self, rpm: Any, b0: Any, position: Any = None) -> None:
        """Pass each scheduled policy the conditions of its envs."""
        for pol, sl in zip(self.policies, self._slices(), strict=True):
            sched = getattr(pol, "schedule", None)
            if callable(sched):
                sched(rpm=np.asarray(rpm)[sl], b0=np.asarray(b0)[sl],
                      position=None if position is None else np.asarray(position)[sl])  # fmt: skip

    def predict(
        self,
        observation: NDArray[Any],
        state: Any = None,
        episode_start: NDArray[np.bool_] | None = None,
        deterministic: bool = True,
    ) -> tuple[NDArray[np.float32], list[Any]]:
        """Each policy on its slice; the memory is the list of theirs."""
        obs = np.asarray(observation)
        if obs.shape[0] != self.edges[-1]:
            raise ValueError(f"PolicyBatch: {obs.shape[0]} observations for {int(self.edges[-1])} envs")
        states = [None] * len(self.policies) if state is None else list(state)
        acts, new = [], []
        for j, (pol, sl) in enumerate(zip(self.policies, self._slices(), strict=True)):
            start = None if episode_start is None else np.asarray(episode_start)[sl]
            a, st = pol.predict(obs[sl], state=states[j], episode_start=start, deterministic=deterministic)
            acts.append(np.asarray(a, dtype=np.float32).reshape(self.sizes[j], -1))
            new.append(st)
        return np.concatenate(acts, axis=0), new


class EnvOptionConflict(ValueError):
    """A caller's env option that contradicts the policy's own (:func:`policy_env_config`): a ``ValueError``, of
    its own type so that a command line can tell its user which flag to drop."""


def _own_options(policy: object, where: str) -> tuple[EnvConfig, frozenset[str]]:
    """The policy's own env options (its ``env_kwargs``: a mapping or an :class:`EnvConfig`; none: the defaults)
    and the names it sets."""
    own = getattr(policy, "env_kwargs", None)
    if own is None:
        return EnvConfig(), frozenset()
    if isinstance(own, EnvConfig):
        return own, frozenset(f.name for f in dataclasses.fields(EnvConfig))
    if not isinstance(own, Mapping):
        raise ValueError(
            f"{where}: the policy's env_kwargs must be a mapping of env options or an EnvConfig, got "
            f"{type(own).__name__}"
        )
    try:
        return EnvConfig.from_dict(own), frozenset(own)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where}: the policy's env_kwargs: {' '.join(str(exc).split())}") from None


def policy_env_config(
    policy: object,
    env_kwargs: EnvConfig | Mapping[str, Any] | None,
    where: str,
    version: int | None = None,
) -> EnvConfig:
    """The env options to run ``policy`` with: its own (``policy.env_kwargs``, duck-typed: a mapping of options
    or an :class:`EnvConfig`; a policy without it has none) with the caller's ``env_kwargs`` on top.

    The caller's options add what the policy leaves open and may change the :data:`RUN_OPTIONS` (where the run
    starts, when it ends, its reward); an option of the policy's observation or action (``history``, ``obs``,
    ``version``, ...) given another value than the policy's own is a one-line ``ValueError`` naming ``where``
    (the calling function), the option and both values (:class:`EnvOptionConflict`). ``version``: the rig
    version of the parameters the run uses, which must be the policy's own when it has one (an
    :class:`EnvOptionConflict` otherwise). An :class:`EnvConfig` as
    ``env_kwargs`` gives every option; a policy without ``env_kwargs`` runs with the defaults and the caller's.
    """
    own, fixed = _own_options(policy, where)
    if env_kwargs is None:
        cfg = own
    else:
        if isinstance(env_kwargs, EnvConfig):
            given, keys = env_kwargs, [f.name for f in dataclasses.fields(EnvConfig)]
        elif isinstance(env_kwargs, Mapping):
            given, keys = EnvConfig.from_dict(env_kwargs), list(env_kwargs)
        else:
            raise ValueError(
                f"{where}: env_kwargs must be an EnvConfig, a mapping or None, got {type(env_kwargs).__name__}"
            )
        for key in keys:
            if key in fixed and key not in RUN_OPTIONS and getattr(given, key) != getattr(own, key):
                raise EnvOptionConflict(
                    f"{where}: env_kwargs {key} = {getattr(given, key)!r} contradicts the policy's own {key} = "
                    f"{getattr(own, key)!r} (leave it out to run the policy with its own)"
                )
        cfg = given if isinstance(env_kwargs, EnvConfig) else own.replace(**{k: getattr(given, k) for k in keys})
    if version is not None and "version" in fixed and own.version != version:
        raise EnvOptionConflict(
            f"{where}: the parameters are of rig version {version} but the policy's own env options are version "
            f"{own.version} (run it on that rig: default_params({own.version}), default_protocol({own.version}))"
        )
    return cfg


#: The float records of :func:`run_lockstep`, one value per step and run (its flags come beside them).
_RECORDED = ("vibration", "u", "i", "x_v", "P_L", "stroke", "F_mp", "F_ext", "t", "position", "surface")


def run_lockstep(
    policy: Policy,
    params: Sequence[TurningParams],
    seeds: Sequence[int],
    options: dict[str, Any] | None = None,
    on_step: Callable[[int], None] | None = None,
    env_kwargs: EnvConfig | Mapping[str, Any] | None = None,
    keys: Sequence[str] | None = None,
) -> dict[str, NDArray[Any]]:
    """One episode of each parameter set (seeded ``seeds``), all in one
    :class:`lathe_env.envs.vector_env.TurningVectorEnv` with the env options ``env_kwargs`` (an
    :class:`EnvConfig` or its keywords), so that ``policy.predict`` sees the batch of observations and the
    physics advances in one call per step. The policy's own env options are the default, and a caller's other
    value of one is a ``ValueError`` (:func:`policy_env_config`).

    Returns arrays ``(n_steps, n_envs)``: ``vibration`` [m], ``u`` [V], ``i`` [A], ``x_v`` [1], ``P_L`` [Pa],
    ``stroke`` [m], ``position`` [m from the tailstock end], ``sat`` (any hardware limit active), ``own_sat``
    (the action at the end of the policy's own range, +-1), ``at_end_stop``, ``in_cut``, ``F_mp`` and ``F_ext``
    [N], ``t`` [s],
    and ``terminated`` (n_envs,); ``keys``: only these of the step records (``terminated`` always), to keep the
    memory of long batches small (a whole pass of hundreds of runs). The env runs the rig version of the
    parameters (``EnvConfig.version``).
    A policy with a ``schedule(rpm, b0, position)`` method (a gain-scheduled controller, ``agents.lqg.LQG``)
    is told each run's programmed speed [1/min], width of cut [m] and tool position [m] after the reset: what the
    machine's control knows, never the run's drawn plant. ``n_steps`` is the longest episode of the batch; a run
    that ends early holds all its last values to the end
    (the vector env's autoreset steps after it are discarded), so a run's record does not depend on which other
    runs share its batch.
    """
    plist = list(params)
    n = len(plist)
    # the parameter sets fix the conditions: a trained policy's own randomisation must not redraw them
    cfg = policy_env_config(policy, env_kwargs, "run_lockstep", plist[0].version)
    cfg = cfg.replace(randomize=None, version=plist[0].version)
    venv = TurningVectorEnv(n, plist, config=cfg)
    obs, reset_info = venv.reset(seed=[int(s) for s in seeds], options=options)
    schedule = getattr(policy, "schedule", None)
    if callable(schedule):  # a scheduled controller learns what the machine knows of each run's condition
        schedule(rpm=reset_info["rpm"], b0=reset_info["b0"], position=reset_info.get("position"))
    n_steps = max(q.sim.max_steps for q in plist)
    u_lim = np.array([q.valve.u_max for q in plist]) * (1.0 - 1e-9)
    flags = ("sat", "own_sat", "at_end_stop", "in_cut")
    wanted = set(_RECORDED + flags) if keys is None else set(keys)
    if not wanted <= set(_RECORDED + flags):
        raise ValueError(f"run_lockstep: unknown record keys {sorted(wanted - set(_RECORDED + flags))}")
    rec: dict[str, NDArray[Any]] = {k: np.zeros((n_steps, n)) for k in _RECORDED if k in wanted}
    rec.update({k: np.zeros((n_steps, n), dtype=bool) for k in flags if k in wanted})
    done = np.zeros(n, dtype=bool)
    terminated = np.zeros(n, dtype=bool)
    state: Any = None
    episode_start = np.ones(n, dtype=bool)
    for k in range(n_steps):
        actions, state = policy.predict(obs, state=state, episode_start=episode_start, deterministic=True)
        episode_start[:] = False
        act = np.asarray(actions, dtype=np.float32).reshape(n, -1)
        obs, _, term, trunc, info = venv.step(act)
        step = {key: info[key] for key in _RECORDED if key in rec}
        if "sat" in rec:
            step["sat"] = (np.abs(info["u"]) >= u_lim) | info["spool_saturated"] | info["pressure_saturated"]
        if "own_sat" in rec:
            step["own_sat"] = np.abs(act[:, 0]) >= 1.0 - 1e-6  # at (or beyond) the end of the policy's own range
        for key in ("in_cut", "at_end_stop"):
            if key in rec:
                step[key] = info[key]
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


def record_episode(
    policy: Policy,
    params: TurningParams,
    seed: int = 0,
    start: str = "entry",
    config: EnvConfig | None = None,
    **env_kwargs: Any,
) -> dict[str, NDArray[Any]]:
    """Time traces of one episode (``t``, ``vibration``, ``u``, ``F_mp``, ``F_ext``, ...) for plots; the env
    options as a ``config`` (every option) and/or keywords, the policy's own by default (a caller's other value
    of one is a ``ValueError``: :func:`policy_env_config`)."""
    given: EnvConfig | dict[str, Any] | None = None
    if config is not None:
        given = EnvConfig.from_kwargs(config, **env_kwargs)
    elif env_kwargs:
        given = dict(env_kwargs)
    cfg = policy_env_config(policy, given, "record_episode", params.version)
    rec = run_lockstep(policy, [params], [seed], {"start": start}, env_kwargs=cfg)
    return {k: v[:, 0] if v.ndim == 2 else v for k, v in rec.items()}
