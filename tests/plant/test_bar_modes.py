"""Two bending modes of the bar at the cut (``bar.n_modes = 2``): the plant's workpiece against the beam's
two-mode receptance, the single-mode machine as its limit, steady cutting at rest, and the simulated stability
boundary against the analytic one where the second mode moves it."""

from __future__ import annotations

import numpy as np
import pytest

import lathe_env
from lathe_env.analysis.frequency import b_lim, frf
from lathe_env.evaluation.metrics import growth_rate
from lathe_env.evaluation.rollout import PassivePolicy, run_lockstep
from lathe_env.plant import TurningCore
from lathe_env.plant.rigs import plant_for
from lathe_env.plant.turning import energy, static_equilibrium
from lathe_env.workpiece import bar_at, receptance, static_compliance

W = 2 * np.pi * np.array([20.0, 120.0, 127.0, 160.0, 300.0, 411.0, 600.0, 1100.0])


def two_modes(version: int) -> lathe_env.TurningParams:
    p = lathe_env.default_params(version)  # (v1's default bar has two modes already)
    return p.replace(bar=p.bar.replace(n_modes=2))


def test_the_second_mode_is_left_out_at_its_node() -> None:
    """Mode 2 of the clamped-pinned bar has a node at 0.4425 m; near it its share of the compliance at the cut
    falls below SECOND_MODE_MIN_SHARE and bar_at leaves it out (the machine stays valid across the node)."""
    from lathe_env.workpiece import SECOND_MODE_MIN_SHARE, modal_at

    p = two_modes(1)
    for x in np.linspace(0.42, 0.47, 51):
        red = modal_at(p.bar, float(x), 2)
        q = bar_at(p, float(x))
        kept = q.mech.m_w2 > 0
        assert kept == bool(red.k[0] / red.k[1] > SECOND_MODE_MIN_SHARE)
        assert kept or abs(x - 0.4425) < 6e-3


@pytest.mark.parametrize("version", [0, 1])
@pytest.mark.parametrize("x", [0.1, 0.3, 0.5, 0.8])
def test_the_workpiece_is_the_beams_two_mode_receptance(version: int, x: float) -> None:
    """With the holder jaws off (k_w = h_w = 0) the relative compliance is the bar's plus the tool's: the bar's
    part equals the beam's two-mode point receptance (lathe_env.workpiece.receptance) to rounding."""
    p = bar_at(two_modes(version), x)
    p = p.replace(mech=p.mech.replace(k_w=0.0, h_w=0.0))
    m = p.mech
    tool = 1.0 / (m.k_ct - m.m_ct * W**2 + 1j * W * m.h_ct)
    bar = frf(p, W) - tool
    np.testing.assert_allclose(bar, receptance(p.bar, x, W, 2), rtol=1e-9)
    assert plant_for(p).n_states == (14 if version == 0 else 16)


@pytest.mark.parametrize("version", [0, 1])
def test_without_a_second_mode_it_is_the_single_mode_machine(version: int) -> None:
    """bar.n_modes = 2 with mech.m_w2 = 0 (the parameters' own workpiece): the same FRF and the same simulation."""
    p1 = lathe_env.default_params(version)
    p2 = two_modes(version)
    np.testing.assert_allclose(frf(p2, W), frf(p1, W), rtol=1e-10)
    recs = [run_lockstep(PassivePolicy(), [q.replace(sim=q.sim.replace(episode_s=0.2))], [0]) for q in (p1, p2)]
    np.testing.assert_allclose(recs[1]["vibration"], recs[0]["vibration"], rtol=1e-9, atol=1e-15)


@pytest.mark.parametrize("version", [0, 1])
def test_steady_cutting_is_at_rest_and_its_deflection_is_the_beams(version: int) -> None:
    p = bar_at(two_modes(version), 0.2)
    x_eq, d_eq = static_equilibrium(p)
    core = TurningCore(1, p)
    core.reset(0, "steady", 0.0)
    for _ in range(200):
        core.step(np.zeros(1))
    scale = plant_for(p).state_scale  # each state against its typical size (10 um, 1 cm/s, 1 MPa, ...)
    assert np.max(np.abs(core.x[0] - x_eq) / scale) < 1e-9
    # the workpiece's static deflection under the bar's share of the load: the two modes in series, close to the
    # beam's full static compliance (-3.3 % at 0.2 m; one mode alone: -17.6 %)
    m = p.mech
    F_bar = (1.0 / (1.0 / m.k_ws + 1.0 / m.k_ws2)) * x_eq[1]
    assert x_eq[1] / F_bar == pytest.approx(static_compliance(p.bar, 0.2), rel=0.04)
    assert x_eq[-2] == pytest.approx(F_bar / m.k_ws2, rel=1e-12)
    assert d_eq == pytest.approx(float(np.real(frf(p, 0.0))) * p.cut.k_s * p.cut.b0 * p.cut.a0, rel=1e-9)


def test_free_vibration_only_loses_energy() -> None:
    p = bar_at(two_modes(0), 0.3)
    p = p.replace(cut=p.cut.replace(b0=0.0))
    core = TurningCore(1, p)
    core.reset(0, "entry")
    core.x[0, 1] = 1e-5  # the workpiece displaced, both modes at rest: they exchange and dissipate energy
    e = [float(energy(p, core.x[0]))]
    for _ in range(400):
        core.step(np.zeros(1))
        e.append(float(energy(p, core.x[0])))
    assert np.all(np.diff(e) <= 1e-12 * e[0])
    assert e[-1] < 0.5 * e[0]
    assert np.abs(core.x[0, -2]).max() > 0  # the second mode took part


def test_the_simulated_boundary_is_the_two_mode_one() -> None:
    """At 0.1 m from the tailstock the second mode raises the passive limit at 1500 rpm by 10 % (0.930 -> 1.028
    mm): a cut between the two limits is stable in the two-mode simulation, one just above its limit grows."""
    p = bar_at(two_modes(1), 0.1)
    one = lathe_env.default_params(1)
    p1 = bar_at(one.replace(bar=one.bar.replace(n_modes=1)), 0.1)
    lim2, lim1 = float(b_lim(p, 1500.0)), float(b_lim(p1, 1500.0))
    assert lim2 > 1.05 * lim1
    dt = p.sim.dt_control
    rates = []
    for ratio in (0.97, 1.03):
        q = p.replace(cut=p.cut.replace(b0=ratio * lim2), sim=p.sim.replace(episode_s=2.0))
        rec = run_lockstep(PassivePolicy(), [q], [0], {"start": "steady", "perturbation": 1e-6})
        rates.append(float(growth_rate(rec["vibration"][:, 0] ** 2, dt, window=0.02, skip=0.25)))
    assert 0.97 * lim2 > lim1  # the stable cut is above the single-mode limit
    assert rates[0] < 0 < rates[1], rates
