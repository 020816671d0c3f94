r"""The cutting process as it is (rig version 2): the Kienzle force law, a random cutting force, and the material's
strength varying along the bar.

Force (``h = a0 - d(t) + s(t - tau)`` the chip thickness, :class:`lathe_env.params.CutParams`)::

    F = b0 k(h) h (1 + eps(t))   (h > 0; 0 out of the cut),   k(h) = kc11 (h / 1 mm)^-mc   (Kienzle)

* The kernel (:mod:`lathe_env.plant.kernel`) keeps the exact in-cut map of the *tangent* stiffness
  ``k_c = b0 k_t`` (:attr:`~lathe_env.params.CutParams.k_t`), the linearised cut the analysis and the lobes use,
  and adds the rest of the force, ``F - k_c h``, as a known input over each sub-step: at the sub-step's three
  nodes (start, middle, end) ``(1 + eps(t_node)) F_K(h_0) - k_c h_0``, with ``eps`` exact at the nodes and the
  chip ``h_0`` of the sub-step's start. The rest is second order in the vibration for the law (``F_K(h) - F0 -
  k_c (h - a0) = O((h - a0)^2)``) and 5 % of the force for the noise, so lagging its chip by one 50 us sub-step
  changes nothing the analysis can see (the step-halving test bounds it).
* ``eps`` is an Ornstein-Uhlenbeck process (a first-order shaping filter driven by white noise), standard deviation
  ``sigma = cut.force_sigma``, corner ``w_c = 2 pi cut.force_corner_hz``: autocovariance ``sigma^2 e^{-w_c |t|}``,
  two-sided spectrum ``S_eps(w) = sigma^2 w_c / (pi (w^2 + w_c^2))`` [1 / (rad/s)] (:func:`force_noise_psd` is
  that of ``F0 eps``). It is sampled
  *exactly* at every half sub-step, ``eps[j+1] = phi eps[j] + sigma sqrt(1 - phi^2) xi[j]``, ``phi = e^{-w_c h / 2}``,
  ``xi`` standard normal, and held quadratic between (the kernel's hold of the cutting input): at the default 2 kHz
  corner and 20 kHz sub-steps the low-frequency spectrum of that sampled signal is the continuous one's to 1 %.
  The white numbers come from one generator per env (:class:`ForceNoise`), seeded by the environment's RNG, so
  a run reproduces whatever else shares its batch.
* The material: ``kc11 (1 + eta(x))``, ``eta`` a smooth random field along the bar (:class:`HardnessProfile`),
  drawn per episode by the environment. It changes the parameters themselves (the static force, the tangent, the
  lobes), so it is applied where they are made: at the episode's position and at each bin of a traverse.

Sources of the defaults: :data:`lathe_env.params.V2_FORCE_SIGMA` and its neighbours.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lathe_env.params import KIENZLE_H_REF, TurningParams

__all__ = [
    "ForceNoise",
    "HardnessProfile",
    "cutting_force",
    "force_noise_psd",
    "force_noise_std",
    "process_scalars",
]

FloatArray = NDArray[np.float64]

#: Control steps of white numbers a :class:`ForceNoise` draws at once per env (16 bytes per sub-step: 40 kB an env).
NOISE_BLOCK_STEPS = 128
#: Steps of the material factor ``1 + eta`` [1]: discretisations are cached per parameter set, so the factor is
#: rounded to these steps (0.25 %: a twentieth of the 5 % force noise) and a few dozen sets cover every episode.
HARDNESS_STEP = 0.0025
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


def process_scalars(params: TurningParams) -> dict[str, float]:
    """The kernel's scalars of the process (:data:`lathe_env.plant.maps.KERNEL_SCALARS`): ``F_K(h) = kz_b h^kz_e``
    and the half-sub-step recursion of ``eps`` (module docstring)."""
    c = params.cut
    if c.force_law == "linear":
        kz_b, kz_e = c.b0 * c.k_s, 1.0
    else:
        kz_b, kz_e = c.b0 * c.kc11 * KIENZLE_H_REF**c.mc, 1.0 - c.mc
    phi = math.exp(-2.0 * math.pi * c.force_corner_hz * params.sim.dt / 2.0)
    return {"kz_b": kz_b, "kz_e": kz_e, "ou_phi": phi, "ou_q": c.force_sigma * math.sqrt(1.0 - phi * phi)}


class ForceNoise:
    """The white numbers of the force noise of ``n`` envs: one generator per env, drawn a block of
    :data:`NOISE_BLOCK_STEPS` control steps at a time (``width`` numbers a step: two per sub-step) into
    ``block`` (n, steps x width), which the kernel reads from column ``offset`` on.

    Each env reads its own generator's numbers in order, whenever its resets and the block's refills happen, so
    its force noise depends on its seed alone (a batch of one and a batch of 256 give it the same run)."""

    def __init__(self, n: int, width: int) -> None:
        self.width = width
        self.steps = NOISE_BLOCK_STEPS
        self.block = np.zeros((n, self.steps * width))
        self.gens = [np.random.default_rng(e) for e in range(n)]
        self.cursor = self.steps  # every number used: the first step draws the block

    def seed(self, e: int, seed: int | np.random.SeedSequence) -> None:
        """Give env ``e`` a fresh generator; its numbers are drawn from it from the next :meth:`restart` (a
        reset) on."""
        self.gens[e] = np.random.default_rng(seed)

    def restart(self, e: int) -> None:
        """Redraw env ``e``'s numbers not yet read (a reset: its episode reads on from its generator)."""
        if self.cursor < self.steps:
            self.gens[e].standard_normal(out=self.block[e, self.cursor * self.width :])

    def normal(self, e: int) -> float:
        """One standard normal number from env ``e``'s generator (its numbers in the block stay as they are: a
        reset draws this first, then :meth:`restart`)."""
        return float(self.gens[e].standard_normal())

    def take(self) -> int:
        """The column of this control step's numbers (drawing a new block when the old one is used up)."""
        if self.cursor >= self.steps:
            for e, g in enumerate(self.gens):
                g.standard_normal(out=self.block[e])
            self.cursor = 0
        off = self.cursor * self.width
        self.cursor += 1
        return off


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
        """``1 + eta(x)`` rounded to :data:`HARDNESS_STEP` [1]."""
        return 1.0 + round(float(self.eta(x)) / HARDNESS_STEP) * HARDNESS_STEP

    def apply(self, params: TurningParams, x: float) -> TurningParams:
        """``params`` with the bar's material at ``x``: ``kc11`` (``k_s`` of the linear law) times
        :meth:`factor` (unchanged where the field is 0)."""
        if self.sigma == 0.0:
            return params
        factor = self.factor(x)
        c = params.cut
        if c.force_law == "linear":
            return params.replace(cut=c.replace(k_s=c.k_s * factor))
        return params.replace(cut=c.replace(kc11=c.kc11 * factor))
