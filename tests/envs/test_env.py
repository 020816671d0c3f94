"""TurningEnv through the registry: API checkers, determinism, info contract, input validation, robustness and
randomised conditions (episodes, rewards, rendering and observations: test_env_episode.py)."""

from __future__ import annotations

import functools
import math
import re
import warnings
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from envtools import (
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
from gymnasium.utils.env_checker import check_env as gym_check_env
from hypothesis import given, settings
from hypothesis import strategies as st
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import lathe_env
from lathe_env import stability
from lathe_env.envs.env import ACC_SCALE, OBS_BOUND


@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize("obs", OBS_MODES)
def test_gymnasium_env_checker(env_id: str, obs: str) -> None:
    env = make(env_id, obs=obs, render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(env.unwrapped)
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize("obs", OBS_MODES)
def test_sb3_env_checker(env_id: str, obs: str) -> None:
    env = make(env_id, obs=obs)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_check_env(env.unwrapped, warn=True)
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_registered_spaces(env_id: str) -> None:
    env = make(env_id)
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
    assert env.observation_space == gym.spaces.Box(-OBS_BOUND, OBS_BOUND, (8,), dtype=np.float32)
    assert isinstance(env.unwrapped, lathe_env.TurningEnv)
    assert (env.unwrapped.config.randomize is not None) == (env_id == RANDOM)


# ------------------------------------------------------------------------------------- determinism
@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize("obs", OBS_MODES)
@pytest.mark.parametrize("seed", [0, 987654321])
def test_same_seed_same_trajectory(env_id: str, obs: str, seed: int) -> None:
    a = rollout(env_id, seed, obs=obs)
    b = rollout(env_id, seed, obs=obs)
    assert sum(r[0] == "step" for r in a) == 200
    assert_same_record(a, b)
    if env_id == RANDOM:
        for key in ("rpm", "b0", "b_lim", "b_ratio"):
            assert a[0][2][key] == b[0][2][key]


def test_different_seeds_differ_in_noise_only() -> None:
    a = rollout(TURNING, 1)
    b = rollout(TURNING, 2)
    assert len(a) == len(b)
    # the sensor noise differs from the very first observation on ...
    assert not np.array_equal(a[0][1], b[0][1])
    assert all(not np.array_equal(ra[1], rb[1]) for ra, rb in zip(a, b, strict=True))
    # ... but the physics (reward, flags, info) is deterministic and noise never enters info
    assert all(ra[2:] == rb[2:] for ra, rb in zip(a, b, strict=True))


@pytest.mark.parametrize("obs", OBS_MODES)
def test_different_seeds_draw_different_conditions(obs: str) -> None:
    a = rollout(RANDOM, 1, n_steps=20, obs=obs)
    b = rollout(RANDOM, 2, n_steps=20, obs=obs)
    assert a[0][2]["rpm"] != b[0][2]["rpm"]
    assert a[0][2]["b_ratio"] != b[0][2]["b_ratio"]
    assert not np.array_equal(a[1][1], b[1][1])


@pytest.mark.parametrize("obs", OBS_MODES)
def test_without_sensor_noise_seeds_do_not_matter(obs: str) -> None:
    quiet = p_with(sensor=lathe_env.SensorParams(acc_noise=0.0, current_noise=0.0))
    a = rollout(TURNING, 1, params=quiet, obs=obs)
    b = rollout(TURNING, 2, params=quiet, obs=obs)
    assert_same_record(a, b)


def test_sensor_noise_statistics() -> None:
    """In the unperturbed steady state the measured signals are pure noise of the configured sigma."""
    env = make(TURNING)
    sensor = env.unwrapped.params.sensor
    i_scale = env.unwrapped.params.valve.u_max / env.unwrapped.params.valve.R
    obs, _ = env.reset(seed=7, options={"start": "steady", "perturbation": 0.0})
    acc, cur = [], []
    for _ in range(1000):
        obs, *_ = env.step(act(0.0))
        acc.append(float(obs[0]) * ACC_SCALE)
        cur.append(float(obs[1]) * i_scale)
    assert np.std(acc) == pytest.approx(sensor.acc_noise, rel=0.1)
    assert np.std(cur) == pytest.approx(sensor.current_noise, rel=0.1)
    assert abs(np.mean(acc)) < 4 * sensor.acc_noise / math.sqrt(1000)


# ------------------------------------------------------------------------------------ info contract
@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize("obs", OBS_MODES)
def test_step_info_contract(env_id: str, obs: str) -> None:
    env = make(env_id, obs=obs)
    _, info = env.reset(seed=3)
    assert info["t"] == 0.0
    assert info["vibration"] == info["d"] - info["d_eq"]
    p = env.unwrapped.params
    k = 0
    n_clipped = 0
    for a in action_sequence(300, seed=5, amplitude=1.5):
        _, _, terminated, truncated, info = env.step(a)
        k += 1
        missing = set(CONTRACT_KEYS + FLOAT_KEYS + BOOL_KEYS) - set(info)
        assert not missing, f"info lacks {sorted(missing)}"
        for key in FLOAT_KEYS:
            assert type(info[key]) is float, f"info[{key!r}] is {type(info[key]).__name__}"
            assert math.isfinite(info[key])
        for key in BOOL_KEYS:
            assert type(info[key]) is bool, f"info[{key!r}] is {type(info[key]).__name__}"
        assert info["t"] == pytest.approx(k / p.sim.control_hz, rel=1e-12)
        assert info["d"] == info["x_w"] - info["x_ct"]
        assert info["vibration"] == info["d"] - info["d_eq"]
        assert info["F_ext"] == pytest.approx(p.hydraulic.A_p * info["P_L"], rel=1e-15, abs=1e-300)
        val = float(a[0])
        assert info["action_clipped"] is (abs(val) > 1.0)
        n_clipped += info["action_clipped"]
        assert info["u"] == min(1.0, max(-1.0, val)) * p.valve.u_max
        assert abs(info["x_v"]) <= 1.0
        assert abs(info["P_L"]) <= p.hydraulic.P_s
        assert info["in_cut"] is (info["F_mp"] > 0.0)
        assert info["F_mp"] >= 0.0
        assert info["rpm"] == p.cut.rpm
        assert info["b0"] == p.cut.b0
        if terminated or truncated:
            _, info = env.reset()
            assert info["t"] == 0.0
            p = env.unwrapped.params
            k = 0
    assert n_clipped > 0


def test_time_advances_by_control_period() -> None:
    env = make(TURNING)
    env.reset(seed=0)
    dt = env.unwrapped.params.sim.dt_control
    t_prev = 0.0
    for _ in range(env.unwrapped.params.sim.max_steps):
        *_, info = env.step(act(0.1))
        assert info["t"] - t_prev == pytest.approx(dt, rel=1e-9)
        t_prev = info["t"]
    assert t_prev == pytest.approx(env.unwrapped.params.sim.episode_s, rel=1e-12)


@pytest.mark.parametrize(("control_hz", "substeps"), [(1000.0, 5), (4000.0, 3)])
def test_time_advances_by_control_period_other_rates(control_hz: float, substeps: int) -> None:
    env = make(TURNING, params=p_with(sim=lathe_env.SimParams(control_hz=control_hz, substeps=substeps)))
    env.reset(seed=0)
    for k in range(1, 21):
        *_, info = env.step(act(0.0))
        assert info["t"] == pytest.approx(k / control_hz, rel=1e-12)


@pytest.mark.parametrize("u_max", [10.0, 2.5])
def test_u_is_action_times_u_max(u_max: float) -> None:
    env = make(TURNING, params=p_with(valve=lathe_env.ValveParams(u_max=u_max)))
    env.reset(seed=0)
    for a in (0.0, 0.25, -0.5, 1.0, -1.0, 0.123):
        *_, info = env.step(act(a))
        assert info["u"] == float(np.float32(a)) * u_max
        assert info["action_clipped"] is False


# ------------------------------------------------------------------------------------------ bad input
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_non_finite_action_rejected(value: float, dtype: type[np.floating[Any]]) -> None:
    env = make(TURNING)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([value], dtype=dtype))


@pytest.mark.parametrize("action", [np.zeros(0), np.zeros(2), np.zeros((2, 1)), np.zeros(5), [0.1, 0.2]])
def test_wrong_size_action_rejected(action: Any) -> None:
    env = make(TURNING)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=re.escape("exactly one element")):
        env.step(action)


