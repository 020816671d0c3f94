"""The single env's episodes: truncation, termination, the reward terms, steady starts, rendering and the
observations (the API and the contract are in test_env.py)."""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np
import pytest
from envtools import (  # noqa: F401  (shared by the env tests)
    BOOL_KEYS,
    CONTRACT_KEYS,
    ENV_IDS,
    FLOAT_KEYS,
    OBS_MODES,
    RANDOM,
    TURNING,
    act,
    action_sequence,
    assert_same_record,
    make,
    p_with,
    rollout,
)

import lathe_env


def test_truncated_exactly_at_max_steps() -> None:
    env = make(TURNING)
    env.reset(seed=0)
    n = env.unwrapped.params.sim.max_steps
    assert n == 2000
    for k in range(1, n + 1):
        _, _, terminated, truncated, _ = env.step(act(0.0))
        assert terminated is False
        assert truncated is (k == n), f"step {k}"


@pytest.mark.parametrize(("episode_s", "expected"), [(0.01, 20), (0.0123, 25), (1e-5, 1)])
def test_truncation_follows_episode_length(episode_s: float, expected: int) -> None:
    env = make(TURNING, params=p_with(sim=lathe_env.SimParams(episode_s=episode_s)))
    for _ in range(2):  # and again after a reset
        env.reset(seed=0)
        for k in range(1, expected + 1):
            _, _, terminated, truncated, _ = env.step(act(0.0))
            assert not terminated
            assert truncated is (k == expected)


def test_termination_at_entry_with_tiny_damage_limit() -> None:
    limit = 1e-7
    env = make(TURNING, damage_limit=limit)
    _, info = env.reset(seed=0)
    assert abs(info["vibration"]) > limit  # undeflected at entry: |d - d_eq| = d_eq
    _, reward, terminated, truncated, info = env.step(act(0.0))
    r_cap = (limit / env.unwrapped.config.d_ref) ** 2
    assert terminated is True
    assert truncated is False
    max_steps = env.unwrapped.params.sim.max_steps
    penalty = -r_cap * (max_steps - 1)
    assert reward <= penalty
    assert reward >= penalty - r_cap
    # the step's own cost is capped at r_cap (|e| ~ d_eq >> limit), so the whole episode's worth is charged
    assert reward == pytest.approx(-r_cap * max_steps, rel=1e-12)


@pytest.mark.parametrize("substeps", [1, 10])
@pytest.mark.parametrize("action", [0.3, -1.0])
def test_termination_with_tiny_damage_limit(substeps: int, action: float) -> None:
    """From the unperturbed steady state the actuator pushes the vibration past the limit in a few steps."""
    limit = 1e-7
    params = p_with(sim=lathe_env.SimParams(substeps=substeps))
    env = make(TURNING, params=params, damage_limit=limit)
    env.reset(seed=0, options={"start": "steady", "perturbation": 0.0})
    d_ref, weight = env.unwrapped.config.d_ref, env.unwrapped.config.effort_weight
    r_cap = (limit / d_ref) ** 2
    max_steps = params.sim.max_steps
    effort = weight * float(np.float32(action)) ** 2
    for k in range(1, max_steps + 1):
        _, reward, terminated, truncated, info = env.step(act(action))
        if terminated:
            break
        # |d - d_eq| at the end of a step is one of its sub-step values: it cannot pass the limit unnoticed
        assert abs(info["vibration"]) <= limit, f"step {k}"
        assert truncated is False
        assert -r_cap - effort - 1e-15 <= reward <= -effort
    else:
        pytest.fail("no termination")
    assert 1 < k < max_steps
    assert truncated is False
    penalty = -r_cap * (max_steps - k)
    assert reward <= penalty
    assert reward >= penalty - r_cap - effort - 1e-12
    if substeps == 1:  # the vibration at the end of the step is the only sub-step value
        assert abs(info["vibration"]) > limit
        own = min((info["vibration"] / d_ref) ** 2, r_cap)
        assert reward == pytest.approx(penalty - own - effort, rel=1e-12)


