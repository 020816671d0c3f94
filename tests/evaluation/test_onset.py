"""The simulator's chatter onset against the analytic boundary b_lim (within 2 %)."""

from __future__ import annotations

import numpy as np
import pytest

from lathe_env import stability
from lathe_env.params import TurningParams

SPEEDS = [1300.0, 1500.0, 1900.0]


def at(p: TurningParams, rpm: float, b0: float) -> TurningParams:
    return p.replace(cut=p.cut.replace(rpm=rpm, b0=b0))


@pytest.mark.parametrize("rpm", SPEEDS)
def test_decay_below_and_growth_above_the_boundary(p: TurningParams, rpm: float) -> None:
    b = stability.b_lim(p, rpm)
    sigma = stability.simulated_growth_rate([at(p, rpm, 0.9 * b), at(p, rpm, 1.1 * b)], duration=3.0)
    assert sigma[0] < -0.2  # [1/s]: clearly decaying
    assert sigma[1] > 0.2  # clearly growing


def test_onset_within_2_percent_at_the_default_speed(p: TurningParams) -> None:
    rpm = p.cut.rpm
    b = stability.b_lim(p, rpm)
    sigma = stability.simulated_growth_rate([at(p, rpm, 0.98 * b), at(p, rpm, 1.02 * b)], duration=4.0)
    assert sigma[0] < 0.0 < sigma[1]


def test_one_dof_onset(p1: TurningParams) -> None:
    """The 1-DOF reference: 0.751 mm at 3000 rpm, simulated."""
    b = stability.b_lim(p1, 3000.0)
    assert b == pytest.approx(0.751e-3, rel=2e-3)
    sigma = stability.simulated_growth_rate([at(p1, 3000.0, 0.95 * b), at(p1, 3000.0, 1.05 * b)], duration=3.0)
    assert sigma[0] < 0.0 < sigma[1]


def test_growth_rate_estimator_on_known_signal() -> None:
    dt = 5e-4
    t = np.arange(8000) * dt
    for sigma in (-1.3, 0.0, 0.7):
        v = np.exp(sigma * t) * np.sin(2 * np.pi * 147.0 * t)
        assert stability.growth_rate(v**2, dt) == pytest.approx(sigma, abs=0.01)
    with pytest.raises(ValueError, match="windows"):
        stability.growth_rate(np.ones(10), dt)


def bisect_onset(p: TurningParams, rpm: float, lo: float, hi: float, iters: int = 8) -> float:
    """Bisection on the sign of the simulated growth rate between lo and hi (fractions of b_lim)."""
    b = stability.b_lim(p, rpm)
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        if stability.simulated_growth_rate([at(p, rpm, mid * b)], duration=5.0)[0] > 0:
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi)


@pytest.mark.slow
@pytest.mark.parametrize("rpm", SPEEDS)
def test_bisected_onset_matches_b_lim(p: TurningParams, rpm: float) -> None:
    ratio = bisect_onset(p, rpm, 0.8, 1.2)
    assert ratio == pytest.approx(1.0, abs=0.005)  # DESIGN asks for 2 %; the simulator does far better
