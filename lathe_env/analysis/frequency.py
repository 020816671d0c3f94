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
the eigen-decomposition of the same state-space model the simulator integrates (the linear part of the rig's
plant, ``plant_for(params).linear_part(params)``, :mod:`lathe_env.plant.turning`), so the oracle and the simulator
share one set of equations. On the realistic rig (version 1) that model has the accelerometer's anti-aliasing
filter and the valve's input stage replaced by its linear part; neither touches ``d`` with the valve closed, so
the passive results are those of version 0 for the same machine.

With a linear controller the loop is closed through the plant outputs the controller names (its
``discrete_state_space().inputs``, e.g. ``("a_w", "i")`` or ``("a_meas", "i", "stroke")``) and delayed by the
rig's latency ``L = params.sim.latency_steps`` control periods: the voltage commanded at sample ``k`` acts from
sample ``k + L`` on (:class:`lathe_env.plant.TurningCore`).

References
----------
Altintas, Y., *Manufacturing Automation*, 2nd ed., Cambridge University Press, 2012, ch. 3.
Tlusty, J., Polacek, M., The stability of machine tools against self-excited vibrations in machining, 1963.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lathe_env.params import TurningParams
from lathe_env.plant.maps import step_maps
from lathe_env.plant.rigs import plant_for
from lathe_env.statespace import StateSpace

__all__ = [
    "LinearController",
    "Lobes",
    "b_lim",
    "closed_loop_frf",
    "closed_loop_poles",
    "frf",
    "lobes",
    "measured_outputs",
]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]


def _modal(p: TurningParams) -> tuple[ComplexArray, ComplexArray, float]:
    """Poles and residues of the passive force-to-``d`` transfer function, and the static compliance.

    ``G(s) = sum_i r_i / (s - lambda_i)`` (strictly proper: the force acts through the masses). Modes with zero
    residue (the coil and spool, and the free drift of the eliminator on the closed oil column) drop out, and so
    do the plant's trailing sensor states (``Plant.n_core``: the accelerometer's filter of version 1), which drive
    none of the others: ``G`` is that of the ``n_core`` leading states.
    """
    plant = plant_for(p)
    lm = plant.linear_part(p)
    core = slice(0, lm.n_states if plant.n_core is None else plant.n_core)
    tail = slice(core.stop, lm.n_states)
    if np.any(lm.A[core, tail]) or np.any(lm.c("d")[tail]):
        raise ValueError(f"plant {plant.name}: its trailing states (n_core = {plant.n_core}) drive the core or d")
    A, b_f, c = lm.A[core, core], lm.b("F_mp")[core], lm.c("d")[core]
    lam, V = np.linalg.eig(A)
    W = np.linalg.solve(V, b_f.astype(complex))
    r = (c @ V) * W
    keep = np.abs(r) > 1e-300
    # static compliance from the least-squares solution of A x = -b_f (A has the drift pole at 0, unobservable)
    x0 = np.linalg.lstsq(A, -b_f, rcond=None)[0]
    return lam[keep], r[keep], float(c @ x0)


class LinearController(Protocol):
    """A sampled linear controller ``u[k] = sum_m C_m(z) y_m[k]``: the valve voltage [V] from the plant outputs it
    reads.

    ``discrete_state_space()`` returns the controller as a sampled :class:`StateSpace` (``dt`` = its sample time
    ``Ts`` [s], the rig's control period) whose ``inputs`` are names of outputs of the plant's linear part
    (``plant_for(params).linear_part(params).outputs``: ``"a_w"``, ``"i"``, ``"a_meas"``, ``"stroke"``, ...) and
    whose one output is ``"u"`` [V]. ``frequency_response(omega)`` returns one complex array per input, in the
    same order, ``C_m(j omega)`` [V per unit of ``y_m``] *including* the sampling and the zero-order hold of its
    output, i.e. ``C_m(e^{j omega Ts}) (1 - e^{-j omega Ts}) / (j omega Ts)``, and *not* the rig's latency (the
    analysis adds that from ``params.sim.latency_steps``). ``agents.pid.CascadePID`` implements it (inputs
    ``("a_w", "i")``).
    """

    def frequency_response(self, omega: FloatArray) -> tuple[ComplexArray, ...]: ...

    def discrete_state_space(self) -> StateSpace: ...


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


def measured_outputs(lm: StateSpace, names: tuple[str, ...] = ("a_w", "i")) -> FloatArray:
    """``Cy`` (len(names), n): the rows ``y_m = Cy[m] x`` of the plant outputs ``names`` without their feedthrough
    from the cutting force (``a_w`` gets ``F / m_w`` on top, :meth:`StateSpace.d`)."""
    return np.vstack([lm.c(name) for name in names])


def _controller_loop(params: TurningParams, controller: LinearController) -> tuple[StateSpace, StateSpace, int]:
    """The plant's linear part, the controller's sampled state space (checked against it) and the latency ``L``."""
    lm = plant_for(params).linear_part(params)
    ctrl = controller.discrete_state_space()
    if not ctrl.sampled or ctrl.C.shape[0] != 1:
        raise ValueError(f"the controller must be sampled (dt > 0) with one output u, got dt = {ctrl.dt}")
    if not ctrl.inputs:
        raise ValueError("the controller's state space must name its inputs (plant outputs)")
    for name in ctrl.inputs:
        if name not in lm.outputs:
            raise ValueError(f"the controller reads {name!r}, not an output of the plant; known: {list(lm.outputs)}")
    L = params.sim.latency_steps
    if L and not math.isclose(ctrl.dt, params.sim.dt_control, rel_tol=1e-9):
        raise ValueError(
            f"the latency is {L} control periods of {params.sim.dt_control:.6g} s, the controller samples every "
            f"{ctrl.dt:.6g} s"
        )
    return lm, ctrl, L


