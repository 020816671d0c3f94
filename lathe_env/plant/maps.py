r"""Exact sub-step maps of a plant's linear part, and the per-env scalars of the kernel.

The linear part ``x' = A x + b_u u + b_f F_mp`` is integrated exactly over a sub-step ``h`` by matrix
exponentials computed once per parameter set; the voltage is held over the control period (zero-order hold, as a
DAC does). While the tool is in the cut, the cutting force ``F_mp = k_c (a0 + s(t - tau)) - k_c c x``
(``k_c = b0 k_s``) is affine in the state, so its stiffness ``k_c`` goes *into* the exponential and only the
delayed surface, a smooth known signal, is an input::

    in cut:   x[k+1] = Phi_c x[k] + g_uc u + int_0^h e^{A_c (h-t)} b_f w(t) dt,   w = k_c (a0 + s(t - tau)),
              Phi_c = e^{A_c h},  A_c = A - k_c b_f c,
              w(t) quadratic through w at t[k], t[k] + h/2 and t[k+1] (all three are in the stored past),
              so the integral is g_c0 w_0 + g_c1 (-3 w_0 + 4 w_m - w_1) + g_c2 (2 w_0 - 4 w_m + 2 w_1) with
              g_cj = int_0^h e^{A_c (h-t)} (t/h)^j dt b_f;
    out of cut (the in-cut step would end with h <= 0): the force ramps from F[k] to 0 on the passive map,
              x[k+1] = Phi x[k] + g_u u + (g_0 - g_1) F[k].

So the in-cut dynamics are exact up to the interpolation of ``s(t - tau)`` (third order in ``h``), the stiff coil and
oil-column modes cost nothing in accuracy or stability, and the loss of contact is resolved to the sub-step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from lathe_env.params import TurningParams
from lathe_env.plant.rules import Plant

__all__ = ["KERNEL_SCALARS", "Discretisation", "discretise", "hold_maps", "interpolation_weights", "step_maps"]

FloatArray = NDArray[np.float64]

#: The per-env scalars of the kernel, one record per env (``numpy`` structured dtype; the kernel reads them by
#: name, ``pars[e].kc``).
KERNEL_SCALARS = np.dtype(
    [
        ("kc", "f8"),  # cutting stiffness b0 k_s [N/m]
        ("a0", "f8"),  # feed per revolution, the nominal chip [m]
        ("delay_n", "i8"),  # whole sub-steps of the delay tau / h
        ("delay_w", "f8", (4,)),  # cubic Lagrange weights of s(t - tau) on four stored sub-steps
        ("mid_n", "i8"),  # ... and half a sub-step earlier (the midpoint of the quadratic hold)
        ("mid_w", "f8", (4,)),
        ("dt", "f8"),  # physics sub-step h [s]
        ("d_eq", "f8"),  # static relative displacement of steady cutting [m]
        ("nsub", "i8"),  # physics sub-steps per control step
        ("u_max", "f8"),  # amplifier limit [V]
    ]
)


def interpolation_weights(frac: float) -> tuple[float, float, float, float]:
    """Cubic Lagrange weights of the nodes ``m - 1 .. m + 2`` for the point ``frac`` sub-steps before node
    ``m + 1`` (the delay ``n + frac`` sub-steps behind the current one, node ``m = j - n - 1``)."""
    th = 1.0 - frac
    return (
        -th * (th - 1.0) * (th - 2.0) / 6.0,
        (th + 1.0) * (th - 1.0) * (th - 2.0) / 2.0,
        -(th + 1.0) * th * (th - 2.0) / 2.0,
        (th + 1.0) * th * (th - 1.0) / 6.0,
    )


def step_maps(A: FloatArray, B: FloatArray, h: float, scale: FloatArray | None = None) -> tuple[FloatArray, FloatArray]:
    """``e^{A h}`` and ``int_0^h e^{A s} ds B`` (one Van Loan exponential), evaluated on the states divided by
    ``scale`` when given (a similarity scaling: exact, and well conditioned for states of very different size)."""
    n, m = A.shape[0], B.shape[1]
    D = np.ones(n) if scale is None else np.asarray(scale, dtype=float)
    aug = np.zeros((n + m, n + m))
    aug[:n, :n] = A * D[None, :] / D[:, None]
    aug[:n, n:] = B / D[:, None]
    E = scipy.linalg.expm(aug * h)
    return E[:n, :n] * D[:, None] / D[None, :], E[:n, n:] * D[:, None]


def hold_maps(
    A: FloatArray, b_u: FloatArray, b_f: FloatArray, h: float, scale: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """``Phi, g_u, g_0, g_1, g_2`` of ``x' = A x + b_u u + b_f w`` over ``h``: ``u`` held, and the responses to
    ``w = (t/h)^j``, ``j = 0, 1, 2``.

    One matrix exponential of the augmented system (Van Loan): the inputs are the states of a chain
    ``z1' = (2/h) z2, z2' = z3 / h, z3' = 0`` started at ``z = e_1, e_2, e_3`` (giving ``w = 1, 2 t/h, (t/h)^2``).
    It is evaluated on the states scaled by ``scale`` (``A -> D^-1 A D``), which leaves the result exact and
    keeps scipy's scaling-and-squaring accurate.
    """
    n = A.shape[0]
    D = scale
    aug = np.zeros((n + 4, n + 4))
    aug[:n, :n] = A * D[None, :] / D[:, None]
    aug[:n, n] = b_u / D
    aug[:n, n + 1] = b_f / D
    aug[n + 1, n + 2] = 2.0 / h
    aug[n + 2, n + 3] = 1.0 / h
    E = scipy.linalg.expm(aug * h)
    Phi = E[:n, :n] * D[:, None] / D[None, :]
    return (np.ascontiguousarray(Phi), E[:n, n] * D, E[:n, n + 1] * D, 0.5 * E[:n, n + 2] * D, E[:n, n + 3] * D)


@dataclass(frozen=True)
class Discretisation:
    """Exact sub-step maps of the linear part (module docstring), the probes, the limits and the kernel scalars."""

    Phi: FloatArray  #: (n, n) e^{A h}, tool out of cut
    g_u: FloatArray  #: (n,) zero-order-hold voltage input [state/V]
    g_0: FloatArray  #: (n,) zero-order-hold force input [state/N]
    g_1: FloatArray  #: (n,) ramp force input [state/N]
    Phi_c: FloatArray  #: (n, n) e^{(A - k_c b_f c) h}, tool in cut
    g_uc: FloatArray  #: (n,) in cut: voltage input
    g_c0: FloatArray  #: (n,) in cut: held input w = k_c (a0 + s(t - tau))
    g_c1: FloatArray  #: (n,) in cut: ramp (t/h) of w
    g_c2: FloatArray  #: (n,) in cut: (t/h)^2 of w
    probe_C: FloatArray  #: (n_probes, n) output rows of the plant's probes
    probe_D: FloatArray  #: (n_probes,) their feedthrough from F_mp
    limit_lo: FloatArray  #: (n_limits,) lower bounds of the plant's clamps
    limit_hi: FloatArray  #: (n_limits,) upper bounds
    x_eq: FloatArray  #: (n,) static equilibrium of steady cutting
    d_eq: float  #: static relative displacement G(0) b0 k_s a0 [m]
    scalars: np.void  #: one record of :data:`KERNEL_SCALARS`


def discretise(p: TurningParams, plant: Plant) -> Discretisation:
    """Sub-step maps out of cut and in cut (module docstring), and the kernel's scalars, of ``plant`` at ``p``."""
    lm = plant.linear_model(p)
    h = p.sim.dt
    kc = p.cut.b0 * p.cut.k_s
    b_u, b_f, c = lm.b("u"), lm.b("F_mp"), lm.c("d")
    # parameters far outside a lathe's range overflow here: the maps are checked below, by name, instead of
    # letting numpy's overflow warnings (or NaN maps) through
    with np.errstate(all="ignore"):
        Phi, g_u, g_0, g_1, _ = hold_maps(lm.A, b_u, b_f, h, plant.state_scale)
        Phi_c, g_uc, g_c0, g_c1, g_c2 = hold_maps(lm.A - kc * np.outer(b_f, c), b_u, b_f, h, plant.state_scale)
        x_eq, d_eq = plant.equilibrium(p)
    for name, arr in (("out of cut", Phi), ("in cut", Phi_c), ("in-cut input", g_c0), ("equilibrium", x_eq)):
        if not np.all(np.isfinite(arr)):
            raise ValueError(
                f"the {name} map of these parameters is not finite: the model is numerically meaningless here "
                "(check the masses, stiffnesses and the width of cut b0)"
            )
    delay = p.cut.tau / h
    rec = np.zeros((), dtype=KERNEL_SCALARS)
    rec["kc"] = kc
    rec["a0"] = p.cut.a0
    rec["delay_n"] = math.floor(delay)
    rec["delay_w"] = interpolation_weights(delay - math.floor(delay))
    # the delayed surface half a sub-step earlier, for the midpoint of the quadratic hold
    delay_m = delay + 0.5
    rec["mid_n"] = math.floor(delay_m)
    rec["mid_w"] = interpolation_weights(delay_m - math.floor(delay_m))
    rec["dt"] = h
    rec["d_eq"] = d_eq
    rec["nsub"] = p.sim.substeps
    rec["u_max"] = p.valve.u_max
    clamps = plant.limits(p)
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
        probe_C=np.array([lm.c(name) for name in plant.probes]),
        probe_D=np.array([lm.d(name, "F_mp") for name in plant.probes]),
        limit_lo=np.array([q.lo for q in clamps]),
        limit_hi=np.array([q.hi for q in clamps]),
        x_eq=x_eq,
        d_eq=d_eq,
        scalars=rec[()],  # type: ignore[arg-type]  # numpy types a 0-d record's item as an array
    )