# ---------------------------------------------------------------------------------------- the reward
@pytest.mark.parametrize("action", [0.0, 0.3, -0.8, 1.0, 2.5])
@pytest.mark.parametrize("effort_weight", [0.01, 0.5])
def test_effort_term_of_reward(action: float, effort_weight: float) -> None:
    free = make(TURNING, effort_weight=0.0)
    costly = make(TURNING, effort_weight=effort_weight)
    free.reset(seed=4)
    costly.reset(seed=4)
    a_eff = min(1.0, max(-1.0, float(np.float32(action))))
    for _ in range(100):
        o0, r0, te0, tr0, _ = free.step(act(action))
        o1, r1, te1, tr1, _ = costly.step(act(action))
        np.testing.assert_array_equal(o0, o1)  # the weight changes the reward only
        assert (te0, tr0) == (te1, tr1)
        assert r0 <= 0.0
        assert r1 <= -effort_weight * a_eff**2
        assert r1 == pytest.approx(r0 - effort_weight * a_eff**2, rel=1e-12, abs=1e-15)
        if te0 or tr0:
            break


@pytest.mark.parametrize("action", [0.0, 0.2, -0.6])
def test_reward_is_vibration_squared_with_one_substep(action: float) -> None:
    """With one sub-step the mean over sub-steps is the end value: r = -(e / d_ref)^2 - w a^2."""
    env = make(TURNING, params=p_with(sim=lathe_env.SimParams(substeps=1)))
    env.reset(seed=0)
    d_ref, weight = env.unwrapped.config.d_ref, env.unwrapped.config.effort_weight
    a = float(np.float32(action))
    for _ in range(50):
        _, reward, terminated, _, info = env.step(act(action))
        assert not terminated
        assert reward == pytest.approx(-((info["vibration"] / d_ref) ** 2) - weight * a**2, rel=1e-9)


@pytest.mark.parametrize("obs", OBS_MODES)
def test_steady_state_reward_is_zero(obs: str) -> None:
    env = make(TURNING, obs=obs)
    _, info = env.reset(seed=0, options={"start": "steady", "perturbation": 0.0})
    assert info["vibration"] == 0.0
    for _ in range(20):
        _, reward, terminated, truncated, info = env.step(act(0.0))
        assert abs(reward) < 1e-6
        assert abs(info["vibration"]) < 1e-12
        assert info["in_cut"] is True
        assert not (terminated or truncated)


def test_steady_state_perturbation_sets_vibration() -> None:
    env = make(TURNING)
    _, info = env.reset(seed=0, options={"start": "steady", "perturbation": 5e-6})
    assert info["vibration"] == pytest.approx(5e-6, rel=1e-9)
    _, reward, _, _, info = env.step(act(0.0))
    assert 1e-6 < abs(info["vibration"]) < 1e-5
    assert -1.0 < reward < -0.01  # (e / d_ref)^2 with e of a few um


def test_steady_default_perturbation_is_one_micron() -> None:
    env = make(TURNING)
    _, info = env.reset(seed=0, options={"start": "steady"})
    assert info["vibration"] == pytest.approx(1e-6, rel=1e-9)


# ----------------------------------------------------------------------------------------- rendering
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_render_rgb_array(env_id: str) -> None:
    env = make(env_id, render_mode="rgb_array")
    env.reset(seed=0)
    img0 = env.render()
    assert isinstance(img0, np.ndarray) and img0.dtype == np.uint8
    for _ in range(150):
        env.step(act(0.0))
    img = env.render()
    assert isinstance(img, np.ndarray)
    assert img.dtype == np.uint8
    assert img.ndim == 3 and img.shape[2] == 3
    assert img.shape[0] > 100 and img.shape[1] > 100
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 1
    assert img.shape == img0.shape
    assert not np.array_equal(img, img0)  # the traces were drawn
    env.close()


def test_render_without_render_mode_returns_none() -> None:
    env = make(TURNING)
    env.reset(seed=0)
    env.step(act(0.0))
    with pytest.warns(UserWarning, match="render"):
        assert env.render() is None
    with pytest.warns(UserWarning, match="render"):
        assert env.unwrapped.render() is None


# -------------------------------------------------------------------------------------- observations
@pytest.mark.parametrize("history", [1, 4, 7])
def test_measured_observation_shape(history: int) -> None:
    env = make(TURNING, history=history)
    assert env.observation_space.shape == (2 * history,)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (2 * history,) and obs.dtype == np.float32
    obs, *_ = env.step(act(0.0))
    assert obs.shape == (2 * history,) and obs.dtype == np.float32


def test_default_measured_observation_shape() -> None:
    env = make(TURNING)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (8,) == env.observation_space.shape


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_full_observation_shape(env_id: str) -> None:
    env = make(env_id, obs="full")
    assert env.observation_space.shape == (13,)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (13,) and obs.dtype == np.float32
    obs, *_ = env.step(act(0.3))
    assert obs.shape == (13,) and obs.dtype == np.float32


