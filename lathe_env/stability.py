r"""Analytic stability of regenerative turning: relative compliance and stability lobes.

Linearised about steady cutting (tool always in cut), the cutting force perturbation is
``F = -b0 k_s (d(t) - d(t - tau))`` and acts ``+F`` on the workpiece and ``-F`` on the tool. With the relative
compliance ``G(s) = D(s) / F(s)`` of the structure (``d = x_w - x_ct``), the characteristic equation is::

    1 + b0 k_s (1 - e^{-s tau}) G(s) = 0.

On the boundary ``s = j omega`` it splits into a magnitude and a phase condition:

* ``b_lim(omega) = -1 / (2 k_s Re G(j omega))``, defined where ``Re G < 0``;
* ``omega tau = eps + 2 pi K``, ``K = 0, 1, 2, ...`` (the lobe number) with ``eps = (2 psi + pi) mod 2 pi`` and
  ``psi = atan2(Im G, Re G)``; for ``psi`` in ``(-pi, -pi/2]`` this is the textbook ``eps = 3 pi + 2 psi``.

The boundary at a spindle speed is the smallest ``b_lim(omega)`` over all chatter frequencies ``omega`` that
satisfy the phase condition at that speed, on any lobe. This module evaluates ``G`` on a dense frequency grid from
the eigen-decomposition of the same state-space model the simulator integrates (:func:`lathe_env.dynamics.
linear_model`), so the oracle and the simulator share one set of equations.

References
----------
Altintas, Y., *Manufacturing Automation*, 2nd ed., Cambridge University Press, 2012, ch. 3.
Tlusty, J., Polacek, M., The stability of machine tools against self-excited vibrations in machining, 1963.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lathe_env.dynamics import OUT, LinearModel, linear_model, simulate
from lathe_env.params import TurningParams

__all__ = [
    "LinearController",
    "Lobes",
    "StabilityMap",
    "b_lim",
    "closed_loop_frf",
    "closed_loop_poles",
    "frf",
    "growth_rate",
    "lobes",
    "sd_b_lim",
    "sd_spectral_radius",
    "semi_discretisation_map",
    "simulated_growth_rate",
    "spectral_radius",
    "stability_map",
]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]


def _modal(p: TurningParams) -> tuple[ComplexArray, ComplexArray, float]:
    """Poles and residues of the passive force-to-``d`` transfer function, and the static compliance.

    ``G(s) = sum_i r_i / (s - lambda_i)`` (strictly proper: the force acts through the masses). Modes with zero
    residue (the coil and spool, and the free drift of the eliminator on the closed oil column) drop out.
    """
    lm = linear_model(p)
    lam, V = np.linalg.eig(lm.A)
    W = np.linalg.solve(V, lm.b_f.astype(complex))
    r = (lm.c @ V) * W
    keep = np.abs(r) > 1e-300
    # static compliance from the least-squares solution of A x = -b_f (A has the drift pole at 0, unobservable)
    x0 = np.linalg.lstsq(lm.A, -lm.b_f, rcond=None)[0]
    return lam[keep], r[keep], float(lm.c @ x0)


class LinearController(Protocol):
    """A sampled linear controller ``u = C_a a_w + C_i i`` (voltage from measured acceleration and current).

    ``frequency_response(omega)`` returns ``(C_a(j omega), C_i(j omega))`` [V/(m/s^2)], [V/A] *including* the
    sampling and the zero-order hold of its output, i.e. ``C(e^{j omega Ts}) (1 - e^{-j omega Ts}) / (j omega Ts)``;
    ``discrete_state_space()`` returns ``(Ad, Bd, Cd, Dd, Ts)`` of the controller from ``[a_w, i]`` to ``u``.
    ``agents.pid.CascadePID`` implements it.
    """

    def frequency_response(self, omega: FloatArray) -> tuple[ComplexArray, ComplexArray]: ...

    def discrete_state_space(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, float]: ...


def frf(params: TurningParams, omega: ArrayLike, controller: LinearController | None = None) -> ComplexArray:
    """Relative compliance ``G(j omega) = D / F`` [m/N] of the passive system (valve voltage 0).

    ``omega`` [rad/s], scalar or array; force ``+F`` on the workpiece and ``-F`` on the tool, ``d = x_w - x_ct``.
    At ``omega = 0`` this is the static compliance, so the static deflection of steady cutting is
    ``G(0) b0 k_s a0``.
    """
    if controller is not None:
        return closed_loop_frf(params, omega, controller)
    w = np.asarray(omega, dtype=float)
    lam, r, g0 = _modal(params)
    s = 1j * w[..., None]
    with np.errstate(divide="ignore", invalid="ignore"):
        G = np.sum(r / (s - lam), axis=-1)
    G = np.where(w == 0.0, g0 + 0j, G)
    return np.asarray(G, dtype=complex)


def _measured_outputs(lm: LinearModel) -> FloatArray:
    """``Cy`` (2, 12): the measured ``[a_w, i] = Cy x`` without the cutting force (``a_w`` gets ``F / m_w``)."""
    from lathe_env.dynamics import I_COIL, V_W

    Cy = np.zeros((2, lm.A.shape[0]))
    Cy[0] = lm.A[V_W]
    Cy[1, I_COIL] = 1.0
    return Cy


def closed_loop_frf(params: TurningParams, omega: ArrayLike, controller: LinearController) -> ComplexArray:
    """Relative compliance ``D/F`` [m/N] with ``controller`` closing the valve loop.

    The plant is the 12-state model with outputs ``a_w = A[v_w] x + F / m_w`` and ``i``; the controller acts as
    ``u = C_a a_w + C_i i``. Its frequency response includes the sample-and-hold (emulation: the plant's
    response above the Nyquist frequency is neglected, so aliasing is not modelled; the semi-discretisation of
    issue "Stability lobe diagrams" treats the sampling exactly). ``omega`` > 0 [rad/s].
    """
    w = np.atleast_1d(np.asarray(omega, dtype=float))
    lm = linear_model(params)
    Ca, Ci = controller.frequency_response(w)
    n = lm.A.shape[0]
    Cy = _measured_outputs(lm)
    inv_m = 1.0 / params.mech.m_w
    # (j w I - A - b_u (C_a c_a + C_i c_i)) X = (b_f + b_u C_a / m_w) F
    K = Ca[:, None] * Cy[0][None, :] + Ci[:, None] * Cy[1][None, :]
    M = 1j * w[:, None, None] * np.eye(n) - lm.A - lm.b_u[None, :, None] * K[:, None, :]
    rhs = lm.b_f[None, :] + lm.b_u[None, :] * (Ca * inv_m)[:, None]
    X = np.linalg.solve(M, rhs[..., None])[..., 0]
    G = X @ lm.c
    return np.asarray(G.reshape(np.shape(omega)) if np.ndim(omega) else G[0], dtype=complex)


def closed_loop_poles(params: TurningParams, controller: LinearController) -> ComplexArray:
    """Eigenvalues of the sampled closed loop without cutting (``b0 = 0``), exactly: the plant discretised with
    the controller's zero-order hold and sample time, in feedback with its discrete state space. Stable when
    all lie inside the unit circle, but for the eliminator's free drift at ``z = 1`` (the cylinder position is the
    integral of the flow). Lobes of an unstable closed loop mean nothing."""
    from lathe_env.dynamics import _STATE_SCALE

    Ad, Bd, Cd, Dd, Ts = controller.discrete_state_space()
    lm = linear_model(params)
    Phi, G = _step_maps(lm.A, lm.b_u[:, None], Ts, _STATE_SCALE)
    Gam = G[:, 0]
    Cy = _measured_outputs(lm)
    # x+ = Phi x + Gam (Cd xc + Dd Cy x); xc+ = Ad xc + Bd Cy x
    top = np.hstack([Phi + np.outer(Gam, Dd @ Cy), np.outer(Gam, Cd)])
    bot = np.hstack([Bd @ Cy, Ad])
    return np.asarray(np.linalg.eigvals(np.vstack([top, bot])), dtype=complex)


@dataclass(frozen=True)
class Lobes:
    """Stability boundary per spindle speed.

    ``rpm`` [1/min], ``b_lim`` [m] (``inf`` where no chatter frequency exists), ``f_chatter`` [Hz] and ``lobe``
    (the number ``K`` of whole waves per revolution, -1 where none) of the critical mode.
    """

    rpm: FloatArray
    b_lim: FloatArray
    f_chatter: FloatArray
    lobe: NDArray[np.int64]


def _freq_grid(lam: ComplexArray, r: ComplexArray, df_hz: float, f_max_hz: float | None) -> FloatArray:
    """Uniform frequency grid [rad/s] up to 1.5 x the highest mode that matters (or ``f_max_hz``).

    A mode matters when its peak compliance ``|r| / |Re lambda|`` is at least 1 % of the largest one: a rigid
    tool (k_ct = 1e12) must not stretch the grid to 180 kHz.
    """
    if f_max_hz is None:
        peak = np.abs(r) / np.maximum(np.abs(lam.real), 1e-12)
        big = peak >= 1e-2 * peak.max()
        f_max_hz = 1.5 * float(np.max(np.abs(lam.imag[big]))) / (2 * np.pi) + 50.0
    n = int(np.ceil(f_max_hz / df_hz))
    return 2 * np.pi * np.linspace(df_hz, n * df_hz, n)


def lobes(
    params: TurningParams,
    rpm: ArrayLike,
    *,
    df_hz: float = 0.02,
    f_max_hz: float | None = None,
    controller: LinearController | None = None,
) -> Lobes:
    """Stability lobes at the spindle speeds ``rpm`` (see the module docstring), passive or with ``controller``.

    The phase condition is solved on a uniform grid of spacing ``df_hz`` [Hz] (linear interpolation between grid
    points, then ``G`` evaluated exactly at the interpolated frequency). With a controller the closed loop must
    be stable without cutting (:func:`closed_loop_poles`); otherwise ``ValueError``.
    """
    rpm_arr = np.atleast_1d(np.asarray(rpm, dtype=float))
    if np.any(~np.isfinite(rpm_arr)) or np.any(rpm_arr <= 0):
        raise ValueError(f"rpm must be finite and > 0, got {rpm_arr[(~np.isfinite(rpm_arr)) | (rpm_arr <= 0)]}")
    if not df_hz > 0:
        raise ValueError(f"df_hz must be > 0, got {df_hz}")
    lam, r, _ = _modal(params)
    w = _freq_grid(lam, r, df_hz, f_max_hz)
    if controller is None:

        def G_of(x: FloatArray) -> ComplexArray:
            return np.asarray(np.sum(r / (1j * x[:, None] - lam), axis=1))

    else:
        rho = float(np.max(np.abs(closed_loop_poles(params, controller))))
        # |z| = 1 within rounding is the eliminator's free drift on the oil column (and an unused integrator):
        # marginal, unobservable in d, harmless for chatter
        if rho > 1.0 + 1e-9:
            raise ValueError(f"the closed loop is unstable without cutting (spectral radius {rho:.4f})")

        def G_of(x: FloatArray) -> ComplexArray:
            return closed_loop_frf(params, x, controller)

    G = G_of(w)
    neg = G.real < 0
    eps = np.mod(2 * np.angle(G) + np.pi, 2 * np.pi)
    # consecutive grid pairs inside one Re G < 0 band: eps is continuous there
    seg = neg[:-1] & neg[1:]
    w0, w1 = w[:-1][seg], w[1:][seg]
    e0, e1 = eps[:-1][seg], eps[1:][seg]

    k_s = params.cut.k_s
    out_b = np.full(rpm_arr.shape, np.inf)
    out_f = np.full(rpm_arr.shape, np.nan)
    out_k = np.full(rpm_arr.shape, -1, dtype=np.int64)
    for q, n_rpm in enumerate(rpm_arr):
        tau = 60.0 / n_rpm
        # phi = omega tau - eps must equal 2 pi K at a chatter frequency
        p0 = (w0 * tau - e0) / (2 * np.pi)
        p1 = (w1 * tau - e1) / (2 * np.pi)
        K = np.floor(np.maximum(p0, p1))
        hit = (np.minimum(p0, p1) < K) & (K <= np.maximum(p0, p1)) & (K >= 0)
        if not np.any(hit):
            continue
        a = (K[hit] - p0[hit]) / (p1[hit] - p0[hit])
        wc = w0[hit] + a * (w1[hit] - w0[hit])
        Gc = G_of(wc)
        ok = Gc.real < 0
        if not np.any(ok):
            continue
        b = np.where(ok, -1.0 / (2 * k_s * np.where(ok, Gc.real, -1.0)), np.inf)
        i = int(np.argmin(b))
        out_b[q], out_f[q], out_k[q] = b[i], wc[i] / (2 * np.pi), int(K[hit][i])
    return Lobes(rpm=rpm_arr, b_lim=out_b, f_chatter=out_f, lobe=out_k)


def b_lim(
    params: TurningParams, rpm: ArrayLike, controller: LinearController | None = None, **kwargs: float
) -> FloatArray | float:
    """Stability limit: the largest stable width of cut ``b0`` [m] at spindle speed ``rpm`` [1/min], passive or
    with a linear ``controller``.

    Scalar in, scalar out; array in, array out. Keyword arguments go to :func:`lobes`.
    """
    res = lobes(params, rpm, controller=controller, **kwargs)
    if np.ndim(rpm) == 0:
        return float(res.b_lim[0])
    return res.b_lim


def growth_rate(msv: ArrayLike, dt: float, *, window: float = 0.02, skip: float = 0.5) -> FloatArray:
    """Exponential growth rate [1/s] of a vibration from its mean-square samples ``msv`` (n_steps, ...).

    The RMS over windows of ``window`` seconds (longer than a chatter period) is fitted by ``exp(sigma t)`` by
    least squares on its logarithm, after the first ``skip`` seconds (the entry transient of the non-critical
    modes). ``sigma > 0``: chatter grows; ``sigma < 0``: it decays. Works on trailing batch axes.
    """
    m = np.asarray(msv, dtype=float)
    w = max(1, round(window / dt))
    n = (m.shape[0] // w) * w
    if n < 3 * w:
        raise ValueError(f"need at least 3 windows of {window} s, got {m.shape[0] * dt:.3g} s")
    rms = np.sqrt(m[:n].reshape(n // w, w, *m.shape[1:]).mean(axis=1))
    t = (np.arange(n // w) + 0.5) * w * dt
    sel = t > skip
    if sel.sum() < 3:
        raise ValueError(f"skip = {skip} s leaves fewer than 3 windows")
    logr = np.log(np.maximum(rms[sel], 1e-300)).reshape(int(sel.sum()), -1)
    slope = np.polyfit(t[sel], logr, 1)[0]
    return np.asarray(slope.reshape(m.shape[1:]))


def simulated_growth_rate(params: list[TurningParams], duration: float = 4.0, perturbation: float = 1e-6) -> FloatArray:
    """Growth rate [1/s] of the passive vibration of each parameter set, from the simulator (one batch run).

    Each machine starts in the steady cutting equilibrium with the workpiece displaced by ``perturbation`` [m],
    small against the chip so that the tool stays in the cut and the linear theory applies.
    """
    out = simulate(params, duration, start="steady", perturbation=perturbation)
    return growth_rate(out[:, :, OUT.MSV], params[0].sim.dt_control)


# ----------------------------------------------------------------------------------------- semi-discretisation
def _step_maps(
    A: FloatArray, B: FloatArray, h: float, scale: FloatArray | None = None
) -> tuple[FloatArray, FloatArray]:
    """``e^{A h}`` and ``int_0^h e^{A s} ds B`` (one Van Loan exponential), evaluated on the states divided by
    ``scale`` when given (the similarity scaling of :mod:`lathe_env.dynamics`: exact, and well conditioned for
    the turning model, whose states span 11 orders of magnitude)."""
    import scipy.linalg

    n, m = A.shape[0], B.shape[1]
    D = np.ones(n) if scale is None else np.asarray(scale, dtype=float)
    aug = np.zeros((n + m, n + m))
    aug[:n, :n] = A * D[None, :] / D[:, None]
    aug[:n, n:] = B / D[:, None]
    E = scipy.linalg.expm(aug * h)
    return E[:n, :n] * D[:, None] / D[None, :], E[:n, n:] * D[:, None]


def semi_discretisation_map(
    A_of_t: Callable[[float], ArrayLike],
    B_of_t: Callable[[float], ArrayLike],
    tau: float,
    period: float,
    k: int,
    n: int,
) -> FloatArray:
    """One-period map of ``x' = A(t) x + B(t) x(t - tau)`` by first-order semi-discretisation.

    Insperger and Stepan (2002): the period is cut into ``k`` steps of ``h = period / k``; on each step ``A`` and
    ``B`` are frozen at the step's midpoint, the delayed state is frozen at the midpoint value ``x(t + h/2 - tau)``
    (linear interpolation between the grid points around it) and the rest is integrated exactly. The discrete
    state is ``(x_j, x_{j-1}, ..., x_{j-R})``. ``A_of_t(t)``, ``B_of_t(t)`` return ``(n, n)`` arrays.
    Returns the ``(n (R + 1), n (R + 1))`` map; its spectral radius < 1 means asymptotic stability.

    References
    ----------
    Insperger, T., Stepan, G., Semi-discretization method for delayed systems, Int. J. Numer. Meth. Engng 55
    (2002) 503-518.
    """
    if not (k >= 1 and tau > 0 and period > 0):
        raise ValueError(f"need k >= 1, tau > 0, period > 0, got {k}, {tau}, {period}")
    h = period / k
    q = tau / h - 0.5  # the delayed midpoint sits q steps behind t_j
    qi = math.floor(q)
    qf = q - qi
    if qi < 0:
        raise ValueError(f"the step h = {h:.3g} is too coarse for the delay tau = {tau:.3g}")
    R = qi + 1
    N = n * (R + 1)
    M = np.eye(N)
    for j in range(k):
        t_mid = (j + 0.5) * h
        A = np.asarray(A_of_t(t_mid), dtype=np.float64)
        B = np.asarray(B_of_t(t_mid), dtype=np.float64)
        P, Rm = _step_maps(A, B, h)
        G = np.zeros((N, N))
        G[:n, :n] = P
        # x(t - tau) ~ (1 - qf) x_{j-qi} + qf x_{j-qi-1}
        G[:n, n * qi : n * (qi + 1)] += (1.0 - qf) * Rm
        G[:n, n * (qi + 1) : n * (qi + 2)] += qf * Rm
        G[n:, :-n] = np.eye(N - n)  # shift the history
        M = G @ M
    return M


def spectral_radius(M: FloatArray) -> float:
    """Largest eigenvalue modulus."""
    return float(np.max(np.abs(np.linalg.eigvals(M))))


def _sd_turning_map(
    params: TurningParams, b0: float, controller: LinearController | None, steps_per_delay: int
) -> FloatArray:
    """One-step (passive) or one-control-period (sampled controller) map of the turning model linearised about
    steady cutting, by semi-discretisation; the controller's sampling and hold are exact."""
    from lathe_env.dynamics import _STATE_SCALE, I_COIL, N_STATES, V_W, X_E

    lm = linear_model(params)
    # x_e feeds back into nothing (column X_E of A is zero: only the oil column couples the eliminator, through
    # velocities); drop it, so that its free drift (eigenvalue 1) does not mask the spectral radius
    keep = np.array([j for j in range(N_STATES) if j != X_E])
    n = keep.size
    A, b_f, b_u, c = lm.A[np.ix_(keep, keep)], lm.b_f[keep], lm.b_u[keep], lm.c[keep]
    i_coil, v_w = int(np.flatnonzero(keep == I_COIL)[0]), int(np.flatnonzero(keep == V_W)[0])
    tau = params.cut.tau
    kc = b0 * params.cut.k_s
    Ac = A - kc * np.outer(b_f, c)
    if controller is None:
        m, Ts = 1, tau / steps_per_delay
        nc = 0
        Ad = Bd = Cd = Dd = np.zeros((0, 0))
    else:
        Ad, Bd, Cd, Dd, Ts = controller.discrete_state_space()
        m = max(1, math.ceil(steps_per_delay * Ts / tau))
        nc = Ad.shape[0]
    h = Ts / m
    q = tau / h - 0.5
    qi = math.floor(q)
    qf = q - qi
    R = qi + 2  # stored past relative displacements d_{j-1} .. d_{j-R}
    # z = [x (n), d history (R), xc (nc), u (1)]
    ix, ih, ic, iu = 0, n, n + R, n + R + nc
    N = n + R + nc + 1
    P, Gm = _step_maps(Ac, np.column_stack([kc * b_f, b_u]), h, _STATE_SCALE[keep])

    def d_row(back: int) -> FloatArray:
        """Row picking d_{j-back} from z (back = 0: c x_j)."""
        r = np.zeros(N)
        if back == 0:
            r[ix : ix + n] = c
        else:
            r[ih + back - 1] = 1.0
        return r

    T = np.zeros((N, N))
    T[ix : ix + n, ix : ix + n] = P
    dd = (1.0 - qf) * d_row(qi) + qf * d_row(qi + 1)  # delayed d at the step's midpoint
    T[ix : ix + n] += np.outer(Gm[:, 0], dd)
    T[ix : ix + n, iu] += Gm[:, 1]
    T[ih] = d_row(0)  # d_j moves into the history
    T[ih + 1 : ih + R, ih : ih + R - 1] = np.eye(R - 1)
    T[ic:, ic:] = np.eye(nc + 1)  # controller state and held voltage unchanged within the period
    Mper = np.linalg.matrix_power(T, m)
    if controller is None:
        return Mper
    # at the sampling instant: y = [a_w, i]; a_w = A_c[v_w] x + (k_c / m_w) d(t - tau)
    q0 = tau / h
    q0i = math.floor(q0)
    q0f = q0 - q0i
    y_a = np.zeros(N)
    y_a[ix : ix + n] = Ac[v_w]
    y_a += (kc / params.mech.m_w) * ((1.0 - q0f) * d_row(q0i) + q0f * d_row(q0i + 1))
    y_i = np.zeros(N)
    y_i[ix + i_coil] = 1.0
    Y = np.vstack([y_a, y_i])
    S = np.eye(N)
    S[ic : ic + nc] = 0.0
    S[ic : ic + nc, ic : ic + nc] = Ad
    S[ic : ic + nc] += Bd @ Y
    S[iu] = 0.0
    S[iu, ic : ic + nc] = Cd
    S[iu] += Dd @ Y
    return np.asarray(Mper @ S)