@pytest.mark.parametrize("value", [3.0, -7.0, 1.0000001, -1e30])
def test_out_of_range_action_is_clipped(value: float) -> None:
    env = make(TURNING)
    ref = make(TURNING)
    env.reset(seed=0)
    ref.reset(seed=0)
    u_max = env.unwrapped.params.valve.u_max
    for _ in range(5):
        obs, reward, term, trunc, info = env.step(np.array([value]))
        obs_ref, reward_ref, term_ref, trunc_ref, info_ref = ref.step(act(math.copysign(1.0, value)))
        assert info["u"] == math.copysign(u_max, value)
        assert info["action_clipped"] is True
        assert info_ref["action_clipped"] is False
        # a clipped action acts exactly like the bound
        np.testing.assert_array_equal(obs, obs_ref)
        assert (reward, term, trunc) == (reward_ref, term_ref, trunc_ref)
        assert {k: v for k, v in info.items() if k != "action_clipped"} == {
            k: v for k, v in info_ref.items() if k != "action_clipped"
        }


IN_RANGE_ACTIONS = [0.5, act(0.5), [0.5], np.array([[0.5]]), 0.5 * np.ones(1, dtype=np.float64)]


@pytest.mark.parametrize("action", IN_RANGE_ACTIONS)
def test_in_range_action_not_clipped(action: Any) -> None:
    env = make(TURNING)
    env.reset(seed=0)
    *_, info = env.step(action)
    assert info["action_clipped"] is False
    assert info["u"] == 0.5 * env.unwrapped.params.valve.u_max


