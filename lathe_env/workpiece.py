"""The workpiece along the bar: an Euler-Bernoulli round bar between chuck and tailstock, reduced at the tool.

The lumped model (``lathe_env.plant``) sees the workpiece at the cutting point as one mass ``mech.m_w`` on a
spring ``mech.k_ws`` and a damper ``mech.h_ws`` to ground. This module derives them from the bar
(:class:`lathe_env.params.BarParams`) at the tool's position ``x`` [m from the tailstock end; the chuck is at
``x = L``] by a single-mode reduction, and measures what the reduction leaves out.

Beam (Euler-Bernoulli, no shear, no rotary inertia, no axial force): ``EI w'''' + rho A w_tt = f(x, t)`` with
``A = pi d^2 / 4`` [m^2], ``EI = E pi d^4 / 64`` [N m^2]. Mode ``n`` has the shape ``phi_n(x)`` and the angular
frequency

    omega_n = (beta_n L)^2 sqrt(EI / (rho A L^4))    [rad/s],

with ``beta_n L`` the n-th root of the support case's characteristic equation (:func:`beta_roots`). The shapes
are normalised so that the generalised mass of every mode is the bar's mass, ``int_0^L rho A phi_n^2 dx = rho A L``
(the mean of ``phi_n^2`` over the bar is 1). A unit force at ``x`` then excites mode ``n`` as a single-degree-of-
freedom system seen at ``x`` with

    m_n(x) = rho A L / phi_n(x)^2    [kg],     k_n(x) = m_n(x) omega_n^2    [N/m],
    h_n(x) = 2 zeta omega_n m_n(x)    [N s/m],

and the point receptance at ``x`` is ``G(x, omega) = sum_n 1 / (k_n - m_n omega^2 + i omega h_n)`` [m/N]. The
single-mode reduction (:func:`bar_at`) keeps ``n = 1``: ``mech.m_w = m_1(x)``, ``mech.k_ws = k_1(x)``,
``mech.h_ws = h_1(x)``, so ``k_ws / m_w = omega_1^2`` at every position and ``h_ws / k_ws = 2 zeta / omega_1``.

Defaults (40 mm x 1 m steel, clamped at the chuck, pinned at the tailstock): ``EI = 26 389 N m^2``, bar mass
9.865 kg, ``beta_1 L = 3.92660``, ``f_1 = 126.92 Hz``. At mid-span (:data:`DEFAULT_POSITION`) the reduction gives
``m_w = 4.7253 kg``, ``k_ws = 3.0050e6 N/m``, ``h_ws = 113.05 N s/m``: the v0 defaults (4.73, 3.0e6, 113) to
-0.10 %, +0.17 % and +0.04 % (the defaults are these values rounded; the beam is not scaled to hit them).

Where one mode is not enough (:func:`single_mode_error`, default bar, 200 modes for the full beam). "compliance
error" is ``k_static / k_1 - 1``, the single mode's static compliance against the beam's; "dynamic" is the largest
``|G_1 / G - 1|`` over 120-200 Hz, the chatter band:

============  ==============  ================  ==========  ========  =========
position [m]  static k [N/m]  1-mode k_1 [N/m]  compliance  m_1 [kg]  dynamic
============  ==============  ================  ==========  ========  =========
0.05          4.844e7         7.790e7           -37.8 %     122.5     2200 %
0.10          1.401e7         2.020e7           -30.6 %     31.77     360 %
0.20          4.832e6         5.861e6           -17.6 %     9.216     66 %
0.30          3.109e6         3.367e6           -7.7 %      5.295     19 %
0.50          2.895e6         3.005e6           -3.7 %      4.725     6.9 %
0.70          6.469e6         8.713e6           -25.8 %     13.70     190 %
0.90          1.002e8         3.494e8           -71.3 %     549.4     1000 %
0.95          7.107e8         4.835e9           -85.3 %     7603      510 %
============  ==============  ================  ==========  ========  =========

The single mode is too stiff everywhere (the higher modes add compliance). Its static error is smallest at
0.43 m (-2.3 %), under 5 % in 0.34-0.52 m and under 8 % (with a dynamic error under 20 %) only in 0.30-0.56 m.
Towards the chuck it grows fastest (the clamp makes ``phi_1^2`` vanish as ``(L - x)^4`` while the static
compliance vanishes as ``(L - x)^3``, so the error tends to -100 %); towards the tailstock centre it tends to a
finite -45 % (both vanish as ``x^2``). In the chatter band the higher modes' residual compliance cancels much of
the first mode's above ``f_1`` (an anti-resonance of the point receptance comes down into the band near either
end), so away from mid-span the one-mode dynamics are qualitatively wrong. The series ``sum_n 1 / k_n``
converges to the static compliance as ``n^-3``: at mid-span -3.7 % with 1 mode, -0.16 % with 5, -3e-6 with 50.

Other supports at mid-span (single-mode ``f_1``, ``m_1``, ``k_1``; the beam's static stiffness in brackets):
pinned-pinned 81.24 Hz, 4.932 kg, 1.285e6 N/m (1.267e6); clamped-clamped 184.17 Hz, 3.911 kg, 5.237e6 N/m
(5.067e6); chuck only, at the free tip x = 0: 28.94 Hz, 2.466 kg, 8.156e4 N/m (7.917e4).

References
----------
R. D. Blevins, *Formulas for Natural Frequency and Mode Shape*, Van Nostrand Reinhold, 1979, table 8-1 (roots and
mode shapes); W. C. Young and R. G. Budynas, *Roark's Formulas for Stress and Strain*, 7th ed., table 8.1
(static deflection under a point load).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import numbers
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lathe_env.params import SUPPORTS, BarParams, TurningParams

__all__ = [
    "CHATTER_BAND_HZ",
    "DEFAULT_POSITION",
    "SECOND_MODE_MIN_SHARE",
    "ModalReduction",
    "SingleModeError",
    "bar_at",
    "beta_roots",
    "modal_at",
    "modal_compliance",
    "mode_shapes",
    "natural_frequencies",
    "receptance",
    "single_mode_error",
    "static_compliance",
]

#: The smallest share of the static compliance at the cut (``k_1 / k_2``) for which :func:`bar_at` keeps the
#: bar's second mode (``bar.n_modes = 2``); below it, near the mode's node, the mode is left out.
SECOND_MODE_MIN_SHARE = 1e-4

#: The tool's position [m from the tailstock end] whose single-mode reduction is the v0 default ``mech``
#: (``m_w = 4.73 kg``, ``k_ws = 3.0e6 N/m``, ``h_ws = 113 N s/m``): mid-span of the default bar.
DEFAULT_POSITION = 0.5

#: Chatter band [Hz] over which :func:`single_mode_error` measures the dynamic error of the single mode.
CHATTER_BAND_HZ = (120.0, 200.0)


def _check_supports(supports: str) -> str:
    if not isinstance(supports, str) or supports not in SUPPORTS:
        raise ValueError(f"supports must be one of {', '.join(map(repr, SUPPORTS))}, got {supports!r}")
    return supports


def _check_count(n: int, name: str) -> int:
    if isinstance(n, bool | np.bool_) or not isinstance(n, numbers.Integral) or n < 1:
        raise ValueError(f"{name} must be a whole number >= 1, got {n!r}")
    return int(n)


def _characteristic(supports: str, b: float) -> float:
    """The characteristic function of ``supports`` at ``b = beta L``, scaled by ``1 / cosh b`` to stay O(1)."""
    sech = 2.0 * math.exp(-b) / (1.0 + math.exp(-2.0 * b))  # no overflow of cosh at b > 710
    if supports == "pinned-pinned":
        return math.sin(b)  # sin(bL) = 0
    if supports == "clamped-pinned":
        return math.sin(b) - math.cos(b) * math.tanh(b)  # tan(bL) = tanh(bL)
    if supports == "clamped-clamped":
        return math.cos(b) - sech  # cos(bL) cosh(bL) = 1
    return math.cos(b) + sech  # clamped-free: cos(bL) cosh(bL) = -1


def _bracket(supports: str, n: int) -> tuple[float, float]:
    """An interval holding exactly the n-th nonzero root (n = 1, 2, ...) and a sign change of the function."""
    pi = math.pi
    if supports == "pinned-pinned":
        return (n - 0.5) * pi, (n + 0.5) * pi
    if supports == "clamped-pinned":
        return n * pi, (n + 0.5) * pi  # roots near (n + 1/4) pi
    if supports == "clamped-clamped":
        return n * pi, (n + 1.0) * pi  # roots near (n + 1/2) pi
    return (n - 1.0) * pi, n * pi  # clamped-free: roots near (n - 1/2) pi


@functools.lru_cache(maxsize=64)
def _beta_roots(supports: str, n: int) -> tuple[float, ...]:
    # imported here: scipy.optimize would add 0.15 s to `import lathe_env`, which needs it for nothing else
    from scipy.optimize import brentq

    roots = []
    for k in range(1, n + 1):
        lo, hi = _bracket(supports, k)
        roots.append(float(brentq(lambda b: _characteristic(supports, b), lo, hi, xtol=1e-14, rtol=1e-15)))
    return tuple(roots)


def beta_roots(supports: str, n: int) -> NDArray[np.float64]:
    """The first ``n`` roots ``beta_k L`` (k = 1 ... n) of the characteristic equation of ``supports``.

    ==================  ==========================  ==================================
    supports            characteristic equation     first roots
    ==================  ==========================  ==================================
    pinned-pinned       ``sin(bL) = 0``             pi, 2 pi, 3 pi
    clamped-pinned      ``tan(bL) = tanh(bL)``      3.9266, 7.0686, 10.2102
    clamped-clamped     ``cos(bL) cosh(bL) = 1``    4.7300, 7.8532, 10.9956
    clamped-free        ``cos(bL) cosh(bL) = -1``   1.8751, 4.6941, 7.8548
    ==================  ==========================  ==================================

    Each root is found by :func:`scipy.optimize.brentq` in a bracket of width ``pi/2 ... pi`` that holds it
    alone (the equations are divided by ``cosh(bL)`` so that they stay of order one at high ``n``).

    Parameters
    ----------
    supports : str
        One of :data:`lathe_env.params.SUPPORTS`.
    n : int
        Number of roots, >= 1.

    Returns
    -------
    numpy.ndarray
        ``beta_k L`` [1], shape ``(n,)``, increasing.
    """
    return np.array(_beta_roots(_check_supports(supports), _check_count(n, "n")))


def _sinh_ratio(b: NDArray[np.float64], xi: NDArray[np.float64]) -> NDArray[np.float64]:
    """``sinh(b xi) / sinh(b)`` for ``0 <= xi <= 1`` without overflow or cancellation."""
    return np.exp(b * (xi - 1.0)) * np.expm1(-2.0 * b * xi) / np.expm1(-2.0 * b)


def mode_shapes(supports: str, xi: ArrayLike, n_modes: int) -> NDArray[np.float64]:
    """Mode shapes ``phi_n`` at ``xi = x / L`` (0 the tailstock end, 1 the chuck), normalised to ``mean(phi^2) = 1``.

    With ``b = beta_n L`` (:func:`beta_roots`), ``xi = x / L`` and ``eta = 1 - xi`` (from the chuck):

    - pinned-pinned: ``phi = sqrt(2) sin(b xi)``;
    - clamped-pinned (pinned at ``xi = 0``): ``phi = (sin(b xi) - sin(b) sinh(b xi) / sinh(b)) / sqrt((1 - r^2) / 2)``
      with ``r = sin(b) / sinh(b)`` (the mean of the square of the bracket is ``(1 - r^2) / 2`` when
      ``tan b = tanh b``);
    - clamped-free and clamped-clamped (clamped at ``eta = 0``):
      ``phi = cosh(b eta) - cos(b eta) - sigma (sinh(b eta) - sin(b eta))`` with
      ``sigma = (cosh b + s cos b) / (sinh b + s sin b)``, ``s = +1`` (clamped-free) or ``-1`` (clamped-clamped),
      whose mean square is 1 as it stands.

    For numerical stability at high ``n`` the hyperbolic parts are evaluated in exponential form: the ratio
    ``sinh(b xi) / sinh(b) = exp(b (xi - 1)) expm1(-2 b xi) / expm1(-2 b)`` and
    ``cosh(b eta) - sigma sinh(b eta) = ((1 - sigma) exp(b eta) + (1 + sigma) exp(-b eta)) / 2`` with
    ``(1 - sigma) exp(b eta) = 2 (s (sin b - cos b) - exp(-b)) exp(b (eta - 1)) / (1 - exp(-2b) + 2 s exp(-b) sin b)``,
    so no difference of two large numbers is formed (a direct ``cosh - sinh`` loses all digits by ``n = 10``).
    The sign of a shape is arbitrary (only ``phi^2`` and products of shapes at one point enter the results).
    Shapes are exactly 0 at a supported end.

    Parameters
    ----------
    supports : str
        One of :data:`lathe_env.params.SUPPORTS`.
    xi : array_like
        Positions as fractions of the length, ``0 <= xi <= 1``.
    n_modes : int
        Number of modes, >= 1.

    Returns
    -------
    numpy.ndarray
        ``phi_n(xi)`` [1], shape ``(n_modes, *np.shape(xi))``.
    """
    supports = _check_supports(supports)
    n_modes = _check_count(n_modes, "n_modes")
    xi_a = np.asarray(xi, dtype=float)
    if not np.all((xi_a >= 0.0) & (xi_a <= 1.0)):  # False for NaN
        raise ValueError(f"xi must be in [0, 1] (x / L from the tailstock end), got {xi!r}")
    b = beta_roots(supports, n_modes).reshape((n_modes,) + (1,) * xi_a.ndim)
    x = xi_a[np.newaxis, ...]
    if supports == "pinned-pinned":
        phi = math.sqrt(2.0) * np.sin(b * x)
    elif supports == "clamped-pinned":
        sin_b = np.sin(b)
        r = 2.0 * sin_b * np.exp(-b) / -np.expm1(-2.0 * b)  # sin(b) / sinh(b)
        phi = (np.sin(b * x) - sin_b * _sinh_ratio(b, x)) / np.sqrt((1.0 - r**2) / 2.0)
    else:
        s = 1.0 if supports == "clamped-free" else -1.0
        eta = 1.0 - x
        e = np.exp(-b)
        den = -np.expm1(-2.0 * b) + 2.0 * s * e * np.sin(b)
        sigma = (1.0 + e**2 + 2.0 * s * e * np.cos(b)) / den
        grow = 2.0 * (s * (np.sin(b) - np.cos(b)) - e) * np.exp(b * (eta - 1.0)) / den  # (1 - sigma) e^{b eta}
        phi = 0.5 * (grow + (1.0 + sigma) * np.exp(-b * eta)) - np.cos(b * eta) + sigma * np.sin(b * eta)
    phi = np.array(np.broadcast_to(phi, (n_modes, *xi_a.shape)), dtype=float)
    phi[:, xi_a == 1.0] = 0.0  # the chuck (clamped) or a pinned centre: exact nodes
    if supports != "clamped-free":
        phi[:, xi_a == 0.0] = 0.0
    return phi


def natural_frequencies(bar: BarParams, n_modes: int) -> NDArray[np.float64]:
    """Angular frequencies ``omega_n = (beta_n L)^2 sqrt(EI / (rho A L^4))`` [rad/s] of the first ``n_modes``."""
    n_modes = _check_count(n_modes, "n_modes")
    return beta_roots(bar.supports, n_modes) ** 2 * math.sqrt(bar.EI / (bar.rho * bar.A * bar.L**4))


@dataclass(frozen=True)
class ModalReduction:
    """The bar's modes seen at one point ``position`` [m from the tailstock end] (:func:`modal_at`).

    Each array has shape ``(n_modes,)``. A mode with a node at the point (``phi == 0``: a supported end, or an
    interior node hit exactly) has ``m``, ``k``, ``h`` infinite: it is rigid there and adds no compliance. Near a
    node they are merely very large; sums of compliance use ``phi^2`` (:attr:`compliance`), never ``1 / k``.
    """

    #: position of the point [m from the tailstock end]
    position: float
    #: angular frequencies omega_n [rad/s]
    omega: NDArray[np.float64]
    #: mode shapes at the point, mean(phi^2) = 1 over the bar [1]
    phi: NDArray[np.float64]
    #: effective masses at the point, rho A L / phi^2 [kg]
    m: NDArray[np.float64]
    #: effective stiffnesses at the point, m omega^2 [N/m]
    k: NDArray[np.float64]
    #: effective dampings at the point, 2 zeta omega m [N s/m]
    h: NDArray[np.float64]
    #: static compliance of each mode at the point, phi^2 / (rho A L omega^2) = 1 / k [m/N] (0 at a node)
    compliance: NDArray[np.float64]


def modal_at(bar: BarParams, position: float, n_modes: int = 1) -> ModalReduction:
    """The first ``n_modes`` modes of ``bar`` reduced to the point ``position``.

    ``m_n = rho A L / phi_n(x)^2`` [kg], ``k_n = m_n omega_n^2`` [N/m], ``h_n = 2 zeta omega_n m_n`` [N s/m]
    (the same damping ratio ``bar.zeta`` for every mode), ``1 / k_n = phi_n(x)^2 / (rho A L omega_n^2)`` [m/N].

    Parameters
    ----------
    bar : BarParams
        The bar.
    position : float
        ``x`` [m from the tailstock end], ``0 <= x <= bar.L``.
    n_modes : int
        Number of modes, >= 1.

    Returns
    -------
    ModalReduction
        Infinite ``m``, ``k``, ``h`` (and zero compliance) for a mode with a node at ``x``.
    """
    x = bar.check_position(position)
    n_modes = _check_count(n_modes, "n_modes")
    omega = natural_frequencies(bar, n_modes)
    phi = mode_shapes(bar.supports, x / bar.L, n_modes)
    phi2 = phi**2
    with np.errstate(divide="ignore"):
        m = bar.mass / phi2
    k = m * omega**2
    h = 2.0 * bar.zeta * omega * m
    compliance = phi2 / (bar.mass * omega**2)
    return ModalReduction(position=x, omega=omega, phi=phi, m=m, k=k, h=h, compliance=compliance)


def static_compliance(bar: BarParams, position: float) -> float:
    """Static deflection [m/N] at ``position`` under a unit force there (Euler-Bernoulli, closed form).

    With ``a = x`` (from the tailstock end) and ``b = L - x`` (from the chuck):

    - pinned-pinned: ``a^2 b^2 / (3 EI L)``;
    - clamped-pinned (propped cantilever; superposition of the cantilever from the chuck under the force and under
      the tailstock's reaction ``R = b^2 (3L - b) / (2 L^3)``): ``a^2 b^3 (3L + a) / (12 EI L^3)``, which is
      ``7 L^3 / (768 EI)`` at mid-span;
    - clamped-clamped: ``a^3 b^3 / (3 EI L^3)``;
    - clamped-free (cantilever from the chuck): ``b^3 / (3 EI)``.

    It equals the modal series ``sum_n 1 / k_n(x)`` over all modes (:func:`modal_compliance` converges to it).
    """
    x = bar.check_position(position)
    L, EI = bar.L, bar.EI
    a, b = x, L - x
    if bar.supports == "pinned-pinned":
        return a**2 * b**2 / (3.0 * EI * L)
    if bar.supports == "clamped-pinned":
        return a**2 * b**3 * (3.0 * L + a) / (12.0 * EI * L**3)
    if bar.supports == "clamped-clamped":
        return a**3 * b**3 / (3.0 * EI * L**3)
    return b**3 / (3.0 * EI)


def modal_compliance(bar: BarParams, position: float, n_modes: int = 200) -> float:
    """The static compliance [m/N] at ``position`` of the first ``n_modes`` modes, ``sum_n 1 / k_n(x)``.

    The terms fall as ``n^-4``, so the series converges to :func:`static_compliance` with an error of order
    ``n_modes^-3`` (-0.16 % of mid-span's compliance at 5 modes of the default bar, -3e-6 at 50).
    """
    return float(np.sum(modal_at(bar, position, n_modes).compliance))


def receptance(bar: BarParams, position: float, omega: ArrayLike, n_modes: int = 200) -> NDArray[np.complex128]:
    """Point receptance (dynamic compliance) [m/N] of the bar at ``position``, the sum of the first ``n_modes``.

    ``G(x, omega) = sum_n phi_n(x)^2 / (rho A L (omega_n^2 - omega^2 + 2 i zeta omega_n omega))``, the
    displacement at ``x`` per unit harmonic force at ``x`` (``exp(i omega t)`` convention). ``n_modes = 1`` is the
    single-mode model of :func:`bar_at`: ``1 / (k_ws - m_w omega^2 + i omega h_ws)``.

    Parameters
    ----------
    bar : BarParams
        The bar.
    position : float
        ``x`` [m from the tailstock end].
    omega : array_like
        Angular frequencies [rad/s], finite.
    n_modes : int
        Number of modes, >= 1.

    Returns
    -------
    numpy.ndarray
        Complex, shape of ``omega``.
    """
    w = np.asarray(omega, dtype=float)
    if not np.all(np.isfinite(w)):
        raise ValueError(f"omega must be finite angular frequencies [rad/s], got {omega!r}")
    red = modal_at(bar, position, n_modes)
    wn = red.omega.reshape((n_modes,) + (1,) * w.ndim)
    c = (red.phi**2 / bar.mass).reshape(wn.shape)
    out: NDArray[np.complex128] = np.sum(c / (wn**2 - w**2 + 2j * bar.zeta * wn * w), axis=0)
    return out


def bar_at(params: TurningParams, position: float) -> TurningParams:
    """``params`` with ``mech.m_w``, ``mech.k_ws``, ``mech.h_ws`` the single-mode reduction of ``params.bar`` at
    ``position`` [m from the tailstock end]; everything else unchanged (validated again). With ``bar.n_modes =
    2`` also ``mech.m_w2``, ``k_ws2``, ``h_ws2``: the second mode seen at the cut (``m_2(x) = rho A L /
    phi_2(x)^2``, ...), which the plant adds in series (:mod:`lathe_env.plant.turning`).

    ``m_w = rho A L / phi_1(x)^2`` [kg], ``k_ws = m_w omega_1^2`` [N/m], ``h_ws = 2 zeta omega_1 m_w`` [N s/m]
    (:func:`modal_at`). At :data:`DEFAULT_POSITION` (mid-span, 0.5 m) the default bar gives 4.7253 kg,
    3.0050e6 N/m and 113.05 N s/m: today's defaults 4.73, 3.0e6 and 113 to -0.10 %, +0.17 % and +0.04 % (the
    defaults are these values rounded; the beam is not scaled to hit them). :func:`single_mode_error` says how far
    the single mode is from the full beam at a position (-3.7 % of static compliance at mid-span, -31 % at 0.1 m,
    -71 % at 0.9 m).

    Raises
    ------
    ValueError
        If ``position`` is not in ``[0, L]``, lies on a support (the tailstock centre or the chuck: a node of
        the first mode, where the workpiece does not move), or gives a modal mass outside the lumped model's
        range (within a few micrometres of a support).
    """
    bar = params.bar
    x = bar.check_position(position)
    if x == bar.L or (x == 0.0 and bar.supports != "clamped-free"):
        end = "the chuck" if x == bar.L else "the tailstock centre"
        raise ValueError(
            f"position = {position!r} m is at {end}, a support of the bar ({bar.supports}): the workpiece does "
            f"not move there (a node of mode 1); cut within bar.working_range = {bar.working_range}"
        )
    red = modal_at(bar, x, bar.n_modes)
    second = {}
    # The second mode has a node inside the bar (0.4425 m on the default clamped-pinned bar), where it does not
    # move the cut: near it its effective mass grows without bound. It is left out where its share of the static
    # compliance at the cut, k_1 / k_2, is below SECOND_MODE_MIN_SHARE (it then moves the cut by less than 1e-4 of
    # the first mode at the cut; within about 5 mm of the node on the default bar).
    if bar.n_modes == 2 and red.k[1] * SECOND_MODE_MIN_SHARE < red.k[0]:
        second = {"m_w2": float(red.m[1]), "k_ws2": float(red.k[1]), "h_ws2": float(red.h[1])}
    try:
        mech = params.mech.replace(m_w=float(red.m[0]), k_ws=float(red.k[0]), h_ws=float(red.h[0]), **second)
    except ValueError as err:
        raise ValueError(f"position = {position!r} m is too close to a support of the bar: {err}") from err
    return dataclasses.replace(params, mech=mech)


@dataclass(frozen=True)
class SingleModeError:
    """How far the single-mode reduction is from the full beam at each position (:func:`single_mode_error`).

    Arrays of the shape of ``positions``.
    """

    #: positions [m from the tailstock end]
    positions: NDArray[np.float64]
    #: static stiffness of the beam at the point, 1 / static compliance [N/m]
    k_static: NDArray[np.float64]
    #: single-mode stiffness k_1 = m_1 omega_1^2 [N/m]
    k_single: NDArray[np.float64]
    #: single-mode effective mass m_1 [kg]
    m_single: NDArray[np.float64]
    #: relative error of the single mode's static compliance, k_static / k_single - 1 (negative: too stiff)
    static_error: NDArray[np.float64]
    #: largest |G_1 / G - 1| over the band (the single mode's receptance against ``n_modes`` modes)
    dynamic_error: NDArray[np.float64]


def single_mode_error(
    bar: BarParams,
    positions: ArrayLike,
    band_hz: tuple[float, float] = CHATTER_BAND_HZ,
    n_modes: int = 200,
) -> SingleModeError:
    """The error of the single-mode reduction against the full beam at ``positions`` [m from the tailstock end].

    Static: ``1 / k_1(x)`` against the closed-form :func:`static_compliance`. Dynamic: ``max |G_1 / G - 1|``
    over 81 frequencies evenly spaced in ``band_hz`` [Hz], ``G_1`` the single mode's receptance, ``G`` that of
    ``n_modes`` modes (:func:`receptance`). Positions must lie off the supports.
    """
    xs = np.asarray(positions, dtype=float)
    lo, hi = band_hz
    if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo <= hi):
        raise ValueError(f"band_hz must satisfy 0 <= lo <= hi, finite, got {band_hz!r}")
    w = 2.0 * math.pi * np.linspace(lo, hi, 81)
    out = {name: np.empty(xs.shape) for name in ("k_static", "k_single", "m_single", "static_error", "dynamic_error")}
    for idx, x in np.ndenumerate(xs):
        red = modal_at(bar, float(x), 1)
        if red.phi[0] == 0.0:
            raise ValueError(f"positions must lie off the supports, got {float(x)!r} m on {bar.supports}")
        k_static = 1.0 / static_compliance(bar, float(x))
        out["k_static"][idx] = k_static
        out["k_single"][idx] = red.k[0]
        out["m_single"][idx] = red.m[0]
        out["static_error"][idx] = k_static / red.k[0] - 1.0
        g1 = receptance(bar, float(x), w, 1)
        g = receptance(bar, float(x), w, n_modes)
        out["dynamic_error"][idx] = float(np.max(np.abs(g1 / g - 1.0)))
    return SingleModeError(positions=xs, **out)
