"""``StateSpace.transfer``: the transfer matrix against a closed form and against direct solves, including a
system without an eigenbasis (a shift register, as a policy's observation history); ``zero_order_hold`` against
its closed form."""

from __future__ import annotations

import numpy as np

from lathe_env.statespace import StateSpace, zero_order_hold


def test_a_first_order_system_has_its_closed_form() -> None:
    """``x+ = a x + b w``, ``y = c x + d w``: ``T(z) = c b / (z - a) + d``."""
    a, b, c, d = 0.7, 2.0, -0.5, 0.3
    ss = StateSpace(np.array([[a]]), np.array([[b]]), np.array([[c]]), np.array([[d]]), dt=1e-3)
    z = np.exp(1j * np.linspace(0.01, 3.0, 7))
    np.testing.assert_allclose(ss.transfer(z)[:, 0, 0], c * b / (z - a) + d, rtol=1e-13)


def test_transfer_against_direct_solves_with_and_without_an_eigenbasis() -> None:
    """A random 12-state system with 2 inputs and 2 outputs, and a 6-step delay line (a nilpotent Jordan block:
    no eigenbasis) whose transfer is ``z^-6``."""
    rng = np.random.default_rng(0)
    n = 12
    ss = StateSpace(0.3 * rng.standard_normal((n, n)), rng.standard_normal((n, 2)), rng.standard_normal((2, n)),
                    rng.standard_normal((2, 2)), dt=1e-3)  # fmt: skip
    z = np.exp(1j * np.linspace(0.01, 3.1, 200))
    want = np.array([ss.C @ np.linalg.solve(zk * np.eye(n) - ss.A, ss.B) + ss.D for zk in z])
    np.testing.assert_allclose(ss.transfer(z), want, rtol=1e-9, atol=1e-12)
    H = 6
    A = np.diag(np.ones(H - 1), -1)  # x[j]+ = x[j-1]: a shift register
    B = np.zeros((H, 1))
    B[0] = 1.0
    C = np.zeros((1, H))
    C[0, -1] = 1.0
    delay = StateSpace(A, B, C, np.zeros((1, 1)), dt=1e-3)
    np.testing.assert_allclose(delay.transfer(z)[:, 0, 0], z**-H, rtol=1e-12)


def test_zero_order_hold_is_a_sinc_with_half_a_period_of_delay() -> None:
    """``(1 - e^{-j w T}) / (j w T) = sinc(w T / 2) e^{-j w T / 2}``: the hold's gain and its delay of ``T / 2``."""
    Ts = 5e-4
    w = np.array([0.0, 1.0, 2 * np.pi * 145.0, np.pi / Ts, 1.9 * np.pi / Ts])
    x = w * Ts / 2
    sinc = np.where(x > 0, np.sin(x) / np.where(x > 0, x, 1.0), 1.0)
    np.testing.assert_allclose(zero_order_hold(w, Ts), sinc * np.exp(-1j * x), rtol=1e-12, atol=1e-15)
