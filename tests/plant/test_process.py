"""The cutting process of rig version 2 (:mod:`lathe_env.plant.process`) against outside oracles: the Kienzle law's
closed forms, the linear loop's stationary variance under the force spectrum, v1 as its limit, reproducible noise."""

from __future__ import annotations

import math

import numpy as np
import pytest

import lathe_env
from lathe_env.analysis.frequency import b_lim, closed_loop_frf, frf
from lathe_env.evaluation.rollout import run_lockstep
from lathe_env.params import TurningParams
from lathe_env.plant import kernel
from lathe_env.plant.core import TurningCore, simulate
from lathe_env.plant.process import HardnessProfile, cutting_force, force_noise_psd, sampled_sigma

V2 = lathe_env.default_params(2)


def quiet_bar(p: TurningParams) -> TurningParams:
    """``p`` with a uniform bar and no sensor noise: the force noise alone drives the loop."""
    return p.replace(
        cut=p.cut.replace(hardness_sigma=0.0),
        sensor=p.sensor.replace(acc_noise=0.0, current_noise=0.0, stroke_noise=0.0),
    )


def test_kienzle_numbers_of_the_default_cut() -> None:
    """kc1.1 = 1500 N/mm^2, mc = 0.22 at h = 0.1 mm: secant 2490 N/mm^2, tangent 1942 (v1's k_s = 2000 matches the
    slope, its static force is 20 % low)."""
    c = V2.cut
    assert c.specific_force(1e-4) / 1e6 == pytest.approx(1500.0 * 0.1**-0.22, rel=1e-12)
    assert c.specific_force(1e-4) / 1e6 == pytest.approx(2489.4, abs=0.1)
    assert c.k_t / 1e6 == pytest.approx(0.78 * 2489.4, abs=0.1)
    assert c.F0 == pytest.approx(c.b0 * 2489.4e6 * 1e-4, rel=1e-4)
    h = np.linspace(0.5e-4, 1.5e-4, 5)
    np.testing.assert_allclose(cutting_force(V2, h), c.b0 * 1500e6 * h * (h / 1e-3) ** -0.22, rtol=1e-12)
    assert cutting_force(V2, -1e-5) == 0.0


def test_the_kernels_force_law_is_the_kienzle_law_everywhere() -> None:
    """The kernel's noise-free force of its chip, by the binomial series near the nominal chip and exp(e log h)
    beyond, is the Kienzle law to 1e-12 over a chattering run (both branches, and out of the cut: 0)."""
    p = V2.replace(cut=V2.cut.replace(force_sigma=0.0, hardness_sigma=0.0, b0=2.0 * V2.cut.b0))
    core = TurningCore(4, p, parallel=False)
    for e in range(4):
        core.reset(e, "entry")
    h, fk = [], []
    for _ in range(3000):  # 2.5 x the limit chatters from entry until the tool leaves the cut
        core.step(np.zeros(4))
        h.append(core.proc_state[:, 1].copy())
        fk.append(core.proc_state[:, 2].copy())
    ha, fa = np.concatenate(h), np.concatenate(fk)
    near = np.abs(ha / p.cut.a0 - 1.0) < 0.05
    assert near.any() and (~near & (ha > 0)).any() and (ha <= 0).any()  # every branch is met
    np.testing.assert_allclose(fa, cutting_force(p, ha), rtol=1e-12, atol=0.0)


def test_the_static_deflection_is_the_kienzle_force_on_the_static_compliance() -> None:
    """Steady cutting from tool entry, no noise: d settles at F_K(a0) (1/k_ct + 1/(k_ws + k_w k_b / (k_w + k_b)))
    (the eliminator free, the oil column unloaded), the chip at a0 every revolution."""
    p = quiet_bar(V2).replace(cut=V2.cut.replace(force_sigma=0.0, hardness_sigma=0.0))
    p = p.replace(cut=p.cut.replace(b0=0.5 * float(b_lim(p, p.cut.rpm))))
    m = p.mech
    force = p.cut.b0 * 1500e6 * p.cut.a0 * (p.cut.a0 / 1e-3) ** -0.22
    closed = force * (1.0 / m.k_ct + 1.0 / (m.k_ws + m.k_w * m.k_b / (m.k_w + m.k_b)))
    out = simulate(p, 3.0, start="entry")
    d_end = out[-400:, 0, 0]
    assert np.mean(d_end) == pytest.approx(closed, rel=1e-6)
    assert np.ptp(d_end) < 1e-6 * closed  # the entry transient has died out


