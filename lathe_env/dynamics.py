r"""The physics core: the 12-state turning model, batch-first, and the only place where time advances.

Model (SI units; paper eqs. 2-14, with the stiffness matrix made symmetric, see below)
-------------------------------------------------------------------------------------
Mechanical degrees of freedom ``q = (x_ct, x_w, x_b, x_e)`` [m]: cutting tool, workpiece at the cutting point,
holder body, eliminator mass::

    m_ct x_ct'' + h_ct x_ct' + k_ct x_ct                                            = -F_mp
    m_w  x_w''  + h_w (x_w' - x_b') + h_ws x_w' + k_ws x_w + k_w (x_w - x_b)        = +F_mp
    m_b  x_b''  + h_b x_b' + h_w (x_b' - x_w') + h_e (x_b' - x_e') + k_b x_b
                + k_w (x_b - x_w)                                                   = -F_ext
    m_e  x_e''  + h_e (x_e' - x_b')                                                 = +F_ext

i.e. ``M q'' + H q' + K q = f``. The paper's printed workpiece equation lacks ``k_w (x_w - x_b)`` while the
holder equation has ``k_w (x_b - x_w)``; that breaks Newton's third law (``K`` would not be symmetric). We use the
symmetric form above: ``M``, ``H``, ``K`` are symmetric positive (semi)definite (tested).

Actuator: coil ``L i' + R i = u`` (eq. 3), spool ``x_v'' + 2 zeta omega_n x_v' + omega_n^2 x_v =
omega_n^2 i / i_max`` (eq. 4, ``x_v`` normalised to [-1, 1]), load pressure
``P_L' = (4 beta / V0) (K_q x_v - A_p (x_e' - x_b'))`` (eq. 12) and ``F_ext = A_p P_L`` (eq. 13).

Cutting (eq. 14, with the tool allowed to leave the cut): ``d = x_w - x_ct``,
``h = a0 - d(t) + s(t - tau)``, ``F_mp = b0 k_s max(h, 0)``; the surface left behind is ``s = d`` while cutting
and ``s(t) = s(t - tau) + a0`` out of cut (multiple regeneration), i.e. ``s = min(d, s(t - tau) + a0)``.

State vector (``N_STATES = 12``, float64)::

    0 x_ct  1 x_w  2 x_b  3 x_e        [m]
    4 v_ct  5 v_w  6 v_b  7 v_e        [m/s]
    8 P_L [Pa]   9 i [A]   10 x_v [1]   11 x_v' [1/s]

Numerics
--------
The linear part is integrated exactly over a sub-step ``h`` by matrix exponentials computed once per parameter
set (:func:`discretise`); the voltage is held over the control period (zero-order hold, as a DAC does). While
the tool is in the cut, the cutting force ``F_mp = k_c (a0 + s(t - tau)) - k_c c x`` (``k_c = b0 k_s``) is
affine in the state, so its stiffness ``k_c`` goes *into* the exponential and only the delayed surface, a smooth
known signal, is an input, taken linear in time across the sub-step (first-order hold)::

    in cut:   x[k+1] = Phi_c x[k] + g_uc u + int_0^h e^{A_c (h-t)} b_f w(t) dt,   w = k_c (a0 + s(t - tau)),
              Phi_c = e^{A_c h},  A_c = A - k_c b_f c,
              w(t) quadratic through w at t[k], t[k] + h/2 and t[k+1] (all three are in the stored past),
              so the integral is g_c0 w_0 + g_c1 (-3 w_0 + 4 w_m - w_1) + g_c2 (2 w_0 - 4 w_m + 2 w_1) with
              g_cj = int_0^h e^{A_c (h-t)} (t/h)^j dt b_f;
    out of cut (the in-cut step would end with h <= 0): the force ramps from F[k] to 0 on the passive map,
              x[k+1] = Phi x[k] + g_u u + (g_0 - g_1) F[k].

So the in-cut dynamics are exact up to the interpolation of ``s(t - tau)`` (third order in ``h``), the stiff coil and
oil-column modes cost nothing in accuracy or stability, and the loss of contact is resolved to the sub-step. The
delayed surface is interpolated (cubic) between stored sub-steps of a ring buffer (``tau`` is generally not a
whole number of sub-steps). The rig's hard limits act after each sub-step: the spool stops at ``|x_v| = 1`` (its
velocity into the stop is removed) and the relief valve holds ``|P_L| <= P_s``; the amplifier limit
``|u| <= u_max`` is applied to the input.

The batch object :class:`TurningCore` holds ``n_envs`` independent machines, each with its own parameters, and
advances all of them with one numba-compiled call per control step.
"""

from __future__ import annotations

import math
import time
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any, Literal, overload

import numba
import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from lathe_env.params import TurningParams

