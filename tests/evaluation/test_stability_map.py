"""Simulated stability maps against the analytic lobes (passive and with the PID)."""

from __future__ import annotations

import numpy as np
import pytest

from agents.pid import CascadePID
from lathe_env import stability
from lathe_env.evaluation import PassivePolicy
from lathe_env.params import TurningParams


def test_passive_map_matches_analytic_lobes(p: TurningParams) -> None:
    """Every grid point farther than 5 % from the analytic boundary is classified as the theory says."""
    rpm = np.linspace(1200.0, 2000.0, 7)
    b = np.linspace(0.06e-3, 0.5e-3, 9)
    m = stability.stability_map(PassivePolicy(), p, rpm, b, duration=2.0)
    ana = stability.lobes(p, rpm).b_lim
    ratio = b[:, None] / ana[None, :]
    far = np.abs(ratio - 1) > 0.05
    assert far.sum() > 50
    np.testing.assert_array_equal(m.stable[far], (ratio < 1)[far])
    assert m.stable.any() and (~m.stable).any()
    # chatter near the mode the theory predicts
    chat = ~m.stable & ~m.left_cut
    assert np.all(np.abs(m.f_dominant[chat] - 147.0) < 15.0)


@pytest.mark.parametrize("rpm", [1300.0, 1500.0, 1900.0])
def test_pid_map_boundary_within_5_percent(p: TurningParams, rpm: float) -> None:
    ctrl = CascadePID(p)
    ana = float(stability.b_lim(p, rpm, controller=ctrl))
    b = ana * np.linspace(0.85, 1.15, 13)
    m = stability.stability_map(ctrl, p, [rpm], b, duration=2.0)
    assert m.stable[0, 0] and not m.stable[-1, 0]
    assert m.boundary()[0] == pytest.approx(ana, rel=0.05)


def test_map_rejects_empty_grid(p: TurningParams) -> None:
    with pytest.raises(ValueError, match="non-empty"):
        stability.stability_map(PassivePolicy(), p, [], [1e-4])
