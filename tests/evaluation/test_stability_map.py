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


def test_the_boundary_lies_between_the_last_stable_and_the_first_unstable_depth() -> None:
    """Interpolated to the growth rate's zero only where it changes sign; a point stable by settling (positive
    growth, a small limit cycle) or two negative rates give the midpoint, never a depth outside the bracket (the
    old rule extrapolated a 1 um-kick map of a SAC model to a negative boundary, gain -1.21)."""
    import numpy as np

    from lathe_env.evaluation import StabilityMap

    b0 = np.array([1.0, 2.0, 3.0])
    cases = {  # growth at (1, 2, 3) x 1e-4 m, stable flags -> boundary
        "sign change": ([-2.0, -1.0, 1.0], [True, True, False], 2.5),
        "settled, both positive": ([0.5, 5.0, 10.0], [True, True, False], 2.5),
        "both negative": ([-3.0, -2.0, -1.0], [True, True, False], 2.5),
    }
    for name, (growth, stable, want) in cases.items():
        m = StabilityMap(
            rpm=np.array([1500.0]),
            b0=b0 * 1e-4,
            growth=np.array(growth)[:, None],
            left_cut=np.zeros((3, 1), dtype=bool),
            f_dominant=np.zeros((3, 1)),
            stable=np.array(stable)[:, None],
        )
        assert m.boundary()[0] == pytest.approx(want * 1e-4), name
