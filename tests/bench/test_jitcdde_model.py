"""The independent jitcdde model of bench/jitcdde_model.py against our physics core (skipped without jitcdde)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import load_script

from lathe_env.params import TurningParams
from lathe_env.plant import OUT, simulate, static_equilibrium

pytest.importorskip("jitcdde")


jm = load_script("bench/jitcdde_model.py", "jitcdde_model")


def test_equations_match_linear_model(p: TurningParams) -> None:
    # the independently typed right-hand side has our in-cut Jacobian A - k_c b_f c (and k_c b_f for d(t - tau))
    assert jm.jacobian_check(p) < 1e-9


def test_jitcdde_agrees_with_core(p: TurningParams) -> None:
    duration = 0.2
    t, dev_j, wall = jm.run(p, duration)
    out = simulate(p, duration, start="steady", perturbation=1e-6)
    dev_o = out[:, 0, OUT.D] - static_equilibrium(p)[1]
    assert t.shape == dev_o.shape == (400,)
    np.testing.assert_allclose(t[[0, -1]], [1 / 2000, 0.2])
    assert wall > 0.0
    assert np.max(np.abs(dev_o)) > 5e-7  # a non-trivial signal (the 1 um perturbation oscillating)
    err = np.linalg.norm(dev_j - dev_o) / np.linalg.norm(dev_o)
    assert err < 1e-3, err
