"""The evaluation protocol (lathe_env.evaluation): grid, policies, determinism, chatter verdicts, metric oracles."""

from __future__ import annotations

import csv
import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray

from lathe_env.evaluation import (
    METRICS,
    EvalProtocol,
    EvalResult,
    PassivePolicy,
    default_protocol,
    evaluate,
    record_episode,
)
from lathe_env.evaluation.scoring import _run_metrics
from lathe_env.params import TurningParams
from lathe_env.stability import b_lim

#: The reduced protocol of ``train.py --reduced`` (2 speeds x 2 widths x 1 seed, 0.3 s).
REDUCED = EvalProtocol(rpm_grid=(1300.0, 1900.0), b_ratios=(0.7, 1.6), seeds=(0,), episode_s=0.3)
DT = 5e-4  # control period of the defaults [s]


class FeedbackPolicy:
    """Voltage proportional to the measured acceleration: its actions depend on the (seeded) sensor noise. (The
    gain is small and of the sign that damps, so no run ends at the damage limit.)"""

    def predict(
        self,
        observation: NDArray[Any],
        state: Any = None,
        episode_start: NDArray[np.bool_] | None = None,
        deterministic: bool = True,
    ) -> tuple[NDArray[np.float32], Any]:
        obs = np.asarray(observation, dtype=np.float64)
        return (0.01 * obs[:, :1]).astype(np.float32), state


# ----------------------------------------------------------------------------------------------- protocol grid
def test_default_protocol_has_60_conditions(p: TurningParams) -> None:
    proto = default_protocol()
    assert proto == EvalProtocol()
    runs = proto.conditions()
    assert len(runs) == 5 * 4 * 3 == 60
    assert {r["rpm"] for r in runs} == {1200.0, 1400.0, 1600.0, 1800.0, 2000.0}
    assert {r["b_ratio"] for r in runs} == {0.7, 1.2, 1.6, 2.0}
    assert {r["seed"] for r in runs} == {0, 1, 2}
    # every (rpm, ratio, seed) exactly once
    assert len({(r["rpm"], r["b_ratio"], r["seed"]) for r in runs}) == 60
    limits = {rpm: float(b_lim(p, rpm)) for rpm in proto.rpm_grid}
    floor = proto.floor(p)
    for r in runs:
        assert r["b_lim"] == pytest.approx(limits[r["rpm"]], rel=1e-12)  # the passive limit at the run's speed
        assert r["b0"] == pytest.approx(r["b_ratio"] * floor, rel=1e-12)  # the same depths at every speed
        q = r["params"]
        assert isinstance(q, TurningParams)
        assert q.cut.b0 == pytest.approx(r["b0"], rel=1e-12)
        assert q.cut.rpm == r["rpm"]
        assert q.sim.episode_s == proto.episode_s == 3.0
        assert q.mech == p.mech and q.valve == p.valve and q.hydraulic == p.hydraulic
    assert proto.steady_window == 1.0


def test_protocol_floor_is_the_smallest_passive_limit(p: TurningParams) -> None:
    """``b_floor``: the smallest analytic passive limit over the grid's speeds (0.1491 mm for the defaults, README),
    so every width of cut below it is passive-stable at every speed of the grid."""
    proto = default_protocol()
    floor = proto.floor(p)
    assert floor * 1e3 == pytest.approx(0.1491, abs=5e-5)
    dense = np.asarray(b_lim(p, np.linspace(1200.0, 2000.0, 801)))
    assert floor == pytest.approx(float(np.min(dense)), rel=1e-3)
    assert all(floor <= float(b_lim(p, rpm)) * (1 + 1e-9) for rpm in proto.rpm_grid)
    single = EvalProtocol(rpm_grid=(1500.0,))
    assert single.floor(p) == pytest.approx(float(b_lim(p, 1500.0)), rel=1e-12)


