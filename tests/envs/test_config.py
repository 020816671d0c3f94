"""Env options for learning agents: the action range (action_volts), the start of resets without options, the
log reward, and the choice of the physics kernel (serial, threaded, timed)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lathe_env.envs.env import TurningEnv
from lathe_env.envs.vector_env import TurningVectorEnv
from lathe_env.params import TurningParams
from lathe_env.plant import TurningCore


def test_action_volts_scales_the_voltage_and_keeps_the_effort_in_u_max(p: TurningParams) -> None:
    small = TurningEnv(p, action_volts=0.01)
    full = TurningEnv(p)
    small.reset(seed=0)
    full.reset(seed=0)
    # action 0.5 of a 10 mV range is the same voltage as action 0.5e-3 of the 10 V range
    _, r_small, *_, info_small = small.step(np.array([0.5], dtype=np.float32))
    _, r_full, *_, info_full = full.step(np.array([0.5e-3], dtype=np.float32))
    assert info_small["u"] == pytest.approx(0.005, rel=1e-12)
    assert info_full["u"] == pytest.approx(0.005, rel=1e-6)  # float32 action
    assert r_small == pytest.approx(r_full, rel=1e-6)  # the effort term weighs u / u_max in both
    _, _, *_, info = small.step(np.array([3.0], dtype=np.float32))
    assert info["u"] == pytest.approx(0.01) and info["action_clipped"]


@pytest.mark.parametrize("bad", [0.0, -1.0, 20.0, math.nan, "1"])
def test_bad_action_volts_is_named(p: TurningParams, bad: object) -> None:
    with pytest.raises(ValueError, match="action_volts"):
        TurningEnv(p, action_volts=bad)  # type: ignore[arg-type]


def test_start_option_sets_the_default_reset(p: TurningParams) -> None:
    env = TurningEnv(p, start="steady")
    _, info = env.reset(seed=0)
    assert info["d"] == pytest.approx(info["d_eq"] + 1e-6, rel=1e-9)
    _, info = env.reset(seed=0, options={"start": "entry"})  # an explicit option still wins
    assert info["d"] == 0.0
    vec = TurningVectorEnv(2, p.replace(sim=p.sim.replace(episode_s=0.002)), start="steady")
    vec.reset(seed=0)
    for _ in range(4):
        vec.step(np.zeros(2))
    _, _, _, _, info = vec.step(np.zeros(2))  # the autoreset starts steady too
    np.testing.assert_allclose(info["d"], info["d_eq"] + 1e-6, rtol=1e-9)
    with pytest.raises(ValueError, match="start must be 'entry' or 'steady'"):
        TurningEnv(p, start="middle")  # type: ignore[arg-type]


def test_log_reward_is_the_log_of_the_quadratic_one(p: TurningParams) -> None:
    quad = TurningEnv(p)
    log = TurningEnv(p, reward="log", log_floor=1e-4)
    quad.reset(seed=1)
    log.reset(seed=1)
    rng = np.random.default_rng(0)
    for _ in range(300):
        a = rng.uniform(-0.01, 0.01, 1).astype(np.float32)
        _, rq, *_ = quad.step(a)
        _, rl, *_ = log.step(a)
        assert rl == -math.log(1e-4 - rq)
    # the same order of preference: a quieter step has a larger reward under both
    assert -math.log(1e-4 + 1e-3) > -math.log(1e-4 + 1e-2)
    with pytest.raises(ValueError, match="reward must be one of 'quadratic', 'log'"):
        TurningEnv(p, reward="cubic")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="log_floor must be finite and > 0"):
        TurningEnv(p, reward="log", log_floor=0.0)


@pytest.mark.parametrize("parallel", [False, True, None])
def test_every_kernel_choice_gives_the_same_numbers(p: TurningParams, parallel: bool | None) -> None:
    conds = [p.replace(cut=p.cut.replace(rpm=1200.0 + 40.0 * k)) for k in range(20)]
    ref = TurningCore(20, conds, parallel=False)
    core = TurningCore(20, conds, parallel=parallel)
    for e in range(20):
        ref.reset(e, "steady", 1e-6)
        core.reset(e, "steady", 1e-6)
    u = np.random.default_rng(2).normal(scale=0.01, size=(400, 20))
    for j in range(400):
        assert np.array_equal(core.step(u[j]), ref.step(u[j]))
    if parallel is None:  # auto mode has timed both kernels
        assert all(math.isfinite(t) and t > 0 for t in core._kernel_s)
    with pytest.raises(ValueError, match="parallel must be None"):
        TurningCore(2, p, parallel="yes")  # type: ignore[arg-type]
