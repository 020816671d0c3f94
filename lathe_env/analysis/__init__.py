"""The analysis layer: linear stability of the delayed cutting loop, passive or with a sampled linear controller.

* :mod:`~lathe_env.analysis.frequency`: relative compliance ``G(j omega)``, closed-loop compliance and poles,
  stability lobes ``b_lim(rpm)``;
* :mod:`~lathe_env.analysis.semidiscretisation`: the same boundary by semi-discretisation (Insperger and Stepan).
"""

from lathe_env.analysis.frequency import (
    LinearController,
    Lobes,
    b_lim,
    closed_loop_frf,
    closed_loop_poles,
    frf,
    lobes,
    measured_outputs,
)
from lathe_env.analysis.semidiscretisation import sd_b_lim, sd_spectral_radius, semi_discretisation_map, spectral_radius

__all__ = [
    "LinearController",
    "Lobes",
    "b_lim",
    "closed_loop_frf",
    "closed_loop_poles",
    "frf",
    "lobes",
    "measured_outputs",
    "sd_b_lim",
    "sd_spectral_radius",
    "semi_discretisation_map",
    "spectral_radius",
]
