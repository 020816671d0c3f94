"""Model selection by the machinist's score (:mod:`agents.pass_selection`), on a short stretch of mid-span where a
pass costs about a second."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import lathe_env
from agents.pass_selection import SelectionConfig, SelectionScore, pass_selection_score, selection_set
from lathe_env.analysis.along_bar import lobes_along_bar
from lathe_env.envs.plant_spread import ROBUST_V2
from lathe_env.evaluation import PassivePolicy
from lathe_env.evaluation.machinist import held_out_plants

#: v2 on 470-530 mm of mid-span (``bar.margin = 0.47``)
P = lathe_env.default_params(2).replace(bar=lathe_env.default_params(2).bar.replace(margin=0.47))
CFG = SelectionConfig(speeds=(2050.0,), draws=1)


class Gain:
    """Voltage = -g x the first observation (the filtered acceleration), clipped: an active law, cheap to run."""

    def __init__(self, g: float) -> None:
        self.g = g

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:  # fmt: skip
        return np.clip(-self.g * np.asarray(observation)[:, :1], -1.0, 1.0).astype(np.float32), state


def test_the_selection_set_is_drawn_from_the_training_spread_and_misses_the_held_out_plants() -> None:
    plants = selection_set(P, SelectionConfig(draws=3))
    assert [n for n, _ in plants] == ["nominal", "draw 0", "draw 1", "draw 2"] and plants[0][1] is P
    assert selection_set(P, SelectionConfig(draws=3)) == plants  # the same set for every checkpoint
    held = list(held_out_plants(P).values())
    lo, hi = ROBUST_V2.kc
    for _, q in plants[1:]:
        assert q != P and q not in held
        assert lo <= q.cut.kc11 / P.cut.kc11 <= hi  # the material's factor inside the training range
        assert q.bar.supports in ROBUST_V2.supports


def test_the_passive_holder_keeps_every_constraint_at_its_analytic_limit() -> None:
    """The oracle: the passive holder's selection limits are its analytic whole-bar limits (to the bisection's 2 %
    and the segments' bias), its coil current is zero and its roundness is its own, so it is feasible."""
    res = pass_selection_score(PassivePolicy(), P, CFG)
    x0, x1 = P.bar.working_range
    for (_, q), lim in zip(selection_set(P, CFG), res.limits, strict=True):
        analytic = float(lobes_along_bar(q, np.linspace(x0, x1, 41), [2050.0]).whole_bar[0])
        assert lim.b0 == pytest.approx(analytic, rel=0.05)
    assert res.clean == [True, True] and res.i_rms == [0.0, 0.0]
    assert res.roundness_um == pytest.approx(res.passive_roundness_um, rel=1e-12)
    assert res.feasible and res.broken == [] and res.key == (True, res.mrr) and res.mrr > 0
    row = res.row()
    assert row["feasible"] == 1.0 and row["i_rms_mA"] == 0.0 and row["roundness_ratio"] == pytest.approx(1.0)


def test_a_law_that_breaks_the_current_limit_ranks_below_any_that_keeps_it() -> None:
    strict = SelectionConfig(speeds=(2050.0,), draws=1, i_rms_max=1e-9)
    res = pass_selection_score(Gain(0.3), P, strict)
    assert not res.feasible and any("coil current" in line for line in res.broken)
    assert max(res.i_rms) > 1e-9
    # the same limits with no current: feasible, so first, whatever the removal rates
    n = len(res.conditions)
    quiet = SelectionScore(res.conditions, res.limits, [True] * n, [0.0] * n, res.passive_roundness_um,
                           res.passive_roundness_um, strict)  # fmt: skip
    assert quiet.feasible and quiet.key > res.key


def test_a_selection_score_says_what_was_broken() -> None:
    res = SelectionScore([("nominal", 2050.0)], [], [False], [3e-3], [2.0], [1.0], CFG)
    assert res.broken == [
        "chatters at the common depth (nominal at 2050 rpm)",
        "coil current 3.00 mA RMS > 2.30 mA (nominal at 2050 rpm)",
        "roundness 2 um > 1 x passive 1 um (nominal at 2050 rpm)",
    ]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [({"speeds": ()}, "speeds"), ({"draws": -1}, "draws"), ({"i_rms_max": 0.0}, "i_rms_max"),
     ({"segment_s": float("nan")}, "segment_s")],
)  # fmt: skip
def test_selection_config_bad_input(kwargs: dict[str, Any], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        SelectionConfig(**kwargs)
