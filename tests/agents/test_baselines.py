"""The registry of named baselines (agents.baselines.registry): unknown names, every baseline a policy with
``predict`` on both rigs, the labels of the benchmark's standard, and the places that read it (the residual
wrapper's bases, the tables' best baseline, the figures' colours)."""

from __future__ import annotations

import numpy as np
import pytest

from agents.baselines import registry
from agents.baselines.lqg import LQG
from agents.baselines.pid import CascadePID
from agents.residual import BASES, ResidualController
from lathe_env.envs import EnvConfig
from lathe_env.evaluation import METRICS, EvalResult, PassivePolicy
from lathe_env.evaluation.tables import best_baseline
from lathe_env.params import default_params


def test_unknown_name_is_one_line_listing_the_known() -> None:
    with pytest.raises(ValueError) as info:
        registry.baseline("pdi")
    msg = str(info.value)
    assert "\n" not in msg
    assert "'pdi'" in msg
    for name in registry.baseline_names():
        assert name in msg
    with pytest.raises(ValueError, match="known: passive, pid, lqg"):
        registry.make_baseline("")


def test_the_registry_holds_passive_pid_and_lqg_in_report_order() -> None:
    assert registry.baseline_names() == ("passive", "pid", "lqg")
    assert registry.compared_names() == ("pid", "lqg")
    assert registry.residual_bases() == ("pid", "lqg") == BASES


def test_labels_follow_the_benchmark_standard() -> None:
    kinds = {name: registry.baseline(name).kind for name in registry.baseline_names()}
    assert kinds == {"passive": "practical", "pid": "practical", "lqg": "oracle"}
    for b in registry.BASELINES.values():
        assert b.summary and "\n" not in b.summary


@pytest.mark.parametrize("version", [0, 1])
@pytest.mark.parametrize("name", registry.baseline_names())
def test_every_baseline_builds_a_policy_with_predict(name: str, version: int) -> None:
    policy = registry.make_baseline(name, version)
    n_obs = EnvConfig(version=version).n_obs
    act, _ = policy.predict(np.zeros((3, n_obs), dtype=np.float32), None, np.ones(3, dtype=bool), True)
    act = np.asarray(act)
    assert act.shape == (3, 1)
    assert np.all(np.isfinite(act)) and np.all(np.abs(act) <= 1.0)
    text = registry.baseline(name).describe(policy)
    assert text and "\n" not in text


def test_the_factories_are_the_laws_on_the_nominal_machine() -> None:
    assert isinstance(registry.make_baseline("passive"), PassivePolicy)
    pid = registry.make_baseline("pid", 1)
    assert isinstance(pid, CascadePID) and pid.params.version == 1
    lqg = registry.make_baseline("lqg", params=default_params(0))
    assert isinstance(lqg, LQG) and lqg.params == default_params(0)


def test_the_residual_wrapper_takes_its_bases_from_the_registry() -> None:
    res = ResidualController(0.03, "pid", 0)
    assert isinstance(res.controller, CascadePID)
    with pytest.raises(ValueError, match="one of pid, lqg"):
        ResidualController(0.03, "passive", 0)


def fake_result(name: str, rms: float) -> EvalResult:
    run = {k: 0.0 for k in METRICS} | {"rms_um": rms, "chatter": False}
    return EvalResult(name, [run])


def test_best_baseline_is_of_the_names_it_is_given() -> None:
    results = [fake_result("passive", 3.0), fake_result("pid", 0.4), fake_result("lqg", 0.01), fake_result("m", 0.0)]
    best = best_baseline(results, registry.compared_names())
    assert best is not None and best.name == "lqg"
    only_pid = best_baseline(results, ("pid",))
    assert only_pid is not None and only_pid.name == "pid"
    assert best_baseline(results, ()) is None


def test_the_figures_draw_the_baselines_in_their_colours() -> None:
    # the benchmark's figures as they were: passive red, the PID blue, the LQG from the cycle; "PID" in legends
    assert registry.palette() == {"passive": "tab:red", "pid": "tab:blue"}
    assert registry.legend_names() == {"pid": "PID"}
