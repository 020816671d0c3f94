r"""Semi-discretisation (Insperger and Stepan): the stability of the delayed linear loop from a finite map.

A second method, independent of the frequency-domain lobes of :mod:`lathe_env.analysis.frequency` (it shares
only the state-space model): the delay, the sampled controller and its zero-order hold are all in one map over
a control period (or one step, passive), whose spectral radius below 1 means asymptotic stability. The model is
the rig's linear part (``plant_for(params).linear_part(params)``: on version 1 with the accelerometer's filter);
a controller reads the plant outputs it names and its command acts ``params.sim.latency_steps`` samples later.

References
----------
Insperger, T., Stepan, G., Semi-discretization method for delayed systems, Int. J. Numer. Meth. Engng 55
(2002) 503-518.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lathe_env.analysis.frequency import LinearController, _controller_loop, b_lim, measured_outputs
from lathe_env.params import TurningParams
from lathe_env.plant.maps import step_maps
from lathe_env.plant.rigs import plant_for

__all__ = ["sd_b_lim", "sd_spectral_radius", "semi_discretisation_map", "spectral_radius"]

FloatArray = NDArray[np.float64]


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
        P, Rm = step_maps(A, B, h)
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
    r"""One-step (passive) or one-control-period (sampled controller) map of the turning model linearised about
    steady cutting, by semi-discretisation; the controller's sampling, hold and latency are exact.

    Linearised cutting: ``F = k_c (d(t - tau) - d(t))``, ``k_c = b0 k_s``, so ``x' = (A - k_c b_f c_d) x +
    k_c b_f d(t - tau) + b_u v`` with ``v`` [V] the voltage held over the control period. The discrete state is
    ``z = [x, d_{j-1} .. d_{j-R}, xc, v, q_1 .. q_L]``: the plant (the eliminator's position left out when nothing
    reads it: it drives no other state), the stored past displacements [m], the controller's state, the held
    voltage and, with latency ``L = params.sim.latency_steps``, the ``L`` commands not yet applied [V], oldest
    first. At a sampling instant the controller reads ``y_m = c_m x + d_m F`` (``F`` with ``d(t - tau)``
    interpolated there) and::

        u = Cd xc + Dd y,  xc <- Ad xc + Bd y,  v <- q_1, (q_1 .. q_L) <- (q_2 .. q_L, u)   (L > 0)
        v <- u                                                                            (L = 0)

    then ``m`` sub-steps of ``h = Ts / m`` advance the plant and the history with ``xc``, ``v`` and the queue
    frozen.
    """
    lm = plant_for(params).linear_part(params)
    scale = plant_for(params).state_scale
    if controller is None:
        names: tuple[str, ...] = ()
        L = 0
    else:
        _, ctrl, L = _controller_loop(params, controller)
        names = ctrl.inputs
    Cy_full = measured_outputs(lm, names) if names else np.zeros((0, lm.n_states))
    # x_e feeds back into nothing (column x_e of A is zero: only the oil column couples the eliminator, through
    # velocities); drop it, so that its free drift (eigenvalue 1) does not mask the spectral radius -- unless the
    # controller reads it (the stroke)
    x_e = lm.state("x_e")
    drop = not np.any(lm.A[:, x_e]) and not np.any(Cy_full[:, x_e])
    keep = np.array([j for j in range(lm.n_states) if not (drop and j == x_e)])
    n = keep.size
    A, b_f, b_u, c = lm.A[np.ix_(keep, keep)], lm.b("F_mp")[keep], lm.b("u")[keep], lm.c("d")[keep]
    tau = params.cut.tau
    kc = b0 * params.cut.k_t
    Ac = A - kc * np.outer(b_f, c)
    if controller is None:
        m, Ts = 1, tau / steps_per_delay
        nc = 0
        Ad = Bd = Cd = Dd = np.zeros((0, 0))
    else:
        Ad, Bd, Cd, Dd, Ts = ctrl.A, ctrl.B, ctrl.C[0], ctrl.D[0], ctrl.dt  # one output: the voltage
        m = max(1, math.ceil(steps_per_delay * Ts / tau))
        nc = Ad.shape[0]
    h = Ts / m
    q = tau / h - 0.5
    qi = math.floor(q)
    qf = q - qi
    R = qi + 2  # stored past relative displacements d_{j-1} .. d_{j-R}
    # z = [x (n), d history (R), xc (nc), v (1), pending commands (L)]
    ix, ih, ic, iu, iq = 0, n, n + R, n + R + nc, n + R + nc + 1
    N = n + R + nc + 1 + L
    P, Gm = step_maps(Ac, np.column_stack([kc * b_f, b_u]), h, scale[keep])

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
    T[ic:, ic:] = np.eye(nc + 1 + L)  # controller state, held voltage and queue unchanged within the period
    Mper = np.linalg.matrix_power(T, m)
    if controller is None:
        return Mper
    # at the sampling instant: y_m = c_m x + d_m F, F = k_c (d(t - tau) - c x); a_w has d_m = 1 / m_w
    q0 = tau / h
    q0i = math.floor(q0)
    q0f = q0 - q0i
    d_del = (1.0 - q0f) * d_row(q0i) + q0f * d_row(q0i + 1)
    Y = np.zeros((len(names), N))
    for k, name in enumerate(names):
        d_m = lm.d(name, "F_mp")
        Y[k, ix : ix + n] = Cy_full[k, keep] - kc * (d_m * c)
        if d_m != 0.0:
            Y[k] += (kc * d_m) * d_del
    S = np.eye(N)
    S[ic : ic + nc] = 0.0
    S[ic : ic + nc, ic : ic + nc] = Ad
    S[ic : ic + nc] += Bd @ Y
    u_row = np.zeros(N)
    u_row[ic : ic + nc] = Cd
    u_row += Dd @ Y
    S[iu] = 0.0
    if L == 0:
        S[iu] = u_row
    else:
        S[iu, iq] = 1.0  # the oldest pending command acts from now on
        S[iq : N - 1] = 0.0
        S[iq : N - 1, iq + 1 : N] = np.eye(L - 1)
        S[N - 1] = u_row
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
