"""Pass searches dealt to several processes (:mod:`lathe_env.evaluation.parallel_search`): the same results bit
for bit as in one process, on a short stretch of mid-span where a pass costs about a second."""

from __future__ import annotations

import pytest
from test_machinist import FAST, Gain, P

from lathe_env.evaluation import PassivePolicy
from lathe_env.evaluation.parallel_search import deal, pass_limits_parallel
from lathe_env.evaluation.productivity import pass_limits


def test_deal_gives_every_part_the_same_mix() -> None:
    # two policies, four speeds each (costs: segments); each part gets two of each, the costliest spread
    keys = ["a"] * 4 + ["b"] * 4
    costs = [4.0, 3.0, 2.0, 1.0] * 2
    parts = deal(keys, costs, 2)
    assert parts == [[0, 3, 4, 7], [1, 2, 5, 6]]
    assert sorted(i for part in parts for i in part) == list(range(8))
    assert deal(["a"], [1.0], 3) == [[0]]  # empty parts dropped


def test_searches_in_two_processes_are_the_searches_in_one() -> None:
    """The oracle is the search in this process: every limit, bracket end and pass count is the same, in the
    order of the conditions, for the passive holder and a gain law at 2050 rpm (one process each)."""
    pols = [PassivePolicy(), Gain(0.3)]
    runs = [P.replace(cut=P.cut.replace(rpm=2050.0))] * 2
    guesses = [4.5e-4, 4.6e-4]
    reach = [1.0, 2.0]
    rounds: list[tuple[int, int]] = []
    fast = {**FAST, "rtol": 0.1}  # a coarse search: the comparison is of the processes, not of the limits
    two = pass_limits_parallel(pols, runs, guesses, reach=reach, workers=2, on_round=lambda k, n: rounds.append((k, n)),
                               **fast)  # fmt: skip
    one = pass_limits(pols, runs, guesses, reach=reach, **fast)
    assert [(a.b0, a.b_chatter, a.n_passes, a.rpm) for a in two] == [
        (b.b0, b.b_chatter, b.n_passes, b.rpm) for b in one
    ]
    assert rounds and rounds[-1][0] >= max(lim.n_passes for lim in one)  # every part's rounds reported
    with pytest.raises(ValueError, match="workers must be a whole number >= 1"):
        pass_limits_parallel(pols, runs, guesses, reach=reach, workers=0, **FAST)


def test_the_benchmark_baselines_pickle_to_a_worker() -> None:
    """The workers get their policies pickled: the PID and the LQG (their rig's observation scales included)."""
    import pickle

    from lathe_env.cli.machinist import entries
    from lathe_env.params import default_params

    p = default_params(2)
    for e in entries(p):
        pol = e.make(p)
        back = pickle.loads(pickle.dumps(pol))
        assert type(back) is type(pol)
        if hasattr(pol, "rig"):
            assert (back.rig.version, back.rig.sensor_names) == (pol.rig.version, pol.rig.sensor_names)
