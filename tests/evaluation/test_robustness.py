"""The robustness set and the held-out grid (lathe_env.evaluation.robustness): each plant error changes exactly the
fields it names by its stated factor, the drawn null bias is per run and deterministic, the held-out grid is
outside what tuners and trainers see, and evaluate_robustness runs the same policy object on every varied plant."""

from __future__ import annotations

import dataclasses
import math
from typing import Any, ClassVar

import numpy as np
import pytest
from numpy.typing import NDArray

import lathe_env
from agents.pid import GAIN_RPM
from agents.training import HELD_OUT as TRAINING_SELECTION
from lathe_env.analysis.frequency import b_lim
from lathe_env.envs.config import RandomConditions
from lathe_env.evaluation import (
    ROBUSTNESS_V0,
    ROBUSTNESS_V1,
    EvalProtocol,
    PassivePolicy,
    PlantVariation,
    RobustnessResult,
    default_protocol,
    evaluate,
    evaluate_robustness,
    held_out_protocol,
    robustness_variations,
)
from lathe_env.evaluation.protocol import POSITIONS_V1
from lathe_env.params import TurningParams
from lathe_env.workpiece import bar_at

P0 = lathe_env.default_params(0)
P1 = lathe_env.default_params(1)
#: The tiny grid of the end-to-end tests: 1 speed x 2 widths x 1 seed, 0.2 s (400 control steps).
TINY = EvalProtocol(rpm_grid=(1600.0,), b_ratios=(0.7, 1.6), seeds=(0,), episode_s=0.2)

#: The issue's set, written out independently of the module: name -> {path: ("x", factor) | ("+", step) |
#: ("=", value)}; the bar's second mode (k_ws2, m_w2) scales with its first.
EXPECTED: dict[str, dict[str, tuple[str, float]]] = {
    "k_ws +20 %": {"mech.k_ws": ("x", 1.2), "mech.k_ws2": ("x", 1.2)},
    "k_ws -20 %": {"mech.k_ws": ("x", 0.8), "mech.k_ws2": ("x", 0.8)},
    "m_w +20 %": {"mech.m_w": ("x", 1.2), "mech.m_w2": ("x", 1.2)},
    "m_w -20 %": {"mech.m_w": ("x", 0.8), "mech.m_w2": ("x", 0.8)},
    "k_b +20 %": {"mech.k_b": ("x", 1.2)},
    "k_b -20 %": {"mech.k_b": ("x", 0.8)},
    "valve bandwidth -30 %": {"valve.omega_n": ("x", 0.7)},
    "latency +1 step": {"sim.latency_steps": ("+", 1)},
    "sensor noise x3": {
        "sensor.acc_noise": ("x", 3.0),
        "sensor.current_noise": ("x", 3.0),
        "sensor.stroke_noise": ("x", 3.0),
    },
    "valve at datasheet max": {"valve.threshold": ("=", 0.005), "valve.hysteresis": ("=", 0.03)},
}
V1_ONLY = ("valve at datasheet max", "null bias +-2 %")


def flat(p: TurningParams) -> dict[str, Any]:
    """Every field of ``p`` as ``{"group.field": value}`` (and ``version``)."""
    out: dict[str, Any] = {}
    for group, fields in dataclasses.asdict(p).items():
        if isinstance(fields, dict):
            out.update({f"{group}.{k}": v for k, v in fields.items()})
        else:
            out[group] = fields
    return out


def at_condition(p: TurningParams, position: float | None = None) -> TurningParams:
    """A run's machine as the protocol builds it: the bar's modes at ``position``, then a cutting condition."""
    m = p if position is None else bar_at(p, position)
    return m.replace(cut=m.cut.replace(rpm=1700.0, b0=2.0e-4))


# ------------------------------------------------------------------------------------------------- the variations
def test_the_sets_are_the_issues() -> None:
    assert [v.name for v in ROBUSTNESS_V0] == list(EXPECTED)[:9]
    assert [v.name for v in ROBUSTNESS_V1] == [*EXPECTED, "null bias +-2 %"]
    assert robustness_variations(0) is ROBUSTNESS_V0 and robustness_variations(1) is ROBUSTNESS_V1
    assert all(v.versions == (0, 1, 2) for v in ROBUSTNESS_V0)
    assert all(v.versions == (1, 2) for v in ROBUSTNESS_V1 if v.name in V1_ONLY)
    assert robustness_variations(2) is ROBUSTNESS_V1  # the same machine
    assert [v.name for v in ROBUSTNESS_V1 if v.drawn] == ["null bias +-2 %"]


