"""Turning-v1 and TurningRandom-v1 (the realistic rig) through the registry: API checkers, the observation
layout, latency as the env exposes it, the stroke and end-stop infos, version checks, the drawn null bias, and
the vector env against Gymnasium's sync vector env."""

from __future__ import annotations

import dataclasses
import re
import warnings
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from envtools import BOOL_KEYS, FLOAT_KEYS
from gymnasium.utils.env_checker import check_env as gym_check_env
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import lathe_env
from lathe_env.envs.batch import ACC_SCALE, STROKE_SCALE
from lathe_env.envs.env import TurningEnv
from lathe_env.envs.vector_env import TurningVectorEnv

V1_IDS = ["lathe_env/Turning-v1", "lathe_env/TurningRandom-v1"]


@pytest.mark.parametrize("env_id", V1_IDS)
@pytest.mark.parametrize("obs", ["measured", "full"])
def test_checkers(env_id: str, obs: str) -> None:
    env = gym.make(env_id, obs=obs)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(env.unwrapped)
        sb3_check_env(env.unwrapped, warn=True)
    env.close()


@pytest.mark.parametrize("history", [1, 4, 8])
def test_observation_sizes(history: int) -> None:
    env = gym.make("lathe_env/Turning-v1", history=history)
    assert env.observation_space.shape == (4 * history,)
    full = gym.make("lathe_env/Turning-v1", obs="full", history=history)
    assert full.observation_space.shape == (12 + 6 + history,)
    assert env.unwrapped.params.version == 1


def test_measured_channels_and_latency() -> None:
    """Each step of the history is (filtered acceleration, current, stroke, action sent); with one period of
    latency the action acts one step later: ``info["u"]`` is the voltage applied."""
    env = gym.make("lathe_env/Turning-v1", history=3)
    p = env.unwrapped.params
    obs, _ = env.reset(seed=0)
    assert np.all(obs[3::4] == 0.0)  # no action sent yet
    a = np.array([0.4], np.float32)
    obs1, _, _, _, info1 = env.step(a)
    assert obs1[3] == pytest.approx(0.4)
    assert info1["u"] == 0.0  # the first command is still in the controller's output register
    assert info1["i"] == 0.0
    obs2, _, _, _, info2 = env.step(np.array([-0.2], np.float32))
    assert info2["u"] == pytest.approx(0.4 * p.valve.u_max)
    assert info2["i"] > 0.0
    assert obs2[3] == pytest.approx(-0.2) and obs2[7] == pytest.approx(0.4)  # newest first
    # the channels are the probes with noise, on their scales
    q = p.replace(sensor=p.sensor.replace(acc_noise=0.0, current_noise=0.0, stroke_noise=0.0))
    quiet = gym.make("lathe_env/Turning-v1", params=q)
    quiet.reset(seed=0)
    for _ in range(20):
        o, _, _, _, info = quiet.step(np.array([0.3], np.float32))
    core = quiet.unwrapped._batch.core
    assert o[0] == pytest.approx(core.probe("a_meas", 0) / ACC_SCALE, rel=1e-6)
    assert o[1] == pytest.approx(info["i"] / p.valve.i_max, rel=1e-6)
    assert o[2] == pytest.approx(info["stroke"] / STROKE_SCALE, rel=1e-5, abs=1e-7)


def test_info_has_stroke_and_end_stop_on_both_versions() -> None:
    for env_id in ("lathe_env/Turning-v0", "lathe_env/Turning-v1"):
        env = gym.make(env_id)
        env.reset(seed=1)
        _, _, _, _, info = env.step(np.array([0.5], np.float32))
        for key in FLOAT_KEYS:
            assert type(info[key]) is float, key
        for key in BOOL_KEYS:
            assert type(info[key]) is bool, key
        assert info["at_end_stop"] is False


