"""``lathe_env/TurningPass-v2``: one whole pass per episode at a drawn speed and depth, paid in the metal cut with
an acceptable surface. Checked: both env checkers, the draw, the return of a clean pass against the volume of the
cut by hand, and that chatter and effort cost."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import lathe_env
from lathe_env import PASS_DRAW, PASS_SECONDS

ID = "lathe_env/TurningPass-v2"


def _short(b0: float, rpm: float = 1500.0) -> lathe_env.TurningParams:
    """The pass's parameters on 470-530 mm of mid-span only (24 s of cutting at 1500 rpm), a fixed condition."""
    p = lathe_env.default_params(2)
    return p.replace(cut=p.cut.replace(b0=b0, rpm=rpm), bar=p.bar.replace(margin=0.47),
                     sim=p.sim.replace(episode_s=PASS_SECONDS))  # fmt: skip


def _run(env: gym.Env, action: float = 0.0) -> tuple[float, int, bool, dict]:  # type: ignore[type-arg]
    _, info0 = env.reset(seed=3)
    total, n = 0.0, 0
    while True:
        _, r, term, trunc, info = env.step(np.array([action], dtype=np.float32))
        total += float(r)
        n += 1
        if term or trunc:
            return total, n, term, {**info0, **info}


def test_both_env_checkers() -> None:
    env = gym.make(ID)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(env.unwrapped)
        sb3_check_env(env.unwrapped, warn=True)
    env.close()


def test_the_registration_is_one_pass_at_a_drawn_condition() -> None:
    env = gym.make(ID)
    cfg = env.unwrapped.config
    assert cfg.traverse and cfg.reward == "pass" and cfg.randomize == PASS_DRAW and cfg.d_ref == 5e-6
    assert env.spec is not None and env.spec.max_episode_steps == round(PASS_SECONDS * 2000)
    rpm = [env.reset(seed=s)[1]["rpm"] for s in range(20)]
    _, info = env.reset(seed=0)
    assert 1000.0 <= min(rpm) < max(rpm) <= 2500.0
    assert info["position"] == pytest.approx(0.05)  # tool entry at the start of the working length
    assert 0.5 * 1.5e-4 <= info["b0"] <= 4.0 * 1.5e-4


def test_a_clean_pass_returns_its_volume() -> None:
    """A shallow cut (0.05 mm, a third of the passive limit there) without effort: every step is paid, and the
    return is the metal of the pass, ``pi D b0 L`` (the revolutions ``L / a0`` times ``pi D a0 b0`` each): 40 mm x
    0.05 mm x 60 mm = 0.377 cm^3, to the last step's part of the length."""
    b0 = 5e-5
    env = gym.make(ID, params=_short(b0), randomize=None)
    total, n, term, info = _run(env)
    p = _short(b0)
    x0, x1 = p.bar.working_range
    volume = math.pi * p.bar.d * b0 * (x1 - x0) * 1e6
    assert not term and info["position"] == pytest.approx(x1, abs=1e-5)
    assert total == pytest.approx(volume, rel=2.0 / n)
    assert volume == pytest.approx(0.377, abs=1e-3)
    # full-scale effort costs effort_weight of every step's metal (and a kick of the cut at the valve, still clean)
    pushed, _, _, _ = _run(gym.make(ID, params=_short(b0), randomize=None), action=1.0)
    assert pushed == pytest.approx((1.0 - 0.01) * total, rel=1e-3)


def test_chatter_is_not_paid() -> None:
    """At 2 x the analytic limit (0.16 mm at 1500 rpm on this stretch) the passive cut chatters: most of the pass
    is unpaid, or the damage limit ends it."""
    env = gym.make(ID, params=_short(3.3e-4), randomize=None)
    total, _, _, _ = _run(env)
    p = _short(3.3e-4)
    x0, x1 = p.bar.working_range
    volume = math.pi * p.bar.d * 3.3e-4 * (x1 - x0) * 1e6
    assert total < 0.5 * volume
