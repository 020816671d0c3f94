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
from lathe_env.plant.process import process_scalars
from lathe_env.plant.rules import Plant

__all__ = [
    "KERNEL_SCALARS",
    "ContactMaps",
    "Discretisation",
    "discretise",
    "hold_maps",
    "interpolation_weights",
    "step_maps",
]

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
        # the valve's input stage (plants with a ValveInput; lathe_env.plant.rules): the sub-step mean of the
        # source is v_alpha * x[source] + v_beta * u; then m = mean / scale + null_bias, the play, the dead band
        ("v_alpha", "f8"),
        ("v_beta", "f8"),
        ("v_inv_scale", "f8"),  # 1 / scale [1/A]
        ("v_bias", "f8"),  # null bias [1]
        ("v_half_play", "f8"),  # hysteresis / 2 [1]
        ("v_threshold", "f8"),  # dead band half-width [1]
        ("v_gu", "f8"),  # the voltage's sub-step map, which touches the source alone [A/V]
        # the end stops (plants with an EndStop): |x[a] - x[b]| <= st_limit [m]
        ("st_limit", "f8"),
        # the cutting process of rig version 2 (lathe_env.plant.process): F_K(h) = kz_b h^kz_e (kz_f0 = F_K(a0))
        # and the force noise's recursion over a sub-step, eps' = ou_phi eps + ou_q xi
        ("kz_b", "f8"),
        ("kz_e", "f8"),
        ("kz_f0", "f8"),
        ("kz_bc", "f8", (7,)),  # the binomial coefficients C(kz_e, 1..7) of the series of (1 + y)^kz_e
        ("inv_a0", "f8"),  # 1 / a0 [1/m]
        ("ou_phi", "f8"),
        ("ou_q", "f8"),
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
class ContactMaps:
    """The maps of one contact state of a plant with nonlinear stages (:class:`Discretisation.blocks`): the maps
    of :class:`Discretisation` for that linear part, and the responses to the held spool command ``c`` out of
    cut and in cut. (In contact the linear part has the stop's stiffness and damping inside; its preload is a
    shift of the free state, :mod:`lathe_env.plant.kernel`.)"""

    Phi: FloatArray
    g_u: FloatArray
    g_0: FloatArray
    g_1: FloatArray
    Phi_c: FloatArray
    g_uc: FloatArray
    g_c0: FloatArray
    g_c1: FloatArray
    g_c2: FloatArray
    g_cmd: FloatArray  #: (n,) held spool command, out of cut [state/1]
    g_cmd_c: FloatArray  #: (n,) ... in cut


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
    #: plants with a valve stage or end stops: the maps free of the stops and in contact (``(free, contact)``;
    #: without stops both are the free maps); empty for a purely linear plant
    blocks: tuple[ContactMaps, ...] = ()


def _maps(A: FloatArray, b_u: FloatArray, b_f: FloatArray, c: FloatArray, kc: float, h: float, scale: FloatArray,
          held: FloatArray | None) -> tuple[FloatArray, ...]:  # fmt: skip
    """Out-of-cut and in-cut maps of one linear part (module docstring), and, when ``held`` (n,) is given, the
    responses to that held input out of cut and in cut."""
    Phi, g_u, g_0, g_1, _ = hold_maps(A, b_u, b_f, h, scale)
    Ac = A - kc * np.outer(b_f, c)
    Phi_c, g_uc, g_c0, g_c1, g_c2 = hold_maps(Ac, b_u, b_f, h, scale)
    if held is None:
        return Phi, g_u, g_0, g_1, Phi_c, g_uc, g_c0, g_c1, g_c2
    _, H0 = step_maps(A, held[:, None], h, scale)
    _, H1 = step_maps(Ac, held[:, None], h, scale)
    return Phi, g_u, g_0, g_1, Phi_c, g_uc, g_c0, g_c1, g_c2, H0[:, 0], H1[:, 0]


