"""The analysis on the realistic rig (version 1): the plant's linear part with the accelerometer's filter, the
controller's latency, and linear controllers that name the plant outputs they read.

The test controller is a velocity feedback on the filtered acceleration with a proportional current loop
(optionally centring the stroke), written here so that it does not depend on ``agents.pid``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.typing import NDArray

import lathe_env
from lathe_env import stability
from lathe_env.evaluation.metrics import growth_rate
from lathe_env.params import TurningParams
from lathe_env.plant import OUT, TurningCore
from lathe_env.plant.turning import I_COIL
from lathe_env.statespace import StateSpace

#: The feedback gains scale with the inverse of the flow gain (the same force per measured signal): 1 A/(m/s) of
#: velocity gain (about 50 x the tuned v0 PID's ``-ki_a``, 0.0216) on a valve of 1.1e-5 m^3/s, rescaled to v1's.
GAIN_SCALE = 1.1e-5 / lathe_env.default_params(1).hydraulic.K_q
#: Velocity gain [A/(m/s)]; current-loop gain [V/A] about half the v0 PID's ``kp_i`` (97).
K_V, KP_I = 1.0 * GAIN_SCALE, 50.0


def v1_linear() -> TurningParams:
    """The realistic rig with the valve's input stage linear (no threshold, play or null bias); latency 1."""
    p = lathe_env.default_params(version=1)
    return p.replace(valve=p.valve.replace(threshold=0.0, hysteresis=0.0, null_bias=0.0))


def at(p: TurningParams, rpm: float, latency: int | None = None) -> TurningParams:
    sim = p.sim if latency is None else p.sim.replace(latency_steps=latency)
    return p.replace(cut=p.cut.replace(rpm=rpm), sim=sim)


def sampled_response(ss: StateSpace, omega: NDArray[np.float64]) -> tuple[NDArray[np.complex128], ...]:
    """``C (z I - A)^-1 B + D`` at ``z = e^{j omega Ts}`` times the zero-order hold, one array per input."""
    w = np.atleast_1d(np.asarray(omega, dtype=float))
    z = np.exp(1j * w * ss.dt)
    n = ss.n_states
    X = np.linalg.solve(z[:, None, None] * np.eye(n) - ss.A, np.broadcast_to(ss.B, (w.size, *ss.B.shape)))
    C = np.einsum("j,wjk->wk", ss.C[0], X) + ss.D[0]
    zoh = (1 - np.exp(-1j * w * ss.dt)) / (1j * w * ss.dt)
    return tuple(C[:, k] * zoh for k in range(C.shape[1]))


class VelocityFeedback:
    """``v[k+1] = lam v[k] + Ts a[k]`` (leaky integral of the acceleration, corner ``f_leak``),
    ``i_ref = k_v v[k+1]``, ``u = kp_i (i_ref - i) - kp_i k_st stroke`` [V]; reads ``(acc, "i")`` or, with a
    stroke gain ``k_st`` [A/m], ``(acc, "i", "stroke")``."""

    def __init__(
        self, p: TurningParams, k_v: float = K_V, kp_i: float = KP_I, k_st: float = 0.0, acc: str = "a_meas"
    ) -> None:
        Ts = p.sim.dt_control
        lam = math.exp(-2 * math.pi * 5.0 * Ts)
        g = kp_i * k_v
        B, D = np.array([[Ts, 0.0]]), np.array([[g * Ts, -kp_i]])
        inputs: tuple[str, ...] = (acc, "i")
        if k_st:
            B, D, inputs = np.array([[Ts, 0.0, 0.0]]), np.array([[g * Ts, -kp_i, -kp_i * k_st]]), (*inputs, "stroke")
        self.ss = StateSpace(np.array([[lam]]), B, np.array([[g * lam]]), D, Ts, inputs=inputs, outputs=("u",))

    def discrete_state_space(self) -> StateSpace:
        return self.ss

    def frequency_response(self, omega: NDArray[np.float64]) -> tuple[NDArray[np.complex128], ...]:
        return sampled_response(self.ss, omega)


class DelayLine:
    """``inner`` followed by an ``L``-sample delay line of its voltage, inside the controller."""

    def __init__(self, inner: VelocityFeedback, L: int) -> None:
        s = inner.ss
        nc, m = s.n_states, s.B.shape[1]
        N = nc + L
        A, B, C, D = np.zeros((N, N)), np.zeros((N, m)), np.zeros((1, N)), np.zeros((1, m))
        A[:nc, :nc], B[:nc] = s.A, s.B
        A[nc : N - 1, nc + 1 : N] = np.eye(L - 1)  # the queue, oldest first
        A[N - 1, :nc], B[N - 1] = s.C[0], s.D[0]  # the new command joins it
        C[0, nc] = 1.0  # the oldest leaves
        self.ss = StateSpace(A, B, C, D, s.dt, inputs=s.inputs, outputs=("u",))

    def discrete_state_space(self) -> StateSpace:
        return self.ss

    def frequency_response(self, omega: NDArray[np.float64]) -> tuple[NDArray[np.complex128], ...]:
        return sampled_response(self.ss, omega)


