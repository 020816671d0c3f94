"""Semi-discretisation (Insperger and Stepan), the second, independent linear method: against the delayed
Mathieu equation, the 1-DOF reference figures, and the frequency-domain lobes (passive and with the PID)."""

from __future__ import annotations

import numpy as np
import pytest

from agents.pid import CascadePID
from lathe_env import stability
from lathe_env.params import TurningParams

SPEEDS = [1300.0, 1500.0, 1900.0]


def test_delayed_mathieu_reference() -> None:
    """x'' + a1 x' + (delta + eps cos t) x = b x(t - 2 pi), delta = 3, eps = 2, b = -0.15, a1 = 0.1: the
    converged spectral radius of the one-period map is about 0.5120."""
    d, e, b, a1 = 3.0, 2.0, -0.15, 0.1

    def A(t: float) -> np.ndarray:
        return np.array([[0.0, 1.0], [-(d + e * np.cos(t)), -a1]])

    def B(t: float) -> np.ndarray:
        return np.array([[0.0, 0.0], [b, 0.0]])

    rho = [
        stability.spectral_radius(stability.semi_discretisation_map(A, B, 2 * np.pi, 2 * np.pi, k, 2))
        for k in (40, 80, 160)
    ]
    assert rho[-1] == pytest.approx(0.5120, abs=5e-4)
    # first-order convergence: the error halves with the step
    err = [0.5120 - r for r in rho]
    assert err[0] > err[1] > err[2] > 0
    assert 1.6 < err[0] / err[1] < 5.0


@pytest.mark.parametrize("rpm", [3000.0, 5000.0, 9500.0])
def test_one_dof_reference_convergence(p1: TurningParams, rpm: float) -> None:
    """Reference: +0.03 % to +0.3 % above the analytic boundary at 160 steps per delay, 3000-9500 rpm."""
    rel = stability.sd_b_lim(p1, rpm, steps_per_delay=160) / stability.b_lim(p1, rpm) - 1
    assert 0.0002 < rel < 0.0035


@pytest.mark.parametrize("rpm", SPEEDS)
def test_passive_methods_agree_within_1_percent(p: TurningParams, rpm: float) -> None:
    sd = stability.sd_b_lim(p, rpm)
    assert sd == pytest.approx(stability.b_lim(p, rpm), rel=0.01)


@pytest.mark.parametrize("rpm", SPEEDS)
def test_pid_methods_agree_within_2_percent(p: TurningParams, rpm: float) -> None:
    """The frequency-domain lobes treat the sampling by emulation (no aliasing); semi-discretisation has the
    sample-and-hold exactly. With the tuned PID they agree within 1.3 % (0.0, -0.2, +1.2 % at 1300, 1500, 1900
    rpm at 320 steps per delay)."""
    q = p.replace(cut=p.cut.replace(rpm=rpm))
    ctrl = CascadePID(q)
    sd = stability.sd_b_lim(q, rpm, controller=ctrl)
    assert sd == pytest.approx(stability.b_lim(q, rpm, controller=ctrl), rel=0.02)


def test_spectral_radius_crosses_one_at_the_boundary(p: TurningParams) -> None:
    b = stability.sd_b_lim(p, 1500.0)
    assert stability.sd_spectral_radius(p.replace(cut=p.cut.replace(rpm=1500.0)), 0.99 * b) < 1.0
    assert stability.sd_spectral_radius(p.replace(cut=p.cut.replace(rpm=1500.0)), 1.01 * b) > 1.0
    with pytest.raises(ValueError, match="bracket"):
        stability.sd_b_lim(p, 1500.0, bracket=(2 * b, 3 * b))
