"""Pass searches dealt to several processes (:mod:`lathe_env.evaluation.parallel_search`): the same results bit
for bit as in one process, on a short stretch of mid-span where a pass costs about a second."""

from __future__ import annotations

from typing import Any

import numpy as np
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


class Gain16(Gain):
    """The gain law on a 16-step observation history (a learned model's options beside the baselines')."""

    seen: set[int] = set()  # noqa: RUF012  (the observation widths it was given)

    @property
    def env_kwargs(self) -> dict[str, int]:
        return {"history": 16}

    def predict(self, observation: Any, *args: Any, **kwargs: Any) -> tuple[np.ndarray, Any]:
        self.seen.add(np.asarray(observation).shape[1])
        return super().predict(observation, *args, **kwargs)


def test_a_batch_of_policies_on_other_env_options_gives_each_its_own_pass() -> None:
    """Passes of policies on different env options share a call (the machinist's searches of a learned model
    beside the baselines): each runs in a vector env of its own options, and its pass is the pass it has alone;
    an option that contradicts one of the policies is refused before any pass."""
    from lathe_env.evaluation import simulate_passes
    from lathe_env.evaluation.rollout import EnvOptionConflict

    pols = [Gain16(0.3), PassivePolicy(), Gain(0.3)]
    runs = [P.replace(cut=P.cut.replace(rpm=2050.0, b0=4.5e-4))] * 3
    env = FAST["env_kwargs"]
    both = simulate_passes(pols, runs, segments=3, env_kwargs=env)
    for pol, run, got in zip(pols, runs, both, strict=True):
        alone = simulate_passes(pol, [run], segments=3, env_kwargs=env)[0]
        np.testing.assert_array_equal(got.rms_um, alone.rms_um)
        assert got.i_rms == alone.i_rms
    assert Gain16.seen == {16 * 4}  # 16 steps of the 4 signals, in the batch and alone
    with pytest.raises(EnvOptionConflict, match="history = 4 contradicts the policy's own history = 16"):
        pass_limits(pols, runs, 4.5e-4, **{**FAST, "env_kwargs": {**env, "history": 4}})
