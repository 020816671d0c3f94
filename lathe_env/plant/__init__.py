"""The plant layer: the turning machine's model and the one integrator that advances it.

* :mod:`lathe_env.plant.turning`: the plant of the paper (states, linear part, sensors, limits) as :data:`PLANT`;
* :mod:`lathe_env.plant.rules`: what a plant declares (:class:`Plant`) and the rule kinds (:class:`Clamp`);
* :mod:`lathe_env.plant.maps`: the exact sub-step maps of a linear part and the kernel's per-env scalars;
* :mod:`lathe_env.plant.kernel`: the numba kernel, lane-wise across envs;
* :mod:`lathe_env.plant.core`: :class:`TurningCore`, the batch of machines, and :func:`simulate`.
"""

from lathe_env.plant.core import OUT, TurningCore, simulate
from lathe_env.plant.maps import Discretisation, discretise
from lathe_env.plant.rules import Clamp, Plant
from lathe_env.plant.turning import (
    N_STATES,
    PLANT,
    STATE_NAMES,
    STATE_SCALE,
    energy,
    linear_model,
    mechanical_matrices,
    static_equilibrium,
)

__all__ = [
    "N_STATES",
    "OUT",
    "PLANT",
    "STATE_NAMES",
    "STATE_SCALE",
    "Clamp",
    "Discretisation",
    "Plant",
    "TurningCore",
    "discretise",
    "energy",
    "linear_model",
    "mechanical_matrices",
    "simulate",
    "static_equilibrium",
]
