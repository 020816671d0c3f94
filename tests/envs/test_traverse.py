"""The traverse (the tool moving along the bar at the feed) and the simulated pass: the feed speed, the end of the
pass, the plant following the position (static equilibrium and chatter growth against frozen-position runs,
convergence in the bin width), and the pass's chatter map against the analytic limits along the bar."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import lathe_env
from lathe_env.analysis.along_bar import lobes_along_bar
from lathe_env.evaluation.bar_pass import simulate_pass
from lathe_env.evaluation.metrics import growth_rate
from lathe_env.evaluation.rollout import PassivePolicy, run_lockstep
from lathe_env.workpiece import bar_at

P1 = lathe_env.default_params(1)
#: passive, 0.2 mm at 1500 rpm: grows at about 2.8 /s at 0.6 m (b_lim there 0.151 mm)
CHATTERING = P1.replace(cut=P1.cut.replace(b0=0.2e-3), sim=P1.sim.replace(episode_s=2.0))
STEADY = {"start": "steady", "perturbation": 1e-6}


def _growth(rec: dict[str, np.ndarray], dt: float) -> float:
    return float(growth_rate(rec["vibration"][:, 0] ** 2, dt, window=0.02, skip=0.0))


def test_the_tool_moves_at_the_feed_and_the_pass_ends_at_the_working_length() -> None:
    p = P1.replace(sim=P1.sim.replace(episode_s=10.0))
    env = gym.make("lathe_env/Turning-v1", params=p, traverse=True)
    _, info = env.reset(seed=0)
    lo, hi = p.bar.working_range
    assert info["position"] == lo  # a pass starts at the tailstock end of the working length
    speed = p.cut.a0 * p.cut.rpm / 60.0  # 0.1 mm/rev x 25 rev/s = 2.5 mm/s
    n_steps = 400
    for _ in range(n_steps):
        *_, info = env.step(np.zeros(1, dtype=np.float32))
    # the position of a step is where the tool is at its start
    assert info["position"] == pytest.approx(lo + (n_steps - 1) * speed * p.sim.dt_control, rel=1e-12)
    # started 1 mm before the end: truncated after 0.4 s (1 mm / 2.5 mm/s), not after episode_s
    env.reset(seed=0, options={"position": hi - 1e-3})
    n = 0
    while True:
        *_, term, trunc, info = env.step(np.zeros(1, dtype=np.float32))
        n += 1
        if term or trunc:
            break
    assert trunc and not term
    assert n == pytest.approx(1e-3 / (speed * p.sim.dt_control), abs=1)
    assert info["position"] <= hi
    env.close()


def test_the_equilibrium_follows_the_bar() -> None:
    """At each step the static deflection is that of the bar at the centre of the tool's position bin."""
    w = 1e-3
    p = P1.replace(sim=P1.sim.replace(episode_s=2.0))
    env = gym.make("lathe_env/Turning-v1", params=p, traverse=True, traverse_bin=w)
    env.reset(seed=0, options={"position": 0.08})  # near the tailstock: the stiffness changes 3 % per mm
    seen = {}
    for _ in range(4000):
        *_, info = env.step(np.zeros(1, dtype=np.float32))
        seen[int(np.floor(info["position"] / w))] = info["d_eq"]
    assert len(seen) >= 5
    for j, d_eq in seen.items():
        frozen = gym.make("lathe_env/Turning-v1", params=p)
        _, fi = frozen.reset(seed=0, options={"position": (j + 0.5) * w})
        assert d_eq == pytest.approx(fi["d_eq"], rel=1e-12)
        frozen.close()
    env.close()


def test_a_slow_traverse_grows_chatter_as_the_frozen_bar_does() -> None:
    """Passive chatter over 2 s of traverse (5 mm from 0.6 m; the two-mode bar of v1) grows at the rate of the
    frozen bar at its middle, within 0.1 % for bins of 1 mm and finer (0.3 % for 2 mm); the frozen rates at its two
    ends differ by 3.4 %; the rate converges as the bins shrink."""
    dt = CHATTERING.sim.dt_control
    x0, x1 = 0.6, 0.6 + 2.0 * CHATTERING.cut.a0 * CHATTERING.cut.rpm / 60.0
    frozen = {
        x: _growth(run_lockstep(PassivePolicy(), [bar_at(CHATTERING, x)], [0], STEADY), dt)
        for x in (x0, 0.5 * (x0 + x1), x1)
    }
    mid = frozen[0.5 * (x0 + x1)]
    assert abs(frozen[x0] - frozen[x1]) > 0.02 * mid  # the plant does change over the traverse
    by_bin = {}
    for w in (2e-3, 1e-3, 5e-4, 2.5e-4):
        rec = run_lockstep(
            PassivePolicy(), [CHATTERING], [0], {**STEADY, "position": x0}, None, {"traverse": True, "traverse_bin": w}
        )
        step = CHATTERING.cut.a0 * CHATTERING.cut.rpm / 60.0 * dt  # the last step starts one step short of x1
        assert rec["position"][-1, 0] == pytest.approx(x1 - step, abs=1e-12)
        by_bin[w] = _growth(rec, dt)
        assert by_bin[w] == pytest.approx(mid, rel=1e-3 if w <= 1e-3 else 5e-3)
    # converging in the bin width (measured: 5.3e-3 from 2 to 1 mm, 4.6e-4 from 0.5 to 0.25 mm)
    assert abs(by_bin[2.5e-4] - by_bin[5e-4]) < 0.5 * abs(by_bin[1e-3] - by_bin[2e-3])


def test_a_pass_chatters_where_the_analytic_limit_is_below_the_depth() -> None:
    """A passive pass over 0.3-0.7 m at 0.2 mm, 1500 rpm: the windows flagged as chatter are those where the
    analytic b_lim of the bar there is below 0.2 mm, except within 15 % of the boundary (slow growth from the
    1 um start of a segment); at 0.8 x the smallest limit over the bar nothing chatters."""
    p = P1.replace(bar=P1.bar.replace(margin=0.3))
    res = simulate_pass(PassivePolicy(), p, b0=0.2e-3, rpm=1500.0, segments=20, window=4e-3)
    b_lim = lobes_along_bar(p, res.positions, [1500.0]).b_lim[:, 0]
    analytic = b_lim < res.b0
    assert np.mean(analytic == res.chatter) >= 0.9
    off = analytic != res.chatter
    assert np.all(np.abs(b_lim[off] / res.b0 - 1.0) < 0.15), b_lim[off]
    assert 0.3 < res.chatter_free_fraction < 0.8
    assert res.chatter_starts == pytest.approx(0.3)  # the soft middle begins at once

    calm = simulate_pass(PassivePolicy(), p, b0=0.8 * float(b_lim.min()), rpm=1500.0, segments=20, window=4e-3)
    assert calm.chatter_free_fraction == 1.0 and calm.chatter_starts is None
    assert np.nanmax(calm.rms_um) < 1.0


def test_bad_pass_arguments_are_refused() -> None:
    with pytest.raises(ValueError, match="segments"):
        simulate_pass(PassivePolicy(), P1, segments=0)
    with pytest.raises(ValueError, match="window"):
        simulate_pass(PassivePolicy(), P1, window=2.0)
    with pytest.raises(ValueError, match="traverse_bin"):
        gym.make("lathe_env/Turning-v1", traverse=True, traverse_bin=0.0)