def test_full_observation_zero_in_steady_state() -> None:
    env = make(TURNING, obs="full")
    obs, _ = env.reset(seed=0, options={"start": "steady", "perturbation": 0.0})
    assert np.all(np.abs(obs) < 1e-6)
    for _ in range(50):
        obs, *_ = env.step(act(0.0))
        assert np.all(np.abs(obs) < 1e-6)


def test_full_observation_shows_perturbation() -> None:
    env = make(TURNING, obs="full")
    obs, _ = env.reset(seed=0, options={"start": "steady", "perturbation": 3e-6})
    expected = np.zeros(13, dtype=np.float32)
    expected[1] = 0.3  # x_w - x_w,eq in units of 10 um
    expected[12] = 0.3  # the last revolution was cut with the workpiece displaced (a consistent history)
    np.testing.assert_allclose(obs, expected, atol=1e-6)


@pytest.mark.parametrize("history", [2, 4])
def test_measured_history_is_shifted(history: int) -> None:
    env = make(TURNING, history=history)
    obs, _ = env.reset(seed=0)
    first = obs.reshape(history, 2)
    assert np.all(first == first[0])  # the history starts filled with the initial measurement
    prev = obs
    for a in action_sequence(30, amplitude=1.0):
        obs, *_ = env.step(a)
        np.testing.assert_array_equal(obs[2:], prev[:-2])  # newest first
        prev = obs


@pytest.mark.parametrize("obs", OBS_MODES)
def test_a_non_finite_state_ends_the_episode_without_nan(obs: str) -> None:
    # a state that left the numerical range (injected: valid parameters do not get there) ends the episode at
    # once, with a zero observation and the damage limit's reward, never a NaN
    env = make(obs=obs)
    env.reset(seed=0)
    env.step(act(0.0))
    core = env.unwrapped.core
    core.x[0, 1] = math.nan
    ob, reward, terminated, truncated, info = env.step(act(0.0))
    assert terminated and not truncated and info["non_finite"]
    assert np.all(ob == 0.0) and math.isfinite(reward)
    cfg = env.unwrapped.config
    steps_left = env.unwrapped.params.sim.max_steps - 2 + 1
    assert reward == pytest.approx(-((cfg.damage_limit / cfg.d_ref) ** 2) * steps_left)
    ob, info = env.reset(seed=1)
    assert np.all(np.isfinite(ob))
    _, _, terminated, _, info = env.step(act(0.0))
    assert not terminated and not info["non_finite"]


def test_a_non_finite_state_in_a_vector_env_ends_that_sub_env_only() -> None:
    venv = lathe_env.TurningVectorEnv(3)
    venv.reset(seed=0)
    venv.batch.core.x[1, 5] = math.inf
    ob, reward, terminated, _, info = venv.step(np.zeros((3, 1), np.float32))
    assert terminated.tolist() == [False, True, False]
    assert info["non_finite"].tolist() == [False, True, False]
    assert np.all(np.isfinite(ob)) and np.all(np.isfinite(reward))


@pytest.mark.parametrize("perturbation", [1e305, -0.02, None, [1e-6], "1e-6"])
def test_perturbation_out_of_bounds_or_not_a_number_rejected(perturbation: Any) -> None:
    env = make()
    with pytest.raises(ValueError, match="perturbation"):
        env.reset(seed=0, options={"start": "steady", "perturbation": perturbation})


def test_nice_limits_are_1_2_5_steps() -> None:
    from lathe_env.envs.render import nice_limit

    assert [nice_limit(v) for v in (0.7, 1.0, 1.01, 3.0, 7.5, 12.0, -40.0, 0.0)] == [1, 1, 2, 5, 10, 20, 50, 1e-3]


def test_render_axes_stay_fixed_and_only_grow_within_an_episode() -> None:
    env = make(render_mode="rgb_array")
    env.reset(seed=0)
    frames, limits = [], []
    for _ in range(300):
        env.step(act(0.0))
        frames.append(env.render())
        limits.append(list(env.unwrapped._renderer._limits))
    assert all(f.shape == frames[0].shape and f.dtype == np.uint8 for f in frames)
    for a, b in itertools.pairwise(limits):
        assert all(y >= x for x, y in zip(a, b, strict=True))  # never shrink: a video does not jitter
    lo, hi = env.unwrapped._renderer.axes[-1].get_xlim()  # time relative to now over a fixed window
    tau_ms = 1e3 * env.unwrapped.params.cut.tau
    assert hi == 0.0 and lo == pytest.approx(-3 * tau_ms, rel=0.02)
    env.reset(seed=1)
    assert env.unwrapped._renderer is None  # a new episode starts with new axes