@pytest.mark.parametrize(("version", "position"), [(0, None), (1, 0.3)], ids=["v0", "v1 at 0.3 m (two bar modes)"])
def test_each_variation_changes_exactly_its_fields_by_its_factor(version: int, position: float | None) -> None:
    base = at_condition(lathe_env.default_params(version), position)
    before = flat(base)
    if position is not None:
        assert before["mech.m_w2"] > 0 and before["mech.k_ws2"] > 0  # the second mode is there to be scaled
    for v in robustness_variations(version):
        after = flat(v.apply(base, seed=3))
        changed = {k for k in before if after[k] != before[k]}
        if v.name == "null bias +-2 %":
            assert changed == {"valve.null_bias"}
            assert -0.02 <= after["valve.null_bias"] <= 0.02
            continue
        rules = EXPECTED[v.name]
        named = {k for k in rules if before[k] != 0}  # v0 has no second bar mode (0 x 1.2 = 0) and latency 0
        assert named <= changed <= set(rules), v.name
        if version == 1 or v.name not in ("k_ws +20 %", "k_ws -20 %", "m_w +20 %", "m_w -20 %"):
            assert changed == set(rules), v.name  # every named field really moves
        for k, (op, x) in rules.items():
            want = {"x": before[k] * x, "+": before[k] + x, "=": x}[op]
            assert after[k] == pytest.approx(want, rel=1e-12, abs=0.0), (v.name, k)
        assert after["version"] == version


def test_latency_and_datasheet_figures_per_rig() -> None:
    lat = {v.name: v for v in ROBUSTNESS_V1}["latency +1 step"]
    assert lat.apply(P0).sim.latency_steps == 1 and lat.apply(P1).sim.latency_steps == 2
    assert isinstance(lat.apply(P1).sim.latency_steps, int)
    worst_valve = {v.name: v for v in ROBUSTNESS_V1}["valve at datasheet max"].apply(P1).valve
    assert (P1.valve.threshold, P1.valve.hysteresis) == (0.002, 0.02)  # nominal v1, below the maxima
    assert (worst_valve.threshold, worst_valve.hysteresis) == (0.005, 0.03)


def test_unknown_or_wrong_version_is_a_clear_error() -> None:
    valve_max = {v.name: v for v in ROBUSTNESS_V1}["valve at datasheet max"]
    with pytest.raises(ValueError, match=r"rig version\(s\) \(1, 2\) only, got parameters of version 0"):
        valve_max.apply(P0)
    with pytest.raises(ValueError, match="versions must be a non-empty subset"):
        PlantVariation("x", "y", scale=(("mech.k_b", 2.0),), versions=(3,))
    with pytest.raises(ValueError, match="version must be one of"):
        robustness_variations(3)
    with pytest.raises(ValueError, match="version must be one of"):
        held_out_protocol(3)
    with pytest.raises(ValueError, match=r"do not exist on rig version 0"):
        evaluate_robustness(PassivePolicy(), TINY, variations=ROBUSTNESS_V1)  # refused before any run
    with pytest.raises(ValueError, match="not a numeric field"):
        PlantVariation("x", "y", scale=(("mech.k_nope", 2.0),))
    with pytest.raises(ValueError, match="not a numeric field"):
        PlantVariation("x", "y", assign=(("bar.supports", 1.0),))
    with pytest.raises(ValueError, match="twice"):
        PlantVariation("x", "y", scale=(("mech.k_b", 2.0),), assign=(("mech.k_b", 1e7),))
    with pytest.raises(ValueError, match="changes nothing"):
        PlantVariation("x", "y")
    with pytest.raises(ValueError, match="seed must be an int >= 0"):
        ROBUSTNESS_V1[-1].apply(P1, seed=-1)
    with pytest.raises(ValueError, match=r"mech\.k_b must be > 0"):  # the varied machine is validated again
        PlantVariation("x", "y", scale=(("mech.k_b", -1.0),)).apply(P0)


def test_drawn_null_bias_is_per_run_within_2_percent_and_deterministic() -> None:
    bias = ROBUSTNESS_V1[-1]
    conds = default_protocol(1).conditions()  # 3 positions x 5 speeds x 4 widths x 3 seeds
    drawn = np.array([bias.apply(c["params"], c["seed"]).valve.null_bias for c in conds])
    assert np.all(np.abs(drawn) <= 0.02)
    assert len(set(drawn.tolist())) == len(conds) == 180  # every run its own: condition, position and seed
    assert drawn.min() < -0.015 and drawn.max() > 0.015 and abs(drawn.mean()) < 0.004  # uniform over +-2 %
    again = np.array([bias.apply(c["params"], c["seed"]).valve.null_bias for c in default_protocol(1).conditions()])
    np.testing.assert_array_equal(drawn, again)  # the same on a second call (floor and bar computed anew)
    one = conds[0]["params"]
    assert bias.draw(one, 0) == bias.draw(one, 0) != bias.draw(one, 1)
    assert bias.apply(one, 0).valve.null_bias == bias.draw(one, 0)["valve.null_bias"]


