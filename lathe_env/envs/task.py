r"""The task of the environments: actions, reward, termination and truncation, for ``n`` envs at once.

Reward of a step (``TurningEnv`` documents the terms), with ``msv`` the mean over the step's sub-steps of
``(d - d_eq)^2`` [m^2], ``a = u / u_max`` and ``r_cap = (damage_limit / d_ref)^2``::

    quadratic:  r = -min(msv / d_ref^2, r_cap) - effort_weight a^2
    log:        r = -log(log_floor - r_quadratic)                     (r_quadratic <= 0 always)
    pass:       r = V (1[msv <= d_ref^2] - effort_weight a^2)

``pass`` (``lathe_env/TurningPass-v2``) pays the metal a step removes, ``V = pi D n a0 b0 dt`` [cm^3] (the batch
multiplies it in: :attr:`lathe_env.envs.batch.EnvBatch.volume`), when the step's vibration RMS is within ``d_ref``
(an acceptable surface), so a pass's return is the volume it cut acceptably, less the effort.

An episode terminates when the largest ``|d - d_eq|`` of a step exceeds ``damage_limit`` (its reward then also
pays ``-r_cap`` for every step left, ``pass``: ``-effort_weight`` of every step's volume, so that diverging never
pays) or when a state goes non-finite (the same ending, with a zero observation); it is truncated at
``max_steps`` (or at the end of a traverse's pass).

The reward kinds are :data:`REWARDS` (name -> code); a new kind is one entry there and one branch in
:func:`reward_env`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

__all__ = ["REWARDS", "TaskScalars", "as_real_actions", "non_finite", "reward_env", "set_actions"]

FloatArray = NDArray[np.float64]

#: The reward kinds: their names (``EnvConfig.reward``) and the codes :func:`reward_env` branches on.
REWARDS: Mapping[str, int] = {"quadratic": 0, "log": 1, "pass": 2}
_LOG = REWARDS["log"]
_PASS = REWARDS["pass"]


@dataclass(frozen=True)
class TaskScalars:
    """The task's constants, as :func:`reward_env` reads them (:meth:`as_array`)."""

    inv_dref2: float  #: 1 / d_ref^2 [1/m^2]
    r_cap: float  #: the per-step cap of the vibration term, (damage_limit / d_ref)^2
    effort_weight: float  #: weight of a^2
    damage_limit: float  #: vibration that ends an episode [m]
    log_floor: float  #: the floor of the log reward
    reward: int  #: the reward kind's code (:data:`REWARDS`)

    def as_array(self) -> FloatArray:
        """The scalars in the order :func:`reward_env` reads them."""
        return np.array(
            [self.inv_dref2, self.r_cap, self.effort_weight, self.damage_limit, self.log_floor, float(self.reward)]
        )


@numba.njit(cache=True, inline="always")
def reward_env(
    e: int,
    bad: bool,
    msv: float,
    max_abs_v: float,
    steps: NDArray[np.int64],
    max_steps: NDArray[np.int64],
    a: FloatArray,
    task: FloatArray,
    reward: FloatArray,
    terminated: NDArray[np.bool_],
    truncated: NDArray[np.bool_],
) -> None:
    """Reward and end flags of env ``e`` after its step (module docstring; ``task`` is
    :meth:`TaskScalars.as_array`); ``bad``: a state went non-finite, which ends the episode as the damage limit
    does (its reward for this and every step left), so that no NaN reaches a reward and diverging never pays."""
    inv_dref2, r_cap, effort_weight, damage_limit, log_floor = task[0], task[1], task[2], task[3], task[4]
    if int(task[5]) == _PASS:  # per unit of the step's volume, which the batch multiplies in
        if bad:
            r = -effort_weight * (max_steps[e] - steps[e] + 1)
            term = True
        else:
            r = (1.0 if msv * inv_dref2 <= 1.0 else 0.0) - effort_weight * a[e] * a[e]
            term = max_abs_v > damage_limit
            if term:
                r -= effort_weight * (max_steps[e] - steps[e])
        reward[e] = r
        terminated[e] = term
        truncated[e] = steps[e] >= max_steps[e] and not term
        return
    if bad:
        r = -r_cap * (max_steps[e] - steps[e] + 1)
        term = True
    else:
        r = -min(msv * inv_dref2, r_cap) - effort_weight * a[e] * a[e]
        term = max_abs_v > damage_limit
        if term:
            r -= r_cap * (max_steps[e] - steps[e])
    if int(task[5]) == _LOG:
        r = -math.log(log_floor - r)
    reward[e] = r
    terminated[e] = term
    truncated[e] = steps[e] >= max_steps[e] and not term


@numba.njit(cache=True, inline="always")
def non_finite(e: int, x: FloatArray, out: FloatArray) -> bool:
    """True when a state or an output of env ``e`` is NaN or infinite (the model left its numerical range).

    One sum of them all, tested once: a NaN or an infinity anywhere makes it non-finite (so would a sum past
    1e308, which no state of a lathe reaches), and a branch-free sum costs a few nanoseconds."""
    total = 0.0
    for j in range(x.shape[1]):
        total += x[e, j]
    for j in range(out.shape[1]):
        total += out[e, j]
    return not math.isfinite(total)


@numba.njit(cache=True)
def set_actions(
    actions: FloatArray,
    a: FloatArray,
    clipped: NDArray[np.bool_],
    u_per_action: FloatArray,
    u_max: FloatArray,
    u: FloatArray,
    act: FloatArray,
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


def as_real_actions(actions: Any, what: str = "action") -> Any:
    """``actions`` unchanged when they are real numbers; ``ValueError`` for complex ones (a cast to float would
    drop the imaginary part with only NumPy's warning)."""
    if np.iscomplexobj(actions):
        raise ValueError(f"{what} must be real numbers, got complex {np.asarray(actions).ravel()[:4].tolist()}")
    return actions