def discretise(p: TurningParams, plant: Plant) -> Discretisation:
    """Sub-step maps out of cut and in cut (module docstring), and the kernel's scalars, of ``plant`` at ``p``."""
    lm = plant.linear_model(p)
    h = p.sim.dt
    kc = p.cut.b0 * p.cut.k_t  # the linear law's, or the Kienzle law's tangent (its rest: lathe_env.plant.process)
    b_u, b_f, c = lm.b("u"), lm.b("F_mp"), lm.c("d")
    # parameters far outside a lathe's range overflow here: the maps are checked below, by name, instead of
    # letting numpy's overflow warnings (or NaN maps) through
    valve, stop = plant.valve(p), plant.stop(p)
    blocks: list[ContactMaps] = []
    with np.errstate(all="ignore"):
        Phi, g_u, g_0, g_1, Phi_c, g_uc, g_c0, g_c1, g_c2 = _maps(lm.A, b_u, b_f, c, kc, h, plant.state_scale, None)
        x_eq, d_eq = plant.equilibrium(p)
        if stop is not None and valve is None:
            raise ValueError(f"{plant.name}: the kernel runs end stops only with a valve input stage")
        if valve is not None:
            b_cmd = lm.b(valve.command)
            blocks.append(ContactMaps(*_maps(lm.A, b_u, b_f, c, kc, h, plant.state_scale, b_cmd)))
            A_s = lm.A
            if stop is not None:
                # in contact: F = -k s - h_s s' through the stop's input (its preload k limit sign(s) is a shift of
                # the free state in the kernel)
                b_stop = lm.b(stop.force)
                A_s = lm.A - np.outer(b_stop, stop.stiffness * lm.c(stop.coordinate) + stop.damping * lm.c(stop.rate))
            blocks.append(ContactMaps(*_maps(A_s, b_u, b_f, c, kc, h, plant.state_scale, b_cmd)))
    checks = [("out of cut", Phi), ("in cut", Phi_c), ("in-cut input", g_c0), ("equilibrium", x_eq)]
    checks += [(f"{kind} contact", b.Phi_c) for kind, b in zip(("free", "in"), blocks, strict=False)]
    for name, arr in checks:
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
    for name, value in process_scalars(p).items():
        rec[name] = value
    if valve is not None:
        # the source's sub-step mean is exact only if its row of A couples it to itself alone (a coil: L i' + R i = u)
        row = lm.A[valve.source].copy()
        a = row[valve.source]
        row[valve.source] = 0.0
        if np.any(row != 0.0) or np.any(lm.B[valve.source, 1:] != 0.0):
            raise ValueError(f"{plant.name}: the valve's source state must be driven by itself and the voltage only")
        b = lm.b("u")[valve.source]
        if a != 0.0:
            alpha = math.expm1(a * h) / (a * h)  # mean of e^{a t} over [0, h]
            rec["v_alpha"], rec["v_beta"] = alpha, (alpha - 1.0) * b / a
        else:
            rec["v_alpha"], rec["v_beta"] = 1.0, 0.5 * b * h
        # ... and the voltage must drive that state alone (so the kernel adds it there instead of as a map row):
        # in every map, to the rounding of the exponential (on the scaled states)
        ref = blocks[0].g_u[valve.source]
        sc = plant.state_scale
        for b in blocks:
            for g_u in (b.g_u, b.g_uc):
                rel = np.abs(g_u / sc) / abs(ref / sc[valve.source])
                rel[valve.source] = abs(g_u[valve.source] - ref) / abs(ref)
                if not np.all(rel <= 1e-12):
                    raise ValueError(f"{plant.name}: the voltage must drive the valve's source state alone")
        rec["v_gu"] = ref
        rec["v_inv_scale"] = 1.0 / valve.scale
        rec["v_bias"] = valve.null_bias
        rec["v_half_play"] = 0.5 * valve.hysteresis
        rec["v_threshold"] = valve.threshold
    if stop is not None:
        rec["st_limit"] = stop.limit
        # the kernel applies a stop's preload by moving x[a] (see lathe_env.plant.kernel): exact only if nothing
        # else depends on x[a] itself
        if np.any(lm.A[:, stop.a] != 0.0) or np.any(np.outer(b_f, c)[:, stop.a] != 0.0):
            raise ValueError(f"{plant.name}: the end stop's state {stop.a} must be free (no spring to ground)")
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
        blocks=tuple(blocks),
    )