def closed_loop_frf(params: TurningParams, omega: ArrayLike, controller: LinearController) -> ComplexArray:
    r"""Relative compliance ``D/F`` [m/N] with ``controller`` closing the valve loop.

    The plant is the rig's linear part ``x' = A x + b_u u + b_f F`` (:func:`plant_for`, ``linear_part``) with
    the outputs the controller reads, ``y_m = c_m x + d_m F`` (``d_m = 1 / m_w`` for ``a_w``, 0 for the current,
    the stroke and the filtered ``a_meas`` of version 1). The controller acts as
    ``u = e^{-j omega Ts L} sum_m C_m(j omega) y_m``: ``C_m`` its frequency response with the sample-and-hold,
    ``Ts`` [s] its sample time and ``L = params.sim.latency_steps`` the rig's latency in control periods. So::

        (j omega I - A - b_u sum_m K_m c_m) X = (b_f + b_u sum_m K_m d_m) F,   K_m = e^{-j omega Ts L} C_m,
        G = c_d X.

    Emulation: the plant's response above the Nyquist frequency is neglected, so aliasing is not modelled; the
    semi-discretisation (:mod:`lathe_env.analysis.semidiscretisation`) treats the sampling exactly.
    ``omega`` > 0 [rad/s].
    """
    w = np.atleast_1d(np.asarray(omega, dtype=float))
    lm, ctrl, L = _controller_loop(params, controller)
    names = ctrl.inputs
    b_u, b_f, c = lm.b("u"), lm.b("F_mp"), lm.c("d")
    Cw = tuple(controller.frequency_response(w))
    if len(Cw) != len(names):
        raise ValueError(f"the controller's frequency response has {len(Cw)} arrays for its {len(names)} inputs")
    if L:
        lag = np.exp(-1j * w * ctrl.dt * L)  # the command reaches the amplifier L samples later
        Cw = tuple(C * lag for C in Cw)
    n = lm.A.shape[0]
    Cy = measured_outputs(lm, names)
    K = Cw[0][:, None] * Cy[0][None, :]
    for C, row in zip(Cw[1:], Cy[1:], strict=True):
        K = K + C[:, None] * row[None, :]
    M = 1j * w[:, None, None] * np.eye(n) - lm.A - b_u[None, :, None] * K[:, None, :]
    # the cutting force reaches the controller directly through the outputs with feedthrough (a_w)
    feed: ComplexArray | None = None
    for C, name in zip(Cw, names, strict=True):
        d_m = lm.d(name, "F_mp")
        if d_m != 0.0:
            feed = C * d_m if feed is None else feed + C * d_m
    rhs = np.broadcast_to(b_f[None, :], (w.size, n)) if feed is None else b_f[None, :] + b_u[None, :] * feed[:, None]
    X = np.linalg.solve(M, rhs[..., None])[..., 0]
    G = X @ c
    return np.asarray(G.reshape(np.shape(omega)) if np.ndim(omega) else G[0], dtype=complex)


def closed_loop_poles(params: TurningParams, controller: LinearController) -> ComplexArray:
    """Eigenvalues of the sampled closed loop without cutting (``b0 = 0``), exactly: the plant discretised with
    the controller's zero-order hold and sample time ``Ts``, in feedback with its discrete state space through the
    plant outputs it reads, with the rig's latency ``L = params.sim.latency_steps`` as an exact delay line::

        x[k+1]  = Phi x[k] + Gam v[k],           v[k] = u[k - L]   (the voltage acting during sample k, V)
        xc[k+1] = Ad xc[k] + Bd Cy x[k],         u[k] = Cd xc[k] + Dd Cy x[k]

    (``Phi = e^{A Ts}``, ``Gam = int_0^Ts e^{A s} ds b_u``; the ``L`` commands not yet applied are ``L`` extra
    states, ``(u[k-L], ..., u[k-1])``). Stable when all lie inside the unit circle, but for the eliminator's free
    drift at ``z = 1`` (the cylinder position is the integral of the flow) when nothing feeds the stroke back.
    Lobes of an unstable closed loop mean nothing."""
    lm, ctrl, L = _controller_loop(params, controller)
    Ad, Bd, Cd, Dd, Ts = ctrl.A, ctrl.B, ctrl.C, ctrl.D, ctrl.dt
    Phi, G = step_maps(lm.A, lm.b("u")[:, None], Ts, plant_for(params).state_scale)
    Gam = G[:, 0]
    Cy = measured_outputs(lm, ctrl.inputs)
    n, nc = Phi.shape[0], Ad.shape[0]
    if L == 0:
        # x+ = Phi x + Gam (Cd xc + Dd Cy x); xc+ = Ad xc + Bd Cy x
        top = np.hstack([Phi + np.outer(Gam, Dd @ Cy), np.outer(Gam, Cd)])
        bot = np.hstack([Bd @ Cy, Ad])
        return np.asarray(np.linalg.eigvals(np.vstack([top, bot])), dtype=complex)
    # z = [x (n), xc (nc), pending commands oldest first (L)]
    N = n + nc + L
    iq = n + nc
    T = np.zeros((N, N))
    T[:n, :n] = Phi
    T[:n, iq] = Gam  # the oldest pending command acts now
    T[n:iq, :n] = Bd @ Cy
    T[n:iq, n:iq] = Ad
    T[iq : N - 1, iq + 1 : N] = np.eye(L - 1)  # the queue moves on
    T[N - 1, :n] = (Dd @ Cy)[0]  # the new command joins it at the end
    T[N - 1, n:iq] = Cd[0]
    return np.asarray(np.linalg.eigvals(T), dtype=complex)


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

    k_s = params.cut.k_t  # the small-signal slope (k_s of the linear law, the Kienzle tangent)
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
