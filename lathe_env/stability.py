"""Stability of regenerative turning in one namespace (its public API).

The analytic relative FRF and lobes for the passive system and for linear controllers
(:mod:`lathe_env.analysis.frequency`), the semi-discretisation (:mod:`lathe_env.analysis.semidiscretisation`),
and the simulation-based stability maps for any policy (:mod:`lathe_env.evaluation.stability_maps`), with the
growth-rate estimator they share (:mod:`lathe_env.evaluation.metrics`). This module only re-exports: it sits
above the evaluation layer, and nothing inside the package imports it.

>>> from lathe_env import default_params, stability
>>> round(float(stability.b_lim(default_params(), 1500.0)) * 1e3, 4)
0.1882
"""

from lathe_env.analysis.frequency import (
    LinearController,
    Lobes,
    b_lim,
    closed_loop_frf,
    closed_loop_poles,
    frf,
    lobes,
)
from lathe_env.analysis.semidiscretisation import sd_b_lim, sd_spectral_radius, semi_discretisation_map, spectral_radius
from lathe_env.evaluation.metrics import growth_rate
from lathe_env.evaluation.stability_maps import StabilityMap, simulated_growth_rate, stability_map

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