def sd_spectral_radius(
    params: TurningParams, b0: float, controller: LinearController | None = None, steps_per_delay: int = 320
) -> float:
    """Spectral radius of the semi-discretised map at width of cut ``b0`` [m] (< 1: stable).

    Eigenvalues within 1e-9 of exactly 1 are left out: they are integrators with zero gain (an unused PID
    integrator), decoupled from the vibration.
    """
    lam = np.linalg.eigvals(_sd_turning_map(params, b0, controller, steps_per_delay))
    lam = lam[np.abs(lam - 1.0) > 1e-9]
    return float(np.max(np.abs(lam)))


def sd_b_lim(
    params: TurningParams,
    rpm: float,
    controller: LinearController | None = None,
    *,
    steps_per_delay: int = 320,
    bracket: tuple[float, float] | None = None,
    tol: float = 1e-4,
) -> float:
    """Stability limit [m] at ``rpm`` by semi-discretisation: bisection on the spectral radius.

    A second method, independent of the frequency-domain :func:`lobes` (it shares only the state-space model):
    the delay, the sampled controller and the hold are all in the map. ``bracket`` [m] defaults to
    0.5-1.5 x the analytic boundary; ``tol`` is relative. The error falls with the step (``steps_per_delay``):
    +1.7 %, +0.42 %, +0.11 % at 160, 320, 640 steps per delay at 1500 rpm for the default machine (its chatter
    period is only about 27 steps at 160); +0.03 % to +0.3 % at 160 for the 1-DOF reference.
    """
    p = params.replace(cut=params.cut.replace(rpm=rpm))
    if bracket is None:
        est = float(b_lim(p, rpm, controller=controller, df_hz=0.1))
        bracket = (0.5 * est, 1.5 * est)
    lo, hi = bracket
    if sd_spectral_radius(p, lo, controller, steps_per_delay) >= 1.0:
        raise ValueError(f"unstable already at the lower end of the bracket, b0 = {lo:.4g} m")
    if sd_spectral_radius(p, hi, controller, steps_per_delay) < 1.0:
        raise ValueError(f"stable still at the upper end of the bracket, b0 = {hi:.4g} m")
    while hi - lo > tol * hi:
        mid = 0.5 * (lo + hi)
        if sd_spectral_radius(p, mid, controller, steps_per_delay) < 1.0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


