"""The turning model written independently with jitcdde, and measured against our physics core.

Run with ``OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/jitcdde_model.py`` (needs ``.venv/bin/pip install
jitcdde`` and a C compiler). The variable matters only for our core's figure on a loaded machine: each
:func:`~lathe_env.plant.core.simulate` call builds its matrix exponentials, and a multi-threaded BLAS competing for
busy cores turned that 0.4 ms into about 14 ms (our rate then reads ~30 instead of ~100 simulated s per wall s).

This is the model as a researcher without ``lathe_env`` would write it: the twelve first-order equations typed in
from the physical parameters (paper eqs. 2-14, symmetric holder-jaw spring, see the docstring of
:mod:`lathe_env.plant.turning`), handed to jitcdde as symbolic expressions, compiled to C and integrated with
jitcdde's adaptive Bogacki-Shampine 3(2) pair and its cubic Hermite interpolation of the past. Nothing of
``lathe_env`` is used to build the equations; ``lathe_env`` only supplies the parameter values, the static
equilibrium for the initial condition, and the reference to compare with.

Choices, all meant to be fair to jitcdde:

* **Scaled states.** jitcdde applies one ``atol`` and ``rtol`` to all components (max norm), and in SI units the
  states span 11 orders of magnitude (``x`` ~ 1e-5 m, ``P_L`` ~ 1e4 Pa). The states are therefore integrated in
  units that make them O(1): positions in um, velocities in mm/s, ``P_L`` in kPa, ``i`` in mA, ``x_v`` as is and
  ``x_v'`` in 1/ms. Time stays in seconds.
* **Always in cut.** The force is the smooth ``F = b0 k_s (a0 - d(t) + d(t - tau))``, ``d = x_w - x_ct``, with the
  surface ``s = d``; that the chip stays positive over the run is checked (asserted) afterwards, so the
  ``max(h, 0)`` and multiple-regeneration branches of the full model are never needed.
* **Initial past.** ``constant_past`` at the perturbed equilibrium, then ``adjust_diff`` (the jitcdde docs'
  recommendation when the early times matter). Its only effect is to give the anchor at ``t = 0`` the derivative
  ``f(x(0))`` instead of 0; because all velocities are zero at ``t = 0`` the delayed quantity ``d`` is untouched
  by it, so the past of ``d`` is exactly the constant ``d_eq + perturbation`` of our core's ``"steady"`` reset.
* **Compiled** with ``compile_C`` (jitcxde's default flags ``-O3 -ffast-math -march=native``), the force as a
  helper and the anchor look-up shared by the two delayed components (``automatic_anchor_helpers``), delays and
  ``max_delay`` given so nothing is searched. Compilation is timed separately and never counted as integration.
* **Passive holder**: the valve voltage is 0, so the coil, spool and relief-valve limits of the rig never act.
"""

from __future__ import annotations

import math
import statistics
import time
from typing import Any

import numpy as np
import symengine
from jitcdde import jitcdde, t, y
from numpy.typing import NDArray

from lathe_env.params import TurningParams, default_params
from lathe_env.plant import OUT, linear_model, simulate, static_equilibrium

FloatArray = NDArray[np.float64]

N = 12
#: Unit of each integrated state in SI (um, mm/s, kPa, mA, 1, 1/ms): the states jitcdde sees are ``x_SI / SCALE``.
SCALE = np.array([1e-6] * 4 + [1e-3] * 4 + [1e3, 1e-3, 1.0, 1e3])
#: Default tolerances of :func:`build`/:func:`run` (scaled units): relative L2 error of d - d_eq about 7e-6 over
#: the default second, 10x within the 1e-3 of the test.
DEFAULT_RTOL = 1e-8
DEFAULT_ATOL = 1e-8
#: Tolerances (``rtol = atol``) :func:`compare` tries, loosest first, until jitcdde is as accurate as our core.
TOL_LADDER = (1e-6, 3e-7, 1e-7, 3e-8, 1e-8, 3e-9, 1e-9, 3e-10, 1e-10, 3e-11, 1e-11)
#: Perturbation of x_w at t = 0 [m] (as ``simulate(..., start="steady", perturbation=1e-6)``).
PERTURBATION = 1e-6


