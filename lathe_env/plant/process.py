r"""The cutting process as it is (rig version 2): the Kienzle force law, a random cutting force, and the material's
strength varying along the bar.

Force (``h = a0 - d(t) + s(t - tau)`` the chip thickness, :class:`lathe_env.params.CutParams`)::

    F = b0 k(h) h (1 + eps(t))   (h > 0; 0 out of the cut),   k(h) = kc11 (h / 1 mm)^-mc   (Kienzle)

* The kernel (:mod:`lathe_env.plant.kernel`) keeps the exact in-cut map of the *tangent* stiffness
  ``k_c = b0 k_t`` (:attr:`~lathe_env.params.CutParams.k_t`), the linearised cut the analysis and the lobes use,
  and adds the rest of the force, ``F - k_c h``, as a known input over each sub-step: at the sub-step's three
  nodes (start, middle, end) ``(1 + eps(t_node)) F_K(h_0) - k_c h_0``, with ``eps`` exact at the start and the
  end (linear at the middle) and the chip ``h_0`` of the sub-step's start. The rest is second order in the
  vibration for the law (``F_K(h) - F0 - k_c (h - a0) = O((h - a0)^2)``) and 5 % of the force for the noise, so
  lagging its chip by one 50 us sub-step changes nothing the analysis can see (the tests: the simulated variance
  is the linear loop's to 5 %, the static deflection the closed form's to 1e-6).
* ``eps`` is an Ornstein-Uhlenbeck process (a first-order shaping filter driven by white noise), standard deviation
  ``sigma = cut.force_sigma``, corner ``w_c = 2 pi cut.force_corner_hz``: autocovariance ``sigma^2 e^{-w_c |t|}``,
  two-sided spectrum ``S_eps(w) = sigma^2 w_c / (pi (w^2 + w_c^2))`` [1 / (rad/s)] (:func:`force_noise_psd` is
  that of ``F0 eps``). It is sampled exactly at the sub-steps, ``eps[j+1] = phi eps[j] + s sqrt(1 - phi^2)
  xi[j]``, ``phi = e^{-w_c h}``, ``xi`` standard normal, and held linear between (the kernel's hold of the
  cutting input). The integral of that signal over many sub-steps, what the structure responds to, has the
  low-frequency spectrum ``s^2 x coth(x) / (pi w_c)``, ``x = w_c h / 2``, so the samples' standard deviation is
  ``s = sigma / sqrt(x coth x)`` (:func:`sampled_sigma`: 0.984 sigma at the 2 kHz corner and 20 kHz sub-steps)
  and the spectrum is the continuous one's in the structure's band (to (w h)^2 / 12, 1 % at the tool's 1.1 kHz).
  The white numbers come from one stream per env inside the kernel (:mod:`lathe_env.plant.normals`), seeded
  by the environment's RNG, so a run reproduces whatever else shares its batch.
* The material: ``kc11 (1 + eta(x))``, ``eta`` a smooth random field along the bar (:class:`HardnessProfile`),
  drawn per episode by the environment and set on the core at the episode's position and at each bin of a
  traverse (:meth:`lathe_env.plant.core.TurningCore.set_kc_factor`): the force law and the static equilibrium
  scale with it; the tangent map stays the nominal one, so the few per cent are part of the force's rest, as the
  noise is, and a bar costs no new discretisation.

Sources of the defaults: :data:`lathe_env.params.V2_FORCE_SIGMA` and its neighbours.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lathe_env.params import KIENZLE_H_REF, TurningParams

__all__ = [
    "HardnessProfile",
    "cutting_force",
    "force_noise_psd",
    "force_noise_std",
    "process_scalars",
    "sampled_sigma",
]

FloatArray = NDArray[np.float64]

#: Cosine components of a :class:`HardnessProfile` (spectral sampling of a Gaussian covariance).
HARDNESS_MODES = 16


def cutting_force(params: TurningParams, h: ArrayLike) -> FloatArray:
    """The noise-free cutting force ``b0 k(h) h`` [N] at chip thickness ``h`` [m] (0 where ``h <= 0``)."""
    c = params.cut
    ha = np.asarray(h, dtype=float)
    pos = np.maximum(ha, 0.0)
    if c.force_law == "linear":
        return np.asarray(c.b0 * c.k_s * pos)
    with np.errstate(divide="ignore"):
        f = c.b0 * c.kc11 * KIENZLE_H_REF**c.mc * pos ** (1.0 - c.mc)
    return np.asarray(np.where(ha > 0.0, f, 0.0))


def force_noise_std(params: TurningParams) -> float:
    """Standard deviation of the cutting force's random part ``F0 sigma`` [N] in steady cutting."""
    return params.cut.F0 * params.cut.force_sigma


