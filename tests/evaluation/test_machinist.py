"""The batched pass search (:func:`lathe_env.evaluation.productivity.pass_limits`), policies side by side
(:class:`lathe_env.evaluation.rollout.PolicyBatch`) and the machinist's benchmark
(:mod:`lathe_env.evaluation.machinist`) on a short stretch of mid-span, where a pass costs a second."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

import lathe_env
from lathe_env.analysis.along_bar import lobes_along_bar
from lathe_env.evaluation import PassivePolicy
from lathe_env.evaluation.bar_pass import simulate_passes
from lathe_env.evaluation.machinist import (
    Entry,
    MachinistConfig,
    held_out_mrr,
    held_out_plants,
    lobe_speed,
    machinist_score,
    mrr_gain,
)
from lathe_env.evaluation.productivity import _is_clean, pass_limits
from lathe_env.evaluation.rollout import PolicyBatch
from lathe_env.workpiece import bar_at

#: v2 on 470-530 mm of mid-span (``bar.margin = 0.47``): 24 s of cutting at 1500 rpm, 3 segments of 20 mm
P = lathe_env.default_params(2).replace(bar=lathe_env.default_params(2).bar.replace(margin=0.47))
FAST: dict[str, Any] = {"segments": 3, "chatter_um": 5.0, "env_kwargs": {"traverse_bin": 5e-3}}


def _analytic(p: lathe_env.TurningParams, rpm: list[float]) -> np.ndarray:
    x0, x1 = p.bar.working_range
    return np.asarray(lobes_along_bar(p, np.linspace(x0, x1, 21), rpm).whole_bar)


class Gain:
    """A proportional law on the valve (voltage = -g x the filtered acceleration): an active policy that is not
    the passive holder, cheap to run."""

    def __init__(self, g: float) -> None:
        self.g = g

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:  # fmt: skip
        obs = np.asarray(observation)
        return np.clip(-self.g * obs[:, :1], -1.0, 1.0).astype(np.float32), state


def test_batched_search_meets_the_analytic_limit_from_good_and_bad_guesses() -> None:
    """The passive holder is linear: its pass limit is the analytic whole-bar limit of the stretch, within the
    bisection's rtol and the growth time (2 rtol, as ``test_productivity``), at 1500 and 2050 rpm. From a guess
    3 x too deep or 3 x too shallow (2050 rpm) the bracket moves and the search ends at the same kind of answer:
    ``b0`` simulated clean, ``b_chatter`` simulated chattering, ``b_chatter / b0 - 1 <= rtol``."""
    rtol = 2e-2
    b_an = _analytic(P, [1500.0, 2050.0, 2050.0, 2050.0])
    runs = [P.replace(cut=P.cut.replace(rpm=r)) for r in (1500.0, 2050.0, 2050.0, 2050.0)]
    guesses = [b_an[0], b_an[1], 3.0 * b_an[2], b_an[3] / 3.0]
    lims = pass_limits(PassivePolicy(), runs, guesses, rtol=rtol, **FAST)
    for k, lim in enumerate(lims):
        ratio = lim.b0 / b_an[k]
        assert ratio == pytest.approx(1.0, abs=2 * rtol), (k, ratio)
        assert lim.b_chatter / lim.b0 - 1.0 <= rtol + 1e-12
        assert lim.at_limit is not None and _is_clean(lim.at_limit, 5.0) and lim.at_limit.b0 == lim.b0
    # a bad guess costs passes (measured: 5 from the analytic guess, 12-14 from 3 x off), not the answer
    assert all(lim.n_passes <= 6 for lim in lims[:2]) and all(lim.n_passes > 6 for lim in lims[2:])


def test_a_search_in_a_batch_is_the_search_alone() -> None:
    """A run's record does not depend on its batch, so neither does a search: the same limit alone and beside
    other speeds and another policy."""
    alone = pass_limits(PassivePolicy(), [P.replace(cut=P.cut.replace(rpm=2050.0))], 4.5e-4, **FAST)[0]
    runs = [P.replace(cut=P.cut.replace(rpm=r)) for r in (1500.0, 2050.0, 2050.0)]
    both = pass_limits([PassivePolicy(), PassivePolicy(), Gain(0.5)], runs, [1.6e-4, 4.5e-4, 4.5e-4], **FAST)
    assert both[1].b0 == alone.b0 and both[1].b_chatter == alone.b_chatter and both[1].n_passes == alone.n_passes


class Scheduled(Gain):
    """A gain scheduled on the speed it is told (``schedule``, as the LQG's designs): wrong conditions, other
    actions."""

    def schedule(self, rpm: Any, b0: Any, position: Any = None) -> None:
        self.g = 0.5 * np.asarray(rpm, dtype=float)[:, None] / 1500.0

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:  # fmt: skip
        return np.clip(-self.g * np.asarray(observation)[:, :1], -1.0, 1.0).astype(np.float32), state


def test_a_scheduled_policy_between_others_is_told_its_own_conditions() -> None:
    """Passes of one scheduled policy with another's between them (a pool's order) are one slice of the batch,
    each scheduled on its own speed: the same as alone; a PolicyBatch that would split it is refused."""
    sched = Scheduled(0.0)
    q1, q2 = (P.replace(cut=P.cut.replace(rpm=r, b0=1.2e-4)) for r in (1500.0, 2050.0))
    mixed = simulate_passes([sched, PassivePolicy(), sched], [q1, q1, q2], segments=3)
    for q, got in ((q1, mixed[0]), (q2, mixed[2])):
        alone = simulate_passes(Scheduled(0.0), [q], segments=3)[0]
        assert np.array_equal(got.rms_um, alone.rms_um) and got.i_rms == alone.i_rms > 0.0
    assert mixed[1].i_rms == 0.0
    with pytest.raises(ValueError, match="one slice only"):
        PolicyBatch([sched, PassivePolicy(), sched], [3, 3, 3])


def test_policy_batch_is_each_policy_alone() -> None:
    """Two policies side by side give each one's own passes, bit for bit."""
    q = P.replace(cut=P.cut.replace(rpm=1500.0, b0=1.2e-4))
    alone = simulate_passes(Gain(0.5), [q], segments=3)[0]
    mixed = simulate_passes([PassivePolicy(), Gain(0.5)], [q, q], segments=3)
    assert np.array_equal(mixed[1].rms_um, alone.rms_um)
    assert mixed[1].i_rms == alone.i_rms > 0.0
    assert mixed[0].i_rms == 0.0
    with pytest.raises(ValueError, match="one size"):
        PolicyBatch([PassivePolicy()], [1, 2])
    with pytest.raises(ValueError, match="one policy or one per"):
        simulate_passes([PassivePolicy()], [q, q], segments=3)


