"""The cascade PID on the realistic rig (version 1): its gains per version, its state space with the stroke
input against its law, the stroke-centring loop against its analytic offset, and the levels it commands."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import lathe_env
from agents.pid import CENTRING_RAD_S, GAINS_FILE_V1, CascadePID, PIDGains, centring_gain, default_gains
from lathe_env.envs.batch import ACC_SCALE, STROKE_SCALE
from lathe_env.evaluation import run_lockstep


def test_gains_follow_the_rig_version() -> None:
    p0, p1 = lathe_env.default_params(0), lathe_env.default_params(1)
    assert CascadePID(p0).gains == default_gains(0)
    assert CascadePID(p1).gains == default_gains(1) == PIDGains.load(GAINS_FILE_V1)
    assert default_gains(0).kp_s == 0.0  # v0's shipped gains: no stroke loop (v0 observes no stroke)
    assert default_gains(1).kp_s == pytest.approx(centring_gain(p1, default_gains(1).kp_i), rel=1e-12)


def test_state_space_reads_the_stroke_as_the_law_does() -> None:
    """The discrete state space's response to a stroke sequence equals the law's (all gains on, no saturation)."""
    p = lathe_env.default_params(1)
    p = p.replace(valve=p.valve.replace(u_max=1e9))
    g = PIDGains(kp_a=-5e-4, ki_a=-0.5, kd_a=3e-6, kp_i=100.0, ki_i=2e4, i_ref_max=1e9, kp_s=5.0)
    ctrl = CascadePID(p, g)
    ss = ctrl.discrete_state_space()
    assert ss.inputs == ("a_meas", "i", "stroke")
    rng = np.random.default_rng(1)
    n = 400
    y = np.column_stack([rng.normal(0, 30, n), rng.normal(0, 1e-3, n), rng.normal(0, 1e-4, n)])
    xc = np.zeros(ss.n_states)
    xc[ss.states.index("a_prev")] = y[0, 0]  # the law takes a[-1] = a[0] (no derivative kick at the start)
    u_ss = []
    for k in range(n):
        u_ss.append(float(ss.C[0] @ xc + ss.D[0] @ y[k]))
        xc = ss.A @ xc + ss.B @ y[k]
    # the law through predict, on v1 observations (history 1: acc, current, stroke, action)
    obs = np.column_stack([y[:, 0] / ACC_SCALE, y[:, 1] / ctrl.i_scale, y[:, 2] / STROKE_SCALE, np.zeros(n)])
    state = None
    u_law = []
    for k in range(n):
        act, state = ctrl.predict(obs[k : k + 1], state, np.array([k == 0]))
        u_law.append(float(act[0, 0]) * ctrl.u_max)
    np.testing.assert_allclose(u_law, u_ss, rtol=1e-6, atol=1e-9 * np.max(np.abs(u_ss)))
    C = ctrl.frequency_response(np.array([2 * np.pi * 10.0]))
    assert len(C) == 3


def stroke_run(bias: float, kp_s: float, seconds: float = 10.0, noise: bool = True) -> dict[str, np.ndarray]:
    p = lathe_env.default_params(1)
    p = p.replace(valve=p.valve.replace(null_bias=bias), sim=p.sim.replace(episode_s=seconds))
    if not noise:
        p = p.replace(sensor=p.sensor.replace(acc_noise=0.0, current_noise=0.0, stroke_noise=0.0))
    g = dataclasses.replace(default_gains(1), kp_s=kp_s)
    rec = run_lockstep(CascadePID(p, g), [p], [0])
    return {k: v[:, 0] if v.ndim == 2 else v for k, v in rec.items()}


@pytest.mark.slow
def test_stroke_centring_holds_the_eliminator_off_its_stops_against_a_null_bias() -> None:
    """A 2 % null bias over a 10 s cut from tool entry. Without sensor noise the centring loop holds the stroke at
    the proportional loop's offset ``bias K_q / (A_p CENTRING_RAD_S)`` (13 um), within the play of the dead
    band and the hysteresis around it (8 um). With the sensor noise the outer loop's integral of the measured
    acceleration random-walks (the accelerometer's white noise integrated), and the centring loop turns that
    current into a stroke offset too: still far from the 10 mm stops. Without the loop the eliminator drifts on."""
    p = lathe_env.default_params(1)
    kp_s = default_gains(1).kp_s
    per_current = p.hydraulic.K_q / (p.hydraulic.A_p * CENTRING_RAD_S)  # stroke per unit of current fraction [m]
    offset = 0.02 * per_current
    band = (p.valve.threshold + p.valve.hysteresis / 2) * per_current
    quiet = stroke_run(0.02, kp_s, noise=False)
    tail = quiet["stroke"][len(quiet["stroke"]) // 2 :]
    assert np.max(np.abs(tail - offset)) < band + 0.2 * offset
    on = stroke_run(0.02, kp_s)
    assert not on["at_end_stop"].any() and not on["terminated"]
    assert np.max(np.abs(on["stroke"])) < 0.05 * p.hydraulic.stroke_max
    # without the loop nothing holds the eliminator: it drifts on, and is far past the centred stroke in 2 s
    off = stroke_run(0.02, 0.0, seconds=2.0, noise=False)
    assert abs(off["stroke"][-1]) > 5 * np.max(np.abs(tail))
    assert abs(off["stroke"][-1]) > abs(off["stroke"][len(off["stroke"]) // 2]) * 1.5


def test_v1_pid_commands_a_real_valve_level_and_beats_passive() -> None:
    """At the default condition the v1 PID works at 5-50 % of rated current (RMS over the default 1 s episode from
    tool entry, as the valve's sizing rule in ``lathe_env.params.V1_K_Q`` reads it), far above the valve's
    threshold and below rated current at its peak, and its vibration is below the passive holder's."""
    p = lathe_env.default_params(1)
    pid = run_lockstep(CascadePID(p), [p], [0])
    passive = run_lockstep(CascadePID(p, PIDGains(kp_a=0.0, kp_i=0.0)), [p], [0])
    half = slice(pid["i"].shape[0] // 2, None)
    i_rms = float(np.sqrt(np.mean(pid["i"][:, 0] ** 2))) / p.valve.i_max
    assert 0.05 <= i_rms <= 0.5
    assert i_rms > 10 * p.valve.threshold
    assert np.max(np.abs(pid["i"])) < p.valve.i_max
    v_pid = float(np.sqrt(np.mean(pid["vibration"][half, 0] ** 2)))
    v_pas = float(np.sqrt(np.mean(passive["vibration"][half, 0] ** 2)))
    assert v_pid < 0.5 * v_pas
    assert np.max(np.abs(pid["P_L"])) < p.hydraulic.P_s
    assert np.max(np.abs(pid["x_v"])) < 1.0


def test_a_residual_policy_sits_on_the_pid_of_its_rig() -> None:
    """The residual wrapper and a residual model's policy read the rig version from their env, so that a v1
    residual agent acts on top of the v1 PID (which reads the v1 observation), not v0's."""
    pytest.importorskip("stable_baselines3")
    from agents.sb3 import residual_wrapper
    from lathe_env.envs.sb3 import make_sb3_vec_env

    for version in (0, 1):
        venv = make_sb3_vec_env(f"lathe_env/Turning-v{version}", n_envs=2, seed=0, env_kwargs={})
        wrapped = residual_wrapper(venv, 0.1)
        assert wrapped.law.controller.version == version
        obs = wrapped.reset()
        wrapped.step_async(np.zeros((2, 1), np.float32))
        obs, *_ = wrapped.step_wait()
        assert np.all(np.isfinite(obs))
