"""A trained policy's tangent law (agents.linearise): the Jacobian against the policy itself, the state space
against the polynomials, the closed loop against the analysis's own controllers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from agents.linearise import LinearisedPolicy, linearise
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
    n = 40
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
    class Fake:
        name = "f"
        residual_volts = 0.1
        env_config = load_policy(SAC_V0).env_config

    with pytest.raises(ValueError, match="residual"):
        linearise(Fake())
    pol = load_policy(SAC_V0)
    with pytest.raises(ValueError, match="operating point of shape"):
        linearise(pol, operating=np.zeros(3))