def test_protocol_episode_length_and_custom_machine(p: TurningParams) -> None:
    proto = EvalProtocol(rpm_grid=(1500.0,), b_ratios=(0.5, 1.0), seeds=(7,), episode_s=0.25)
    stiff = p.replace(mech=p.mech.replace(k_ws=1.5 * p.mech.k_ws))
    runs = proto.conditions(stiff)
    assert len(runs) == 2
    limit = float(b_lim(stiff, 1500.0))  # one speed: the floor is the limit there, of the given machine
    assert limit != pytest.approx(float(b_lim(p, 1500.0)), rel=1e-3)
    assert proto.floor(stiff) == pytest.approx(limit, rel=1e-12)
    for r in runs:
        assert r["params"].sim.episode_s == 0.25
        assert r["params"].sim.max_steps == 500
        assert r["params"].mech == stiff.mech
        assert r["b0"] == pytest.approx(r["b_ratio"] * limit, rel=1e-12)
        assert r["seed"] == 7


@pytest.mark.parametrize(
    "kwargs",
    [
        {"rpm_grid": ()},
        {"rpm_grid": (1500.0, -1.0)},
        {"rpm_grid": (0.0,)},
        {"rpm_grid": (math.nan,)},
        {"rpm_grid": (math.inf,)},
        {"b_ratios": ()},
        {"b_ratios": (-0.1,)},
        {"b_ratios": (math.nan,)},
        {"b_ratios": (math.inf,)},
        {"seeds": ()},
        {"episode_s": 0.0},
        {"episode_s": -1.0},
        {"episode_s": math.nan},
        {"episode_s": math.inf},
        {"start": "bogus"},
    ],
)
def test_invalid_protocol_raises(kwargs: dict[str, Any]) -> None:
    with pytest.raises(ValueError):
        EvalProtocol(**kwargs)


# ------------------------------------------------------------------------------------------------- policies
def test_passive_policy_shapes() -> None:
    pol = PassivePolicy()
    for n in (1, 3, 60):
        actions, state = pol.predict(np.ones((n, 8), dtype=np.float32), state="memory")
        assert actions.shape == (n, 1)
        assert actions.dtype == np.float32
        assert not actions.any()
        assert state == "memory"
    actions, state = pol.predict(np.ones(8, dtype=np.float32))
    assert actions.shape == (1, 1)
    assert state is None


# -------------------------------------------------------------------------------------------- evaluate runs
def test_evaluate_runs_and_summary() -> None:
    res = evaluate(PassivePolicy(), REDUCED, name="passive")
    assert isinstance(res, EvalResult)
    assert res.name == "passive"
    assert len(res.runs) == 4
    keys = {"policy", "rpm", "b_ratio", "b0", "b_lim", "seed", *METRICS, "left_cut", "terminated", "chatter"}
    for run in res.runs:
        assert set(run) == keys
        assert run["policy"] == "passive"
        assert run["u_rms_V"] == 0.0
        assert run["sat_frac"] == 0.0
        assert 0.0 < run["settling_s"] <= REDUCED.episode_s + 1e-12
        assert run["peak_um"] >= run["rms_um"] > 0.0
    s = res.summary()
    assert s["n_runs"] == 4.0
    rms = np.array([r["rms_um"] for r in res.runs])
    assert s["rms_um_mean"] == pytest.approx(float(rms.mean()))
    assert s["rms_um_std"] == pytest.approx(float(rms.std()))
    assert s["no_chatter_frac"] == pytest.approx(np.mean([not r["chatter"] for r in res.runs]))
    assert {f"{m}_{x}" for m in METRICS for x in ("mean", "std")} <= set(s)


def _same_runs(a: list[dict[str, Any]], b: list[dict[str, Any]]) -> bool:
    """Equal run dicts, with NaN equal to NaN (a growth rate may be NaN)."""

    def norm(v: Any) -> Any:
        return "nan" if isinstance(v, float) and math.isnan(v) else v

    return [{k: norm(v) for k, v in r.items()} for r in a] == [{k: norm(v) for k, v in r.items()} for r in b]