__all__ = [
    "N_STATES",
    "OUT",
    "STATE_NAMES",
    "Discretisation",
    "LinearModel",
    "TurningCore",
    "discretise",
    "energy",
    "linear_model",
    "mechanical_matrices",
    "simulate",
    "static_equilibrium",
]

FloatArray = NDArray[np.float64]

N_STATES = 12
STATE_NAMES = ("x_ct", "x_w", "x_b", "x_e", "v_ct", "v_w", "v_b", "v_e", "P_L", "i", "x_v", "xdot_v")
X_CT, X_W, X_B, X_E, V_CT, V_W, V_B, V_E, P_L, I_COIL, X_V, XD_V = range(N_STATES)


# Output columns as plain module constants (numba reads globals as compile-time constants).
_O_D = 0
_O_F_MP = 1
_O_F_EXT = 2
_O_MSV = 3
_O_IN_CUT = 4
_O_CUT_FRACTION = 5
_O_SPOOL_SAT = 6
_O_PRESSURE_SAT = 7
_O_ACC_W = 8
_O_MAX_ABS_V = 9
_O_S = 10


class OUT:
    """Columns of the per-control-step output of :meth:`TurningCore.step` (values at the end of the step,
    unless said otherwise)."""

    D = _O_D  #: relative displacement d = x_w - x_ct [m]
    F_MP = _O_F_MP  #: cutting force [N]
    F_EXT = _O_F_EXT  #: actuator force A_p P_L [N]
    MSV = _O_MSV  #: mean over the sub-steps of (d - d_eq)^2 [m^2]
    IN_CUT = _O_IN_CUT  #: 1.0 if the tool is in the cut
    CUT_FRACTION = _O_CUT_FRACTION  #: fraction of the sub-steps in cut
    SPOOL_SAT = _O_SPOOL_SAT  #: 1.0 if the spool hit its stop in any sub-step
    PRESSURE_SAT = _O_PRESSURE_SAT  #: 1.0 if the relief valve limited P_L in any sub-step
    ACC_W = _O_ACC_W  #: workpiece acceleration x_w'' [m/s^2]
    MAX_ABS_V = _O_MAX_ABS_V  #: max over the sub-steps of |d - d_eq| [m]
    S = _O_S  #: surface just cut s(t) [m]
    N = _O_S + 1


#: Batches at least this large may be stepped on all of numba's threads (``numba.set_num_threads``); smaller ones
#: run on one, where waking the threads costs more than it saves. Either way the result is the same bit for bit.
PARALLEL_MIN_ENVS = 16
#: In ``parallel=None`` (auto) mode the slower kernel is re-timed once every this many steps, times how much
#: slower it was (capped at 64x), so that a kernel which became faster (the other cores went idle) is noticed
#: and a much slower one costs little to watch.
_PROBE_EVERY = 64
#: Consecutive steps of a timing burst of the other kernel.
_PROBE_BURST = 6

# Columns of the per-env scalar parameter array used by the kernel.
_KC, _A0, _DELAY_N, _DELAY_F, _PS, _DT, _DEQ, _INV_MW, _NSUB, _DELAY_NM, _DELAY_FM = range(11)
_NPAR = 11
# Rows of the per-env vector array: out of cut g_u, g_0 - g_1; in cut g_uc and the weights of w_0, w_m, w_1;
# row of A for x_w''.
_GU, _G01, _GUC, _GW0, _GWM, _GW1, _AROW = range(7)
_NG = 7


