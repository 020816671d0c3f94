"""The analytic oracle against independent reference figures and closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg

from lathe_env import stability
from lathe_env.params import TurningParams
from lathe_env.plant import linear_model, mechanical_matrices, static_equilibrium


def test_undamped_natural_frequencies_match_reference(p: TurningParams) -> None:
    M, _, K = mechanical_matrices(p)
    kh = p.hydraulic.k_h
    K = K.copy()
    K[2:4, 2:4] += kh * np.array([[1.0, -1.0], [-1.0, 1.0]])  # closed valve: the oil column is a spring
    f = np.sqrt(scipy.linalg.eigh(K, M, eigvals_only=True)) / (2 * math.pi)
    np.testing.assert_allclose(f, [145.1, 175.2, 949.3, 1125.4], atol=0.1)
    # the same modes appear in the 12-state model with the dampers removed
    mech0 = p.mech.replace(h_ct=0.0, h_w=0.0, h_ws=0.0, h_b=0.0, h_e=0.0)
    lam = np.linalg.eigvals(linear_model(p.replace(mech=mech0)).A)
    osc = np.sort(np.unique(np.round(np.abs(lam.imag[np.abs(lam.real) < 1e-6]) / (2 * math.pi), 6)))
    np.testing.assert_allclose(osc[osc > 1.0], f, rtol=1e-6)


def test_frf_matches_direct_solve(p: TurningParams) -> None:
    lm = linear_model(p)
    w = 2 * math.pi * np.array([10.0, 100.0, 147.0, 175.0, 600.0, 949.0, 1125.0, 2500.0])
    G = stability.frf(p, w)
    direct = [lm.c("d") @ np.linalg.solve(1j * wi * np.eye(12) - lm.A, lm.b("F_mp")) for wi in w]
    np.testing.assert_allclose(G, direct, rtol=1e-8)


def test_frf_static_is_static_compliance(p: TurningParams) -> None:
    _, d_eq = static_equilibrium(p)
    F0 = p.cut.b0 * p.cut.k_s * p.cut.a0
    assert stability.frf(p, 0.0) == pytest.approx(d_eq / F0, rel=1e-10)
    # continuity at omega -> 0 (the eliminator drift pole is unobservable in d)
    assert stability.frf(p, 1e-3).real == pytest.approx(d_eq / F0, rel=1e-6)


def test_passive_reference_figures(p: TurningParams) -> None:
    w = 2 * math.pi * np.linspace(100.0, 200.0, 100001)
    G = stability.frf(p, w)
    assert w[np.argmin(G.real)] / (2 * math.pi) == pytest.approx(148.0, abs=1.0)
    lob = stability.lobes(p, np.linspace(1200.0, 2000.0, 801))
    assert lob.b_lim.min() == pytest.approx(0.149e-3, rel=0.01)
    assert stability.b_lim(p, 1500.0) == pytest.approx(0.188e-3, rel=0.01)
    # the default condition is 1.3 x the passive limit (the passive system chatters)
    assert p.cut.b0 / stability.b_lim(p, p.cut.rpm) == pytest.approx(1.3, rel=1e-3)


def test_one_dof_reference(p1: TurningParams) -> None:
    k, zeta = 1e7, 0.02
    b_min = 2 * k * zeta * (1 + zeta) / p1.cut.k_s
    assert b_min == pytest.approx(0.204e-3, rel=1e-3)
    rpm = np.linspace(3000.0, 9500.0, 6501)
    lob = stability.lobes(p1, rpm)
    assert lob.b_lim.min() == pytest.approx(b_min, rel=2e-3)
    # the lobe minima touch b_min at about 4445 rpm (K = 2) and 7000 rpm (K = 1)
    for center, K in ((4445.0, 2), (7000.0, 1)):
        sel = np.abs(rpm - center) < 300
        i = np.argmin(lob.b_lim[sel])
        assert rpm[sel][i] == pytest.approx(center, rel=0.01)
        assert lob.lobe[sel][i] == K
        assert lob.b_lim[sel][i] == pytest.approx(b_min, rel=2e-3)
    at = stability.lobes(p1, [3000.0])
    assert at.b_lim[0] == pytest.approx(0.751e-3, rel=2e-3)
    assert at.f_chatter[0] == pytest.approx(227.5, abs=0.3)


def test_one_dof_closed_form(p1: TurningParams) -> None:
    """b_lim(omega) = -1/(2 k_s Re G) with G = 1/(k - m w^2 + j w c), and the chatter frequency on the lobe."""
    m = p1.mech
    for rpm in (3500.0, 5000.0, 8000.0):
        lob = stability.lobes(p1, [rpm])
        w = 2 * math.pi * lob.f_chatter[0]
        G = 1.0 / (m.k_ws - m.m_w * w**2 + 1j * w * m.h_ws)
        assert lob.b_lim[0] == pytest.approx(-1.0 / (2 * p1.cut.k_s * G.real), rel=1e-4)


@pytest.mark.parametrize("rpm", [1250.0, 1500.0, 1777.0, 2000.0])
def test_boundary_solves_characteristic_equation(p: TurningParams, rpm: float) -> None:
    lob = stability.lobes(p, [rpm])
    w = 2 * math.pi * lob.f_chatter[0]
    tau = 60.0 / rpm
    G = stability.frf(p, w)
    residual = 1 + lob.b_lim[0] * p.cut.k_s * (1 - np.exp(-1j * w * tau)) * G
    assert abs(residual) < 1e-3
    assert lob.lobe[0] == math.floor(w * tau / (2 * math.pi))


def test_b_lim_shapes_and_errors(p: TurningParams) -> None:
    assert isinstance(stability.b_lim(p, 1500.0), float)
    arr = stability.b_lim(p, np.array([1300.0, 1500.0]))
    assert isinstance(arr, np.ndarray) and arr.shape == (2,)
    with pytest.raises(ValueError, match="rpm"):
        stability.b_lim(p, -5.0)
    with pytest.raises(ValueError, match="rpm"):
        stability.b_lim(p, float("nan"))
    with pytest.raises(ValueError, match="df_hz"):
        stability.lobes(p, [1500.0], df_hz=0.0)
