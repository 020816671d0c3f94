"""The scheduled LQG where it has always been imported from: the design and the policy
(:mod:`agents.baselines.lqg`) and the choice of its weights (:mod:`agents.tuning.lqg`) under one name, so that
``agents.lqg.LQG``, ``agents.lqg.tune`` and the ``module:attr`` strings of the records keep working."""

from __future__ import annotations

from agents.baselines.lqg import (
    DESIGN_CACHE,
    LQG,
    SENSORS,
    WEIGHTS_FILES,
    DelayedModel,
    LQGDesign,
    LQGWeights,
    default_weights,
    delayed_model,
    design,
)
from agents.tuning.lqg import FORCE_NOISES, U_REFS, tune

__all__ = [
    "DESIGN_CACHE",
    "FORCE_NOISES",
    "LQG",
    "SENSORS",
    "U_REFS",
    "WEIGHTS_FILES",
    "DelayedModel",
    "LQGDesign",
    "LQGWeights",
    "default_weights",
    "delayed_model",
    "design",
    "tune",
]
