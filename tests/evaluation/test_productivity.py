"""The productivity score (:mod:`lathe_env.evaluation.productivity`): the removal rate by hand, bad input, and the
simulated pass limit of the passive holder (a linear law) against the analytic whole-bar limit."""

from __future__ import annotations

import math

import numpy as np
import pytest

import lathe_env
from lathe_env.analysis.along_bar import lobes_along_bar
from lathe_env.evaluation import (
    PassivePolicy,
    PassLimit,
    best_speed,
    material_removal_rate,
    pass_limit,
    productivity_curve,
)


def test_mrr_by_hand() -> None:
    """40 mm bar, 1500 rpm, 0.1 mm/rev, 0.2 mm deep: v_c = pi 0.040 m 1500 /min = 188.50 m/min, and
    v_c [m/min] x f [mm] x a_p [mm] is in cm^3/min: 188.50 x 0.1 x 0.2 = 3.770 cm^3/min."""
    p = lathe_env.default_params(2)
    assert p.bar.d == 0.040 and p.cut.a0 == 1.0e-4
    assert material_removal_rate(p, 2.0e-4, 1500.0) == pytest.approx(188.4956 * 0.1 * 0.2, rel=1e-6)
    assert material_removal_rate(p, 2.0e-4, 1500.0) == pytest.approx(3.770, abs=1e-3)
    # linear in each of depth, speed, feed and diameter
    q = p.replace(cut=p.cut.replace(a0=2.0e-4), bar=p.bar.replace(d=0.080))
    assert material_removal_rate(q, 4.0e-4, 3000.0) == pytest.approx(16 * 3.770, abs=2e-2)
    assert material_removal_rate(p, 0.0, 1500.0) == 0.0


@pytest.mark.parametrize(
    ("b0", "rpm", "match"),
    [(math.nan, 1500.0, "b0"), (-1e-4, 1500.0, "b0"), (1e-4, 0.0, "rpm"), (1e-4, math.inf, "rpm"), (True, 1.0, "b0")],
)
def test_mrr_bad_input(b0: float, rpm: float, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        material_removal_rate(lathe_env.default_params(2), b0, rpm)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"b_lo": 2e-4, "b_hi": 1e-4}, "b_lo must be smaller than b_hi"),
        ({"b_lo": 1e-4, "b_hi": 1e-4}, "b_lo must be smaller than b_hi"),
        ({"b_lo": math.nan, "b_hi": 1e-4}, "b_lo"),
        ({"b_lo": 1e-4, "b_hi": math.inf}, "b_hi"),
        ({"b_lo": 0.0, "b_hi": 1e-4}, "b_lo"),
        ({"b_lo": 1e-4, "b_hi": 2e-4, "rtol": 0.0}, "rtol"),
        ({"b_lo": 1e-4, "b_hi": 2e-4, "rtol": 1.0}, "rtol"),
        ({"b_lo": 1e-4, "b_hi": 2e-4, "rtol": math.nan}, "rtol"),
        ({"b_lo": 1e-4, "b_hi": 2e-4, "rpm": -5.0}, "rpm"),
    ],
)
def test_pass_limit_bad_input(kwargs: dict[str, float], match: str) -> None:
    """Checked before anything is simulated: one line naming the argument."""
    args = {"rpm": 1500.0, **kwargs}
    rpm = args.pop("rpm")
    with pytest.raises(ValueError, match=match) as info:
        pass_limit(PassivePolicy(), lathe_env.default_params(2), rpm, **args)
    assert "\n" not in str(info.value)


def test_curve_bad_input_and_best_speed() -> None:
    p = lathe_env.default_params(2)
    with pytest.raises(ValueError, match="one per speed"):
        productivity_curve(PassivePolicy(), p, [1500.0, 2000.0], b_lo=[1e-4], b_hi=2e-4)
    with pytest.raises(ValueError, match="non-empty"):
        productivity_curve(PassivePolicy(), p, [], b_lo=1e-4, b_hi=2e-4)
    with pytest.raises(ValueError, match="at least one"):
        best_speed([])
    a = PassLimit(b0=2e-4, b_chatter=2.1e-4, rpm=1500.0, mrr=3.77, n_passes=1, wall_s=0.0, segments=1)
    b = PassLimit(b0=4e-4, b_chatter=4.1e-4, rpm=2000.0, mrr=10.05, n_passes=1, wall_s=0.0, segments=1)
    assert best_speed([a, b]) is b


