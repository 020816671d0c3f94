"""The physics core against oracles: matrix structure, energy, exact discretisation, static deflection,
loss of contact and multiple regeneration, step-halving convergence, batch independence."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
import scipy.signal

from lathe_env import stability
from lathe_env.params import TurningParams
from lathe_env.plant import OUT, PLANT, TurningCore, energy, linear_model, mechanical_matrices, simulate, turning
from lathe_env.plant.maps import discretise


def per_substep(p: TurningParams) -> TurningParams:
    """Same physics sub-step, one sub-step per control step, so every sub-step is observable."""
    return p.replace(sim=p.sim.replace(control_hz=p.sim.control_hz * p.sim.substeps, substeps=1))


def test_matrices_symmetric_and_definite(p: TurningParams) -> None:
    M, H, K = mechanical_matrices(p)
    for X in (M, H, K):
        np.testing.assert_array_equal(X, X.T)
    assert np.all(np.linalg.eigvalsh(M) > 0)
    assert np.all(np.linalg.eigvalsh(H) >= -1e-9)
    eig_k = np.linalg.eigvalsh(K)
    assert np.all(eig_k >= -1e-6)
    assert np.sum(eig_k < 1e-6 * eig_k.max()) == 1  # the eliminator's only spring is the oil column
    # Newton's third law: the jaw spring pulls workpiece and holder with equal and opposite forces
    assert K[1, 2] == K[2, 1] == -p.mech.k_w


def test_state_space_is_the_second_order_model(p: TurningParams) -> None:
    lm = linear_model(p)
    M, H, K = mechanical_matrices(p)
    rng = np.random.default_rng(0)
    x = rng.normal(size=12) * turning.STATE_SCALE
    F, u = 37.0, 1.7
    dx = lm.A @ x + lm.b("F_mp") * F + lm.b("u") * u
    q, v, P = x[0:4], x[4:8], x[8]
    Fext = p.hydraulic.A_p * P
    f = np.array([-F, F, -Fext, Fext])
    np.testing.assert_allclose(M @ dx[4:8] + H @ v + K @ q, f, rtol=1e-9, atol=1e-9 * np.abs(f).max())
    hy, va = p.hydraulic, p.valve
    assert dx[8] == pytest.approx(4 * hy.beta / hy.V0 * (hy.K_q * x[10] - hy.A_p * (x[7] - x[6])), rel=1e-12)
    assert dx[9] == pytest.approx((u - va.R * x[9]) / va.L, rel=1e-12)
    xv_dd = va.omega_n**2 * (x[9] / va.i_max - x[10]) - 2 * va.zeta * va.omega_n * x[11]
    assert dx[11] == pytest.approx(xv_dd, rel=1e-12)


def scaled(X: np.ndarray) -> np.ndarray:
    """A matrix or vector in the states' own units (what 'accurate' means for a badly scaled system)."""
    D = turning.STATE_SCALE
    return X / D[:, None] * D[None, :] if X.ndim == 2 else X / D