@pytest.mark.parametrize(
    "options",
    [{"bogus": 1}, {"start": "steady", "perturbaton": 1e-6}, {"seed": 3}],
)
def test_unknown_reset_option_rejected(options: dict[str, Any]) -> None:
    env = make(TURNING)
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(seed=0, options=options)


@pytest.mark.parametrize("start", ["bogus", "Steady", "", None])
def test_bad_start_rejected(start: Any) -> None:
    env = make(TURNING)
    with pytest.raises(ValueError, match=re.escape("options['start']")):
        env.reset(seed=0, options={"start": start})


@pytest.mark.parametrize("perturbation", [math.nan, math.inf])
def test_non_finite_perturbation_rejected(perturbation: float) -> None:
    env = make(TURNING)
    with pytest.raises(ValueError, match="finite"):
        env.reset(seed=0, options={"start": "steady", "perturbation": perturbation})


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"obs": "bogus"}, "obs"),
        ({"obs": "Full"}, "obs"),
        ({"history": 0}, "history"),
        ({"history": -3}, "history"),
        ({"history": 2.5}, "history"),
        ({"d_ref": -1.0}, "d_ref"),
        ({"d_ref": 0.0}, "d_ref"),
        ({"d_ref": math.inf}, "d_ref"),
        ({"damage_limit": math.nan}, "damage_limit"),
        ({"damage_limit": -1e-3}, "damage_limit"),
        ({"effort_weight": -0.1}, "effort_weight"),
        ({"effort_weight": math.nan}, "effort_weight"),
        ({"render_revs": 0.0}, "render_revs"),
    ],
)
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_bad_env_kwargs_rejected(env_id: str, kwargs: dict[str, Any], name: str) -> None:
    with pytest.raises(ValueError, match=re.escape(name)):
        make(env_id, **kwargs)