def rhs_si(p: TurningParams, x: list[Any], d_delayed: Any, u: Any = 0.0) -> list[Any]:
    """Right-hand side ``x'`` (12 expressions, SI) of the in-cut model at state ``x`` (12 expressions, SI).

    ``d_delayed`` is ``d(t - tau) = x_w(t - tau) - x_ct(t - tau)``, ``u`` the valve voltage. Written from the
    physical parameters: four masses (tool, workpiece at the cut, holder body, eliminator), the coil, the spool and
    the oil column of the cylinder.
    """
    m, va, hy, cut = p.mech, p.valve, p.hydraulic, p.cut
    # x_e enters only through the oil column (no spring to ground): P_L carries the cylinder's compression
    x_ct, x_w, x_b, _x_e, v_ct, v_w, v_b, v_e, P_L, i, x_v, xd_v = x
    d = x_w - x_ct
    F = cut.b0 * cut.k_s * (cut.a0 - d + d_delayed)  # cutting force, tool pushed away (-), workpiece (+)
    F_ext = hy.A_p * P_L  # cylinder force: -F_ext on the holder, +F_ext on the eliminator
    a_ct = (-m.h_ct * v_ct - m.k_ct * x_ct - F) / m.m_ct
    a_w = (-m.h_w * (v_w - v_b) - m.h_ws * v_w - m.k_ws * x_w - m.k_w * (x_w - x_b) + F) / m.m_w
    a_b = (-m.h_b * v_b - m.h_w * (v_b - v_w) - m.h_e * (v_b - v_e) - m.k_b * x_b - m.k_w * (x_b - x_w) - F_ext) / m.m_b
    a_e = (-m.h_e * (v_e - v_b) + F_ext) / m.m_e
    dP_L = 4.0 * hy.beta / hy.V0 * (hy.K_q * x_v - hy.A_p * (v_e - v_b))
    di = (u - va.R * i) / va.L
    dd_v = va.omega_n**2 * (i / va.i_max - x_v) - 2.0 * va.zeta * va.omega_n * xd_v
    return [v_ct, v_w, v_b, v_e, a_ct, a_w, a_b, a_e, dP_L, di, xd_v, dd_v]


def jacobian_check(p: TurningParams) -> float:
    """Largest relative difference between the Jacobian of :func:`rhs_si` and our ``A - k_c b_f c`` (and of the
    delayed-``d`` column against ``k_c b_f``); a sanity check of the independently typed equations."""
    xs = list(symengine.symbols(" ".join(f"x{k}" for k in range(N))))
    dd = symengine.Symbol("d_delayed")
    f = rhs_si(p, xs, dd)
    J = np.array([[float(symengine.diff(fi, xj)) for xj in xs] for fi in f])
    Jd = np.array([float(symengine.diff(fi, dd)) for fi in f])
    lm = linear_model(p)
    b_f, c = lm.b("F_mp"), lm.c("d")
    kc = p.cut.b0 * p.cut.k_s
    ref = np.concatenate([lm.A - kc * np.outer(b_f, c), (kc * b_f)[:, None]], axis=1)
    got = np.concatenate([J, Jd[:, None]], axis=1)
    if np.any((ref == 0.0) != (got == 0.0)):
        return math.inf
    nz = ref != 0.0
    return float(np.max(np.abs(got[nz] - ref[nz]) / np.abs(ref[nz])))


def build(p: TurningParams, rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL) -> Any:
    """The compiled jitcdde integrator of the model with parameters ``p`` (tolerances in the scaled units).

    Compiles C code (a few seconds); reuse the object for several runs (:func:`run` with ``dde=``).
    """
    tau = p.cut.tau
    S = [float(s) for s in SCALE]
    x = [S[k] * y(k) for k in range(N)]
    d_delayed = S[1] * y(1, t - tau) - S[0] * y(0, t - tau)
    f_si = rhs_si(p, x, d_delayed)
    f = [f_si[k] / S[k] for k in range(N)]
    dde = jitcdde(f, n=N, delays=[tau], max_delay=tau, automatic_anchor_helpers=True, verbose=False)
    dde.compile_C(simplify=False, do_cse=False)
    _set_tolerances(dde, p, rtol, atol)
    return dde


def _set_tolerances(dde: Any, p: TurningParams, rtol: float, atol: float) -> None:
    """(Re)set the step-size control of ``dde``: no recompilation, and the adapted step starts afresh."""
    dde.set_integration_parameters(
        rtol=rtol,
        atol=atol,
        first_step=1e-6,
        min_step=1e-12,
        max_step=0.5 * p.cut.tau,  # never let a step contain its own delayed past (accuracy keeps steps far below)
    )


def _initial_state(p: TurningParams) -> tuple[FloatArray, float]:
    """Scaled initial state (equilibrium with x_w + PERTURBATION) and ``d_eq`` [m]."""
    x_eq, d_eq = static_equilibrium(p)
    x0 = x_eq.copy()
    x0[1] += PERTURBATION
    return x0 / SCALE, d_eq