def test_v2_with_the_linear_law_and_no_noise_is_v1() -> None:
    """Rig v2 with the paper's linear law, no force noise and a uniform bar runs v1's physics, to rounding."""
    v1 = lathe_env.default_params(1)
    p2 = V2.replace(cut=v1.cut)
    assert p2.version == 2 and p2.cut.force_law == "linear" and p2.cut.force_sigma == 0.0
    u = 0.3 * np.sin(np.arange(1000) * 0.05)
    a, b = simulate(v1, 0.5, start="entry", u=u), simulate(p2, 0.5, start="entry", u=u)
    scale = np.max(np.abs(a), axis=(0, 1)) + 1e-300
    assert np.max(np.abs(a - b) / scale) < 1e-9


def test_the_force_noise_is_the_documented_process() -> None:
    """eps at the control instants: standard deviation s = sigma / sqrt(x coth x) (the samples' own), correlation
    e^{-w_c dt} at a lag of dt."""
    p = V2.replace(cut=V2.cut.replace(force_corner_hz=500.0, hardness_sigma=0.0, b0=1e-4))
    core = TurningCore(8, p, parallel=False)
    for e in range(8):
        core.seed_force_noise(e, e)
        core.reset(e, "steady", 0.0)
    eps = np.array([(core.step(np.zeros(8)), core.eps.copy())[1] for _ in range(20000)])
    assert eps.std() == pytest.approx(sampled_sigma(p), rel=0.02)
    x = math.pi * 500.0 * p.sim.dt
    assert sampled_sigma(p) == pytest.approx(0.05 / math.sqrt(x / math.tanh(x)), rel=1e-12)
    for lag in (1, 2):
        r = np.mean(eps[lag:] * eps[:-lag]) / np.mean(eps * eps)
        assert r == pytest.approx(math.exp(-2 * math.pi * 500.0 * lag * p.sim.dt_control), abs=0.02)
    # the documented spectrum integrates to the force's variance
    w = np.linspace(-2e6, 2e6, 2_000_001)
    assert np.trapezoid(force_noise_psd(p, w), w) == pytest.approx((p.cut.F0 * 0.05) ** 2, rel=0.01)


def test_an_envs_force_noise_depends_on_its_seed_alone() -> None:
    """The same seed gives the same run in a batch of one and in a batch of eight (reset at another point of the
    noise block), and the threaded kernel gives the serial one's run to the bit."""
    p = quiet_bar(V2)

    def run(n: int, e: int, parallel: bool, warmup: int) -> np.ndarray:
        core = TurningCore(n, p, parallel=parallel)
        for _ in range(warmup):
            core.step(np.zeros(n))
        for i in range(n):
            core.seed_force_noise(i, 100 + i if i != e else 7)
            core.reset(i, "steady", 1e-6)
        return np.array([core.step(np.full(n, 0.1))[e].copy() for _ in range(300)])

    ref = run(1, 0, False, 0)
    np.testing.assert_array_equal(ref, run(8, 5, False, 37))
    np.testing.assert_array_equal(ref, run(8, 5, True, 37))
    assert not np.array_equal(ref, run(1, 0, False, 0)[::-1])


