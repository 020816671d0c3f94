"""The cascade PID: its law against an independent scalar implementation, batching, memory, anti-windup, and its
linear model (the analytic closed loop) against the simulator."""

from __future__ import annotations

import math

import numpy as np
import pytest

import lathe_env
from agents.pid import CascadePID, PIDGains
from lathe_env import stability
from lathe_env.envs.env import ACC_SCALE
from lathe_env.evaluation import run_lockstep
from lathe_env.params import TurningParams

GAINS = PIDGains(kp_a=-1e-5, ki_a=-1e-2, kd_a=3e-8, tf_a=1e-3, i_ref_max=0.05, kp_i=100.0, ki_i=2e4)


def reference_law(a_seq: np.ndarray, i_seq: np.ndarray, g: PIDGains, Ts: float, u_max: float) -> list[float]:
    """The module docstring's law, written out in scalar Python (independent of the vectorised code)."""
    I_a = D = I_i = 0.0
    a_prev = None
    out = []
    for a, i in zip(a_seq, i_seq, strict=True):
        if a_prev is None:
            a_prev = a
        e_a = -a
        D = g.tf_a / (g.tf_a + Ts) * D - g.kd_a / (g.tf_a + Ts) * (a - a_prev)
        v_a = g.kp_a * e_a + I_a + D
        i_ref = max(-g.i_ref_max, min(g.i_ref_max, v_a))
        if not (v_a != i_ref and math.copysign(1, e_a * g.ki_a) == math.copysign(1, v_a)):
            I_a += g.ki_a * Ts * e_a
        e_i = i_ref - i
        v_i = g.kp_i * e_i + I_i
        u = max(-u_max, min(u_max, v_i))
        if not (v_i != u and math.copysign(1, e_i * g.ki_i) == math.copysign(1, v_i)):
            I_i += g.ki_i * Ts * e_i
        a_prev = a
        out.append(u / u_max)
    return out


def obs_of(a: np.ndarray, i: np.ndarray, p: TurningParams) -> np.ndarray:
    """Measured observations (history 1) of accelerations [m/s^2] and currents [A]."""
    return np.column_stack([a / ACC_SCALE, i / (p.valve.u_max / p.valve.R)])


def test_matches_reference_law(p: TurningParams) -> None:
    rng = np.random.default_rng(0)
    n = 300
    a = 30 * np.sin(2 * np.pi * 147 * np.arange(n) / 2000) + rng.normal(0, 5, n)
    i = rng.normal(0, 2e-3, n)
    ctrl = CascadePID(p, GAINS)
    state = None
    got = []
    for k in range(n):
        act, state = ctrl.predict(obs_of(a[k : k + 1], i[k : k + 1], p), state, np.array([k == 0]))
        got.append(float(act[0, 0]))
    ref = reference_law(a, i, GAINS, p.sim.dt_control, p.valve.u_max)
    np.testing.assert_allclose(got, ref, rtol=1e-5, atol=1e-7)  # float32 actions
    # first step by hand: u = kp_i (kp_a (-a0) - i0) with no integrator or derivative yet
    assert got[0] == pytest.approx(GAINS.kp_i * (GAINS.kp_a * (-a[0]) - i[0]) / p.valve.u_max, rel=1e-5)


def test_batched_envs_do_not_share_memory(p: TurningParams) -> None:
    rng = np.random.default_rng(1)
    n, m = 200, 3
    a = rng.normal(0, 50, (n, m))
    i = rng.normal(0, 1e-3, (n, m))
    ctrl = CascadePID(p, GAINS)
    state = None
    batch = np.zeros((n, m))
    for k in range(n):
        start = np.array([k == 0, k == 0, k in (0, 120)])  # env 2 starts a new episode at step 120
        act, state = ctrl.predict(
            np.stack([obs_of(a[k : k + 1, e], i[k : k + 1, e], p)[0] for e in range(m)]), state, start
        )
        batch[k] = act[:, 0]
    Ts, u_max = p.sim.dt_control, p.valve.u_max
    for e in range(2):
        np.testing.assert_allclose(batch[:, e], reference_law(a[:, e], i[:, e], GAINS, Ts, u_max), rtol=1e-5, atol=1e-7)
    # episode_start cleared env 2 only
    np.testing.assert_allclose(
        batch[:120, 2], reference_law(a[:120, 2], i[:120, 2], GAINS, Ts, u_max), rtol=1e-5, atol=1e-7
    )
    np.testing.assert_allclose(
        batch[120:, 2], reference_law(a[120:, 2], i[120:, 2], GAINS, Ts, u_max), rtol=1e-5, atol=1e-7
    )


def test_anti_windup_keeps_integrators_near_saturation(p: TurningParams) -> None:
    """A long saturated error: without anti-windup I_a would grow without bound; with clamping it stays where it
    entered saturation."""
    g = PIDGains(kp_a=0.0, ki_a=-1e-2, kd_a=0.0, i_ref_max=1e-3, kp_i=100.0, ki_i=1e5)
    ctrl = CascadePID(p, g)
    state = None
    n = 4000  # 2 s of a constant -100 m/s^2 error: the free integral would be -1e-2 * -100 * 2 = 2 A
    for _ in range(n):
        act, state = ctrl.predict(obs_of(np.array([100.0]), np.array([0.0]), p), state)
    I_a, I_i = state[0, 0], state[0, 3]
    assert I_a <= g.i_ref_max + abs(g.ki_a) * 100 * ctrl.Ts  # at most one step past the saturation value
    assert I_i <= p.valve.u_max + g.ki_i * g.i_ref_max * ctrl.Ts
    assert act[0, 0] == pytest.approx(1.0)
    # and it leaves saturation soon after the error reverses: I_i has only ~u_max to unwind, at
    # ki_i Ts |e_i| = 1e5 * 5e-4 * 1e-3 = 0.05 V a step (without anti-windup: 2 A of I_a, about 2e4 steps)
    steps = 0
    while act[0, 0] >= 1.0 and steps < 400:
        act, state = ctrl.predict(obs_of(np.array([-100.0]), np.array([0.0]), p), state)
        steps += 1
    assert steps < 250