@pytest.mark.parametrize("render_mode", ["human", "rgb_array_list", "ansi", ""])
@pytest.mark.parametrize("randomize", [None, lathe_env.RandomConditions()])
def test_bad_render_mode_rejected(render_mode: str, randomize: lathe_env.RandomConditions | None) -> None:
    # directly: gym.make turns "human" into "rgb_array" plus its HumanRendering wrapper before the env sees it
    with pytest.raises(ValueError, match=re.escape("render_mode")):
        lathe_env.TurningEnv(render_mode=render_mode, randomize=randomize)


@pytest.mark.parametrize("params", ["default", 1.0, {}, lathe_env.default_params().cut])
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_params_must_be_turning_params(env_id: str, params: Any) -> None:
    with pytest.raises(ValueError, match=re.escape("params must be a TurningParams")):
        make(env_id, params=params)


# -------------------------------------------------------------------------------------- robustness
def run_random(env: gym.Env[Any, Any], n_steps: int, seed: int) -> dict[str, Any]:
    """``n_steps`` steps, actions uniform in [-1.5, 1.5], resetting at episode ends; returns the record."""
    actions = np.random.default_rng(seed).uniform(-1.5, 1.5, size=(n_steps, 1))
    shape = env.observation_space.shape
    assert shape is not None
    observations = np.empty((n_steps + 1, *shape), dtype=np.float32)
    rewards = np.empty(n_steps)
    obs, _ = env.reset(seed=seed)
    observations[0] = obs
    n_term = n_trunc = n_clipped = 0
    bad_dtype = 0
    for j in range(n_steps):
        obs, reward, terminated, truncated, info = env.step(actions[j])
        bad_dtype += obs.dtype != np.float32 or obs.shape != shape
        observations[j + 1] = obs
        rewards[j] = reward
        n_clipped += info["action_clipped"]
        if terminated or truncated:
            n_term += terminated
            n_trunc += truncated
            obs, _ = env.reset()
            bad_dtype += obs.dtype != np.float32 or obs.shape != shape
    return {
        "obs": observations,
        "rewards": rewards,
        "terminated": n_term,
        "truncated": n_trunc,
        "clipped": n_clipped,
        "bad_dtype": bad_dtype,
    }