# --------------------------------------------------------------------------------------------------- held-out grid
@pytest.mark.parametrize("version", [0, 1])
def test_held_out_grid_is_outside_what_tuners_and_trainers_see(version: int) -> None:
    h = held_out_protocol(version)
    proto = default_protocol(version)
    trained_rpm = [RandomConditions().rpm_range, lathe_env.RANDOM_V1.rpm_range, (min(GAIN_RPM), max(GAIN_RPM))]
    seen_rpm = {*proto.rpm_grid, *TRAINING_SELECTION.rpm_grid}
    for lo, hi in [*trained_rpm, (min(seen_rpm), max(seen_rpm))]:
        assert (lo, hi) == (1200.0, 2000.0)
        assert all(not lo <= r <= hi for r in h.rpm_grid)
    assert min(h.rpm_grid) < 1200.0 and max(h.rpm_grid) > 2000.0  # both sides
    assert not set(h.b_ratios) & {*proto.b_ratios, *TRAINING_SELECTION.b_ratios}
    assert max(h.b_ratios) > RandomConditions().b_ratio_range[1]
    assert not set(h.seeds) & {*proto.seeds, *TRAINING_SELECTION.seeds}
    if version == 0:
        assert h.positions == () and h.n_runs == 60
    else:
        lo, hi = P1.bar.working_range
        assert h.positions and all(lo < x < hi for x in h.positions)
        assert not set(h.positions) & set(POSITIONS_V1) and h.n_runs == 120
    # depths: multiples of the grid's own floor, the smallest passive limit over its own 1000-2500 rpm
    floor = h.floor()
    dense = np.linspace(min(h.rpm_grid), max(h.rpm_grid), 1501)
    machines = [m for _, m in h.machines()]
    assert floor == pytest.approx(min(float(np.min(b_lim(m, dense))) for m in machines), rel=1e-3)
    runs = h.conditions()
    assert all(r["b0"] == pytest.approx(r["b_ratio"] * floor, rel=1e-12) for r in runs)
    own = np.array([r["b0"] / r["b_lim"] for r in runs])
    assert own.max() > 2.0  # partly beyond the 0.5-2.0 x b_lim that training draws
    assert all(r["b0"] < r["b_lim"] for r in runs if r["b_ratio"] == min(h.b_ratios))  # passive-stable everywhere


# ----------------------------------------------------------------------------------------------- evaluate_robustness
class CountingPassive(PassivePolicy):
    """The passive holder that counts how often it is built and asked, and carries a 'tuned' attribute."""

    built: ClassVar[int] = 0

    def __init__(self) -> None:
        type(self).built += 1
        self.gain = 0.0  # stands for tuned gains: must be the same after the robustness run
        self.calls = 0

    def predict(
        self,
        observation: NDArray[Any],
        state: Any = None,
        episode_start: NDArray[np.bool_] | None = None,
        deterministic: bool = True,
    ) -> tuple[NDArray[np.float32], Any]:
        self.calls += 1
        return super().predict(observation, state, episode_start, deterministic)