def force_noise_psd(params: TurningParams, omega: ArrayLike) -> FloatArray:
    """Two-sided power spectral density [N^2 s / rad] of the random force ``F0 eps(t)`` at ``omega`` [rad/s]:
    ``(F0 sigma)^2 w_c / (pi (w^2 + w_c^2))`` (the transform of its autocovariance ``(F0 sigma)^2 e^{-w_c |t|}``
    over ``2 pi``), so that ``integral_{-inf}^{inf} S dw = (F0 sigma)^2``."""
    w = np.asarray(omega, dtype=float)
    wc = 2.0 * math.pi * params.cut.force_corner_hz
    return np.asarray(force_noise_std(params) ** 2 * wc / (math.pi * (w**2 + wc**2)))


def sampled_sigma(params: TurningParams) -> float:
    r"""Standard deviation of the force noise's samples at the sub-steps (a fraction, module docstring): ``sigma /
    sqrt(x coth x)``, ``x = w_c h / 2``, so that the spectrum the structure sees, that of the samples held linear
    between, is the continuous process's at low frequency (at the default ``x = 0.314``: 0.984 sigma)."""
    c = params.cut
    x = math.pi * c.force_corner_hz * params.sim.dt
    return c.force_sigma / math.sqrt(x / math.tanh(x)) if x > 0 else c.force_sigma


def process_scalars(params: TurningParams) -> dict[str, float | list[float]]:
    """The kernel's scalars of the process (:data:`lathe_env.plant.maps.KERNEL_SCALARS`): ``F_K(h) = kz_b h^kz_e``,
    ``kz_f0 = F_K(a0)``, the binomial coefficients of its series about ``a0``, ``1 / a0``, and the sub-step
    recursion of ``eps`` (module docstring)."""
    c = params.cut
    if c.force_law == "linear":
        kz_b, kz_e = c.b0 * c.k_s, 1.0
    else:
        kz_b, kz_e = c.b0 * c.kc11 * KIENZLE_H_REF**c.mc, 1.0 - c.mc
    phi = math.exp(-2.0 * math.pi * c.force_corner_hz * params.sim.dt)
    bc = [kz_e]  # C(e, k) = C(e, k - 1) (e - k + 1) / k
    for k in range(2, 8):
        bc.append(bc[-1] * (kz_e - (k - 1.0)) / k)
    return {
        "kz_b": kz_b,
        "kz_e": kz_e,
        "kz_f0": kz_b * c.a0**kz_e,
        "kz_bc": bc,
        "inv_a0": 1.0 / c.a0,
        "ou_phi": phi,
        "ou_q": sampled_sigma(params) * math.sqrt(1.0 - phi * phi),
    }


@dataclass(frozen=True)
class HardnessProfile:
    r"""The material's strength along one bar: ``kc11 (1 + eta(x))``, ``eta(x) = sigma sqrt(2 / M) sum_m
    cos(kappa_m x + phi_m)`` with ``kappa_m ~ N(0, 1 / l^2)``, ``phi_m ~ U(0, 2 pi)`` (:data:`HARDNESS_MODES`
    terms): a stationary field of standard deviation ``sigma = cut.hardness_sigma`` and covariance
    ``sigma^2 exp(-dx^2 / (2 l^2))``, ``l = cut.hardness_length`` (spectral sampling; Gaussian as ``M`` grows)."""

    sigma: float
    kappa: tuple[float, ...]
    phase: tuple[float, ...]

    @classmethod
    def draw(cls, params: TurningParams, rng: np.random.Generator) -> HardnessProfile:
        """One bar's profile, drawn from ``rng``."""
        c = params.cut
        kappa = rng.normal(0.0, 1.0 / c.hardness_length, HARDNESS_MODES)
        phase = rng.uniform(0.0, 2.0 * math.pi, HARDNESS_MODES)
        return cls(c.hardness_sigma, tuple(kappa.tolist()), tuple(phase.tolist()))

    def eta(self, x: ArrayLike) -> FloatArray:
        """``eta(x)`` at positions ``x`` [m from the tailstock end] (unrounded)."""
        xa = np.asarray(x, dtype=float)[..., None]
        terms = np.cos(np.asarray(self.kappa) * xa + np.asarray(self.phase))
        return np.asarray(self.sigma * math.sqrt(2.0 / len(self.kappa)) * terms.sum(axis=-1))

    def factor(self, x: float) -> float:
        """The material factor ``1 + eta(x)`` on the cutting force at ``x`` [m from the tailstock end]
        (dimensionless)."""
        return 1.0 + float(self.eta(x))