@pytest.mark.parametrize("policy_cls", [PassivePolicy, FeedbackPolicy])
def test_evaluate_is_deterministic(policy_cls: type) -> None:
    a = evaluate(policy_cls(), REDUCED)
    b = evaluate(policy_cls(), REDUCED)
    assert _same_runs(a.runs, b.runs)
    assert not any(r["terminated"] for r in a.runs)


def test_seeds_draw_the_sensor_noise() -> None:
    """The seeds matter to a policy that reads the observation (so the determinism test is not vacuous) and
    not to the passive holder, which ignores it."""
    proto = EvalProtocol(rpm_grid=(1500.0,), b_ratios=(0.7,), seeds=(0, 1), episode_s=0.3)
    fb = evaluate(FeedbackPolicy(), proto).runs
    assert fb[0]["rms_um"] != fb[1]["rms_um"]
    passive = evaluate(PassivePolicy(), proto).runs
    assert passive[0]["rms_um"] == passive[1]["rms_um"]


def test_passive_chatter_verdicts() -> None:
    """At 0.7 x the passive floor the passive holder is stable; at 1.6 and 2 x it chatters."""
    proto = EvalProtocol(rpm_grid=(1300.0, 1900.0), b_ratios=(0.7, 1.6, 2.0), seeds=(0,), episode_s=0.3)
    res = evaluate(PassivePolicy(), proto)
    for run in res.runs:
        if run["b_ratio"] < 1.0:
            assert not run["chatter"], run
            assert run["growth"] < 0.0
            assert not run["left_cut"] and not run["terminated"]
        else:
            assert run["chatter"], run
    ratios = {r["b_ratio"]: r for r in res.runs if r["rpm"] == 1300.0}
    assert ratios[2.0]["rms_um"] > ratios[1.6]["rms_um"] > ratios[0.7]["rms_um"]


def test_record_episode_traces(p: TurningParams) -> None:
    q = p.replace(sim=p.sim.replace(episode_s=0.1))
    rec = record_episode(PassivePolicy(), q, seed=0, start="entry")
    n = q.sim.max_steps
    for key in ("t", "vibration", "u", "F_mp", "F_ext", "sat", "in_cut"):
        assert rec[key].shape == (n,), key
    assert np.all(np.diff(rec["t"]) > 0)
    assert rec["t"][-1] == pytest.approx(0.1)
    assert not rec["u"].any()
    assert not bool(rec["terminated"].any())