def test_the_threaded_kernel_keeps_the_process_state() -> None:
    a, b = (TurningCore(4, V2, parallel=False) for _ in range(2))
    for core in (a, b):
        for e in range(4):
            core.seed_force_noise(e, e)
            core.reset(e, "steady", 1e-6)
    for _ in range(20):
        for core, fn in ((a, kernel.step_serial), (b, kernel.step_parallel)):
            fn(core.arrays, np.full(4, 0.2))
    for name in ("x", "out", "proc_state", "F", "rng"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def test_the_hardness_profile_has_its_statistics() -> None:
    """Over many bars: eta has the standard deviation sigma and the Gaussian covariance of length l."""
    rng = np.random.default_rng(0)
    x = np.array([0.2, 0.2 + V2.cut.hardness_length])
    etas = np.array([HardnessProfile.draw(V2, rng).eta(x) for _ in range(4000)])
    assert etas[:, 0].std() == pytest.approx(V2.cut.hardness_sigma, rel=0.05)
    assert np.corrcoef(etas.T)[0, 1] == pytest.approx(math.exp(-0.5), abs=0.05)


# ---------------------------------------------------------------------------------------------- the variance oracle
#: The conditions of the oracle: (rpm, width of cut / b_lim), mid-span (chosen before the results were known: the
#: issue's 0.5 and 0.8 of the limit at its speeds).
CONDITIONS = [(1500.0, 0.5), (1200.0, 0.8), (2000.0, 0.8)]


def _linear_rig(rpm: float, ratio: float) -> TurningParams:
    """v2 at a condition, made linear for the oracle: no valve threshold, hysteresis, sensor noise or material
    variation (the stops are never reached)."""
    p = quiet_bar(V2)
    p = p.replace(valve=p.valve.replace(threshold=0.0, hysteresis=0.0), cut=p.cut.replace(rpm=rpm))
    return p.replace(cut=p.cut.replace(b0=ratio * float(b_lim(p, rpm))), sim=p.sim.replace(episode_s=6.0))


def _stationary_variance(p: TurningParams, controller: object | None) -> float:
    """``integral |T(j w)|^2 S_F(w) dw`` over all w, ``T = G / (1 + k_c (1 - e^{-j w tau}) G)`` with ``G`` the
    structure's compliance at the cut (with the controller closing the valve loop)."""
    kc = p.cut.b0 * p.cut.k_t
    f = np.concatenate([np.arange(0.01, 1000.0, 0.01), np.arange(1000.0, 20000.0, 0.5)])
    w = 2 * np.pi * f
    G = frf(p, w) if controller is None else closed_loop_frf(p, w, controller)  # type: ignore[arg-type]
    T = G / (1 + kc * (1 - np.exp(-1j * w * p.cut.tau)) * G)
    return float(2 * np.trapezoid(np.abs(T) ** 2 * force_noise_psd(p, w), w))


@pytest.mark.slow
@pytest.mark.parametrize("name", ["passive", "pid", "lqg"])
def test_the_simulated_variance_is_the_linear_loops(name: str) -> None:
    """128 runs of 5 s (after 1 s of settling, 2.7 of the slowest loop's time constants) from steady cutting
    against the stationary variance of the linear loop under the force spectrum, within 5 % at each condition
    (measured: passive 0.982 / 1.016 / 0.995, PID 0.991 / 0.993 / 0.955, LQG 0.997 / 0.997 / 0.998; the PID's
    sampled loop is emulated, without aliasing)."""
    from agents.baselines.lqg import LQG
    from agents.baselines.pid import CascadePID
    from lathe_env.evaluation.rollout import PassivePolicy

    for rpm, ratio in CONDITIONS:
        p = _linear_rig(rpm, ratio)
        policy: object
        if name == "passive":
            policy, ctrl = PassivePolicy(), None
        elif name == "pid":
            policy = ctrl = CascadePID(p)
        else:
            lqg = LQG(V2)
            lqg.schedule(np.array([rpm]), np.array([p.cut.b0]), None)
            policy, ctrl = lqg, lqg.design_for(rpm, p.cut.b0, None)
        n = 128
        rec = run_lockstep(policy, [p] * n, list(range(n)), {"start": "steady", "perturbation": 0.0}, None, None)
        var = np.mean(rec["vibration"][2000:] ** 2)
        ratio_measured = var / _stationary_variance(p, ctrl)
        print(name, rpm, ratio, f"{ratio_measured:.4f}")
        assert ratio_measured == pytest.approx(1.0, abs=0.05), (rpm, ratio)