def test_discretisation_matches_scipy_and_quadrature(p: TurningParams) -> None:
    lm = linear_model(p)
    h = p.sim.dt
    disc = discretise(p, PLANT)
    B = np.column_stack([lm.b("u"), lm.b("F_mp")])
    Ad, Bd, *_ = scipy.signal.cont2discrete((lm.A, B, np.eye(12), np.zeros((12, 2))), h, method="zoh")
    np.testing.assert_allclose(scaled(disc.Phi), scaled(Ad), rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(scaled(disc.g_u), scaled(Bd[:, 0]), rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(scaled(disc.g_0), scaled(Bd[:, 1]), rtol=1e-7, atol=1e-9)
    kc = p.cut.b0 * p.cut.k_s
    Ac = lm.A - kc * np.outer(lm.b("F_mp"), lm.c("d"))
    for A, got in ((lm.A, disc.g_1), (Ac, disc.g_c1)):
        ramp, _ = scipy.integrate.quad_vec(
            lambda t, A=A: scipy.linalg.expm(A * (h - t)) @ lm.b("F_mp") * (t / h), 0.0, h
        )
        np.testing.assert_allclose(scaled(got), scaled(ramp), rtol=1e-7, atol=1e-9)
    quad, _ = scipy.integrate.quad_vec(lambda t: scipy.linalg.expm(Ac * (h - t)) @ lm.b("F_mp") * (t / h) ** 2, 0.0, h)
    np.testing.assert_allclose(scaled(disc.g_c2), scaled(quad), rtol=1e-7, atol=1e-9)
    # in cut: the cutting stiffness k_c = b0 k_s acts inside the exponential
    np.testing.assert_allclose(scaled(disc.Phi_c), scaled(scipy.linalg.expm(Ac * h)), rtol=1e-8, atol=1e-10)
    # the coil and spool do not feel the mechanics: exact structural zeros survive the scaling
    assert np.max(np.abs(scaled(disc.Phi_c)[9:12, 0:9])) < 1e-12


def test_energy_never_grows_without_cutting_or_flow(p: TurningParams) -> None:
    q = per_substep(p.replace(cut=p.cut.replace(b0=0.0)))
    core = TurningCore(1, q)
    rng = np.random.default_rng(1)
    core.x[0, :9] = rng.normal(size=9) * turning.STATE_SCALE[:9]  # i = x_v = 0: the valve stays closed
    E = [float(energy(q, core.x[0]))]
    for _ in range(4000):
        core.step(np.zeros(1))
        E.append(float(energy(q, core.x[0])))
    E_arr = np.array(E)
    assert np.all(np.diff(E_arr) <= 1e-12 * E_arr[0])
    assert E_arr[-1] < 0.5 * E_arr[0]  # and the dampers do dissipate


def test_energy_is_conserved_without_damping(p: TurningParams) -> None:
    mech = p.mech.replace(h_ct=0.0, h_w=0.0, h_ws=0.0, h_b=0.0, h_e=0.0)
    q = per_substep(p.replace(mech=mech, cut=p.cut.replace(b0=0.0)))
    core = TurningCore(1, q)
    core.x[0, :9] = np.random.default_rng(2).normal(size=9) * turning.STATE_SCALE[:9]
    E0 = float(energy(q, core.x[0]))
    for _ in range(20000):  # 1 s
        core.step(np.zeros(1))
    assert float(energy(q, core.x[0])) == pytest.approx(E0, rel=1e-9)


def test_static_deflection_is_G0_b0_ks_a0(p: TurningParams) -> None:
    q = p.replace(cut=p.cut.replace(b0=0.5 * stability.b_lim(p, p.cut.rpm)))
    out = simulate(q, 4.0, start="entry")[:, 0]
    G0 = stability.frf(q, 0.0).real
    expected = G0 * q.cut.b0 * q.cut.k_s * q.cut.a0
    assert out[-1, OUT.D] == pytest.approx(expected, rel=1e-4)
    assert out[-1, OUT.F_MP] == pytest.approx(q.cut.b0 * q.cut.k_s * q.cut.a0, rel=1e-4)
    # and the steady start sits exactly in that equilibrium
    still = simulate(q, 0.2, start="steady", perturbation=0.0)[:, 0]
    assert np.max(np.abs(still[:, OUT.D] - expected)) < 1e-12 * expected


def test_cutting_force_never_negative_and_tool_leaves_cut(p: TurningParams) -> None:
    q = per_substep(p.replace(cut=p.cut.replace(b0=2.6 * p.cut.b0)))
    out = simulate(q, 1.5, start="entry")[:, 0]
    assert np.all(out[:, OUT.F_MP] >= 0.0)
    out_of_cut = out[:, OUT.IN_CUT] == 0.0
    assert out_of_cut.any(), "strong chatter must lift the tool out of the cut"
    assert np.all(out[out_of_cut, OUT.F_MP] == 0.0)


def test_multiple_regeneration_thicker_chip_next_revolution(p: TurningParams) -> None:
    """Pull the workpiece off the tool: no chip, the old surface stays, and one revolution later the tool meets
    the chip of two feeds there."""
    q = per_substep(p.replace(cut=p.cut.replace(b0=0.3 * stability.b_lim(p, p.cut.rpm))))
    n_rev = round(q.cut.tau * q.sim.control_hz)
    assert n_rev == q.cut.tau * q.sim.control_hz  # a whole number of sub-steps: s(t - tau) is a stored sample
    core = TurningCore(1, q)
    core.reset(0, "steady", perturbation=0.0)
    core.x[0, turning.X_W] += 3 * q.cut.a0  # knock the workpiece off the tool
    kc, a0 = q.cut.b0 * q.cut.k_s, q.cut.a0
    rec = []
    for _ in range(3 * n_rev):
        out = core.step(np.zeros(1))[0].copy()
        s_del = float(core.delayed_surface()[0])
        rec.append((out[OUT.D], out[OUT.F_MP], out[OUT.S], out[OUT.IN_CUT], s_del))
    d, F, s, in_cut, s_del = np.array(rec).T
    cut, air = in_cut == 1.0, in_cut == 0.0
    assert air[:5].all(), "the displaced workpiece is off the tool at first"
    assert cut.sum() > n_rev
    # while cutting the force is the chip force and the surface is the tool's path
    np.testing.assert_allclose(F[cut], kc * (a0 - d[cut] + s_del[cut]), rtol=1e-9)
    np.testing.assert_array_equal(s[cut], d[cut])
    # out of cut: the old surface stays, one feed deeper for the next pass
    np.testing.assert_allclose(s[air], s_del[air] + a0, rtol=1e-12)
    np.testing.assert_allclose(s_del[n_rev:], s[: 2 * n_rev], rtol=1e-12)
    # one revolution after an air cut, where the tool is back in the cut: the chip is two feeds on the surface of
    # two passes ago, minus the motion -- thicker than a nominal chip; eq. 14 with d(t - tau) would be wrong here
    # (the tool did not follow d through the air)
    j = np.flatnonzero(air[: 2 * n_rev] & cut[n_rev : 3 * n_rev]) + n_rev
    assert j.size > 0
    np.testing.assert_allclose(F[j], kc * (2 * a0 - d[j] + s_del[j - n_rev]), rtol=1e-9)
    assert F[j].max() > 1.2 * kc * a0
    assert np.all(F[j] < kc * (a0 - d[j] + d[j - n_rev]))


def trajectory(p: TurningParams, start: str, u: np.ndarray | None = None, duration: float = 0.5) -> np.ndarray:
    out = simulate(p, duration, start=start, u=u)[:, 0]  # type: ignore[arg-type]
    return out[:, OUT.D] - discretise(p, PLANT).d_eq


@pytest.mark.parametrize("start", ["entry", "steady"])
def test_step_halving_changes_trajectory_below_1e3(p: TurningParams, start: str) -> None:
    fine = p.replace(sim=p.sim.replace(substeps=2 * p.sim.substeps))
    a, b = trajectory(p, start), trajectory(fine, start)
    err = np.linalg.norm(a - b) / np.linalg.norm(b)
    assert err < 1e-3
    assert err < 2e-6  # what the quadratic hold of s(t - tau) buys: 1e-3 was the requirement
    # and the method is fourth order while the tool stays in the cut: halving again divides the change by 16
    finer = p.replace(sim=p.sim.replace(substeps=4 * p.sim.substeps))
    err2 = np.linalg.norm(b - trajectory(finer, start)) / np.linalg.norm(b)
    assert 12.0 < err / err2 < 20.0


def test_step_halving_with_saturating_valve(p: TurningParams) -> None:
    n = round(0.5 * p.sim.control_hz)
    u = 10.0 * np.sin(2 * np.pi * 147.0 * np.arange(n) / p.sim.control_hz)
    fine = p.replace(sim=p.sim.replace(substeps=2 * p.sim.substeps))
    a, b = trajectory(p, "entry", u), trajectory(fine, "entry", u)
    assert np.linalg.norm(a - b) / np.linalg.norm(b) < 1e-3
    sat = simulate(p, 0.5, start="entry", u=u)[:, 0, OUT.SPOOL_SAT]
    assert sat.mean() > 0.1  # the spool does hit its stops in this test


def test_batch_envs_are_independent(p: TurningParams) -> None:
    ps = [
        p,
        p.replace(cut=p.cut.replace(rpm=1300.0, b0=2e-4)),
        p.replace(mech=p.mech.replace(m_w=5.0), cut=p.cut.replace(rpm=1999.0)),
    ]
    n = 400
    u = np.random.default_rng(3).uniform(-10, 10, size=(n, 3))
    batch = simulate(ps, n / p.sim.control_hz, start="entry", u=u)
    for e, pe in enumerate(ps):
        single = simulate(pe, n / p.sim.control_hz, start="entry", u=u[:, e])[:, 0]
        np.testing.assert_allclose(batch[:, e], single, rtol=1e-13, atol=1e-300)


def test_buffer_grows_for_a_slower_spindle(p: TurningParams) -> None:
    core = TurningCore(1, p)
    slow = p.replace(cut=p.cut.replace(rpm=300.0))
    core.set_params(0, slow)
    core.reset(0, "entry")
    out = np.array([core.step(np.zeros(1))[0].copy() for _ in range(1000)])
    ref = simulate(slow, 0.5, start="entry")[:, 0]
    np.testing.assert_allclose(out, ref, rtol=1e-13, atol=1e-300)


def test_pressure_relief_and_spool_stops(p: TurningParams) -> None:
    hy = p.hydraulic.replace(P_s=1e5)  # 1 bar: the relief valve acts at once
    q = p.replace(hydraulic=hy)
    out = simulate(q, 0.2, start="entry", u=np.full(400, 10.0))[:, 0]
    core = TurningCore(1, q)
    core.reset(0, "entry")
    for _ in range(400):
        core.step(np.array([10.0]))
        assert abs(core.x[0, turning.P_L]) <= hy.P_s
        assert abs(core.x[0, turning.X_V]) <= 1.0
    assert out[:, OUT.PRESSURE_SAT].any() and out[:, OUT.SPOOL_SAT].any()
    assert np.all(np.abs(out[:, OUT.F_EXT]) <= hy.A_p * hy.P_s * (1 + 1e-12))
    assert np.isclose(np.abs(out[:, OUT.F_EXT]), hy.A_p * hy.P_s, rtol=1e-12).mean() > 0.5


def test_voltage_is_clipped_to_amplifier_range(p: TurningParams) -> None:
    a = simulate(p, 0.05, start="entry", u=np.full(100, 1e6))
    b = simulate(p, 0.05, start="entry", u=np.full(100, p.valve.u_max))
    np.testing.assert_array_equal(a, b)


def test_simulate_rejects_bad_input(p: TurningParams) -> None:
    with pytest.raises(ValueError, match="duration"):
        simulate(p, -1.0)
    with pytest.raises(ValueError, match="u must be finite"):
        simulate(p, 0.01, u=np.full(20, np.nan))
    with pytest.raises(ValueError, match="control_hz"):
        simulate([p, p.replace(sim=p.sim.replace(control_hz=1000.0))], 0.01)
    with pytest.raises(ValueError, match="start"):
        TurningCore(1, p).reset(0, "bogus")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="perturbation"):
        TurningCore(1, p).reset(0, "steady", float("nan"))