def mechanical_matrices(p: TurningParams) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Mass, damping and stiffness matrices ``M, H, K`` (4 x 4) of ``q = (x_ct, x_w, x_b, x_e)``.

    ``K`` is the symmetric form (the holder-jaw spring ``k_w`` acts on both workpiece and holder); the oil column
    is not in ``K``: it is the state ``P_L`` (with the valve closed it is the spring ``4 beta A_p^2 / V0``).
    """
    m = p.mech
    M = np.diag([m.m_ct, m.m_w, m.m_b, m.m_e])
    H = np.array(
        [
            [m.h_ct, 0.0, 0.0, 0.0],
            [0.0, m.h_w + m.h_ws, -m.h_w, 0.0],
            [0.0, -m.h_w, m.h_b + m.h_w + m.h_e, -m.h_e],
            [0.0, 0.0, -m.h_e, m.h_e],
        ]
    )
    K = np.array(
        [
            [m.k_ct, 0.0, 0.0, 0.0],
            [0.0, m.k_ws + m.k_w, -m.k_w, 0.0],
            [0.0, -m.k_w, m.k_b + m.k_w, 0.0],
            [0.0, 0.0, 0.0, 0.0],
        ]
    )
    return M, H, K


@dataclass(frozen=True)
class LinearModel:
    """Continuous-time linear part ``x' = A x + b_u u + b_f F_mp``, output ``d = c x``.

    Shapes: ``A`` (12, 12), ``b_u``, ``b_f``, ``c`` (12,). ``u`` in V, ``F_mp`` in N, ``d`` in m.
    """

    A: FloatArray
    b_u: FloatArray
    b_f: FloatArray
    c: FloatArray


def linear_model(p: TurningParams) -> LinearModel:
    """Assemble the state-space matrices of the 12-state model (see the module docstring)."""
    M, H, K = mechanical_matrices(p)
    Minv = np.diag(1.0 / np.diag(M))
    v, hy = p.valve, p.hydraulic
    A = np.zeros((N_STATES, N_STATES))
    A[0:4, 4:8] = np.eye(4)
    A[4:8, 0:4] = -Minv @ K
    A[4:8, 4:8] = -Minv @ H
    # F_ext = A_p P_L acts -F_ext on the holder and +F_ext on the eliminator (eq. 2).
    A[V_B, P_L] = -hy.A_p / p.mech.m_b
    A[V_E, P_L] = +hy.A_p / p.mech.m_e
    c_mb = 4.0 * hy.beta / hy.V0  # eq. 12
    A[P_L, X_V] = c_mb * hy.K_q
    A[P_L, V_E] = -c_mb * hy.A_p
    A[P_L, V_B] = +c_mb * hy.A_p
    A[I_COIL, I_COIL] = -v.R / v.L  # eq. 3
    A[X_V, XD_V] = 1.0  # eq. 4
    A[XD_V, X_V] = -(v.omega_n**2)
    A[XD_V, XD_V] = -2.0 * v.zeta * v.omega_n
    A[XD_V, I_COIL] = v.omega_n**2 / v.i_max
    b_u = np.zeros(N_STATES)
    b_u[I_COIL] = 1.0 / v.L
    b_f = np.zeros(N_STATES)
    b_f[V_CT] = -1.0 / p.mech.m_ct
    b_f[V_W] = +1.0 / p.mech.m_w
    c = np.zeros(N_STATES)
    c[X_W], c[X_CT] = 1.0, -1.0
    return LinearModel(A=A, b_u=b_u, b_f=b_f, c=c)


@dataclass(frozen=True)
class Discretisation:
    """Exact sub-step maps of the linear part (see the module docstring) plus the kernel's scalars."""

    Phi: FloatArray  #: (12, 12) e^{A h}, tool out of cut
    g_u: FloatArray  #: (12,) zero-order-hold voltage input [state/V]
    g_0: FloatArray  #: (12,) zero-order-hold force input [state/N]
    g_1: FloatArray  #: (12,) ramp force input [state/N]
    Phi_c: FloatArray  #: (12, 12) e^{(A - k_c b_f c) h}, tool in cut
    g_uc: FloatArray  #: (12,) in cut: voltage input
    g_c0: FloatArray  #: (12,) in cut: held input w = k_c (a0 + s(t - tau))
    g_c1: FloatArray  #: (12,) in cut: ramp (t/h) of w
    g_c2: FloatArray  #: (12,) in cut: (t/h)^2 of w
    a_row: FloatArray  #: (12,) row of A giving x_w'' (plus F_mp / m_w)
    x_eq: FloatArray  #: (12,) static equilibrium of steady cutting
    d_eq: float  #: static relative displacement G(0) b0 k_s a0 [m]
    pars: FloatArray  #: (_NPAR,) kernel scalars


def static_equilibrium(p: TurningParams) -> tuple[FloatArray, float]:
    """Static equilibrium under the steady cutting force ``F0 = b0 k_s a0`` (valve closed, ``P_L = 0``).

    The eliminator has no spring to ground, so its position is fixed by the hydraulic spring being unloaded:
    ``x_e = x_b``. Returns the state (12,) and ``d_eq = x_w - x_ct`` [m].
    """
    _, _, K = mechanical_matrices(p)
    F0 = p.cut.b0 * p.cut.k_s * p.cut.a0
    q = np.linalg.solve(K[:3, :3], np.array([-F0, F0, 0.0]))
    x = np.zeros(N_STATES)
    x[X_CT], x[X_W], x[X_B], x[X_E] = q[0], q[1], q[2], q[2]
    return x, float(q[1] - q[0])


def energy(p: TurningParams, x: FloatArray) -> FloatArray:
    """Stored energy [J] of states ``x`` (..., 12): kinetic + elastic + oil column ``V0 P_L^2 / (8 beta)``.

    With no cutting and no valve flow this never grows: the dampers only dissipate, and the oil column exchanges
    ``A_p P_L (x_e' - x_b')`` with the masses without loss (eq. 12).
    """
    M, _, K = mechanical_matrices(p)
    q, v = x[..., 0:4], x[..., 4:8]
    kin = 0.5 * np.einsum("...i,ij,...j->...", v, M, v)
    pot = 0.5 * np.einsum("...i,ij,...j->...", q, K, q)
    oil = p.hydraulic.V0 * x[..., P_L] ** 2 / (8.0 * p.hydraulic.beta)
    return np.asarray(kin + pot + oil)