def simulated_growth(
    p: TurningParams, ctrl: VelocityFeedback, b0: NDArray[np.float64], duration: float = 3.0
) -> NDArray[np.float64]:
    """Growth rate [1/s] of the vibration at each width of cut ``b0`` [m], the controller in the loop of a
    :class:`TurningCore` (one batch; from steady cutting with 1 um of displacement; no sensor noise)."""
    plist = [p.replace(cut=p.cut.replace(b0=float(b))) for b in b0]
    n = len(plist)
    core = TurningCore(n, plist, parallel=False)
    for e in range(n):
        core.reset(e, "steady", 1e-6)
    ss = ctrl.discrete_state_space()
    assert ss.inputs == ("a_meas", "i")
    xc = np.zeros((n, ss.n_states))
    a = np.array([core.probe("a_meas", e) for e in range(n)])
    steps = round(duration / p.sim.dt_control)
    msv = np.zeros((steps, n))
    for k in range(steps):
        y = np.column_stack([a, core.x[:, I_COIL]])
        u = xc @ ss.C[0] + y @ ss.D[0]
        xc = xc @ ss.A.T + y @ ss.B.T
        out = core.step(u)
        a = out[:, OUT.ACC_MEAS].copy()
        msv[k] = out[:, OUT.MSV]
        # linear all along: in the cut, no limit reached
        assert np.all(out[:, OUT.IN_CUT] == 1.0)
        assert not np.any(out[:, [OUT.SPOOL_SAT, OUT.PRESSURE_SAT, OUT.AT_END_STOP]])
        assert np.all(np.abs(u) < p.valve.u_max)
    return growth_rate(msv, p.sim.dt_control)


def test_passive_analysis_is_the_same_on_v1_and_v0() -> None:
    """The filter does not touch d and the valve is closed: frf, lobes and semi-discretisation of the same
    machine agree to rounding (v1's valve stage, its flow gain and its latency do not matter passively). v1's
    plant has 16 states (the filter and the bar's second mode, absent here: an undriven filler) against v0's 12, so
    its eigen-decomposition rounds differently: 1.5e-9 at the static end."""
    p0, p1 = lathe_env.default_params(0), lathe_env.default_params(1)
    assert p1.sim.latency_steps == 1
    w = 2 * np.pi * np.array([0.0, 10.0, 100.0, 147.0, 175.0, 600.0, 949.0, 1125.0, 2500.0])
    np.testing.assert_allclose(stability.frf(p1, w), stability.frf(p0, w), rtol=1e-8)
    rpm = np.linspace(1200.0, 2000.0, 81)
    l0, l1 = stability.lobes(p0, rpm), stability.lobes(p1, rpm)
    np.testing.assert_allclose(l1.b_lim, l0.b_lim, rtol=1e-8)
    np.testing.assert_allclose(l1.f_chatter, l0.f_chatter, rtol=1e-8)
    np.testing.assert_array_equal(l1.lobe, l0.lobe)
    assert stability.b_lim(p1, 1500.0) == pytest.approx(0.1882e-3, rel=1e-3)
    sd0 = stability.sd_b_lim(p0, 1500.0, steps_per_delay=160)
    assert stability.sd_b_lim(p1, 1500.0, steps_per_delay=160) == pytest.approx(sd0, rel=1e-8)


@pytest.mark.parametrize(("rpm", "latency"), [(1300.0, 1), (1500.0, 1), (1500.0, 2)])
def test_simulated_onset_matches_the_analytic_boundary(rpm: float, latency: int) -> None:
    """A linear controller on a_meas and i on the linear v1 rig: the simulated chatter onset (the zero of the
    growth rate, bracketed on a grid of b0 in one batch) within 2 % of the frequency-domain b_lim with the
    filter and the latency (measured: +0.6 %, +0.7 %, +0.6 %)."""
    p = at(v1_linear(), rpm, latency)
    ctrl = VelocityFeedback(p)
    b = float(stability.b_lim(p, rpm, controller=ctrl))
    if latency == 1:
        assert b > 1.4 * float(stability.b_lim(p, rpm))  # the controller does raise the limit
    ratios = np.linspace(0.96, 1.06, 11)
    sigma = simulated_growth(p, ctrl, b * ratios)
    assert sigma[0] < 0.0 < sigma[-1]
    i = int(np.flatnonzero(sigma > 0)[0])
    assert np.all(sigma[:i] < 0) and np.all(sigma[i:] > 0)  # one crossing
    onset = ratios[i - 1] + (ratios[i] - ratios[i - 1]) * sigma[i - 1] / (sigma[i - 1] - sigma[i])
    assert onset == pytest.approx(1.0, abs=0.02)


