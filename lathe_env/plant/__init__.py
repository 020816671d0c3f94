"""The plant layer: the turning machine's model and the one integrator that advances it.

* :mod:`lathe_env.plant.turning`: the plant of the paper (states, linear part, sensors, limits) as :data:`PLANT`;
* :mod:`lathe_env.plant.rules`: what a plant declares (:class:`Plant`) and the rule kinds (:class:`Clamp`);
* :mod:`lathe_env.plant.rig`: what a rig is (:class:`Rig`: plants, sensor channels, observation layouts, decoding);
* :mod:`lathe_env.plant.rigs`: the rig registry (:func:`rig_for`, :func:`plant_for`), the only place that knows the
  rig versions;
* :mod:`lathe_env.plant.columns`: the core's output columns (:func:`out_columns`, :class:`OUT`);
* :mod:`lathe_env.plant.maps`: the exact sub-step maps of a linear part and the kernel's per-env scalars;
* :mod:`lathe_env.plant.kernel`: the numba kernel, lane-wise across envs;
* :mod:`lathe_env.plant.core`: :class:`TurningCore`, the batch of machines, and :func:`simulate`.
"""

from lathe_env.plant.core import OUT, TurningCore, simulate
from lathe_env.plant.maps import Discretisation, discretise
from lathe_env.plant.rig import Channel, Rig, StateColumn
from lathe_env.plant.rigs import RIGS, plant_for, rig_for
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
    "RIGS",
    "STATE_NAMES",
    "STATE_SCALE",
    "Channel",
    "Clamp",
    "Discretisation",
    "Plant",
    "Rig",
    "StateColumn",
    "TurningCore",
    "discretise",
    "energy",
    "linear_model",
    "mechanical_matrices",
    "plant_for",
    "rig_for",
    "simulate",
    "static_equilibrium",
]