def _stretch() -> tuple[lathe_env.TurningParams, np.ndarray]:
    """v2 cut on 450-550 mm of mid-span only (``bar.margin = 0.45``; the bar is the whole bar), and the positions
    of that stretch for the analytic limit."""
    p = lathe_env.default_params(2)
    p = p.replace(bar=p.bar.replace(margin=0.45))
    x0, x1 = p.bar.working_range
    return p, np.linspace(x0, x1, 41)


def test_passive_pass_limit_is_the_analytic_whole_bar_limit() -> None:
    """The passive holder is a linear law: its deepest chatter-free pass is the analytic whole-bar limit
    ``min_x b_lim(x)`` over the positions the pass covers, when the chatter rule sees chatter only.

    Pass: 450-550 mm (29 s of cutting at 2050 rpm), v2 with its process noise, 8 segments, seed 0, bracket 0.6-1.2 x
    the analytic limit (0.4882 mm, decided at the 450 mm end, where the pass starts), rtol 2e-2, a window chatters
    above 5 um RMS. The noise-forced vibration of a stable cut there is 2.5 um per mm of depth (0.75 um at 0.3 mm,
    RMS of 2 mm windows, linear in depth), 1.2 um at the limit, so 5 um is reached by growth only. Measured: 0.4873 mm
    clean, 0.4926 mm chatters: ratio 0.998. Tolerance 2 rtol: one for the bisection (the limit lies in ``[b0, b0 (1 +
    rtol))``), one for the growth time (a cut just above the limit grows slowly and the tool moves on).
    """
    p, pos = _stretch()
    b_an = float(lobes_along_bar(p, pos, [2050.0]).whole_bar[0])
    assert b_an == pytest.approx(4.882e-4, rel=5e-3)
    rtol = 2e-2
    lim = pass_limit(
        PassivePolicy(), p, 2050.0, b_lo=0.6 * b_an, b_hi=1.2 * b_an, rtol=rtol, segments=8, chatter_um=5.0
    )
    assert lim.b0 / b_an == pytest.approx(1.0, abs=2 * rtol), lim.b0 / b_an
    assert lim.b_chatter / lim.b0 - 1.0 <= rtol
    assert lim.n_passes == 2 + math.ceil(math.log2(math.log(2.0) / math.log(1.0 + rtol)))
    assert lim.mrr == pytest.approx(material_removal_rate(p, lim.b0, 2050.0))
    assert lim.segments == 8


@pytest.mark.slow
def test_benchmark_chatter_rule_stops_at_the_noise_floor() -> None:
    """With the benchmark's chatter rule (a window above 1 um RMS), the pass limit of v2 is where the vibration the
    force noise drives reaches 1 um, below the stability limit.

    Same stretch, 1500 rpm (analytic 0.1633 mm, decided at the 550 mm end), 8 segments, seed 0, bracket 0.6-1.2,
    rtol 2e-2. Measured: 0.1371 mm clean, 0.1386 mm chatters, ratio 0.839 (2050 rpm: 0.575; at 5 um the same search
    gives 1.054 and 0.998). Why: the cutting force's 5 % noise drives the bar's mode, whose damping falls to zero at
    the limit, ``zeta(b0) ~ 1 - b0 / b_lim``, with a force ``~ b0``: an RMS ``~ b0 / sqrt(1 - b0 / b_lim)``.
    Calibrated on the pass at 0.05 mm (0.31 x the limit; largest of 50 windows 0.20 um) it reaches 1 um at 0.80 x the
    limit; the largest window at 0.14 mm (0.86 x) is 1.06 um. The bounds: 0.75 (that model's 0.80 less the spread of
    the largest window between noise draws) and 0.95 (well clear of the stability limit: the rule binds first).
    """
    p, pos = _stretch()
    b_an = float(lobes_along_bar(p, pos, [1500.0]).whole_bar[0])
    assert b_an == pytest.approx(1.633e-4, rel=5e-3)
    lim = pass_limit(PassivePolicy(), p, 1500.0, b_lo=0.6 * b_an, b_hi=1.2 * b_an, rtol=2e-2, segments=8)
    assert 0.75 <= lim.b0 / b_an <= 0.95, lim.b0 / b_an