# ------------------------------------------------------------------------------------ simulated stability maps
@dataclass(frozen=True)
class StabilityMap:
    """Simulated stability of a policy on a grid: arrays ``(len(b_grid), len(rpm_grid))``.

    ``growth`` [1/s]: exponential growth rate of the vibration over the second half (seed-averaged);
    ``left_cut``: the tool left the cut in some seed; ``f_dominant`` [Hz]: the largest spectral peak of the
    vibration; ``stable``: the tool never left the cut, and ``growth < 0`` or the vibration has decayed to the
    round-off floor (below 1e-6 of the initial perturbation, where a fitted growth rate means nothing).
    """

    rpm: FloatArray
    b0: FloatArray
    growth: FloatArray
    left_cut: NDArray[np.bool_]
    f_dominant: FloatArray
    stable: NDArray[np.bool_]

    def boundary(self) -> FloatArray:
        """Per speed, the largest ``b0`` below which every grid point is stable (linear interpolation of the
        growth rate to its zero between the last stable and the first unstable point) [m]; NaN if none."""
        out = np.full(self.rpm.shape, np.nan)
        for j in range(self.rpm.size):
            bad = np.flatnonzero(~self.stable[:, j])
            if bad.size == 0 or bad[0] == 0:
                continue
            i = bad[0]
            g0, g1 = self.growth[i - 1, j], self.growth[i, j]
            a = g0 / (g0 - g1) if (g1 > g0 and not self.left_cut[i, j]) else 0.5
            out[j] = self.b0[i - 1] + a * (self.b0[i] - self.b0[i - 1])
        return out