@pytest.mark.parametrize(("version", "L"), [(1, 1), (1, 2), (0, 2)])
def test_latency_is_an_exact_delay_of_the_command(version: int, L: int) -> None:
    """The rig's latency of L samples gives the same closed loop as an L-sample delay line inside the
    controller: poles, closed-loop FRF and the semi-discretised map, on either rig."""
    base = v1_linear() if version == 1 else lathe_env.default_params(0)
    p = at(base, 1300.0, L)
    p_none = at(base, 1300.0, 0)
    inner = VelocityFeedback(p, k_v=K_V if version == 1 else 0.02, acc="a_meas" if version == 1 else "a_w")
    delayed = DelayLine(inner, L)
    np.testing.assert_allclose(
        np.sort_complex(stability.closed_loop_poles(p, inner)),
        np.sort_complex(stability.closed_loop_poles(p_none, delayed)),
        atol=1e-10,
    )
    w = 2 * np.pi * np.array([50.0, 147.0, 175.0, 600.0, 949.0])
    np.testing.assert_allclose(
        stability.closed_loop_frf(p, w, inner), stability.closed_loop_frf(p_none, w, delayed), rtol=1e-10
    )
    b0 = 0.15e-3
    rho = stability.sd_spectral_radius(p, b0, inner, steps_per_delay=160)
    assert rho == pytest.approx(stability.sd_spectral_radius(p_none, b0, delayed, steps_per_delay=160), rel=1e-10)


@pytest.mark.parametrize(("L", "k_st"), [(1, 0.0), (2, 0.0), (1, 35.0)])
def test_semidiscretisation_and_frequency_method_agree_with_latency(L: int, k_st: float) -> None:
    """With the filter, the latency and (last case) a stroke feedback that the eliminator's position then takes
    part in: within 2 % at 320 steps per delay (measured at 1300 rpm: +1.0 %, +0.5 %, +1.0 %)."""
    p = at(v1_linear(), 1300.0, L)
    ctrl = VelocityFeedback(p, k_st=k_st * GAIN_SCALE)
    if k_st:
        # the stroke feedback pulls the eliminator's free drift (z = 1) inside the unit circle
        assert np.max(np.abs(stability.closed_loop_poles(p, ctrl))) < 0.999
    b = float(stability.b_lim(p, 1300.0, controller=ctrl))
    sd = stability.sd_b_lim(p, 1300.0, controller=ctrl, steps_per_delay=320, bracket=(0.95 * b, 1.05 * b), tol=1e-3)
    assert sd == pytest.approx(b, rel=0.02)


def test_latency_lowers_the_controlled_limit() -> None:
    """Each sample of latency is phase lag of the damping force: the boundary at 1300 and 1500 rpm and the
    lowest boundary at the chatter mode, ``-1 / (2 k_s min Re G)`` over 100-250 Hz, fall with L = 0, 1, 2."""
    p = v1_linear()
    ctrl = VelocityFeedback(p)
    w = 2 * np.pi * np.linspace(100.0, 250.0, 1501)
    floor, at_speed = [], []
    for L in (0, 1, 2):
        q = at(p, 1500.0, L)
        floor.append(-1.0 / (2 * q.cut.k_s * float(np.min(stability.closed_loop_frf(q, w, ctrl).real))))
        at_speed.append(np.asarray(stability.b_lim(q, np.array([1300.0, 1500.0]), controller=ctrl)))
    assert floor[0] > floor[1] > floor[2]
    assert np.all(at_speed[0] > at_speed[1]) and np.all(at_speed[1] > at_speed[2])


def test_controller_inputs_are_checked() -> None:
    p = v1_linear()
    ctrl = VelocityFeedback(p, acc="a_accel")  # not an output of the plant
    with pytest.raises(ValueError, match="a_accel"):
        stability.closed_loop_poles(p, ctrl)
    slow = VelocityFeedback(p.replace(sim=p.sim.replace(control_hz=1000.0)))  # samples at 1 kHz, latency of 2 kHz
    with pytest.raises(ValueError, match="latency"):
        stability.closed_loop_frf(p, np.array([900.0]), slow)

    class Short(VelocityFeedback):
        def frequency_response(self, omega: NDArray[np.float64]) -> tuple[NDArray[np.complex128], ...]:
            return super().frequency_response(omega)[:1]

    with pytest.raises(ValueError, match="inputs"):
        stability.closed_loop_frf(p, np.array([900.0]), Short(p))