#: Typical size of each state (10 um, 1 cm/s, 1 MPa, 10 mA, full spool, its rate): the similarity scaling that
#: makes the matrix exponential well conditioned (P_L in Pa and x in m are 11 orders of magnitude apart).
_STATE_SCALE = np.array([1e-5] * 4 + [1e-2] * 4 + [1e6, 1e-2, 1.0, 1e3])


def _hold_maps(A: FloatArray, b_u: FloatArray, b_f: FloatArray, h: float) -> tuple[FloatArray, ...]:
    """``Phi, g_u, g_0, g_1, g_2`` of ``x' = A x + b_u u + b_f w`` over ``h``: ``u`` held, and the responses to
    ``w = (t/h)^j``, ``j = 0, 1, 2``.

    One matrix exponential of the augmented system (Van Loan): the inputs are the states of a chain
    ``z1' = (2/h) z2, z2' = z3 / h, z3' = 0`` started at ``z = e_1, e_2, e_3`` (giving ``w = 1, 2 t/h, (t/h)^2``).
    It is evaluated on the states scaled by ``_STATE_SCALE`` (``A -> D^-1 A D``), which leaves the result exact
    and keeps scipy's scaling-and-squaring accurate.
    """
    n = A.shape[0]
    D = _STATE_SCALE
    aug = np.zeros((n + 4, n + 4))
    aug[:n, :n] = A * D[None, :] / D[:, None]
    aug[:n, n] = b_u / D
    aug[:n, n + 1] = b_f / D
    aug[n + 1, n + 2] = 2.0 / h
    aug[n + 2, n + 3] = 1.0 / h
    E = scipy.linalg.expm(aug * h)
    Phi = E[:n, :n] * D[:, None] / D[None, :]
    return (np.ascontiguousarray(Phi), E[:n, n] * D, E[:n, n + 1] * D, 0.5 * E[:n, n + 2] * D, E[:n, n + 3] * D)


def discretise(p: TurningParams) -> Discretisation:
    """Sub-step maps out of cut and in cut (module docstring), and the kernel's scalars."""
    lm = linear_model(p)
    h = p.sim.dt
    kc = p.cut.b0 * p.cut.k_s
    Phi, g_u, g_0, g_1, _ = _hold_maps(lm.A, lm.b_u, lm.b_f, h)
    Phi_c, g_uc, g_c0, g_c1, g_c2 = _hold_maps(lm.A - kc * np.outer(lm.b_f, lm.c), lm.b_u, lm.b_f, h)
    x_eq, d_eq = static_equilibrium(p)
    delay = p.cut.tau / h
    delay_n = math.floor(delay)
    pars = np.zeros(_NPAR)
    pars[_KC] = kc
    pars[_A0] = p.cut.a0
    pars[_DELAY_N] = delay_n
    pars[_DELAY_F] = delay - delay_n
    pars[_PS] = p.hydraulic.P_s
    pars[_DT] = h
    pars[_DEQ] = d_eq
    pars[_INV_MW] = 1.0 / p.mech.m_w
    pars[_NSUB] = p.sim.substeps
    # the delayed surface half a sub-step earlier, for the midpoint of the quadratic hold
    delay_m = delay + 0.5
    pars[_DELAY_NM] = math.floor(delay_m)
    pars[_DELAY_FM] = delay_m - math.floor(delay_m)
    return Discretisation(
        Phi=Phi,
        g_u=g_u,
        g_0=g_0,
        g_1=g_1,
        Phi_c=Phi_c,
        g_uc=g_uc,
        g_c0=g_c0,
        g_c1=g_c1,
        g_c2=g_c2,
        a_row=lm.A[V_W].copy(),
        x_eq=x_eq,
        d_eq=d_eq,
        pars=pars,
    )


@numba.njit(cache=True)
def _delayed(buf: FloatArray, e: int, j: int, n: int, f: float) -> float:
    """s at the fractional index ``j - n - f`` by cubic Lagrange interpolation of four stored sub-steps.

    The nodes are ``m - 1 .. m + 2`` with ``m = j - n - 1``; the newest, ``j - n + 1``, is in the past because
    the delay spans at least two sub-steps (``n >= 2``, checked by :class:`TurningParams`). Cubic rather than
    linear so that the delay term is not what limits the accuracy: its error is O(h^4) against the O(h^2) of
    the force hold.
    """
    L = buf.shape[1]
    i0 = (j - n - 2) % L  # node m - 1; one modulo, the other three nodes wrap by a comparison (cheaper)
    i1 = i0 + 1 if i0 + 1 < L else 0
    i2 = i1 + 1 if i1 + 1 < L else 0
    i3 = i2 + 1 if i2 + 1 < L else 0
    th = 1.0 - f
    wm1 = -th * (th - 1.0) * (th - 2.0) / 6.0
    w0 = (th + 1.0) * (th - 1.0) * (th - 2.0) / 2.0
    w1 = -(th + 1.0) * th * (th - 2.0) / 2.0
    w2 = (th + 1.0) * th * (th - 1.0) / 6.0
    return wm1 * buf[e, i0] + w0 * buf[e, i1] + w1 * buf[e, i2] + w2 * buf[e, i3]


