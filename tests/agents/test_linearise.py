"""A trained policy's tangent law (agents.linearise): the Jacobian against the policy itself, the state space
against the polynomials, the closed loop against the analysis's own controllers."""

from __future__ import annotations

import copy
import dataclasses
from pathlib import Path

import numpy as np
import pytest

from agents.linearise import LinearisedPolicy, LinearisedResidual, base_law, linearise, steady_state
from agents.policy_files import load_policy
from lathe_env import default_params
from lathe_env.analysis.frequency import b_lim
from lathe_env.envs.batch import ACC_SCALE

ROOT = Path(__file__).resolve().parents[2]
SAC_V0 = ROOT / "models" / "sac_TurningRandom-v0_seed0.zip"


@pytest.fixture(scope="module")
def sac() -> tuple[object, LinearisedPolicy]:
    pol = load_policy(SAC_V0)
    return pol, linearise(pol)


def test_the_law_predicts_the_policy_for_small_changes_of_its_inputs(sac: tuple[object, LinearisedPolicy]) -> None:
    """``pi(o* + delta) - pi(o*)`` against the tangent law applied to the same inputs, in volts: first order, so
    the error falls with the size of the change (a wrong scale or channel order misses by the whole value)."""
    pol, lin = sac
    p = default_params(0)
    H = lin.history
    rng = np.random.default_rng(0)
    o0 = lin.operating_point
    u_a = pol.env_config.action_volts
    base = float(pol.predict(o0[None, :], deterministic=True)[0].ravel()[0]) * u_a
    sd = np.sqrt(np.asarray(pol.normalization["var"]))  # the spread the network saw in training
    scales = np.tile([ACC_SCALE, p.valve.u_max / p.valve.R], H)  # raw observation = physical value / scale
    direction = sd * rng.standard_normal(2 * H)
    errs = []
    for size in (0.01, 0.003, 0.001):  # fractions of that spread (all 32 entries at once)
        d_obs = size * direction
        u = float(pol.predict((o0 + d_obs)[None, :], deterministic=True)[0].ravel()[0]) * u_a - base
        y = (d_obs * scales).reshape(H, 2).T  # (input, lag) in m/s^2 and A
        u_lin = float(np.sum(lin.b * y))
        errs.append(abs(u - u_lin) / abs(u_lin))
    assert errs[-1] < 0.01, errs
    assert errs[-1] < errs[0] / 3, errs  # first order: the error shrinks with the change


def test_the_state_space_is_the_polynomial_law() -> None:
    """:meth:`discrete_state_space` at ``z = e^{j w Ts}`` with the hold equals :meth:`frequency_response` (a law
    with action feedback, as on v1, where the observation holds the actions sent)."""
    rng = np.random.default_rng(1)
    H = 6
    lin = LinearisedPolicy(
        name="t",
        inputs=("a_meas", "i", "stroke"),
        b=rng.standard_normal((3, H)),
        f=0.1 * rng.standard_normal(H),
        Ts=5e-4,
        operating_point=np.zeros(4 * H),
    )
    w = 2 * np.pi * np.array([1.0, 37.0, 150.0, 610.0])
    ss = lin.discrete_state_space()
    z = np.exp(1j * w * ss.dt)
    X = np.linalg.solve(
        z[:, None, None] * np.eye(ss.n_states) - ss.A, np.broadcast_to(ss.B, (w.size, *ss.B.shape)).astype(complex)
    )
    C = np.einsum("j,wjk->wk", ss.C[0], X) + ss.D[0]
    zoh = (1 - np.exp(-1j * w * ss.dt)) / (1j * w * ss.dt)
    for m, Cm in enumerate(lin.frequency_response(w)):
        np.testing.assert_allclose(C[:, m] * zoh, Cm, rtol=1e-10)
    # and the time domain: the impulse response of the state space is the recursion of the law
    n = 15
    x = np.zeros(ss.n_states)
    u_ss = []
    u_rec: list[float] = []
    for k in range(n):
        yk = np.array([1.0 if k == 0 else 0.0, 0.0, 0.0])
        u_ss.append(float(ss.C[0] @ x + ss.D[0] @ yk))
        x = ss.A @ x + ss.B @ yk
        past = sum(lin.f[j] * u_rec[k - 1 - j] for j in range(H) if k - 1 - j >= 0)
        u_rec.append((lin.b[0, k] if k < H else 0.0) + past)
    np.testing.assert_allclose(u_ss, u_rec, rtol=1e-12, atol=1e-14)