def test_frequency_response_matches_the_discrete_law(p: TurningParams) -> None:
    """C(e^{jwTs}) from the state space against the response of the time-domain law to a sampled sinusoid."""
    g = PIDGains(kp_a=-1e-5, ki_a=-1e-2, kd_a=3e-8, kp_i=100.0, ki_i=0.0, i_ref_max=1e9)
    ctrl = CascadePID(p.replace(valve=p.valve.replace(u_max=1e9)), g)
    Ts, f = ctrl.Ts, 147.0
    w = 2 * np.pi * f
    n = 20000
    k = np.arange(n)
    a = np.cos(w * k * Ts)
    u = np.array(reference_law(a, np.zeros(n), g, Ts, 1e9)) * 1e9
    # steady-state phasor of the discrete output (the ZOH factor is not in the samples)
    tail = slice(n // 2, n)
    ph = 2 * np.mean(u[tail] * np.exp(-1j * w * k[tail] * Ts))
    Ca, _ = ctrl.frequency_response(np.array([w]))
    zoh = (1 - np.exp(-1j * w * Ts)) / (1j * w * Ts)
    assert abs(Ca[0] / zoh - ph) < 2e-3 * abs(ph)


def test_closed_loop_with_zero_gains_is_passive(p: TurningParams) -> None:
    ctrl = CascadePID(p, PIDGains(kp_a=0.0, kp_i=0.0))
    w = 2 * np.pi * np.array([50.0, 147.0, 175.0, 900.0])
    np.testing.assert_allclose(stability.frf(p, w, controller=ctrl), stability.frf(p, w), rtol=1e-9)
    assert stability.b_lim(p, 1500.0, controller=ctrl) == pytest.approx(stability.b_lim(p, 1500.0), rel=1e-9)


@pytest.mark.parametrize("rpm", [1300.0, 1500.0, 1900.0])
def test_analytic_pid_boundary_matches_simulation(p: TurningParams, rpm: float) -> None:
    """The closed-loop lobes (sampled controller, emulation) against the simulator: decay at 0.95, growth at 1.05
    of the analytic boundary (the issue asks for agreement within 5 %)."""
    q = p.replace(
        cut=p.cut.replace(rpm=rpm),
        sensor=p.sensor.replace(acc_noise=0.0, current_noise=0.0),
        sim=p.sim.replace(episode_s=3.0),
    )
    ctrl = CascadePID(q, PIDGains(kp_a=-1e-5, kd_a=3e-8, ki_a=-1e-2, kp_i=100.0))
    b = stability.b_lim(q, rpm, controller=ctrl)
    assert b > 1.5 * stability.b_lim(q, rpm)  # the controller does raise the limit
    conds = [q.replace(cut=q.cut.replace(b0=f * b)) for f in (0.95, 1.05)]
    rec = run_lockstep(ctrl, conds, [0, 0], {"start": "steady", "perturbation": 1e-6})
    sigma = stability.growth_rate(rec["vibration"] ** 2, q.sim.dt_control, skip=1.0)
    assert sigma[0] < 0.0 < sigma[1]


def test_unstable_loop_is_rejected(p: TurningParams) -> None:
    ctrl = CascadePID(p, PIDGains(kp_a=0.0, kp_i=5000.0))  # beyond the discrete limit of the current loop
    assert np.max(np.abs(stability.closed_loop_poles(p, ctrl))) > 1.0
    with pytest.raises(ValueError, match="unstable"):
        stability.b_lim(p, 1500.0, controller=ctrl)


def test_default_gains_load_and_bad_gains(p: TurningParams) -> None:
    ctrl = CascadePID()
    assert isinstance(ctrl.gains, PIDGains)
    with pytest.raises(ValueError, match=r"gains\.tf_a"):
        PIDGains(tf_a=0.0)
    with pytest.raises(ValueError, match=r"gains\.kp_a"):
        PIDGains(kp_a=float("nan"))
    with pytest.raises(ValueError, match="observation"):
        ctrl.predict(np.zeros((2,)).reshape(1, 2)[:, :1])


def test_gains_round_trip(tmp_path: object, p: TurningParams) -> None:
    import pathlib

    path = pathlib.Path(str(tmp_path)) / "g.json"
    GAINS.save(path, {"note": "test"})
    assert PIDGains.load(path) == GAINS


def test_default_condition_pid_cuts_without_chatter() -> None:
    p = lathe_env.default_params()
    ctrl = CascadePID(p)
    rec = run_lockstep(ctrl, [p], [0], {"start": "entry"})
    v = rec["vibration"][:, 0]
    half = v[v.size // 2 :]
    assert rec["in_cut"].all()
    assert np.sqrt(np.mean(half**2)) < 0.5e-6  # passive: about 10 um; what is left is the sensor-noise floor
    assert stability.b_lim(p, p.cut.rpm, controller=ctrl) > 1.2 * p.cut.b0  # and the cut is linearly stable