@numba.njit(cache=True)
def _delayed_all(buf: FloatArray, k: NDArray[np.int64], pars: FloatArray, res: FloatArray) -> None:
    """``res[e] = s(t - tau)`` of every env at its current time."""
    for e in range(buf.shape[0]):
        res[e] = _delayed(buf, e, k[e], int(pars[e, _DELAY_N]), pars[e, _DELAY_F])


@numba.njit(cache=True, inline="always")
def _step_env(
    e: int,
    x: FloatArray,
    F: FloatArray,
    W: FloatArray,
    buf: FloatArray,
    k: NDArray[np.int64],
    t: FloatArray,
    PhiT: FloatArray,
    G: FloatArray,
    pars: FloatArray,
    u: FloatArray,
    out: FloatArray,
    y: FloatArray,
) -> None:
    """Advance env ``e`` by one control step (``pars[e, _NSUB]`` sub-steps) with voltage ``u[e]`` [V] held;
    ``y`` is scratch space of length 12."""
    L = buf.shape[1]
    kc = pars[e, _KC]
    a0 = pars[e, _A0]
    dn = int(pars[e, _DELAY_N])
    df = pars[e, _DELAY_F]
    dnm = int(pars[e, _DELAY_NM])
    dfm = pars[e, _DELAY_FM]
    ps = pars[e, _PS]
    deq = pars[e, _DEQ]
    nsub = int(pars[e, _NSUB])
    ue = u[e]
    msv = 0.0
    maxv = 0.0
    n_cut = 0
    spool_sat = 0.0
    p_sat = 0.0
    Fk = F[e]
    wk = W[e]
    d = 0.0
    s = 0.0
    for _ in range(nsub):
        # k is kept as a ring-buffer index in [0, L) (wrapped here, not by a modulo)
        j = k[e] + 1
        if j >= L:
            j = 0
        s_del = _delayed(buf, e, j, dn, df)
        w1 = kc * (a0 + s_del)
        wm = kc * (a0 + _delayed(buf, e, j, dnm, dfm))
        # in-cut trial: exact map with the cutting stiffness inside, w quadratic across the sub-step
        # y = Phi_c x + ..., column by column (PhiT holds Phi transposed) so that the row loop is contiguous
        # and runs in SIMD lanes; each y[r] still sums its terms in the order c = 0, 1, ...
        for r in range(N_STATES):
            y[r] = G[e, _GUC, r] * ue + G[e, _GW0, r] * wk + G[e, _GWM, r] * wm + G[e, _GW1, r] * w1
        for c in range(N_STATES):
            xc = x[e, c]
            for r in range(N_STATES):
                y[r] += PhiT[e, 1, c, r] * xc
        chip = a0 - (y[X_W] - y[X_CT]) + s_del
        if chip > 0.0 and kc > 0.0:
            Fn = kc * chip
            n_cut += 1
        else:
            # the tool left the cut within the sub-step: the force ramps down to 0 on the passive map
            Fn = 0.0
            for r in range(N_STATES):
                y[r] = G[e, _GU, r] * ue + G[e, _G01, r] * Fk
            for c in range(N_STATES):
                xc = x[e, c]
                for r in range(N_STATES):
                    y[r] += PhiT[e, 0, c, r] * xc
        for r in range(N_STATES):
            x[e, r] = y[r]
        wk = w1
        # Hard limits of the rig: spool end stops and the relief valve.
        if x[e, X_V] > 1.0:
            x[e, X_V] = 1.0
            if x[e, XD_V] > 0.0:
                x[e, XD_V] = 0.0
            spool_sat = 1.0
        elif x[e, X_V] < -1.0:
            x[e, X_V] = -1.0
            if x[e, XD_V] < 0.0:
                x[e, XD_V] = 0.0
            spool_sat = 1.0
        if x[e, P_L] > ps:
            x[e, P_L] = ps
            p_sat = 1.0
        elif x[e, P_L] < -ps:
            x[e, P_L] = -ps
            p_sat = 1.0
        d = x[e, X_W] - x[e, X_CT]
        # Surface left behind: the cut one, or (out of cut) the old one a feed deeper in the next pass.
        s = min(d, s_del + a0)
        buf[e, j] = s
        k[e] = j
        Fk = Fn
        v = d - deq
        msv += v * v
        if abs(v) > maxv:
            maxv = abs(v)
    F[e] = Fk
    W[e] = wk
    t[e] += nsub * pars[e, _DT]
    acc_w = Fk * pars[e, _INV_MW]
    for c in range(N_STATES):
        acc_w += G[e, _AROW, c] * x[e, c]
    out[e, _O_D] = d
    out[e, _O_F_MP] = Fk
    out[e, _O_F_EXT] = 0.0  # filled in by the caller (needs A_p)
    out[e, _O_MSV] = msv / nsub
    out[e, _O_IN_CUT] = 1.0 if Fk > 0.0 else 0.0
    out[e, _O_CUT_FRACTION] = n_cut / nsub
    out[e, _O_SPOOL_SAT] = spool_sat
    out[e, _O_PRESSURE_SAT] = p_sat
    out[e, _O_ACC_W] = acc_w
    out[e, _O_MAX_ABS_V] = maxv
    out[e, _O_S] = s