def assert_sane(env: gym.Env[Any, Any], rec: dict[str, Any]) -> None:
    """Observations finite and inside the observation space, rewards finite and <= 0."""
    space = env.observation_space
    assert isinstance(space, gym.spaces.Box)
    obs, rewards = rec["obs"], rec["rewards"]
    assert rec["bad_dtype"] == 0
    assert np.all(np.isfinite(obs))
    assert np.all(obs >= space.low) and np.all(obs <= space.high)
    assert all(space.contains(o) for o in obs[:: max(1, len(obs) // 1000)])
    assert np.all(np.isfinite(rewards))
    assert np.all(rewards <= 0.0)


def test_long_random_run() -> None:
    """10**5 steps of random, partly clipped actions on randomised machines (full state, where the clip of the
    observation is reached). The damage limit is raised to 2 mm so that episodes last long enough that the
    reset of TurningRandom-v0 (about 30 ms: two matrix exponentials and a lobe search) does not dominate."""
    env = make(RANDOM, obs="full", damage_limit=2e-3)
    rec = run_random(env, 10**5, seed=2024)
    assert_sane(env, rec)
    assert rec["truncated"] + rec["terminated"] >= 45
    assert rec["clipped"] > 0.2 * 10**5


@pytest.mark.parametrize("obs", OBS_MODES)
def test_random_run_with_default_damage_limit(obs: str) -> None:
    """The registered configuration: random actions end most episodes by termination within tens of steps."""
    env = make(RANDOM, obs=obs)
    rec = run_random(env, 2000, seed=99)
    assert_sane(env, rec)
    assert rec["terminated"] > 10
    # the termination penalty makes those steps the most negative rewards
    assert np.min(rec["rewards"]) < -((env.unwrapped.config.damage_limit / env.unwrapped.config.d_ref) ** 2)


ACTION_FLOATS = st.one_of(
    st.floats(allow_nan=False, allow_infinity=False),
    st.sampled_from([1e300, -1e300, 1.0, -1.0, 1.0000001, 0.0, -0.0, 5e-324]),
    st.floats(-2.0, 2.0),
)


@functools.cache
def cached_env(env_id: str, obs: str) -> gym.Env[Any, Any]:
    """One env per configuration for the property test (hypothesis does not mix with function fixtures)."""
    return make(env_id, obs=obs)


@pytest.mark.parametrize(("env_id", "obs"), [(TURNING, "measured"), (TURNING, "full"), (RANDOM, "measured")])
@settings(max_examples=30, deadline=None)
@given(
    actions=st.lists(ACTION_FLOATS, min_size=1, max_size=80),
    seed=st.integers(0, 2**32 - 1),
    start=st.sampled_from(["entry", "steady"]),
    perturbation=st.floats(-5e-5, 5e-5),
)
def test_property_any_finite_actions(
    env_id: str, obs: str, actions: list[float], seed: int, start: str, perturbation: float
) -> None:
    env = cached_env(env_id, obs)
    space = env.observation_space
    options = {"start": start, "perturbation": perturbation}
    o, _ = env.reset(seed=seed, options=options)
    assert space.contains(o)
    for a in actions:
        o, reward, terminated, truncated, info = env.step(np.array([a], dtype=np.float64))
        assert np.all(np.isfinite(o))
        assert space.contains(o)
        assert math.isfinite(reward)
        assert reward <= 0.0
        assert info["action_clipped"] is (abs(a) > 1.0)
        assert abs(info["u"]) <= env.unwrapped.params.valve.u_max
        if terminated or truncated:
            o, _ = env.reset(options=options)


# ------------------------------------------------------------------------------ randomised conditions
def test_random_conditions_over_resets() -> None:
    env = make(RANDOM)
    base = lathe_env.default_params()
    rpms = []
    for k in range(30):
        _, info = env.reset(seed=100 if k == 0 else None)
        p = env.unwrapped.params
        rpm, ratio = info["rpm"], info["b_ratio"]
        rpms.append(rpm)
        assert 1200.0 <= rpm <= 2000.0
        assert 0.5 <= ratio <= 2.0
        assert info["b0"] == pytest.approx(ratio * info["b_lim"], rel=1e-12)
        assert p.cut.rpm == rpm
        assert p.cut.b0 == pytest.approx(info["b0"], rel=1e-12)
        assert info["b_lim"] == pytest.approx(stability.b_lim(p, rpm), rel=0.01)
        for name, value in vars(p.mech).items():
            default = getattr(base.mech, name)
            assert 0.9 * default <= value <= 1.1 * default, f"mech.{name} = {value} vs default {default}"
        assert sum(getattr(p.mech, n) != getattr(base.mech, n) for n in vars(p.mech)) >= 10
        # only the machine and the condition are drawn
        assert (p.valve, p.hydraulic, p.sensor, p.sim) == (base.valve, base.hydraulic, base.sensor, base.sim)
        assert (p.cut.k_s, p.cut.a0) == (base.cut.k_s, base.cut.a0)
        assert env.unwrapped.base_params == base
    assert max(rpms) - min(rpms) > 300.0
    assert len(set(rpms)) == 30


def test_fixed_condition_reset_info() -> None:
    env = make(TURNING)
    _, info = env.reset(seed=0)
    p = lathe_env.default_params()
    assert info["rpm"] == p.cut.rpm == 1500.0
    assert info["b0"] == p.cut.b0
    assert env.unwrapped.params == p
    assert p.cut.b0 == pytest.approx(1.3 * stability.b_lim(p, 1500.0), rel=1e-3)


# -------------------------------------------------------------------------------------- episode end
