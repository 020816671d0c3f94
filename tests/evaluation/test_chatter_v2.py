"""The chatter rule on a noisy cut (rig version 2): a stable cut's forced vibration, however large, is never chatter;
every cut beyond the analytic limit is; and the part's surface metrics mean what a machinist reads."""

from __future__ import annotations

import math

import numpy as np
import pytest

import lathe_env
from lathe_env.analysis.frequency import b_lim
from lathe_env.evaluation.protocol import EvalProtocol
from lathe_env.evaluation.rollout import PassivePolicy
from lathe_env.evaluation.scoring import evaluate
from lathe_env.evaluation.surface import kinematic_ra, surface_metrics
from lathe_env.params import TurningParams

#: 9 % force variation (the top of the measured 4-9 %), a uniform bar (the analytic limit is the nominal bar's).
NOISY = lathe_env.default_params(2).replace(
    cut=lathe_env.default_params(2).cut.replace(force_sigma=0.09, hardness_sigma=0.0)
)
SPEEDS = (1200.0, 1600.0, 2000.0)
POSITIONS = (0.1, 0.5, 0.8)


def _at_fraction_of_the_limit(fraction: float) -> dict[tuple[float, float], dict[str, object]]:
    """The passive holder's runs of the v2 protocol at ``fraction`` of each condition's own analytic limit."""

    def to_limit(q: TurningParams) -> TurningParams:
        return q.replace(cut=q.cut.replace(b0=fraction * float(b_lim(q, q.cut.rpm))))

    proto = EvalProtocol(version=2, rpm_grid=SPEEDS, b_ratios=(1.0,), seeds=(0,), positions=POSITIONS)
    res = evaluate(PassivePolicy(), proto, params=NOISY, variation=to_limit)
    return {(r["rpm"], r["position"]): r for r in res.runs}


def test_no_stable_cut_with_9_percent_force_variation_is_chatter() -> None:
    """At 0.9 of the limit the noise drives a forced vibration (micrometres mid-span), never flagged."""
    runs = _at_fraction_of_the_limit(0.9)
    assert not any(r["chatter"] for r in runs.values()), {k: r["rms_um"] for k, r in runs.items()}
    assert max(float(r["rms_um"]) for r in runs.values()) > 0.3  # the noise does drive them (not a silent cut)


def test_every_cut_beyond_the_limit_is_chatter() -> None:
    runs = _at_fraction_of_the_limit(1.1)
    assert all(r["chatter"] for r in runs.values()), {k: r["rms_quiet_um"] for k, r in runs.items()}


def test_the_kinematic_roughness_of_a_cut_without_vibration() -> None:
    """Constant height: the feed marks of the nose alone. Ra within 0.5 % of the parabolic tip's closed form
    f^2 / (18 sqrt(3) r_eps) and within 3.5 % of the textbook f^2 / (32 r_eps); Rz = f^2 / (8 r_eps); a round part."""
    f, r = 1e-4, 8e-4
    m = surface_metrics(np.full(4000, 1.5e-5), 5e-4, 0.04, f, r)
    assert m.ra_um * 1e-6 == pytest.approx(f**2 / (18 * math.sqrt(3) * r), rel=5e-3)
    assert m.ra_um * 1e-6 == pytest.approx(kinematic_ra(f, r), rel=0.035)
    assert m.rz_um * 1e-6 == pytest.approx(f**2 / (8 * r), rel=5e-3)
    assert m.roundness_um < 1e-9 and m.waviness_um < 1e-9


def test_roundness_reads_the_lobes_and_ignores_the_eccentricity() -> None:
    """A 3-lobed section of amplitude A has a peak-to-valley of 2 A; a once-per-revolution term (the part off the
    spindle axis) is size and position, not form."""
    dt, tau = 5e-4, 0.04
    t = np.arange(4000) * dt
    lobes = 1e-6 * np.cos(2 * np.pi * 3 * t / tau)
    m = surface_metrics(lobes + 5e-6 * np.sin(2 * np.pi * t / tau), dt, tau, 1e-4, 8e-4)
    assert m.roundness_um == pytest.approx(2.0, rel=0.01)
    assert m.waviness_um == pytest.approx(1.0 / math.sqrt(2), rel=0.01)


def test_surface_metrics_refuse_bad_input() -> None:
    with pytest.raises(ValueError, match="feed must be finite and > 0"):
        surface_metrics(np.zeros(100), 5e-4, 0.04, 0.0, 8e-4)
    with pytest.raises(ValueError, match="1-D"):
        surface_metrics(np.zeros((2, 100)), 5e-4, 0.04, 1e-4, 8e-4)
    assert math.isnan(surface_metrics(np.full(100, np.nan), 5e-4, 0.04, 1e-4, 8e-4).ra_um)