@numba.njit(cache=True)
def _step_kernel(
    x: FloatArray,
    F: FloatArray,
    W: FloatArray,
    buf: FloatArray,
    k: NDArray[np.int64],
    t: FloatArray,
    PhiT: FloatArray,
    G: FloatArray,
    pars: FloatArray,
    u: FloatArray,
    out: FloatArray,
) -> None:
    """Advance every env by one control step, one after the other (the fastest for a few envs)."""
    y = np.empty(N_STATES)
    for e in range(x.shape[0]):
        _step_env(e, x, F, W, buf, k, t, PhiT, G, pars, u, out, y)


@numba.njit(cache=True, parallel=True)
def _step_kernel_parallel(
    x: FloatArray,
    F: FloatArray,
    W: FloatArray,
    buf: FloatArray,
    k: NDArray[np.int64],
    t: FloatArray,
    PhiT: FloatArray,
    G: FloatArray,
    pars: FloatArray,
    u: FloatArray,
    out: FloatArray,
) -> None:
    """:func:`_step_kernel` with the envs spread over numba's threads (for large batches; the envs are
    independent, so the result is the same bit for bit)."""
    for e in numba.prange(x.shape[0]):
        y = np.empty(N_STATES)
        _step_env(e, x, F, W, buf, k, t, PhiT, G, pars, u, out, y)


StartMode = Literal["entry", "steady"]