def test_the_shipped_sac_law_stabilises_beyond_the_passive_limit(sac: tuple[object, LinearisedPolicy]) -> None:
    """The tangent law of the shipped SAC, analysed as a linear controller, raises the stability limit at the
    default speed (the simulated gain of this model is 1.4-1.6, issue 14's table)."""
    _, lin = sac
    p = default_params(0)
    rpm = p.cut.rpm
    assert b_lim(p, rpm, controller=lin) > 1.2 * b_lim(p, rpm)


def test_refusals() -> None:
    res = load_policy(RESIDUAL_V1)
    p = default_params(1)
    with pytest.raises(ValueError, match="base's nominal machine"):  # its LQG was designed for another machine
        linearise(res, p.replace(mech=p.mech.replace(k_b=1.2 * p.mech.k_b)))
    pol = load_policy(SAC_V0)
    with pytest.raises(ValueError, match="operating point of shape"):
        linearise(pol, operating=np.zeros(3))


RESIDUAL_V1 = ROOT / "models" / "residual_lqg" / "td3_TurningRandom-v1_seed0.zip"


def _random_tangent(rng: np.random.Generator, H: int, Ts: float) -> LinearisedPolicy:
    return LinearisedPolicy(
        name="t", inputs=("a_meas", "i", "stroke"), b=1e-3 * rng.standard_normal((3, H)),
        f=0.05 * rng.standard_normal(H), Ts=Ts, operating_point=np.zeros(4 * H),
    )  # fmt: skip


def test_a_residual_whose_network_is_silent_is_its_base() -> None:
    """With the network's terms zero the combined law is the base's own: the LQG's (whose filter, fed the voltage
    sent, closes its own loop) and the PID's, at every frequency."""
    from agents.pid import CascadePID
    from agents.residual import ResidualController

    p = default_params(1)
    w = 2 * np.pi * np.geomspace(5.0, 999.0, 40)
    for base in ("lqg", "pid"):
        res = ResidualController(0.05, base, 1)
        lin = LinearisedResidual("r", base_law(res, p), _random_tangent(np.random.default_rng(0), 8, p.sim.dt_control))
        silent = LinearisedResidual(
            "r", lin.base, dataclasses.replace(lin.residual, b=0 * lin.residual.b, f=0 * lin.residual.f)
        )
        own = (res.controller.design_for(p.cut.rpm, p.cut.b0) if base == "lqg" else CascadePID(p)).frequency_response(w)
        # two routes: the LQG's own law closes its filter's loop in the state space; the residual's opens it and
        # closes it by the division 1 / (1 - Q), through the eigenvectors of the filter with its delay line
        # (ill-conditioned): they agree to 1e-7
        for got, want in zip(silent.frequency_response(w), own, strict=True):
            np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-12 * float(np.max(np.abs(want))))
        assert not np.allclose(lin.frequency_response(w)[0], own[0])  # and the network's terms do change it


def test_the_residual_state_space_is_its_recursion() -> None:
    """The combined state space against the law run as written: the LQG's filter fed the sum sent,
    ``u_s[k] = u_lqg[k] + sum_j b_mj y_m[k-j] + sum_j f_j u_s[k-1-j]``, over 80 steps of random sensor signals;
    and its frequency response against the state space's transfer."""
    from agents.residual import ResidualController

    p = default_params(1)
    rng = np.random.default_rng(3)
    H = 6
    tan = _random_tangent(rng, H, p.sim.dt_control)
    res = ResidualController(0.05, "lqg", 1)
    d = res.controller.design_for(p.cut.rpm, p.cut.b0)
    FA1, FM, KA1, KM = d.fused()
    ss = LinearisedResidual("r", base_law(res, p), tan).discrete_state_space()
    n = 80
    y = rng.standard_normal((n, 3)) * np.array([1.0, 1e-3, 1e-6])  # m/s^2, A, m
    zp = np.zeros(FA1.shape[0])
    x = np.zeros(ss.n_states)
    u_rec: list[float] = []
    u_ss: list[float] = []
    for k in range(n):
        u_lqg = -(KA1 @ zp + KM @ y[k])
        r = sum(tan.b[:, j] @ y[k - j] for j in range(H) if k - j >= 0)
        r += sum(tan.f[j] * u_rec[k - 1 - j] for j in range(H) if k - 1 - j >= 0)
        u_rec.append(float(u_lqg + r))
        zp = FA1 @ zp + FM @ y[k] + d.G * u_rec[-1]
        u_ss.append(float(ss.C[0] @ x + ss.D[0] @ y[k]))
        x = ss.A @ x + ss.B @ y[k]
    np.testing.assert_allclose(u_ss, u_rec, rtol=1e-9, atol=1e-12 * max(map(abs, u_rec)))
    # and frequency_response (the base's transfer functions and the network's polynomials) is that state space
    w = 2 * np.pi * np.geomspace(5.0, 999.0, 60)
    zoh = (1 - np.exp(-1j * w * ss.dt)) / (1j * w * ss.dt)
    T = ss.transfer(np.exp(1j * w * ss.dt))[:, 0, :]
    for m, Cm in enumerate(LinearisedResidual("r", base_law(res, p), tan).frequency_response(w)):
        np.testing.assert_allclose(Cm, T[:, m] * zoh, rtol=1e-6)


