"""The LQG baseline: its design model against the analytic lobes (and step halving), its law against its own
linear model, its analytic lobes against the semi-discretisation, the scheduling (nominal model only), the null
shift's cancellation and the errors of bad input."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.optimize import brentq

from agents.lqg import LQG, LQGWeights, delayed_model, design
from lathe_env import stability
from lathe_env.evaluation import run_lockstep
from lathe_env.params import TurningParams, default_params
from lathe_env.workpiece import bar_at


def _model_limit(p: TurningParams, rpm: float) -> float:
    """The passive stability limit of the design model (spectral radius of ``F`` = 1; the drift at 1 left out)."""

    def rho(b: float) -> float:
        F = delayed_model(p.replace(cut=p.cut.replace(rpm=rpm, b0=b))).F
        lam = np.linalg.eigvals(F)
        return float(np.max(np.abs(lam[np.abs(lam - 1.0) > 1e-9]))) - 1.0

    ref = float(stability.b_lim(p, rpm))
    return float(brentq(rho, 0.5 * ref, 1.5 * ref, xtol=1e-10))


@pytest.mark.parametrize("version", [0, 1])
def test_design_model_has_the_analytic_passive_limit_to_second_order_in_the_step(version: int) -> None:
    """The model's delay and cutting force are right: its passive limit lies within 8 % of the analytic lobes at
    the control rate, and halving the step (4 kHz) quarters the error (the delayed term at the period's midpoint:
    second order, as the semi-discretisation's 1.7, 0.42, 0.11 % at 160, 320, 640 steps per delay)."""
    p = default_params(version)
    rpm = 1500.0
    exact = float(stability.b_lim(p, rpm, df_hz=0.01))
    e1 = _model_limit(p, rpm) / exact - 1.0
    fast = p.replace(sim=p.sim.replace(control_hz=4000.0))
    e2 = _model_limit(fast, rpm) / exact - 1.0
    assert 0.0 < e1 < 0.08
    assert 0.15 < e2 / e1 < 0.35


def test_frequency_response_is_the_state_space_at_every_frequency() -> None:
    """The eigen-decomposition path equals ``C (zI - A)^-1 B + D`` solved directly, times the hold."""
    d = design(default_params(1).replace(cut=default_params(1).cut.replace(b0=3e-4)))
    ss = d.discrete_state_space()
    w = 2 * np.pi * np.array([10.0, 147.0, 151.3, 420.0, 990.0])
    got = d.frequency_response(w)
    z = np.exp(1j * w * d.Ts)
    n = ss.A.shape[0]
    for m in range(len(got)):
        ref = np.array([ss.C[0] @ np.linalg.solve(zz * np.eye(n) - ss.A, ss.B[:, m]) + ss.D[0, m] for zz in z])
        ref *= (1 - np.exp(-1j * w * d.Ts)) / (1j * w * d.Ts)
        np.testing.assert_allclose(got[m], ref, rtol=1e-6)


@pytest.mark.parametrize("version", [0, 1])
def test_predict_is_the_linear_controller_below_saturation(version: int) -> None:
    """Batched ``predict`` on scaled observations runs the linear law of ``discrete_state_space`` step by step."""
    from lathe_env.envs.batch import ACC_SCALE, STROKE_SCALE

    p = default_params(version)
    lqg = LQG(p)
    ss = lqg.discrete_state_space()
    rng = np.random.default_rng(0)
    n_steps = 60
    y = rng.normal(size=(n_steps, len(ss.inputs))) * np.array([0.05, 1e-5, 1e-6][: len(ss.inputs)])
    xc = np.zeros(ss.A.shape[0])
    ref = []
    for k in range(n_steps):
        ref.append(float(ss.C[0] @ xc + ss.D[0] @ y[k]))
        xc = ss.A @ xc + ss.B @ y[k]
    i_scale = p.valve.u_max / p.valve.R
    state = None
    got = []
    for k in range(n_steps):
        obs = np.zeros((2, 8))
        obs[:, 0], obs[:, 1] = y[k, 0] / ACC_SCALE, y[k, 1] / i_scale
        if version == 1:
            obs[:, 2] = y[k, 2] / STROKE_SCALE
        act, state = lqg.predict(obs, state, np.array([k == 0] * 2))
        got.append(float(act[0, 0]) * p.valve.u_max)
        assert act[0, 0] == act[1, 0]
    assert max(abs(r) for r in ref) < p.valve.u_max  # below saturation: the comparison is of the linear law
    np.testing.assert_allclose(got, ref, rtol=1e-5, atol=1e-6 * max(abs(r) for r in ref))


@pytest.mark.slow
def test_lobes_of_a_design_agree_with_the_semi_discretisation() -> None:
    """Two independent methods (frequency domain with the sample-and-hold, and the semi-discretised map with the
    sampling and the latency exact) give one limit for a fixed design on the realistic rig."""
    lqg = LQG(default_params(1))
    m = lqg.machine(1500.0, 3e-4, 0.5)
    d = lqg.design_for(1500.0, 3e-4, 0.5)
    fd = float(stability.b_lim(m, 1500.0, controller=d, df_hz=0.05))
    sd = stability.sd_b_lim(m, 1500.0, controller=d, bracket=(0.7 * fd, 1.3 * fd), tol=1e-3)
    assert sd == pytest.approx(fd, rel=6e-3)


def test_the_scheduled_limit_beats_the_passive_one_and_the_design_is_stable_there() -> None:
    """At 1500 rpm the scheduled LQG's limit is the largest depth whose design holds: its loop is stable there
    (semi-discretisation), not at 3 % above it, and the limit is well above the passive one."""
    p = default_params(0)
    lqg = LQG(p)
    b = lqg.b_lim(1500.0, rtol=1e-2)
    assert b > 3 * float(stability.b_lim(p, 1500.0))
    assert stability.sd_spectral_radius(lqg.machine(1500.0, b), b, lqg.design_for(1500.0, b)) < 1.0
    above = 1.03 * b
    assert stability.sd_spectral_radius(lqg.machine(1500.0, above), above, lqg.design_for(1500.0, above)) >= 1.0


@pytest.fixture
def fresh_designs(monkeypatch: pytest.MonkeyPatch) -> None:
    """An empty process-wide design cache for this test (designs are shared by every LQG of a process)."""
    from collections import OrderedDict

    import agents.baselines.lqg as lqg_module

    monkeypatch.setattr(lqg_module, "_DESIGNS", OrderedDict())


@pytest.mark.usefixtures("fresh_designs")
def test_schedule_takes_what_the_machine_knows_not_the_drawn_plant() -> None:
    """run_lockstep tells the LQG each run's speed, depth and position; a run on a varied plant (k_ws + 20 %)
    gets the same design as the nominal run: the LQG models the nominal machine only."""
    p = bar_at(default_params(1), 0.3)
    lqg = LQG(default_params(1))
    nominal = p.replace(cut=p.cut.replace(rpm=1700.0, b0=2e-4), sim=p.sim.replace(episode_s=0.01))
    varied = nominal.replace(mech=nominal.mech.replace(k_ws=1.2 * nominal.mech.k_ws))
    run_lockstep(lqg, [nominal, varied], [0, 1], {"start": "entry", "position": 0.3})
    assert lqg._scheduled == [(1700.0, 2e-4, 0.3)] * 2
    assert len(lqg.designs) == 1
    ref = design(bar_at(default_params(1), 0.3).replace(cut=nominal.cut), lqg.weights)
    np.testing.assert_allclose(next(iter(lqg.designs.values())).K, ref.K)


def test_position_changes_the_design_on_v1_only() -> None:
    """The bar is stiff near its supports: the v1 design at 0.1 m differs from mid-span's; v0 ignores it."""
    v1 = LQG(default_params(1))
    assert not np.allclose(v1.design_for(1500.0, 2e-4, 0.1).K[:5], v1.design_for(1500.0, 2e-4, 0.5).K[:5])
    v0 = LQG(default_params(0))
    assert v0.design_for(1500.0, 2e-4, 0.1) is v0.design_for(1500.0, 2e-4, 0.5)


@pytest.mark.parametrize(("rpm", "position"), [(1000.0, 0.5), (2050.0, 0.2)])
def test_the_doubling_solver_gives_the_schur_design(rpm: float, position: float) -> None:
    """The two Riccati solvers solve one equation: on v2 at the slowest speed of the machinist's grid (139 states)
    and at its best one near a support, the gains of the regulator (K) and of the filter (M) agree to 1e-4 of
    their size (the Schur method's own rounding on this pencil is a few 1e-6 of the solution, measured), and the
    closed loops have the same slowest pole to 1e-6."""
    p = default_params(2)
    a = LQG(p).design_for(rpm, 2e-4, position)
    b = LQG(p, solver="doubling").design_for(rpm, 2e-4, position)
    assert a is not b
    assert np.linalg.norm(b.K - a.K) <= 1e-4 * np.linalg.norm(a.K)
    assert np.linalg.norm(b.M - a.M) <= 1e-4 * np.linalg.norm(a.M)

    def rho(d: Any) -> float:  # the slowest regulator pole, the null shift's integrator (a pole at 1) left out
        lam = np.linalg.eigvals(d.F - np.outer(d.G, d.K))
        return float(np.max(np.abs(lam[np.abs(lam - 1.0) > 1e-9])))

    assert rho(b) == pytest.approx(rho(a), abs=1e-6) and rho(a) < 1.0
    with pytest.raises(ValueError, match="solver must be one of"):
        LQG(p, solver="newton")


def test_the_doubling_solution_is_kept_where_it_beats_the_schur_one(monkeypatch: pytest.MonkeyPatch) -> None:
    """Near a support (v2, 150 mm, 1000 and 2050 rpm) the regulator's doubling solution has a relative residual
    near 1e-7, more than the old 1e-9 bound but below the Schur method's on the same equation (7e-7 and 2e-6,
    measured): ``dare(..., "doubling")`` keeps it (scipy is not called), and it solves the equation better."""
    import scipy.linalg

    from agents.baselines import riccati
    from agents.baselines.lqg import default_weights, delayed_model

    w = default_weights(2)
    calls: list[int] = []
    real = scipy.linalg.solve_discrete_are

    def spy(*args: Any) -> Any:
        calls.append(1)
        return real(*args)

    def rel(A: Any, B: Any, Q: Any, R: Any, X: Any) -> float:
        res = A.T @ X @ A - A.T @ X @ B @ np.linalg.solve(R + B.T @ X @ B, B.T @ X @ A) + Q - X
        return float(np.linalg.norm(res) / (np.linalg.norm(Q) + np.linalg.norm(A.T @ X @ A)))

    for rpm in (1000.0, 2050.0):
        q = bar_at(default_params(2), 0.15)
        mdl = delayed_model(q.replace(cut=q.cut.replace(rpm=rpm, b0=2e-4)))
        nc = mdl.n_ctrl
        F, G = mdl.F[:nc, :nc], mdl.G[:nc, None]
        Q = np.outer(mdl.c_d[:nc], mdl.c_d[:nc]) / w.d_ref**2 + np.outer(mdl.c_s[:nc], mdl.c_s[:nc]) / w.s_ref**2
        R = np.array([[1.0 / w.u_ref**2]])
        schur = np.asarray(scipy.linalg.solve_discrete_are(F, G, Q, R))
        monkeypatch.setattr(scipy.linalg, "solve_discrete_are", spy)
        X = riccati.dare(F, G, Q, R, "doubling")
        monkeypatch.undo()
        assert not calls
        assert 1e-9 < rel(F, G, Q, R, X) <= riccati.DOUBLING_RESIDUAL
        assert rel(F, G, Q, R, X) < 0.5 * rel(F, G, Q, R, schur)
        assert np.linalg.norm(X - schur) <= 1e-4 * np.linalg.norm(schur)


def test_the_sparse_product_is_the_dense_one() -> None:
    """The filter's product on its non-zero entries only: the same actions as the dense product over a pass's first
    0.2 s on v2 at two speeds and positions side by side (the delays, so the states, differ), to the rounding of
    the sums."""
    p = default_params(2).replace(sim=default_params(2).sim.replace(episode_s=0.2))
    runs = [p.replace(cut=p.cut.replace(rpm=r, b0=2e-4)) for r in (1200.0, 2050.0)]
    opts = {"start": "entry", "position": np.array([0.3, 0.5])}
    dense = run_lockstep(LQG(p), runs, [0, 1], opts, keys=["u", "vibration"])
    sparse = run_lockstep(LQG(p, sparse=True), runs, [0, 1], opts, keys=["u", "vibration"])
    assert np.max(np.abs(dense["u"])) > 0.05  # the law acts
    assert np.allclose(sparse["u"], dense["u"], rtol=0.0, atol=1e-9 * p.valve.u_max)
    assert np.allclose(sparse["vibration"], dense["vibration"], rtol=0.0, atol=1e-12)


@pytest.mark.usefixtures("fresh_designs")  # the test edits its designs: they must not leak into other tests
def test_the_null_shift_estimate_holds_the_stroke() -> None:
    """A 2 % null shift (the catalogue maximum) is estimated and cancelled: the stroke's mean over the second
    second stays within 20 um of its unbiased value; without the feedforward it drifts further."""
    p = default_params(1)
    q = bar_at(p, 0.5)
    q = q.replace(cut=q.cut.replace(rpm=1600.0, b0=2.5e-4), sim=q.sim.replace(episode_s=2.0))
    biased = q.replace(valve=q.valve.replace(null_bias=0.02))
    lqg = LQG(p)
    rec = run_lockstep(lqg, [q, biased], [0, 0], {"start": "entry", "position": 0.5})
    half = rec["stroke"].shape[0] // 2
    offset = float(np.mean(rec["stroke"][half:, 1]) - np.mean(rec["stroke"][half:, 0]))
    assert abs(offset) < 20e-6
    assert not rec["at_end_stop"].any()
    # the same LQG without the null shift's feedforward (its last gain) leaves a larger offset
    for d in lqg.designs.values():
        d.K[-1] = 0.0
    lqg._stacked_key = None
    rec2 = run_lockstep(lqg, [biased], [0], {"start": "entry", "position": 0.5})
    assert abs(float(np.mean(rec2["stroke"][half:, 0]) - np.mean(rec["stroke"][half:, 0]))) > 2 * abs(offset)


def test_bad_input_is_a_clear_error() -> None:
    lqg = LQG(default_params(0))
    with pytest.raises(ValueError, match="one entry per env"):
        lqg.schedule(rpm=[1500.0, 1600.0], b0=[2e-4])
    with pytest.raises(ValueError, match="rpm must be finite"):
        lqg.schedule(rpm=[float("nan")], b0=[2e-4])
    with pytest.raises(ValueError, match="observation must be"):
        lqg.predict(np.zeros((3, 1)))
    with pytest.raises(ValueError, match="d_ref"):
        LQGWeights(d_ref=0.0)


def test_tune_picks_the_worst_case_best_and_writes_every_candidate(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The choice: most chatter-free runs in the worst variation first, then the lowest worst-variation RMS; the
    file holds the weights, every candidate and the command (the robustness runs stubbed by their figures)."""
    import json

    import lathe_env.evaluation as ev
    from agents import lqg as mod

    def fake(policy: LQG, grid: object, **_: object) -> object:
        w = policy.weights
        worst_ok = 1.0 if w.force_noise < 0.5 else 0.5  # the fast filters fail one plant error
        summary = {
            "nominal": {"rms_um_mean": w.u_ref, "no_chatter_frac": 1.0},
            "mean": {"rms_um_mean": 2 * w.u_ref},
            "worst": {
                "no_chatter_frac": worst_ok,
                "chatter_variation": "latency +1 step",
                "rms_um_mean": w.u_ref * w.force_noise,
                "rms_variation": "sensor noise x3",
            },
        }
        return type("R", (), {"summary": lambda self: summary})()

    monkeypatch.setattr(ev, "evaluate_robustness", fake)
    out = tmp_path / "w.json"
    chosen, rows = mod.tune(0, out)
    assert len(rows) == len(mod.U_REFS) * len(mod.FORCE_NOISES)
    assert (chosen.u_ref, chosen.force_noise) == (0.3, 0.1)  # smallest worst RMS among the fully robust ones
    data = json.loads(out.read_text())
    assert data["weights"]["u_ref"] == 0.3 and len(data["candidates"]) == len(rows)
    assert "tune-lqg --version 0" in data["command"]
    assert LQGWeights.load(out) == chosen


def test_the_shipped_weights_are_the_tuned_ones() -> None:
    """LQG() reads the weights file of its rig version (written by tune-lqg), whose choice is among its own
    candidates and is fully chatter-free in the worst variation, or the best there is."""
    import json

    from agents.baselines.lqg import WEIGHTS_FALLBACK
    from agents.lqg import WEIGHTS_FILES, default_weights

    for version, path in WEIGHTS_FILES.items():
        if not path.exists():  # a rig without a tuning of its own reads another's (v2: v1's)
            assert default_weights(version) == default_weights(WEIGHTS_FALLBACK[version])
            path = WEIGHTS_FILES[WEIGHTS_FALLBACK[version]]
        data = json.loads(path.read_text())
        assert LQG(default_params(version)).weights == default_weights(version) == LQGWeights(**data["weights"])
        best_ok = max(c["worst_no_chatter"] for c in data["candidates"])
        assert data["chosen"]["worst_no_chatter"] == best_ok


def test_a_design_without_sensor_noise_is_a_clear_error() -> None:
    p = default_params(0)
    quiet = p.replace(sensor=p.sensor.replace(current_noise=0.0))
    with pytest.raises(ValueError, match=r"sensor noise > 0 .* zero on: i"):
        design(quiet)


def test_the_riccati_fallback_solves_where_the_schur_solver_gives_up(monkeypatch: pytest.MonkeyPatch) -> None:
    """The doubling algorithm gives scipy's Kalman gain where scipy works, and a stable design where scipy's
    generalized-Schur ordering fails (v0, 1600 rpm, the passive floor: one of the grid's ill-conditioned pencils)."""
    import scipy.linalg

    from agents import lqg as mod

    p = default_params(0)
    weights = mod.default_weights(0)
    ok = design(p, weights)

    def refuse(*args: object) -> None:
        raise ValueError("Reordering of (A, B) failed")

    monkeypatch.setattr(scipy.linalg, "solve_discrete_are", refuse)
    doubled = design(p, weights)
    monkeypatch.undo()
    # the same law: the LQR gain, the filter's acceleration gain, and the loop's spectral radius at the cut (the
    # current's gain is ill-determined: nothing but the voltage drives the coil, so its variance tends to zero)
    np.testing.assert_allclose(doubled.K, ok.K, rtol=2e-3, atol=1e-8 * np.abs(ok.K).max())
    np.testing.assert_allclose(doubled.M[:, 0], ok.M[:, 0], rtol=1e-3, atol=1e-6 * np.abs(ok.M[:, 0]).max())
    b0 = p.cut.b0
    rho = [stability.sd_spectral_radius(p, b0, d) for d in (ok, doubled)]
    assert rho[1] == pytest.approx(rho[0], abs=1e-4)
    hard = p.replace(cut=p.cut.replace(rpm=1600.0, b0=1.49e-4))
    # scipy's generalized-Schur ordering fails at this pencil with some LAPACK builds and solves it with others
    # (whether it does is the host's): the design must be stable either way, and the fallback alone too
    monkeypatch.setattr(scipy.linalg, "solve_discrete_are", refuse)
    fallback = design(hard, weights)
    monkeypatch.undo()
    for d in (design(hard, weights), fallback):
        poles = stability.closed_loop_poles(hard, d)
        assert np.max(np.abs(poles)) <= 1.0 + 1e-9
        assert float(stability.b_lim(hard, 1600.0, controller=d, df_hz=0.25)) > 1.49e-4


def test_the_evaluation_runs_the_design_of_each_runs_position() -> None:
    """Scored on the realistic rig's protocol, the LQG runs the design of each run's tool position (the bar is
    10 x stiffer near a support than mid-span): at 100 and 800 mm its own design there, whose steady output is
    far below the mid-span design's run at the same place (its sensors' noise fed back through a law made for the
    soft bar)."""
    from lathe_env.evaluation import EvalProtocol, evaluate

    p = default_params(1)
    proto = EvalProtocol(
        rpm_grid=(1600.0,), b_ratios=(0.7,), seeds=(0,), episode_s=1.0, version=1, positions=(0.1, 0.5, 0.8)
    )
    lqg = LQG(p)
    res = evaluate(lqg, proto, noise_floor=False)
    assert [c[2] for c in lqg._scheduled] == [0.1, 0.5, 0.8]
    b0 = proto.conditions()[0]["b0"]
    for x in (0.1, 0.8):
        assert (1600.0, round(b0 * 1e9) / 1e9, x) in lqg.designs

    # the mid-span design where the tool is at 100 mm (what a controller that ignored the position would run)
    class MidSpan(LQG):
        def schedule(self, rpm: Any, b0: Any, position: Any = None) -> None:
            super().schedule(rpm, b0, [0.5] * len(rpm))

    mid = evaluate(MidSpan(p), proto, noise_floor=False)
    u_own = [r["u_rms_V"] for r in res.runs]
    u_mid = [r["u_rms_V"] for r in mid.runs]
    assert u_own[0] < 0.7 * u_mid[0] and u_own[2] < 0.7 * u_mid[2]
    assert u_own[1] == pytest.approx(u_mid[1], rel=1e-12)
