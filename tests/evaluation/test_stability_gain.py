"""The simulated stability gain per start (kicks of several sizes and tool entry): the passive machine and a
linear controller against the analytic lobes (the same from every start), and a saturating controller whose
gain falls with the size of the kick."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import lathe_env
from agents.pid import CascadePID
from lathe_env.analysis.frequency import b_lim
from lathe_env.evaluation import PassivePolicy, stability_gain

P0 = lathe_env.default_params(0)
RPM = np.array([1200.0, 1600.0, 2000.0])
STARTS = [1e-6, 1e-5, 5e-5, "entry"]


class ClippedPID:
    """The PID with its voltage clipped at ``volts`` [V]: a controller that saturates on large vibration."""

    def __init__(self, volts: float) -> None:
        self.pid = CascadePID(P0)
        self.lim = volts / P0.valve.u_max

    def predict(self, obs: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True) -> Any:
        a, state = self.pid.predict(obs, state, episode_start, deterministic)
        return np.clip(a, -self.lim, self.lim), state


def test_passive_gain_is_one_from_every_start() -> None:
    g = stability_gain(PassivePolicy(), P0, RPM)
    assert list(g.by_start) == STARTS
    for start, gain in g.by_start.items():
        assert gain == pytest.approx(1.0, abs=0.03), start
        np.testing.assert_allclose(g.boundary[start], g.passive, rtol=0.05)
    assert g.worst == min(g.by_start.values())


def test_a_linear_controller_has_its_analytic_gain_from_every_start() -> None:
    pid = CascadePID(P0)
    analytic = float(np.min(b_lim(P0, RPM, controller=pid)) / np.min(b_lim(P0, RPM)))
    g = stability_gain(pid, P0, RPM)
    for start, gain in g.by_start.items():
        assert gain == pytest.approx(analytic, rel=0.03), start


def test_a_saturating_controller_loses_its_gain_on_large_kicks() -> None:
    """Clipped at 5 mV (the PID's RMS on v0 is 3 mV): linear for a 1 um kick, saturated by a 50 um one (measured:
    1.60, 1.24, 1.00 and 1.21 from entry over 1200-2000 rpm)."""
    linear = float(np.min(b_lim(P0, RPM, controller=CascadePID(P0))) / np.min(b_lim(P0, RPM)))
    g = stability_gain(ClippedPID(0.005), P0, RPM)
    assert g.by_start[1e-6] == pytest.approx(linear, rel=0.03)
    assert g.by_start[5e-5] < 0.8 * g.by_start[1e-6]
    assert g.worst == g.by_start[5e-5] < g.by_start[1e-5] < g.by_start[1e-6]
    assert "worst" in g.summary()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"rpm_grid": []}, "rpm_grid"),
        ({"amplitudes": (-1e-6,)}, "amplitudes"),
        ({"amplitudes": (), "include_entry": False}, "no start"),
    ],
)
def test_bad_arguments_are_refused(kwargs: dict[str, Any], message: str) -> None:
    args: dict[str, Any] = {"rpm_grid": RPM, **kwargs}
    with pytest.raises(ValueError, match=message):
        stability_gain(PassivePolicy(), P0, **args)