class TurningCore:
    """``n_envs`` independent turning machines advanced together (batch-first state ``(n_envs, 12)``).

    Each env has its own :class:`TurningParams` (set with :meth:`set_params`); discretisations are cached per
    parameter set, so switching between a few conditions costs one matrix exponential each, once.

    Attributes (all arrays have ``n_envs`` rows): ``x`` (n, 12) state, ``F`` (n,) cutting force at the current
    time [N], ``W`` (n,) the in-cut input ``k_c (a0 + s(t - tau))`` now [N], ``buf`` (n, L) ring buffer of the
    surface ``s`` [m] at past sub-steps, ``k`` (n,) sub-step index of the current time, ``t`` (n,) time since
    reset [s].
    """

    _CACHE_SIZE = 256

    def __init__(self, n_envs: int, params: TurningParams | list[TurningParams], parallel: bool | None = None) -> None:
        if n_envs < 1:
            raise ValueError(f"n_envs must be >= 1, got {n_envs}")
        if parallel not in (None, True, False):
            raise ValueError(f"parallel must be None (auto), True or False, got {parallel!r}")
        self.n_envs = n_envs
        #: ``True``: step on numba's threads; ``False``: on one; ``None`` (auto, for ``n_envs >=
        #: PARALLEL_MIN_ENVS``): time both and use the faster. On a machine whose cores are busy with other work,
        #: a thread pool that waits for a descheduled thread can be 30x slower than one thread (measured with
        #: OpenMP's default spin-waiting), so neither choice is right everywhere.
        self.parallel = parallel
        self._kernel_s = [math.inf, math.inf]  # smoothed wall time per step of the serial, parallel kernel
        self._calls = 0
        self._next_probe = 0
        self._burst_kernel = 0  # the kernel being timed in a burst of _burst_left more steps
        self._burst_left = 0
        self._burst_s: list[float] = []
        self._cache: OrderedDict[TurningParams, Discretisation] = OrderedDict()
        self.x = np.zeros((n_envs, N_STATES))
        self.F = np.zeros(n_envs)
        self.W = np.zeros(n_envs)
        self.k = np.zeros(n_envs, dtype=np.int64)
        self.t = np.zeros(n_envs)
        self.buf = np.zeros((n_envs, 4))
        self.PhiT = np.zeros((n_envs, 2, N_STATES, N_STATES))
        self.G = np.zeros((n_envs, _NG, N_STATES))
        self.pars = np.zeros((n_envs, _NPAR))
        self.x_eq = np.zeros((n_envs, N_STATES))
        self.A_p = np.zeros(n_envs)
        self.u_max = np.zeros(n_envs)
        self.out = np.zeros((n_envs, OUT.N))
        self.params: list[TurningParams] = []
        plist = params if isinstance(params, list) else [params] * n_envs
        if len(plist) != n_envs:
            raise ValueError(f"got {len(plist)} parameter sets for {n_envs} envs")
        for e, pe in enumerate(plist):
            self.params.append(pe)
            self.set_params(e, pe)

    def discretisation(self, p: TurningParams) -> Discretisation:
        """The (cached) discretisation of ``p``."""
        disc = self._cache.get(p)
        if disc is None:
            disc = discretise(p)
            self._cache[p] = disc
            if len(self._cache) > self._CACHE_SIZE:
                self._cache.popitem(last=False)
        else:
            self._cache.move_to_end(p)
        return disc

    def set_params(self, e: int, p: TurningParams) -> None:
        """Give env ``e`` the parameters ``p`` (takes effect now; call :meth:`reset` after)."""
        if not isinstance(p, TurningParams):
            raise ValueError(f"params must be a TurningParams, got {type(p).__name__}")
        disc = self.discretisation(p)
        self.params[e] = p
        self.PhiT[e, 0] = disc.Phi.T
        self.PhiT[e, 1] = disc.Phi_c.T
        self.G[e, _GU] = disc.g_u
        self.G[e, _G01] = disc.g_0 - disc.g_1
        self.G[e, _GUC] = disc.g_uc
        self.G[e, _GW0] = disc.g_c0 - 3.0 * disc.g_c1 + 2.0 * disc.g_c2
        self.G[e, _GWM] = 4.0 * disc.g_c1 - 4.0 * disc.g_c2
        self.G[e, _GW1] = -disc.g_c1 + 2.0 * disc.g_c2
        self.G[e, _AROW] = disc.a_row
        self.pars[e] = disc.pars
        self.x_eq[e] = disc.x_eq
        self.A_p[e] = p.hydraulic.A_p
        self.u_max[e] = p.valve.u_max
        need = int(disc.pars[_DELAY_N]) + 4
        if need > self.buf.shape[1]:
            # Grow the ring buffer for everybody (rare: a slower spindle than seen so far); keep each env's history.
            new = np.zeros((self.n_envs, need))
            for i in range(self.n_envs):
                new[i] = self._unrolled_history(i, need)
            self.buf = new
            self.k[:] = need - 1

    def _unrolled_history(self, e: int, length: int) -> FloatArray:
        """The last ``length`` stored surface values of env ``e``, oldest first (zero-padded)."""
        L = self.buf.shape[1]
        m = min(L, length)
        idx = (self.k[e] - np.arange(m)[::-1]) % L
        hist = np.zeros(length)
        hist[length - m :] = self.buf[e, idx]
        return hist

    def d_eq(self, e: int | slice = slice(None)) -> FloatArray | float:
        """Static relative displacement of steady cutting [m]."""
        return self.pars[e, _DEQ]

    def reset(self, e: int, start: StartMode = "entry", perturbation: float = 0.0) -> None:
        """Start env ``e`` afresh at ``t = 0``.

        ``"entry"``: everything at rest and undeflected, the uncut surface ahead (``s = 0`` for the past
        revolution), and the tool enters the cut at ``t = 0`` with the full chip ``a0`` (the paper's Fig. 8).
        ``"steady"``: the static equilibrium of steady cutting, with the workpiece displaced by ``perturbation``
        [m] (``x_w`` only) and the surface history consistent with it: the last revolution was cut at
        ``s = d_eq + perturbation``, so the chip is ``a0`` at ``t = 0`` and the history has no jump. (A jump at
        ``t = 0`` would come back one revolution later as a step in the force that a fixed-step method resolves
        only to first order.)
        """
        if not math.isfinite(perturbation):
            raise ValueError(f"perturbation must be finite, got {perturbation!r}")
        self.t[e] = 0.0
        L = self.buf.shape[1]
        self.k[e] = L - 1
        if start == "entry":
            self.x[e] = 0.0
            self.buf[e] = 0.0
        elif start == "steady":
            self.x[e] = self.x_eq[e]
            self.x[e, X_W] += perturbation
            self.buf[e] = self.pars[e, _DEQ] + perturbation
        else:
            raise ValueError(f"start must be 'entry' or 'steady', got {start!r}")
        pe = self.pars[e]
        s_del = float(_delayed(self.buf, e, int(self.k[e]), int(pe[_DELAY_N]), float(pe[_DELAY_F])))
        d = self.x[e, X_W] - self.x[e, X_CT]
        self.F[e] = pe[_KC] * max(0.0, pe[_A0] - d + s_del)
        self.W[e] = pe[_KC] * (pe[_A0] + s_del)
        self.buf[e, self.k[e] % L] = min(d, s_del + pe[_A0])

    @overload
    def workpiece_acceleration(self, e: None = None) -> FloatArray: ...
    @overload
    def workpiece_acceleration(self, e: int) -> float: ...
    def workpiece_acceleration(self, e: int | None = None) -> FloatArray | float:
        """x_w'' [m/s^2] at the current time (what the accelerometer measures): of env ``e``, or of all, (n,)."""
        if e is not None:
            return float(self.G[e, _AROW] @ self.x[e] + self.F[e] * self.pars[e, _INV_MW])
        return np.einsum("ij,ij->i", self.G[:, _AROW], self.x) + self.F * self.pars[:, _INV_MW]

    @overload
    def delayed_surface(self, e: None = None) -> FloatArray: ...
    @overload
    def delayed_surface(self, e: int) -> float: ...
    def delayed_surface(self, e: int | None = None) -> FloatArray | float:
        """s(t - tau) [m] at the current time: of env ``e``, or of all, shape (n,)."""
        if e is not None:
            return float(_delayed(self.buf, e, int(self.k[e]), int(self.pars[e, _DELAY_N]), self.pars[e, _DELAY_F]))
        res = np.empty(self.n_envs)
        _delayed_all(self.buf, self.k, self.pars, res)
        return res

    def step(self, u: FloatArray) -> FloatArray:
        """Advance all envs one control step with voltages ``u`` (n,) [V], clipped to ``+-u_max``.

        Returns the output array (n, ``OUT.N``) (a view reused by the next call; copy to keep).
        """
        uc = np.clip(u, -self.u_max, self.u_max)
        args = (self.x, self.F, self.W, self.buf, self.k, self.t, self.PhiT, self.G, self.pars, uc, self.out)
        if self.parallel is False or (self.parallel is None and self.n_envs < PARALLEL_MIN_ENVS):
            _step_kernel(*args)
        elif self.parallel:
            _step_kernel_parallel(*args)
        else:
            self._auto_step(args)
        self.out[:, OUT.F_EXT] = self.A_p * self.x[:, P_L]
        return self.out

    def _auto_step(self, args: tuple[Any, ...]) -> None:
        """One step with the kernel that has been faster lately, or with the other to re-time it.

        The other kernel is timed over a burst of :data:`_PROBE_BURST` consecutive steps and judged by its fastest
        warm step: a thread pool woken for one isolated step pays its wake-up (hundreds of microseconds), which
        says nothing about its speed in use.
        """
        t = self._kernel_s
        best = 0 if t[0] <= t[1] else 1
        if not self._burst_left:
            self._calls += 1
            if math.isinf(t[1 - best]) or self._calls >= self._next_probe:
                ratio = t[1 - best] / t[best] if math.isfinite(t[1 - best]) and math.isfinite(t[best]) else 1.0
                self._next_probe = self._calls + int(_PROBE_EVERY * min(64.0, max(1.0, ratio)))
                self._burst_kernel, self._burst_left, self._burst_s = 1 - best, _PROBE_BURST, []
        which = self._burst_kernel if self._burst_left else best
        t0 = time.perf_counter()
        (_step_kernel_parallel if which else _step_kernel)(*args)
        dt = time.perf_counter() - t0
        if self._burst_left:
            self._burst_s.append(dt)
            self._burst_left -= 1
            if not self._burst_left:  # burst done: its fastest step after the first two (the warm-up)
                t[which] = min(self._burst_s[2:])
        else:
            t[which] = dt if math.isinf(t[which]) else 0.8 * t[which] + 0.2 * dt