def test_a_full_valve_drives_the_eliminator_onto_its_stop() -> None:
    p = lathe_env.default_params(1)
    env = gym.make(
        "lathe_env/Turning-v1",
        params=p.replace(cut=p.cut.replace(b0=0.0), sim=p.sim.replace(episode_s=5.0)),
        max_episode_steps=10_000,
    )
    env.reset(seed=0)
    hit = None
    for k in range(10_000):
        _, _, term, trunc, info = env.step(np.array([1.0], np.float32))
        if info["at_end_stop"]:
            hit = k
            break
        assert not (term or trunc)
    assert hit is not None
    assert info["stroke"] == pytest.approx(p.hydraulic.stroke_max, rel=0.02)


def test_version_mismatch_and_short_history_are_errors() -> None:
    with pytest.raises(ValueError, match="params are of rig version 1 but the env is version 0"):
        gym.make("lathe_env/Turning-v0", params=lathe_env.default_params(1))
    with pytest.raises(ValueError, match="params are of rig version 0 but the env is version 1"):
        gym.make("lathe_env/Turning-v1", params=lathe_env.default_params(0))
    p = lathe_env.default_params(1)
    with pytest.raises(ValueError, match=re.escape("history = 2 is shorter than sim.latency_steps = 3")):
        gym.make("lathe_env/Turning-v1", params=p.replace(sim=p.sim.replace(latency_steps=3)), history=2)
    with pytest.raises(ValueError, match="version must be one of"):
        gym.make("lathe_env/Turning-v1", version=7)


def test_random_v1_draws_a_null_bias() -> None:
    env = gym.make("lathe_env/TurningRandom-v1")
    biases = []
    for seed in range(20):
        _, info = env.reset(seed=seed)
        biases.append(info["null_bias"])
        assert env.unwrapped.params.valve.null_bias == info["null_bias"]
    assert min(biases) >= -0.02 and max(biases) <= 0.02
    assert max(biases) - min(biases) > 0.02  # spread over the range
    with pytest.raises(ValueError, match="needs the realistic rig"):
        gym.make("lathe_env/TurningRandom-v0", randomize=lathe_env.RANDOM_V1).reset(seed=0)


def test_vector_env_matches_sync_vector_env_bit_for_bit() -> None:
    p = lathe_env.default_params(1)
    q = p.replace(sim=p.sim.replace(episode_s=0.04))
    kwargs: dict[str, Any] = {"version": 1, "randomize": lathe_env.RANDOM_V1, "damage_limit": 1.5e-4}
    n = 3
    vec = TurningVectorEnv(n, q, **kwargs)
    ref = SyncVectorEnv([lambda: TurningEnv(q, **kwargs) for _ in range(n)], autoreset_mode=AutoresetMode.NEXT_STEP)
    o1, _ = vec.reset(seed=3)
    o2, _ = ref.reset(seed=3)
    assert np.array_equal(o1, o2)
    rng = np.random.default_rng(0)
    for k in range(200):
        a = rng.uniform(-1.0, 1.0, (n, 1)).astype(np.float32)
        r1, r2 = vec.step(a), ref.step(a)
        for x, y in zip(r1[:4], r2[:4], strict=True):
            assert np.array_equal(x, y), f"step {k}"
        assert set(r1[4]) == set(r2[4])
        for key in ("u", "stroke", "at_end_stop", "i"):
            if key in r1[4]:  # (a step on which every sub-env autoresets has the reset infos only)
                assert np.array_equal(r1[4][key], r2[4][key]), f"step {k}: {key}"