# ------------------------------------------------------------------------------------ metrics on known signals
def _metrics(
    v: NDArray[np.float64], u: NDArray[np.float64] | None = None, sat: Any = None, i: Any = None
) -> dict[str, Any]:
    """The metrics with the second half of the record as the steady window (rated current 1 A)."""
    n = v.shape[0]
    u = np.zeros(n) if u is None else u
    i = np.zeros(n) if i is None else np.asarray(i, dtype=float)
    sat = np.zeros(n, dtype=bool) if sat is None else np.asarray(sat, dtype=bool)
    return _run_metrics(v, u, i, sat, DT, n // 2, 1.0)


def test_metrics_of_a_pure_sine() -> None:
    A = 1e-5  # 10 um
    t = np.arange(2000) * DT
    m = _metrics(A * np.sin(2 * np.pi * 125.0 * t))  # 125 Hz: the samples hit the crests
    assert m["rms_um"] == pytest.approx(A / math.sqrt(2) * 1e6, rel=0.01)
    assert m["peak_um"] == pytest.approx(A * 1e6, rel=1e-9)
    assert m["settling_s"] == pytest.approx(1.0)  # never settles: the episode length
    assert abs(m["growth"]) < 0.05
    m = _metrics(A * np.sin(2 * np.pi * 147.3 * t + 0.3))  # an arbitrary frequency and phase
    assert m["rms_um"] == pytest.approx(A / math.sqrt(2) * 1e6, rel=0.01)
    assert m["peak_um"] == pytest.approx(A * 1e6, rel=0.01)


@pytest.mark.parametrize("f_hz", [125.0, 147.3, 200.0])
def test_settling_and_growth_of_exponentials(f_hz: float) -> None:
    t = np.arange(2000) * DT  # 1 s
    decay = _metrics(1e-5 * np.exp(-10.0 * t) * np.sin(2 * np.pi * f_hz * t))
    assert decay["settling_s"] == pytest.approx(math.log(10.0) / 10.0, abs=0.02)
    assert decay["growth"] == pytest.approx(-10.0, abs=0.2)
    grow = _metrics(1e-6 * np.exp(2.0 * t) * np.sin(2 * np.pi * f_hz * t))
    assert grow["growth"] == pytest.approx(2.0, abs=0.1)
    assert grow["settling_s"] == pytest.approx(1.0)


def test_voltage_and_saturation_metrics() -> None:
    n = 2000
    v = 1e-6 * np.sin(2 * np.pi * 125.0 * np.arange(n) * DT)
    sat = np.zeros(n, dtype=bool)
    sat[::4] = True  # a quarter of the steps
    u = np.where(np.arange(n) % 2 == 0, 3.0, -3.0)
    m = _metrics(v, u, sat)
    assert m["sat_frac"] == pytest.approx(0.25)
    assert m["u_rms_V"] == pytest.approx(3.0)
    assert _metrics(v, sat=np.ones(n, dtype=bool))["sat_frac"] == 1.0
    assert _metrics(v)["sat_frac"] == 0.0


def test_metrics_of_silence() -> None:
    m = _metrics(np.zeros(2000))
    assert m["rms_um"] == 0.0
    assert m["peak_um"] == 0.0
    assert m["settling_s"] == pytest.approx(1.0)


def test_run_record_does_not_depend_on_the_batch() -> None:
    """A run that hits the damage limit scores the same alone and beside a run that lasts the whole episode."""
    from lathe_env.evaluation import run_lockstep

    proto = EvalProtocol(rpm_grid=(1800.0,), b_ratios=(2.5,), seeds=(0,))
    from lathe_env import default_params

    p = default_params()
    floor = proto.floor(p)
    base = p.replace(cut=p.cut.replace(rpm=1800.0), sim=p.sim.replace(episode_s=1.0))
    hard = base.replace(cut=base.cut.replace(b0=2.5 * floor))
    easy = base.replace(cut=base.cut.replace(b0=0.7 * floor))
    alone = run_lockstep(PassivePolicy(), [hard], [0], {"start": "entry"})
    pair = run_lockstep(PassivePolicy(), [hard, easy], [0, 0], {"start": "entry"})
    assert alone["terminated"][0] and pair["terminated"][0] and not pair["terminated"][1]
    for key in ("vibration", "u", "sat", "in_cut", "F_mp"):
        np.testing.assert_array_equal(alone[key][:, 0], pair[key][:, 0])
    assert alone["vibration"].shape[0] == base.sim.max_steps


def test_a_core_install_evaluates_without_tqdm(monkeypatch: pytest.MonkeyPatch) -> None:
    # tqdm comes with the sb3 extra; without it a progress bar is skipped, not an ImportError
    import builtins

    real_import = builtins.__import__

    def no_tqdm(name: str, *args: Any, **kwargs: Any) -> Any:
        if name.startswith("tqdm"):
            raise ImportError("No module named 'tqdm'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_tqdm)
    res = evaluate(PassivePolicy(), REDUCED, progress=True)
    assert len(res.runs) == 4


class _Constant:
    """A policy that always sends ``value`` (in units of its own action range)."""

    def __init__(self, value: float) -> None:
        self.value = value

    def predict(self, obs: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True) -> Any:
        return np.full((np.asarray(obs).shape[0], 1), self.value, dtype=np.float32), state


@pytest.mark.parametrize(("value", "own"), [(1.0, 1.0), (-3.0, 1.0), (0.5, 0.0)])
def test_saturation_of_the_policys_own_range_is_counted_apart_from_the_hardware(value: float, own: float) -> None:
    """With a 10 mV action range (the shipped SAC's) the policy saturates its own range while the amplifier
    (10 V), the spool and the relief valve stay far from theirs: the two fractions are reported separately."""
    res = evaluate(_Constant(value), REDUCED, name="constant", env_kwargs={"action_volts": 0.01})
    for run in res.runs:
        assert run["own_sat_frac"] == own
        assert run["sat_frac"] == 0.0
    # action 1 = u_max (10 V on v0): even half of it (1.7 x the rated current) holds the spool on its stop, so
    # the hardware saturates whether or not the policy's own range does
    full = evaluate(_Constant(value), REDUCED, name="full range")
    for run in full.runs:
        assert run["own_sat_frac"] == own
        assert run["sat_frac"] > 0.9


# ------------------------------------------------------------------------ steady state, noise floor, chatter rule
def test_growth_fit_standard_error_separates_a_floor_from_growth() -> None:
    """White noise's fitted slope is zero within two standard errors; a 1.5 /s exponential is hundreds of them."""
    from lathe_env.evaluation.metrics import growth_fit

    rng = np.random.default_rng(0)
    t = np.arange(2000) * DT
    g, se = growth_fit(rng.normal(size=2000) ** 2, DT, window=0.05, skip=0.0)
    assert abs(float(g)) < 2 * float(se)
    g, se = growth_fit((np.exp(1.5 * t) * np.sin(2 * np.pi * 148.0 * t)) ** 2, DT, window=0.05, skip=0.0)
    assert float(g) == pytest.approx(1.5, rel=1e-2)
    assert float(g) > 100 * float(se)


def test_steady_metrics_ignore_the_entry_transient() -> None:
    """A decaying entry transient on a flat 1 um floor: steady RMS and peak are the floor's, the transient's peak
    and settling are reported apart, and the current is counted against the rated current."""
    n = 6000  # 3 s
    t = np.arange(n) * DT
    v = 20e-6 * np.exp(-5.0 * t) * np.sin(2 * np.pi * 148.0 * t) + 1e-6 * np.sin(2 * np.pi * 125.0 * t)
    i = np.full(n, 0.003)
    m = _run_metrics(v, np.zeros(n), i, np.zeros(n, dtype=bool), DT, 2000, 0.015)
    assert m["rms_um"] == pytest.approx(1 / math.sqrt(2), rel=0.01)
    assert m["peak_um"] == pytest.approx(1.0, rel=0.02)
    assert m["entry_peak_um"] > 15.0
    assert 0.3 < m["settling_s"] < 0.7
    assert m["i_rms_pct"] == pytest.approx(20.0)


def test_noise_x10_floor_is_not_chatter_and_quiet_twin_is_recorded() -> None:
    """The PID with ten times the sensor noise: its steady RMS rises above 1 um but stays flat over 10 s; the rule
    that fits the noisy run flags such runs (the fit scatters), the quiet twin's does not; and a passive run that
    really grows is still chatter."""
    from agents.pid import CascadePID
    from lathe_env import default_params
    from lathe_env.evaluation.scoring import CHATTER_RMS_UM, _dies_out

    p = default_params()

    def loud(q: TurningParams) -> TurningParams:
        s = q.sensor
        return q.replace(sensor=s.replace(acc_noise=10 * s.acc_noise, current_noise=10 * s.current_noise))

    proto = EvalProtocol(rpm_grid=(1200.0, 1600.0, 2000.0), b_ratios=(1.2, 1.6, 2.0), seeds=(0,))
    res = evaluate(CascadePID(p), proto, variation=loud)
    assert max(r["rms_um"] for r in res.runs) > CHATTER_RMS_UM  # the floor is above the amplitude threshold
    assert not any(r["chatter"] for r in res.runs)
    # where the entry transient has settled the RMS is the noise's (near its limit, 2 x the floor at 1200 and
    # 1600 rpm, the PID's transient decays at only 0.6 /s: the quiet twin there is 0.5 um in the third second)
    settled = [r for r in res.runs if r["growth_quiet"] < -2.0]
    assert len(settled) >= 6
    assert all(r["rms_quiet_um"] < 0.01 * r["rms_um"] for r in settled)
    noisy_fit = [r["rms_um"] > CHATTER_RMS_UM and not _dies_out(r["growth"], r["growth_se"]) for r in res.runs]
    assert any(noisy_fit)  # what the quiet twin is for
    long = evaluate(CascadePID(p), dataclasses.replace(proto, episode_s=10.0, steady_s=5.0), variation=loud)
    assert not any(r["chatter"] for r in long.runs)
    for r3, r10 in zip(res.runs, long.runs, strict=True):  # flat: the 10 s steady RMS is the 3 s one within 40 %
        assert r10["rms_um"] == pytest.approx(r3["rms_um"], rel=0.4)
    grow = evaluate(PassivePolicy(), EvalProtocol(rpm_grid=(1800.0,), b_ratios=(1.6,), seeds=(0,)))
    assert grow.runs[0]["chatter"]


def test_chatter_rule_on_the_quiet_twin() -> None:
    """A quiet twin's vibration above 1 um is chatter unless it dies out (decays faster than 0.1 /s with 97.5 %
    confidence): growing, or held in a saturated limit cycle. Below 1 um a dead-band limit cycle building up at
    nanometres is not; leaving the cut always is; without a quiet twin the noisy run is read the same way.
    The cases are runs of the shipped v1 tables (results/v1/robustness_runs.csv.gz)."""
    from lathe_env.evaluation.scoring import CHATTER_GROWTH, is_chatter

    base = {"terminated": False, "left_cut": False, "rms_um": 0.008, "growth": 0.9, "growth_se": 0.2}
    limit_cycle = {**base, "rms_quiet_um": 0.0057, "growth_quiet": 0.154, "growth_quiet_se": 0.0065}
    assert not is_chatter(limit_cycle)  # the LQG's 6 nm dead-band cycle at 2000 rpm, 2 x the floor
    assert is_chatter({**limit_cycle, "rms_quiet_um": 2.0})  # the same growth at 2 um: a linear instability
    assert is_chatter({**limit_cycle, "left_cut": True})
    # the LQG with the holder body 20 % stiffer (k_b +20 %), 1800 rpm, 2 x the floor, mid-span: a saturated
    # limit cycle at 5.8 um, flat
    saturated = {**base, "rms_um": 5.81, "rms_quiet_um": 5.81, "growth_quiet": 0.013, "growth_quiet_se": 0.006}
    assert is_chatter(saturated)
    # the passive holder with the bar 20 % softer (k_ws -20 %), 1200 rpm, 1.2 x the floor: a slow instability,
    # 0.069 +- 0.004 /s
    assert is_chatter({**saturated, "rms_quiet_um": 2.66, "growth_quiet": 0.069, "growth_quiet_se": 0.004})
    # what is left of an entry transient that dies out is not chatter, at any size, and the margin is the
    # decay rate's 97.5 % bound
    decaying = {**saturated, "growth_quiet": -2.2, "growth_quiet_se": 0.05}
    assert not is_chatter(decaying)
    edge = -CHATTER_GROWTH - 2 * 0.01
    assert not is_chatter({**saturated, "growth_quiet": edge - 1e-3, "growth_quiet_se": 0.01})
    assert is_chatter({**saturated, "growth_quiet": edge + 1e-3, "growth_quiet_se": 0.01})
    assert is_chatter({**saturated, "growth_quiet": math.nan, "growth_quiet_se": math.nan})  # no fit, no proof
    noisy_only = {**base, "rms_quiet_um": math.nan, "growth_quiet": math.nan, "growth_quiet_se": math.nan}
    assert not is_chatter(noisy_only)  # 8 nm
    assert is_chatter({**noisy_only, "rms_um": 3.0})
    assert not is_chatter({**noisy_only, "rms_um": 3.0, "growth": -2.2, "growth_se": 0.05})


RESULTS = Path(__file__).resolve().parents[2] / "results"
#: Every shipped table of runs the chatter rule decides (benchmark and robustness, both rig versions).
SHIPPED_RUNS = sorted(RESULTS.glob("**/*_runs.csv.gz"))


def _shipped_rows(path: Path) -> list[dict[str, Any]]:
    """The runs of a shipped CSV with the chatter rule's inputs as numbers and flags."""
    rows = []
    from lathe_env.evaluation.tables import open_runs

    with open_runs(path) as f:
        for r in csv.DictReader(f):
            m: dict[str, Any] = dict(r)
            for k in (
                "rms_um",
                "rms_quiet_um",
                "growth",
                "growth_se",
                "growth_quiet",
                "growth_quiet_se",
                "b0",
                "b_lim",
            ):
                m[k] = float(r[k])
            for k in ("left_cut", "terminated", "chatter"):
                m[k] = r[k] == "True"
            rows.append(m)
    return rows


def test_shipped_tables_are_decided_by_the_chatter_rule() -> None:
    """Every run of every shipped runs CSV carries the verdict of today's rule (a changed rule needs its tables
    rerun, or they report what the rule no longer says)."""
    from lathe_env.evaluation.scoring import is_chatter

    assert len(SHIPPED_RUNS) >= 4
    for path in SHIPPED_RUNS:
        rows = _shipped_rows(path)
        stale = [r for r in rows if r["chatter"] != is_chatter(r)]
        assert not stale, f"{path.relative_to(RESULTS)}: {len(stale)} of {len(rows)} runs, first {stale[0]}"


@pytest.mark.parametrize("table", ["benchmark_runs.csv.gz", "v1/benchmark_runs.csv.gz"])
def test_passive_verdicts_are_the_analytic_lobes(table: str) -> None:
    """The passive holder chatters exactly where the analytic boundary says it must, b0 > b_lim (section 2), on
    every benchmark run of the rig, a slow instability 0.3 % beyond the boundary included (v1: 1200 rpm, 1.6 x the
    floor, mid-span, 0.039 /s, which a rule that waits for growth above 0.1 /s missed). Runs within 1e-4 of the
    boundary, where the vibration neither grows nor decays, may go either way."""
    from lathe_env.evaluation.scoring import is_chatter

    rows = [r for r in _shipped_rows(RESULTS / table) if r["policy"] == "passive"]
    decided = [r for r in rows if abs(r["b0"] / r["b_lim"] - 1.0) > 1e-4]
    assert len(decided) >= 0.9 * len(rows)
    assert [is_chatter(r) for r in decided] == [r["b0"] > r["b_lim"] for r in decided]
    assert sum(r["b0"] > r["b_lim"] for r in decided) >= 18


class _SchedulingSpy:
    """Voltage 0, and a record of what :meth:`schedule` was told (the interface of a scheduled controller)."""

    def __init__(self) -> None:
        self.told: list[tuple[list[float], list[float], list[float] | None]] = []

    def schedule(self, rpm: Any, b0: Any, position: Any = None) -> None:
        self.told.append((list(rpm), list(b0), None if position is None else list(position)))

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> Any:
        return np.zeros((np.shape(observation)[0], 1), dtype=np.float32), state


def test_a_scheduled_controller_is_told_each_runs_position() -> None:
    """On the realistic rig's protocol every run's parameters hold the bar's modes at its position; the env is
    told the position, so a scheduled controller (the LQG) gets each run's own, the noise-free twins' too, and
    not the parameters' default (mid-span), also under a plant error."""
    proto = EvalProtocol(
        rpm_grid=(1500.0,), b_ratios=(0.7,), seeds=(0,), episode_s=0.02, version=1, positions=(0.1, 0.5, 0.8)
    )
    spy = _SchedulingSpy()
    evaluate(spy, proto)
    assert spy.told[-1][2] == [0.1, 0.5, 0.8] * 2
    spy = _SchedulingSpy()
    evaluate(spy, proto, variation=lambda p: p.replace(mech=p.mech.replace(k_ws=1.2 * p.mech.k_ws)), noise_floor=False)
    assert spy.told[-1][2] == [0.1, 0.5, 0.8]