def simulate(
    params: TurningParams | list[TurningParams],
    duration: float,
    *,
    start: StartMode = "steady",
    perturbation: float = 1e-6,
    u: FloatArray | None = None,
) -> FloatArray:
    """Open-loop run of one or many machines; returns the per-control-step outputs ``(n_steps, n_envs, OUT.N)``.

    ``u`` [V] is ``(n_steps,)`` or ``(n_steps, n_envs)`` (default: 0, the passive system). All parameter sets
    must share the control rate. A convenience for oracles and scripts; environments call :class:`TurningCore`.
    """
    plist = params if isinstance(params, list) else [params]
    rates = {q.sim.control_hz for q in plist}
    if len(rates) != 1:
        raise ValueError(f"all parameter sets must share sim.control_hz, got {sorted(rates)}")
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be finite and > 0, got {duration!r}")
    n_steps = max(1, round(duration * plist[0].sim.control_hz))
    core = TurningCore(len(plist), plist)
    for e in range(len(plist)):
        core.reset(e, start, perturbation)
    volts = np.zeros((n_steps, len(plist)))
    if u is not None:
        ua = np.asarray(u, dtype=float)
        volts[:] = ua[:n_steps, None] if ua.ndim == 1 else ua[:n_steps]
        if not np.all(np.isfinite(volts)):
            raise ValueError("u must be finite")
    out = np.empty((n_steps, len(plist), OUT.N))
    for j in range(n_steps):
        out[j] = core.step(volts[j])
    return out
