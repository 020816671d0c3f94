"""The workpiece along the bar: roots, mode shapes, static deflection and the single-mode reduction against
textbook values, the boundary conditions, a finite-element oracle and the reference figures of the default bar."""

from __future__ import annotations

import functools
import math
import re
from typing import Any

import numpy as np
import pytest
import scipy.linalg
from scipy.integrate import quad

import lathe_env
from lathe_env.params import SUPPORTS, BarParams, MechParams, TurningParams
from lathe_env.workpiece import (
    DEFAULT_POSITION,
    bar_at,
    beta_roots,
    modal_at,
    modal_compliance,
    mode_shapes,
    natural_frequencies,
    receptance,
    single_mode_error,
    static_compliance,
)

BAR = BarParams()
#: The end conditions (tailstock end x = 0, chuck x = L) of each support case.
ENDS = {
    "clamped-pinned": ("pinned", "clamped"),
    "pinned-pinned": ("pinned", "pinned"),
    "clamped-free": ("free", "clamped"),
    "clamped-clamped": ("clamped", "clamped"),
}


# ------------------------------------------------------------------------------------ the oracle: finite elements
@functools.lru_cache(maxsize=8)
def fe_model(supports: str, n_el: int = 100) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stiffness and consistent mass matrices of ``n_el`` cubic Hermite beam elements of the default bar, with
    the supports' constraints removed, and the free DOF indices (node i: w at 2i, slope at 2i + 1, x = i L/n_el).

    Hermite elements are exact at the nodes for point loads there (the static deflection is a cubic between loads),
    and their eigenvalues converge as h^4: an oracle independent of the closed forms."""
    h = BAR.L / n_el
    ke = (BAR.EI / h**3) * np.array(
        [[12, 6 * h, -12, 6 * h], [6 * h, 4 * h**2, -6 * h, 2 * h**2], [-12, -6 * h, 12, -6 * h],
         [6 * h, 2 * h**2, -6 * h, 4 * h**2]]
    )  # fmt: skip
    me = (BAR.rho * BAR.A * h / 420.0) * np.array(
        [[156, 22 * h, 54, -13 * h], [22 * h, 4 * h**2, 13 * h, -3 * h**2], [54, 13 * h, 156, -22 * h],
         [-13 * h, -3 * h**2, -22 * h, 4 * h**2]]
    )  # fmt: skip
    n_dof = 2 * (n_el + 1)
    K = np.zeros((n_dof, n_dof))
    M = np.zeros((n_dof, n_dof))
    for e in range(n_el):
        sl = slice(2 * e, 2 * e + 4)
        K[sl, sl] += ke
        M[sl, sl] += me
    fixed = set()
    for node, kind in zip((0, n_el), ENDS[supports], strict=True):
        if kind in ("pinned", "clamped"):
            fixed.add(2 * node)
        if kind == "clamped":
            fixed.add(2 * node + 1)
    free = np.array([i for i in range(n_dof) if i not in fixed])
    return K[np.ix_(free, free)], M[np.ix_(free, free)], free


def fe_static_compliance(supports: str, position: float, n_el: int = 100) -> float:
    K, _, free = fe_model(supports, n_el)
    node = round(position / BAR.L * n_el)
    assert abs(node * BAR.L / n_el - position) < 1e-12, "the load must sit on a node"
    f = (free == 2 * node).astype(float)
    return float(np.linalg.solve(K, f) @ f)


@functools.lru_cache(maxsize=8)
def fe_modes(supports: str, n_el: int = 100) -> tuple[np.ndarray, np.ndarray]:
    """Angular frequencies and mass-normalised mode vectors (generalised mass 1 kg) of the FE model."""
    K, M, _ = fe_model(supports, n_el)
    lam, vec = scipy.linalg.eigh(K, M, subset_by_index=[0, 4])
    return np.sqrt(lam), vec


# ---------------------------------------------------------------------------------------------------- roots
TEXTBOOK = {
    "clamped-pinned": [3.9266, 7.0686, 10.2102],
    "clamped-clamped": [4.7300, 7.8532],
    "clamped-free": [1.8751, 4.6941],
    "pinned-pinned": [math.pi, 2 * math.pi, 3 * math.pi, 4 * math.pi],
}


@pytest.mark.parametrize("supports", SUPPORTS)
def test_beta_roots_match_the_textbook(supports: str) -> None:
    expected = TEXTBOOK[supports]
    assert beta_roots(supports, len(expected)) == pytest.approx(expected, abs=1e-4)


def characteristic(supports: str, b: float) -> float:
    """The characteristic equation as the textbooks write it, divided by its largest term."""
    if supports == "pinned-pinned":
        return math.sin(b)
    if supports == "clamped-pinned":
        return (math.tan(b) - math.tanh(b)) * math.cos(b)
    if supports == "clamped-clamped":
        return (math.cos(b) * math.cosh(b) - 1.0) / math.cosh(b)
    return (math.cos(b) * math.cosh(b) + 1.0) / math.cosh(b)


@pytest.mark.parametrize("supports", SUPPORTS)
def test_beta_roots_solve_the_characteristic_equation(supports: str) -> None:
    roots = beta_roots(supports, 60)
    assert all(abs(characteristic(supports, b)) < 1e-12 for b in roots)
    assert np.all(np.diff(roots) > 2.5) and np.all(np.diff(roots) < 3.8)  # one root per pi, none skipped
    # the asymptotes (n + 1/4) pi, (n + 1/2) pi, (n - 1/2) pi, n pi: no root missed or counted twice
    shift = {"clamped-pinned": 0.25, "clamped-clamped": 0.5, "clamped-free": -0.5, "pinned-pinned": 0.0}[supports]
    assert roots[10:] == pytest.approx((np.arange(11, 61) + shift) * math.pi, abs=1e-9)


def test_beta_roots_far_out_do_not_overflow() -> None:
    assert np.all(np.isfinite(beta_roots("clamped-clamped", 300)))


# ---------------------------------------------------------------------------------------------- mode shapes
def end_derivatives(supports: str, n_modes: int, end: int, h: float) -> np.ndarray:
    """phi, phi', phi'', phi''' at ``end`` (0 or 1 in xi) by one-sided differences into the bar, each divided by
    beta^k so that they are of order one; shape (4, n_modes)."""
    sign = 1.0 if end == 0 else -1.0
    xi = end + sign * h * np.arange(5)
    f = mode_shapes(supports, xi, n_modes)
    d1 = (-3 * f[:, 0] + 4 * f[:, 1] - f[:, 2]) / (2 * h) * sign
    d2 = (2 * f[:, 0] - 5 * f[:, 1] + 4 * f[:, 2] - f[:, 3]) / h**2
    d3 = (-5 * f[:, 0] + 18 * f[:, 1] - 24 * f[:, 2] + 14 * f[:, 3] - 3 * f[:, 4]) / (2 * h**3) * sign
    b = beta_roots(supports, n_modes)
    return np.array([f[:, 0], d1 / b, d2 / b**2, d3 / b**3])


@pytest.mark.parametrize("supports", SUPPORTS)
@pytest.mark.parametrize("end", [0, 1])
def test_mode_shapes_satisfy_the_boundary_conditions(supports: str, end: int) -> None:
    kind = ENDS[supports][end]
    low = end_derivatives(supports, 6, end, h=1e-4)
    high = end_derivatives(supports, 40, end, h=2e-6)[:, 30:]
    third = end_derivatives(supports, 4, end, h=3e-4)[3]
    vanishing = {"pinned": [0, 2], "clamped": [0, 1], "free": [2, 3]}[kind]
    for k in vanishing:
        values = third if k == 3 else low[k]
        assert np.max(np.abs(values)) < 1e-4, f"phi^({k}) at the {kind} end xi = {end}: {values}"
        if k < 3:
            assert np.max(np.abs(high[k])) < 1e-3, f"phi^({k}) of modes 31-40 at xi = {end}: {high[k]}"
    # the other two derivatives do not vanish (the shape is not trivially zero there)
    for k in set(range(4)) - set(vanishing):
        values = third if k == 3 else low[k]
        assert np.min(np.abs(values)) > 0.1


@pytest.mark.parametrize("supports", SUPPORTS)
def test_mode_shapes_are_orthonormal(supports: str) -> None:
    n = 6
    gram = np.empty((n, n))
    for i in range(n):
        for j in range(i, n):
            value, _ = quad(lambda x, i=i, j=j: float(np.prod(mode_shapes(supports, x, j + 1)[[i, j]])), 0, 1)
            gram[i, j] = gram[j, i] = value
    assert gram == pytest.approx(np.eye(n), abs=1e-9)


@pytest.mark.parametrize("supports", SUPPORTS)
@pytest.mark.parametrize("n", [10, 50, 200])
def test_high_modes_stay_normalised_and_bounded(supports: str, n: int) -> None:
    xi = np.linspace(0.0, 1.0, 40 * n + 1)
    phi = mode_shapes(supports, xi, n)[-1]
    assert np.all(np.isfinite(phi)) and np.max(np.abs(phi)) < 2.0 + 1e-9
    weights = np.full(xi.size, 1.0)  # Simpson on an even number of intervals
    weights[1:-1:2], weights[2:-1:2] = 4.0, 2.0
    assert float(weights @ phi**2) / (3.0 * (xi.size - 1)) == pytest.approx(1.0, abs=1e-6)


def test_mode_shape_broadcasts_and_is_exactly_zero_on_supports() -> None:
    xi = np.array([[0.0, 0.25], [0.5, 1.0]])
    phi = mode_shapes("clamped-pinned", xi, 3)
    assert phi.shape == (3, 2, 2)
    assert np.all(phi[:, 0, 0] == 0.0) and np.all(phi[:, 1, 1] == 0.0)
    assert np.abs(mode_shapes("clamped-free", 0.0, 4)) == pytest.approx(np.full(4, 2.0))  # the free tip


@pytest.mark.parametrize("supports", SUPPORTS)
def test_frequencies_and_modal_masses_match_finite_elements(supports: str) -> None:
    bar = BAR.replace(supports=supports)
    omega_fe, vec = fe_modes(supports)
    assert natural_frequencies(bar, 5) == pytest.approx(omega_fe, rel=1e-5)
    _, _, free = fe_model(supports)
    for x in (0.0, 0.1, 0.37, 0.5, 0.9):
        dof = 2 * round(x * 100)
        if dof not in free:
            continue
        w_fe = vec[list(free).index(dof), :3]  # mass-normalised: generalised mass 1, effective mass 1 / w^2
        # 1 / m rather than m: mode 2 of pinned-pinned has a node at mid-span (m = 3e32 kg against FE's 2e19)
        assert 1.0 / modal_at(bar, x, 3).m == pytest.approx(w_fe**2, rel=1e-5, abs=1e-12)


# ------------------------------------------------------------------------------------------ static deflection
@pytest.mark.parametrize("supports", SUPPORTS)
@pytest.mark.parametrize("position", [0.05, 0.1, 0.2, 0.3, 0.5, 0.63, 0.9, 0.95])
def test_static_compliance_matches_finite_elements(supports: str, position: float) -> None:
    bar = BAR.replace(supports=supports)
    assert static_compliance(bar, position) == pytest.approx(fe_static_compliance(supports, position), rel=1e-9)


@pytest.mark.parametrize("supports", SUPPORTS)
@pytest.mark.parametrize("position", [0.05, 0.3, 0.5, 0.9])
def test_modal_series_converges_to_the_static_compliance(supports: str, position: float) -> None:
    bar = BAR.replace(supports=supports)
    exact = static_compliance(bar, position)
    errors = np.array([exact - modal_compliance(bar, position, n) for n in (1, 5, 25, 125, 625)]) / exact
    assert np.all(errors > 0.0)  # every mode adds compliance: the partial sums rise to the limit
    assert errors[-1] < 1e-6
    ratios = errors[:-1] / errors[1:]
    assert np.all(ratios > 2.0)
    # the tail falls as n^-3: 5 x more modes take off 125 x once past the first few
    assert np.all(ratios[2:] > 100.0) and np.all(ratios[2:] < 160.0)


def test_receptance_is_the_static_compliance_at_zero_frequency_and_the_lumped_mode_for_one() -> None:
    for x in (0.1, 0.5):
        assert receptance(BAR, x, 0.0).real == pytest.approx(static_compliance(BAR, x), rel=1e-6)
        red = modal_at(BAR, x, 1)
        w = 2 * math.pi * np.array([50.0, 126.9, 150.0, 200.0])
        lumped = 1.0 / (red.k[0] - red.m[0] * w**2 + 1j * w * red.h[0])
        assert receptance(BAR, x, w, 1) == pytest.approx(lumped, rel=1e-12)
    assert receptance(BAR, 0.5, np.zeros((2, 3)), 4).shape == (2, 3)


def test_a_node_has_infinite_modal_mass_and_no_compliance() -> None:
    red = modal_at(BAR, BAR.L, 3)
    assert np.all(np.isinf(red.m)) and np.all(np.isinf(red.k)) and np.all(np.isinf(red.h))
    assert np.all(red.compliance == 0.0)
    assert modal_compliance(BAR, 0.0) == 0.0 == static_compliance(BAR, 0.0)


# ------------------------------------------------------------------------------ reference figures of the default bar
def test_default_bar_figures() -> None:
    assert BAR.EI == pytest.approx(26389, rel=1e-4)
    assert BAR.mass == pytest.approx(9.87, rel=5e-3)
    assert beta_roots("clamped-pinned", 1)[0] == pytest.approx(3.9266, abs=1e-4)
    assert natural_frequencies(BAR, 1)[0] / (2 * math.pi) == pytest.approx(126.9, rel=5e-3)


@pytest.mark.parametrize(
    ("position", "k_static", "m_modal"), [(0.5, 2.9e6, 4.73), (0.1, 1.4e7, 31.8), (0.05, 4.8e7, 122)]
)
def test_along_the_bar_figures(position: float, k_static: float, m_modal: float) -> None:
    # 4.8e7 is given to two digits: the beam's 4.844e7 is 0.9 % above it
    assert 1.0 / static_compliance(BAR, position) == pytest.approx(k_static, rel=5e-3 if position != 0.05 else 1e-2)
    assert modal_at(BAR, position, 1).m[0] == pytest.approx(m_modal, rel=5e-3)
    assert natural_frequencies(BAR, 1)[0] / (2 * math.pi) == pytest.approx(126.9, rel=5e-3)


@pytest.mark.parametrize(
    ("supports", "position", "f1", "m_modal", "k_modal"),
    [
        ("pinned-pinned", 0.5, 81.2, 4.93, 1.285e6),
        ("clamped-clamped", 0.5, 184.2, 3.91, 5.24e6),
        ("clamped-free", 0.0, 28.9, 2.47, 8.16e4),
    ],
)
def test_other_supports_figures(supports: str, position: float, f1: float, m_modal: float, k_modal: float) -> None:
    red = modal_at(BAR.replace(supports=supports), position, 1)
    assert red.omega[0] / (2 * math.pi) == pytest.approx(f1, rel=5e-3)
    assert red.m[0] == pytest.approx(m_modal, rel=5e-3)
    assert red.k[0] == pytest.approx(k_modal, rel=5e-3)


# ----------------------------------------------------------------------------------------------------- bar_at
def test_bar_at_the_default_position_gives_the_v0_defaults() -> None:
    p = TurningParams()
    q = bar_at(p, DEFAULT_POSITION)
    assert q.mech.m_w == pytest.approx(p.mech.m_w, rel=5e-3)
    assert q.mech.k_ws == pytest.approx(p.mech.k_ws, rel=5e-3)
    assert q.mech.h_ws == pytest.approx(p.mech.h_ws, rel=5e-3)
    omega1 = natural_frequencies(p.bar, 1)[0]
    assert q.mech.h_ws / q.mech.k_ws == pytest.approx(2 * p.bar.zeta / omega1, rel=1e-12)
    # everything else unchanged
    assert q.replace(mech=p.mech) == p
    assert q.mech.replace(m_w=p.mech.m_w, k_ws=p.mech.k_ws, h_ws=p.mech.h_ws) == p.mech
    assert lathe_env.bar_at is bar_at and lathe_env.BarParams is BarParams


@pytest.mark.parametrize("supports", SUPPORTS)
@pytest.mark.parametrize("position", [0.05, 0.2, 0.5, 0.77, 0.9])
def test_bar_at_keeps_the_first_mode_frequency_everywhere(supports: str, position: float) -> None:
    p = TurningParams(bar=BarParams(supports=supports))
    q = bar_at(p, position)
    omega1 = natural_frequencies(p.bar, 1)[0]
    assert q.mech.k_ws / q.mech.m_w == pytest.approx(omega1**2, rel=1e-12)
    assert q.mech.h_ws == pytest.approx(2 * p.bar.zeta * omega1 * q.mech.m_w, rel=1e-12)
    assert q.bar == p.bar and q.version == p.version


def test_bar_at_works_on_the_realistic_rig() -> None:
    p = lathe_env.default_params(version=1)
    q = bar_at(p, 0.3)
    assert q.version == 1 and q.valve == p.valve and q.mech.m_w == pytest.approx(modal_at(p.bar, 0.3).m[0])


def test_bar_at_the_free_tip_is_allowed() -> None:
    q = bar_at(TurningParams(bar=BarParams(supports="clamped-free")), 0.0)
    assert q.mech.m_w == pytest.approx(2.47, rel=5e-3)


# ------------------------------------------------------------------------------------------ where 1 mode fails
def test_single_mode_error_along_the_bar() -> None:
    xs = np.array([0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 0.9, 0.95])
    err = single_mode_error(BAR, xs)
    assert err.k_static / (1.0 + err.static_error) == pytest.approx(err.k_single, rel=1e-12)
    assert np.all(err.static_error < 0.0)  # the single mode is too stiff everywhere
    assert err.static_error[4] == pytest.approx(-0.0365, abs=1e-3)
    assert err.static_error[1] == pytest.approx(-0.306, abs=1e-3)
    assert err.static_error[6] == pytest.approx(-0.713, abs=1e-3)
    assert err.dynamic_error[4] < 0.1 and np.all(err.dynamic_error[[0, 1, 5, 6, 7]] > 1.0)
    assert err.m_single[[0, 1, 4]] == pytest.approx([122.5, 31.77, 4.725], rel=1e-3)


# ------------------------------------------------------------------------------------------------- validation
@pytest.mark.parametrize("position", [math.nan, -1e-9, -0.1, 1.0 + 1e-9, 2.0, math.inf, -math.inf])
def test_position_off_the_bar_is_refused(position: float) -> None:
    match = re.escape("position must be in [0, bar.L = 1.0] m from the tailstock end")
    for call in (
        lambda: bar_at(TurningParams(), position),
        lambda: modal_at(BAR, position),
        lambda: static_compliance(BAR, position),
        lambda: receptance(BAR, position, 100.0),
    ):
        with pytest.raises(ValueError, match=match):
            call()


@pytest.mark.parametrize("position", ["0.5", None, True, np.array([0.5])])
def test_position_must_be_a_number(position: Any) -> None:
    with pytest.raises(ValueError, match="position must be a real number"):
        bar_at(TurningParams(), position)


@pytest.mark.parametrize(
    ("supports", "position", "where"),
    [
        ("clamped-pinned", 0.0, "the tailstock centre"),
        ("clamped-pinned", 1.0, "the chuck"),
        ("pinned-pinned", 0.0, "the tailstock centre"),
        ("clamped-clamped", 1.0, "the chuck"),
        ("clamped-free", 1.0, "the chuck"),
    ],
)
def test_bar_at_a_support_is_refused(supports: str, position: float, where: str) -> None:
    with pytest.raises(ValueError, match=rf"position = {position!r} m is at {where}, a support of the bar"):
        bar_at(TurningParams(bar=BarParams(supports=supports)), position)


def test_bar_at_too_close_to_a_support_names_the_position_and_the_field() -> None:
    with pytest.raises(ValueError, match=r"position = 1e-07 m is too close to a support.*mech\.m_w"):
        bar_at(TurningParams(), 1e-7)


@pytest.mark.parametrize("supports", ["free-free", "Clamped-Pinned", "", 3, None])
def test_unknown_supports_are_refused(supports: Any) -> None:
    allowed = ", ".join(map(repr, SUPPORTS))
    with pytest.raises(ValueError, match=re.escape(f"bar.supports must be one of {allowed}, got {supports!r}")):
        BarParams(supports=supports)
    with pytest.raises(ValueError, match=re.escape(f"supports must be one of {allowed}")):
        beta_roots(supports, 1)


@pytest.mark.parametrize(
    ("changes", "text"),
    [
        ({"d": -0.04}, "bar.d must be > 0, got -0.04"),
        ({"d": 0.0}, "bar.d must be > 0, got 0.0"),
        ({"L": math.nan}, "bar.L must be finite, got nan"),
        ({"E": "steel"}, "bar.E must be a real number, got 'steel'"),
        ({"rho": -1.0}, "bar.rho must be > 0, got -1.0"),
        ({"zeta": -0.01}, "bar.zeta must be >= 0, got -0.01"),
        ({"zeta": 1.0}, "bar.zeta must be < 1"),
        ({"margin": -0.01}, "bar.margin must be >= 0, got -0.01"),
        ({"margin": 0.5}, "bar.margin = 0.5 m leaves no working length"),
        ({"d": 1.0}, "bar.d = 1.0 m must be smaller than bar.L"),
    ],
)
def test_bad_bar_parameters_are_refused_by_name(changes: dict[str, Any], text: str) -> None:
    with pytest.raises(ValueError, match=re.escape(text)):
        BarParams(**changes)


def test_bar_group_in_turning_params() -> None:
    p = TurningParams()
    assert p.bar == BarParams() and hash(p.replace(bar=BarParams())) == hash(p)
    with pytest.raises(ValueError, match="bar must be a BarParams, got str"):
        TurningParams(bar="clamped-pinned")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=re.escape("bar.supports must be one of")):
        p.bar.replace(supports="free")


def test_bar_fields_carry_units_sources_and_store_plain_values() -> None:
    import dataclasses

    for f in dataclasses.fields(BarParams):
        assert f.metadata["unit"].strip() and f.metadata["source"].strip()
    bar = BarParams(L=np.float64(1.2), supports=np.str_("pinned-pinned"))
    assert type(bar.L) is float and type(bar.supports) is str
    assert bar == BarParams(L=1.2, supports="pinned-pinned")


def test_working_range() -> None:
    assert BAR.working_range == (0.05, 0.95)
    assert BarParams(L=0.6, margin=0.1).working_range == pytest.approx((0.1, 0.5))
    lo, hi = BAR.working_range
    for x in (lo, hi):
        assert bar_at(TurningParams(), x).mech.m_w > 0


@pytest.mark.parametrize("n", [0, -1, 1.5, True, "3"])
def test_mode_count_must_be_a_whole_number(n: Any) -> None:
    with pytest.raises(ValueError, match="n_modes must be a whole number >= 1"):
        modal_at(BAR, 0.5, n)
    with pytest.raises(ValueError, match="n must be a whole number >= 1"):
        beta_roots("clamped-pinned", n)


@pytest.mark.parametrize("xi", [-0.1, 1.1, math.nan, [0.5, math.nan]])
def test_mode_shapes_refuse_xi_off_the_bar(xi: Any) -> None:
    with pytest.raises(ValueError, match=re.escape("xi must be in [0, 1]")):
        mode_shapes("clamped-pinned", xi, 2)


def test_mech_params_untouched_by_the_bar() -> None:
    # the lumped model's own defaults stay what they were (the bar only feeds them through bar_at)
    assert MechParams().m_w == 4.73 and MechParams().k_ws == 3.0e6 and MechParams().h_ws == 113.0