def run(
    p: TurningParams,
    duration: float = 1.0,
    rtol: float = DEFAULT_RTOL,
    atol: float = DEFAULT_ATOL,
    *,
    dde: Any = None,
) -> tuple[FloatArray, FloatArray, float]:
    """Simulate ``duration`` seconds from the perturbed steady cut; return ``(t, d - d_eq, wall_seconds)``.

    ``t`` are the control instants ``k / control_hz`` (k = 1..n), ``d - d_eq`` in m, and ``wall_seconds`` the time
    of the integration only (setting the past and integrating; not compiling). ``dde`` is an integrator from
    :func:`build` for the same ``p`` (compiled here if not given); ``rtol``/``atol`` are applied to it either way.
    Asserts that the tool never leaves the cut (chip > 0) at the output instants.
    """
    if dde is None:
        dde = build(p, rtol, atol)
    else:
        _set_tolerances(dde, p, rtol, atol)
    n_steps = max(1, round(duration * p.sim.control_hz))
    times = np.arange(1, n_steps + 1) / p.sim.control_hz
    y0, d_eq = _initial_state(p)
    out = np.empty(n_steps)
    s_w, s_ct = SCALE[1], SCALE[0]
    if len(dde.past):
        dde.purge_past()
    t0 = time.perf_counter()
    dde.constant_past(y0, time=0.0)
    dde.adjust_diff()
    for k, tk in enumerate(times):
        state = dde.integrate(tk)
        out[k] = s_w * state[1] - s_ct * state[0]
    wall = time.perf_counter() - t0
    dev = out - d_eq
    # chip h = a0 - d(t) + d(t - tau), with d(t - tau) = d_eq + PERTURBATION for t < tau
    tt = np.concatenate([[0.0], times])
    dv = np.concatenate([[PERTURBATION], dev])
    delayed = np.interp(times - p.cut.tau, tt, dv, left=PERTURBATION)
    chip = p.cut.a0 - dev + delayed
    assert np.all(chip > 0.0), f"the tool left the cut (min chip {chip.min():.3g} m): model not valid"
    return times, dev, wall


def rel_l2(a: FloatArray, ref: FloatArray) -> float:
    """Relative L2 error ``||a - ref|| / ||ref||``."""
    return float(np.linalg.norm(a - ref) / np.linalg.norm(ref))


def _core_deviation(p: TurningParams, duration: float) -> FloatArray:
    """Our core's ``d - d_eq`` [m] at the end of each control step (passive, "steady" start)."""
    out = simulate(p, duration, start="steady", perturbation=PERTURBATION)
    return np.asarray(out[:, 0, OUT.D] - static_equilibrium(p)[1])


def compare(p: TurningParams | None = None, duration: float = 1.0) -> dict[str, float]:
    """Speed and accuracy of jitcdde and of our core on the same ``duration`` seconds of cutting.

    Reference: our core with 8x the default sub-steps. Our core runs at its default sub-steps; jitcdde at the
    loosest tolerance of :data:`TOL_LADDER` (``rtol = atol``, scaled units) whose error is no worse than ours and
    than 1e-3. Rates are simulated seconds per wall second, medians of 3: jitcdde's
    integration only (one compiled object, compile time reported apart), ours :func:`simulate` after a warm-up call.
    """
    p = default_params() if p is None else p
    p_ref = p.replace(sim=p.sim.replace(substeps=8 * p.sim.substeps))
    ref = _core_deviation(p_ref, duration)

    _core_deviation(p, duration)  # warm-up (numba compilation, caches)
    walls = []
    for _ in range(3):
        t0 = time.perf_counter()
        dev_o = _core_deviation(p, duration)
        walls.append(time.perf_counter() - t0)
    wall_o = statistics.median(walls)
    err_o = rel_l2(dev_o, ref)

    t0 = time.perf_counter()
    dde = build(p)
    compile_s = time.perf_counter() - t0
    target = min(err_o, 1e-3)
    tol = TOL_LADDER[-1]
    for tol in TOL_LADDER:
        if rel_l2(run(p, duration, tol, tol, dde=dde)[1], ref) <= target:
            break
    walls = []
    for _ in range(3):
        _, dev_j, wall = run(p, duration, tol, tol, dde=dde)
        walls.append(wall)
    wall_j = statistics.median(walls)

    rate_j, rate_o = duration / wall_j, duration / wall_o
    return {
        "jitcdde_rate": rate_j,
        "jitcdde_error": rel_l2(dev_j, ref),
        "jitcdde_rtol": tol,
        "jitcdde_atol": tol,
        "jitcdde_compile_s": compile_s,
        "ours_rate": rate_o,
        "ours_error": err_o,
        "ours_substeps": float(p.sim.substeps),
        "ratio_ours_over_jitcdde": rate_o / rate_j,
        "jacobian_rel_error": jacobian_check(p),
    }


def main() -> None:
    """Print the figures of :func:`compare` for the default condition."""
    r = compare()
    print("one second of cutting, default params (1500 rpm, b0 = 2.447e-4 m), passive, steady start + 1 um")
    print(f"  Jacobian of the jitcdde RHS vs linear_model: max rel. diff {r['jacobian_rel_error']:.2e}")
    print(f"  jitcdde  rtol={r['jitcdde_rtol']:.0e} atol={r['jitcdde_atol']:.0e} (scaled units)")
    print(f"           compile {r['jitcdde_compile_s']:.2f} s (not counted)")
    print(f"           {r['jitcdde_rate']:10.2f} sim s / wall s   rel. L2 error {r['jitcdde_error']:.2e}")
    print(f"  ours     substeps={int(r['ours_substeps'])}")
    print(f"           {r['ours_rate']:10.2f} sim s / wall s   rel. L2 error {r['ours_error']:.2e}")
    print(f"  ratio ours / jitcdde: {r['ratio_ours_over_jitcdde']:.1f}x")


if __name__ == "__main__":
    main()