def test_random_v1_draws_each_quantity_in_its_range_and_nothing_else() -> None:
    """What TurningRandom-v1 draws at a reset (its docs list it): the speed, the tool position, every mass,
    damping and stiffness of the machine within +-10 % of the bar's values at that position (the second bar mode
    with its first mode's factors), the width of cut as a ratio of the drawn machine's limit, the valve's null
    shift. Each of them varies over 24 resets; the valve's threshold and hysteresis, the sensors, the latency and
    the hydraulics stay at the rig's values."""
    from lathe_env.envs.config import _SECOND_MODE
    from lathe_env.workpiece import bar_at

    env = gym.make("lathe_env/TurningRandom-v1")
    base = lathe_env.default_params(1)
    factors: dict[str, list[float]] = {}
    drawn: dict[str, list[float]] = {k: [] for k in ("rpm", "position", "b_ratio", "null_bias")}
    for seed in range(24):
        _, info = env.reset(seed=seed)
        p = env.unwrapped._batch.params[0]  # type: ignore[attr-defined]
        at = bar_at(base, info["position"])
        for k in drawn:
            drawn[k].append(info[k])
        for name, value in vars(p.mech).items():
            ref = getattr(at.mech, name)
            factors.setdefault(name, []).append(value / ref if ref else 1.0)
        for name, first in _SECOND_MODE.items():
            assert factors[name][-1] == pytest.approx(factors[first][-1], rel=1e-12)
        assert (p.hydraulic, p.sensor, p.sim) == (base.hydraulic, base.sensor, base.sim)
        assert p.valve == base.valve.replace(null_bias=info["null_bias"])
        assert p.bar == base.bar
    lo, hi = base.bar.working_range
    ranges = {"rpm": (1200.0, 2000.0), "position": (lo, hi), "b_ratio": (0.5, 2.0), "null_bias": (-0.02, 0.02)}
    for k, (a, b) in ranges.items():
        v = np.asarray(drawn[k])
        assert a <= v.min() and v.max() <= b, k
        assert v.max() - v.min() > 0.4 * (b - a), k  # spread over the range, not one value
    varied = [n for n, f in factors.items() if np.ptp(f) > 0]
    for name, f in factors.items():
        if getattr(base.mech, name) == 0:
            continue  # a zero stays zero whatever its factor
        assert 0.9 - 1e-12 <= min(f) and max(f) <= 1.1 + 1e-12, name
        assert np.ptp(f) > 0.08, name
    assert len(varied) >= 10, varied
    env.close()


def test_random_depths_against_a_fixed_reference() -> None:
    """``b_reference`` draws the width of cut as a ratio of a fixed width (the protocols' passive floor) instead of
    the drawn machine's local limit, which near the bar's stiff ends is 1.2-1.4 mm; the limit is still reported."""
    ref = 1.5e-4
    rnd = dataclasses.replace(lathe_env.RANDOM_V1, b_reference=ref)
    env = gym.make("lathe_env/TurningRandom-v1", randomize=rnd)
    local = gym.make("lathe_env/TurningRandom-v1")
    for seed in range(6):
        _, info = env.reset(seed=seed)
        _, info_local = local.reset(seed=seed)
        assert info["b0"] == pytest.approx(info["b_ratio"] * ref, rel=1e-12)
        assert env.unwrapped._batch.params[0].cut.b0 == info["b0"]  # type: ignore[attr-defined]
        # the same draws otherwise: the local-limit env's depth is the same ratio of its limit
        assert info["b_lim"] == info_local["b_lim"] and info["b_ratio"] == info_local["b_ratio"]
        assert info_local["b0"] == pytest.approx(info_local["b_ratio"] * info_local["b_lim"], rel=1e-12)
    for bad in (0.0, -1e-4, float("nan"), "1e-4"):
        with pytest.raises(ValueError, match="b_reference"):
            dataclasses.replace(lathe_env.RANDOM_V1, b_reference=bad)


def test_randomize_from_a_mapping() -> None:
    """A hyperparameter file or a JSON record gives ``randomize`` as a mapping of its fields (lists for pairs)."""
    from lathe_env.envs.config import EnvConfig, RandomConditions

    cfg = EnvConfig(randomize={"rpm_range": [1300, 1900], "b_reference": 1.5e-4})
    assert cfg.randomize == RandomConditions(rpm_range=(1300.0, 1900.0), b_reference=1.5e-4)
    assert EnvConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ValueError, match=r"unknown fields \['rpm'\]"):
        EnvConfig(randomize={"rpm": 1500})