def stability_map(
    policy: object,
    params: TurningParams,
    rpm_grid: ArrayLike,
    b_grid: ArrayLike,
    *,
    seeds: tuple[int, ...] = (0,),
    duration: float = 2.0,
    perturbation: float = 1e-6,
    sensor_noise: bool = False,
    progress: bool = False,
    env_kwargs: dict[str, Any] | None = None,
) -> StabilityMap:
    """Run ``policy`` (anything with SB3's ``predict``) on every (b0, rpm) of the grid at once and classify.

    Each point starts in the steady cutting equilibrium with the workpiece displaced by ``perturbation`` [m]
    (the linear regime, so that the growth rate measures the stability of the loop) and runs ``duration`` s;
    the growth rate is fitted over the second half (:func:`growth_rate`). Sensor noise is off by default: with
    it, a stable closed loop settles on a noise floor whose fitted growth is about zero, which blurs the
    classification near the boundary; pass ``sensor_noise=True`` to map the loop as the sensors see it.
    ``env_kwargs`` are the TurningEnv options the policy needs (a trained model's observation history, say).
    """
    from lathe_env.evaluation import run_lockstep

    rpm = np.atleast_1d(np.asarray(rpm_grid, dtype=float))
    bs = np.atleast_1d(np.asarray(b_grid, dtype=float))
    if rpm.size == 0 or bs.size == 0 or not seeds:
        raise ValueError("rpm_grid, b_grid and seeds must be non-empty")
    base = params.replace(sim=params.sim.replace(episode_s=duration))
    if not sensor_noise:
        base = base.replace(sensor=base.sensor.replace(acc_noise=0.0, current_noise=0.0))
    points = [(i, j, s) for i in range(bs.size) for j in range(rpm.size) for s in seeds]
    plist = [base.replace(cut=base.cut.replace(rpm=float(rpm[j]), b0=float(bs[i]))) for i, j, _ in points]
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=base.sim.max_steps, desc=f"stability map {bs.size} x {rpm.size}", unit="step")
    rec = run_lockstep(
        policy,  # type: ignore[arg-type]
        plist,
        [s for _, _, s in points],
        {"start": "steady", "perturbation": perturbation},
        (lambda _k: bar.update(1)) if bar else None,
        env_kwargs,
    )
    if bar is not None:
        bar.close()
    dt = base.sim.dt_control
    v = rec["vibration"]
    half = v[v.shape[0] // 2 :]
    sigma = growth_rate(v**2, dt, window=0.02, skip=duration / 2)
    spec = np.abs(np.fft.rfft(half - half.mean(axis=0), axis=0))
    freqs = np.fft.rfftfreq(half.shape[0], dt)
    f_dom = freqs[np.argmax(spec[1:], axis=0) + 1]
    left = ~rec["in_cut"].all(axis=0) | rec["terminated"]
    # the vibration is d - d_eq with d_eq ~ 1e-5 m: a decayed run reaches the round-off floor (~1e-20 m), where
    # its "growth" fit is about zero; such a run is stable
    decayed = np.sqrt(np.mean(half[-max(1, half.shape[0] // 4) :] ** 2, axis=0)) < 1e-6 * abs(perturbation)
    shape = (bs.size, rpm.size, len(seeds))
    growth = np.asarray(sigma).reshape(shape).mean(axis=2)
    left_cut = np.asarray(left.reshape(shape).any(axis=2), dtype=bool)
    gone = decayed.reshape(shape).all(axis=2)
    f_dominant = f_dom.reshape(shape)[:, :, 0]
    stable = ((growth < 0) | gone) & ~left_cut
    return StabilityMap(rpm=rpm, b0=bs, growth=growth, left_cut=left_cut, f_dominant=f_dominant, stable=stable)