def strip(runs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [{k: v for k, v in r.items() if k != "variation"} for r in runs]


def test_evaluate_robustness_runs_every_variation_with_the_same_policy() -> None:
    CountingPassive.built = 0
    policy = CountingPassive()
    res = evaluate_robustness(policy, TINY, name="passive")
    assert isinstance(res, RobustnessResult)
    assert list(res.results) == [v.name for v in ROBUSTNESS_V0]  # v0's set: the version of the default params
    assert CountingPassive.built == 1 and policy.gain == 0.0  # one object, never rebuilt nor re-tuned
    assert policy.calls == (1 + len(ROBUSTNESS_V0)) * 400  # one batch of 400 steps per variation and the nominal
    assert res.nominal is not None
    assert nan_equal(strip(res.nominal.runs)) == nan_equal(evaluate(PassivePolicy(), TINY, name="passive").runs)
    rms = {name: [r["rms_um"] for r in e.runs] for name, e in res.results.items()}
    nominal = [r["rms_um"] for r in res.nominal.runs]
    for name, e in res.results.items():
        assert len(e.runs) == TINY.n_runs == 2 and {r["variation"] for r in e.runs} == {name}
    # the machine's errors change the passive physics ...
    for name in ("k_ws +20 %", "k_ws -20 %", "m_w +20 %", "m_w -20 %", "k_b +20 %", "k_b -20 %"):
        assert all(abs(a - b) > 1e-3 * b for a, b in zip(rms[name], nominal, strict=True)), name
    # ... the valve, the controller's timing and the sensors cannot: the passive holder commands 0 V
    for name in ("valve bandwidth -30 %", "latency +1 step", "sensor noise x3"):
        assert rms[name] == pytest.approx(nominal, rel=1e-9), name
    # +20 % k_ws is the physics of a 20 % stiffer bar, written without the module
    stiffer = evaluate(
        PassivePolicy(),
        TINY,
        name="passive",
        variation=lambda p: p.replace(mech=p.mech.replace(k_ws=1.2 * p.mech.k_ws)),
    )
    assert nan_equal(strip(res.results["k_ws +20 %"].runs)) == nan_equal(stiffer.runs)
    # the summary: per-variation rows, the worst, the mean over the variations
    s = res.summary()
    assert [r["variation"] for r in s["rows"]] == list(res.results)
    means = {name: float(np.mean(v)) for name, v in rms.items()}
    for row in s["rows"]:
        assert row["rms_um_mean"] == pytest.approx(means[row["variation"]], rel=1e-12)
        assert row["rms_vs_nominal"] == pytest.approx(means[row["variation"]] / np.mean(nominal), rel=1e-12)
        assert row["n_runs"] == 2 and row["u_rms_V_mean"] == 0.0
    assert s["worst"]["rms_variation"] == max(means, key=lambda k: means[k])
    assert s["worst"]["rms_um_mean"] == pytest.approx(max(means.values()), rel=1e-12)
    free = {r["variation"]: r["no_chatter_frac"] for r in s["rows"]}
    assert s["worst"]["no_chatter_frac"] == min(free.values())
    assert free[s["worst"]["chatter_variation"]] == min(free.values())
    assert s["mean"]["rms_um_mean"] == pytest.approx(np.mean(list(means.values())), rel=1e-12)
    assert s["nominal"]["variation"] == "nominal" and s["nominal"]["rms_vs_nominal"] == 1.0


def test_drawn_bias_reaches_each_run_in_the_protocols_order() -> None:
    """The drawn variation is run seed by seed: the runs come back in the protocol's order, each with the bias
    drawn for its own seed and condition, and with the physics of that bias."""
    proto = EvalProtocol(
        rpm_grid=(1600.0,), b_ratios=(0.7, 1.6), seeds=(0, 1), episode_s=0.2, version=1, positions=(0.5,)
    )
    bias = ROBUSTNESS_V1[-1]
    res = evaluate_robustness(PassivePolicy(), proto, variations=[bias], nominal=False)
    assert res.nominal is None and math.isnan(res.summary()["rows"][0]["rms_vs_nominal"])
    runs = res.results[bias.name].runs
    conds = proto.conditions()
    assert [(r["b_ratio"], r["seed"]) for r in runs] == [(c["b_ratio"], c["seed"]) for c in conds]
    want = [bias.draw(c["params"], c["seed"])["valve.null_bias"] for c in conds]
    assert [r["valve.null_bias"] for r in runs] == want
    assert len(set(want)) == 4
    floor = proto.floor()
    nominal = evaluate(PassivePolicy(), proto).runs
    mine = [{k: v for k, v in r.items() if k not in ("variation", "valve.null_bias")} for r in runs]
    # the bias reaches the plant: at 0 V the passive valve's spool moves once the bias leaves the play and the dead
    # band (hysteresis / 2 + threshold = 1.2 % of rated current) and the oil column creeps; within them it does not
    inside = P1.valve.hysteresis / 2 + P1.valve.threshold
    assert sorted(abs(w) > inside for w in want) == [False, False, True, True]  # both cases on this grid
    for r, n, w in zip(mine, nominal, want, strict=True):
        assert (r["rms_um"] != n["rms_um"]) == (abs(w) > inside), w
    for seed in proto.seeds:  # the same runs as the machine with that bias set by hand
        fixed = {c["b_ratio"]: w for c, w in zip(conds, want, strict=True) if c["seed"] == seed}
        direct = evaluate(PassivePolicy(), dataclasses.replace(proto, seeds=(seed,)), variation=set_bias(fixed, floor))
        assert nan_equal([r for r in mine if r["seed"] == seed]) == nan_equal(direct.runs)


def nan_equal(runs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """``runs`` with NaN values as ``None``, so that two lists of runs compare equal when their NaNs sit in the
    same places (a short test run's roughness is NaN: too few revolutions)."""
    return [{k: None if isinstance(v, float) and math.isnan(v) else v for k, v in r.items()} for r in runs]


def set_bias(by_ratio: dict[float, float], floor: float) -> Any:
    """A variation setting ``valve.null_bias`` by the run's width of cut (``b0 = ratio x floor``)."""

    def vary(p: TurningParams) -> TurningParams:
        return p.replace(valve=p.valve.replace(null_bias=by_ratio[round(p.cut.b0 / floor, 6)]))

    return vary