@pytest.mark.parametrize("obs", ["measured", "full"])
def test_observe_condition_appends_the_programmed_condition_and_changes_nothing_else(obs: str) -> None:
    """``observe_condition=True``: the same signals as without it (same seed, same actions), then the drawn speed
    / 1000 rpm, width / 0.1 mm and position / bar length of each episode, constant through it (the programmed
    values: ``info`` gives them), in the vector env across its autoresets too."""
    p = lathe_env.default_params(1)
    q = p.replace(sim=p.sim.replace(episode_s=0.02))
    kw: dict[str, Any] = {"version": 1, "randomize": lathe_env.RANDOM_V1, "obs": obs, "history": 2}
    with_c = TurningVectorEnv(2, q, observe_condition=True, **kw)
    without = TurningVectorEnv(2, q, **kw)
    assert with_c.single_observation_space.shape == (without.single_observation_space.shape[0] + 3,)
    o1, info = with_c.reset(seed=5)
    o2, _ = without.reset(seed=5)
    rng = np.random.default_rng(1)
    seen: set[float] = set()
    for _ in range(3 * q.sim.max_steps):
        assert np.array_equal(o1[:, :-3], o2)
        if "rpm" in info:
            want = np.stack([info["rpm"] / 1000.0, info["b0"] / 1e-4, info["position"] / q.bar.L], axis=1)
            np.testing.assert_allclose(o1[:, -3:], want, rtol=1e-6)
            seen.update(info["rpm"].tolist())
        a = rng.uniform(-1.0, 1.0, (2, 1)).astype(np.float32)
        o1, _, _, _, info = with_c.step(a)
        o2, *_ = without.step(a)
    assert len(seen) >= 4  # new conditions after the autoresets, and the observation followed them


def test_observe_condition_follows_the_tool_along_a_traverse() -> None:
    env = gym.make("lathe_env/Turning-v1", observe_condition=True, traverse=True)
    o, info = env.reset(seed=0)
    assert o[-1] == pytest.approx(info["position"] / env.unwrapped.params.bar.L)
    for _ in range(1200):
        o, _, _, _, info = env.step(np.zeros(1, dtype=np.float32))
    assert info["position"] > 0.05 + 1e-3  # the tool moved on (0.1 mm/rev x 25 rev/s x 0.6 s = 1.5 mm)
    assert o[-1] == pytest.approx(info["position"] / env.unwrapped.params.bar.L, abs=1e-6)
    assert o[-3:-1] == pytest.approx([1.5, 2.447], rel=1e-6)  # the default 1500 rpm and 0.2447 mm


def test_observe_condition_must_be_a_bool() -> None:
    with pytest.raises(ValueError, match="observe_condition must be True or False"):
        gym.make("lathe_env/Turning-v1", observe_condition="yes")


# -------------------------------------------------------------------------------------------- complex actions
def test_a_complex_action_is_refused_by_the_env() -> None:
    """A complex action is a one-line ValueError, in the single and the vector env (a cast to float would drop
    its imaginary part with only NumPy's warning)."""
    env = gym.make("lathe_env/TurningRandom-v1")
    venv = gym.make_vec("lathe_env/TurningRandom-v1", num_envs=1, vectorization_mode="vector_entry_point")
    try:
        for e in (env, venv):
            e.reset(seed=0)
            e.step(np.array([0.5]))  # a real action of the same shape is taken
            with pytest.raises(ValueError) as info:
                e.step(np.array([0.5 + 3j]))  # not a voltage: used to drop the imaginary part with a warning
            assert len(str(info.value).splitlines()) == 1, info.value
    finally:
        env.close()
        venv.close()