def test_the_residual_law_predicts_the_shipped_residual_for_small_signals() -> None:
    """The shipped TD3 residual on the LQG, run as the benchmark runs it (:class:`agents.policy_files.SB3Policy`:
    the LQG's filter, the network, the sum, the filter told the sum), from its steady state at the default cut and
    fed small sensor changes for 15 steps (the observation's action entries its own sums): its voltage changes
    against the combined law's, in volts, at three sizes of the change; the LQG's law alone misses by the
    network's share of the output."""
    from lathe_env.envs.batch import STROKE_SCALE

    pol = load_policy(RESIDUAL_V1)
    p = default_params(1)
    lin = linearise(pol, p)
    assert isinstance(lin, LinearisedResidual)
    ss = lin.discrete_state_space()
    o_star, state0 = steady_state(pol, p, pol.env_config)  # type: ignore[attr-defined]
    u_max, H = p.valve.u_max, lin.history
    scales = np.array([ACC_SCALE, u_max / p.valve.R, STROKE_SCALE])
    sd = np.sqrt(np.asarray(pol.normalization["var"]))[:3]  # type: ignore[attr-defined]  # the training's spread
    rng = np.random.default_rng(5)
    n = 15
    direction = rng.standard_normal((n, 3)) * sd * scales  # physical units

    def run(y: np.ndarray) -> np.ndarray:
        """The policy's voltages [V] with sensor changes ``y`` and its own sums in the action entries."""
        state = copy.deepcopy(state0)
        u: list[float] = []
        for k in range(n):
            obs = o_star.copy()
            for j in range(H):
                if k - j >= 0:
                    obs[4 * j : 4 * j + 3] += y[k - j] / scales
                if k - 1 - j >= 0:
                    obs[4 * j + 3] = u[k - 1 - j] / u_max
            act, state = pol.predict(obs[None, :], state=state, episode_start=np.zeros(1, bool), deterministic=True)  # type: ignore[attr-defined]
            u.append(float(np.asarray(act).ravel()[0]) * u_max)
        return np.array(u)

    nominal = run(np.zeros((n, 3)))  # the unperturbed continuation: the reference of the changes
    silent = LinearisedResidual(
        "lqg", lin.base, dataclasses.replace(lin.residual, b=0 * lin.residual.b, f=0 * lin.residual.f)
    ).discrete_state_space()

    def law(sys: object, y: np.ndarray) -> np.ndarray:
        x = np.zeros(sys.n_states)  # type: ignore[attr-defined]
        u = np.zeros(n)
        for k in range(n):
            u[k] = sys.C[0] @ x + sys.D[0] @ y[k]  # type: ignore[attr-defined]
            x = sys.A @ x + sys.B @ y[k]  # type: ignore[attr-defined]
        return u

    errs, errs_lqg = [], []
    for size in (0.03, 0.01, 0.003):
        y = size * direction
        du = run(y) - nominal
        u_lin = law(ss, y)
        errs.append(float(np.max(np.abs(du - u_lin)) / np.max(np.abs(u_lin))))
        errs_lqg.append(float(np.max(np.abs(du - law(silent, y))) / np.max(np.abs(u_lin))))
    # the policy's own continuation drifts (the LQG's memory and the valve's dead band still hunt at 2 s), so the
    # network's Jacobian along the way differs from its tangent at o* by about 1 % over 15 steps, at every size
    # of the change: linear in it
    assert max(errs) < 0.02, errs
    assert min(errs_lqg) > 5 * max(errs), (errs, errs_lqg)  # the network adds 7 % here; the law must hold it