def test_segments_of_equal_cutting_time() -> None:
    """``segment_s``: each pass in as many segments as make each one at most that long at its own feed (60 mm at
    1500 rpm is 24 s: 3 of 8 s; at 2500 rpm 14.4 s: 2), each pass the same as with that many ``segments``."""
    runs = [P.replace(cut=P.cut.replace(rpm=r, b0=1e-4)) for r in (1500.0, 2500.0)]
    both = simulate_passes(PassivePolicy(), runs, segment_s=8.0)
    assert [len(r.segment_starts) for r in both] == [3, 2]
    for res, n, q in zip(both, (3, 2), runs, strict=True):
        alone = simulate_passes(PassivePolicy(), [q], segments=n)[0]
        assert np.array_equal(alone.rms_um, res.rms_um)
    with pytest.raises(ValueError, match="segment_s"):
        simulate_passes(PassivePolicy(), runs, segment_s=0.0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"guess": math.nan}, "guess"),
        ({"guess": 1.0}, "outside"),
        ({"guess": 1e-4, "grow": 1.0}, "grow"),
        ({"guess": 1e-4, "rtol": 0.5}, "rtol"),
        ({"guess": [1e-4, 2e-4]}, "one guess or one per"),
    ],
)
def test_pass_limits_bad_input(kwargs: dict[str, Any], match: str) -> None:
    guess = kwargs.pop("guess")
    with pytest.raises(ValueError, match=match) as info:
        pass_limits(PassivePolicy(), [P], guess, **kwargs)
    assert "\n" not in str(info.value)


def test_held_out_plants_change_what_they_say() -> None:
    """Each held-out plant differs from the nominal one in its own fields, and the physics moves the right way:
    pinned-pinned supports soften mid-span (its bar mode falls) and lower the analytic limit; a harder material
    (kc1.1 + 20 %) lowers it by 1 / 1.2 at every speed (b_lim k_t is a property of the structure)."""
    p = lathe_env.default_params(2)
    plants = held_out_plants(p)
    assert set(plants) == {"pinned-pinned", "kc1.1 +20 %", "kc1.1 -20 %", "bar zeta -50 %", "holder damping -50 %",
                           "valve omega_n -30 %"}  # fmt: skip
    assert plants["pinned-pinned"].bar.supports == "pinned-pinned"
    assert plants["kc1.1 +20 %"].cut.kc11 == pytest.approx(1.2 * p.cut.kc11)
    assert plants["valve omega_n -30 %"].valve.omega_n == pytest.approx(0.7 * p.valve.omega_n)
    assert plants["holder damping -50 %"].mech.h_b == pytest.approx(0.5 * p.mech.h_b)
    assert bar_at(plants["pinned-pinned"], 0.5).mech.k_ws < bar_at(p, 0.5).mech.k_ws
    nominal, harder = _analytic(P, [1500.0, 2050.0]), _analytic(held_out_plants(P)["kc1.1 +20 %"], [1500.0, 2050.0])
    assert harder == pytest.approx(nominal / 1.2, rel=1e-3)


def test_lobe_speed_is_the_analytic_best() -> None:
    """Speed selection reads the largest ``rpm x b_lim`` off the nominal lobes: on v2's whole bar, 2040-2050 rpm
    (the whole-bar limit there is 0.457 mm at 2050 rpm, 3 x the worst speeds')."""
    p = lathe_env.default_params(2)
    r, b = lobe_speed(p, np.arange(1000.0, 2501.0, 25.0))
    assert r == 2050.0 and b == pytest.approx(4.57e-4, rel=1e-2)


def test_machinist_score_on_a_stretch() -> None:
    """The whole benchmark, reduced: two speeds with one refinement, one held-out plant, the passive holder and a
    practical gain law. Checked: the rows are there and mean what they say (speed selection is the passive holder at
    the lobe speed; every chosen speed was simulated; the do-no-harm list holds exactly the plants where the
    policy's pass at the passive clean limit chatters), and the surface at the common depth is that of a cut."""
    gain = Gain(0.3)
    cfg = MachinistConfig(speeds=(1500.0, 2050.0), refine=(50.0,), plants=("pinned-pinned",), segments=6,
                          lobe_step=25.0, workers=1)  # fmt: skip
    res = machinist_score([Entry("passive", "passive", lambda _q: PassivePolicy()),
                           Entry("gain", "practical", lambda _q: gain)], P, cfg)  # fmt: skip
    assert set(res.scores) == {"passive", "gain", "speed selection"}
    sel, pas, act = res.scores["speed selection"], res.scores["passive"], res.scores["gain"]
    assert sel.best is pas.at(res.lobe_rpm)
    assert sel.held_out["pinned-pinned"] is res.passive_at[("pinned-pinned", res.lobe_rpm)]
    assert act.chosen_rpm == act.best.rpm and len(act.curve) >= 3  # two speeds and at least one refinement
    # the bar between centres: every limit lower than on the nominal plant
    assert res.passive_at[("pinned-pinned", res.lobe_rpm)].b0 < pas.at(res.lobe_rpm).b0
    assert act.held_out["pinned-pinned"].b0 < act.best.b0
    assert mrr_gain(sel, sel) == 0.0 and held_out_mrr(sel) == sel.held_out["pinned-pinned"].mrr
    # the passive holder's first bracket on the plant is its analytic limit there (pinned-pinned about halves the
    # nominal one): no walk, 5 bisections and at most 2 checks of an assumed end, and the limit found is the
    # analytic one to the tolerance and the segments' bias
    q = held_out_plants(P)["pinned-pinned"]
    for (plant, rpm), lim in res.passive_at.items():
        if plant == "pinned-pinned":
            assert lim.n_passes <= 7
            assert lim.b0 == pytest.approx(float(_analytic(q, [rpm])[0]), rel=0.05)
    for name in ("passive", "gain"):
        c = res.scores[name].common
        assert c is not None and c.surface is not None
        assert c.b0 == pytest.approx(0.8 * pas.at(res.lobe_rpm).b0) and c.rpm == res.lobe_rpm
        # the part is rougher than the feed marks alone, with a finite roundness
        assert c.surface.ra_um > 0.35 and math.isfinite(c.surface.roundness_um)
    assert res.scores["passive"].common is not None and res.scores["passive"].common.i_rms == 0.0
    with pytest.raises(ValueError, match="first entry must be the passive"):
        machinist_score([Entry("gain", "practical", lambda _q: gain)], P, cfg)
    with pytest.raises(ValueError, match="reach must be a number >= 1"):
        Entry("gain", "practical", lambda _q: gain, reach=0.5)
    with pytest.raises(ValueError, match="unknown held-out"):
        machinist_score([Entry("passive", "passive", lambda _q: PassivePolicy())], P,
                        MachinistConfig(speeds=(1500.0,), plants=("steel",)))  # fmt: skip
