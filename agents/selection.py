"""The model-selection grid: the conditions a training run is scored on to keep its best checkpoint, and that an
Optuna sweep and the LQG's tuning score candidates on (:func:`held_out`).

Its speeds, depths, seeds and (on v1) tool positions are those of neither the benchmark protocol nor the held-out
grid of :func:`lathe_env.evaluation.held_out_protocol`, so that choosing a model never sees the conditions it is
reported on. A module of its own so that the tuners (:mod:`agents.tuning.lqg`) and the training
(:mod:`agents.training`) can both read it without importing each other.
"""

from __future__ import annotations

import dataclasses

from lathe_env.evaluation import EvalProtocol
from lathe_env.plant.rigs import rig_for

__all__ = ["HELD_OUT", "HELD_OUT_POSITIONS_V1", "held_out"]

#: Conditions of the evaluation during training: between the benchmark grid's speeds (1200, 1400, ... 2000) and
#: depths (0.7, 1.2, 1.6, 2.0 x the passive floor), with other seeds, so that model selection never sees the
#: benchmark.
HELD_OUT = EvalProtocol(rpm_grid=(1300.0, 1700.0, 1900.0), b_ratios=(0.9, 1.4, 1.8), seeds=(101,), episode_s=1.0)
#: ... on the realistic rig also at these tool positions [m from the tailstock end] (off the benchmark's 0.1, 0.5,
#: 0.8 and the held-out grid's 0.3, 0.65 of :func:`lathe_env.evaluation.held_out_protocol`): 27 runs.
HELD_OUT_POSITIONS_V1 = (0.2, 0.45, 0.7)


def held_out(version: int) -> EvalProtocol:
    """The model-selection grid of rig ``version`` (:data:`HELD_OUT`; on v1 at :data:`HELD_OUT_POSITIONS_V1`)."""
    return dataclasses.replace(
        HELD_OUT, version=version, positions=HELD_OUT_POSITIONS_V1 if rig_for(version).along_bar else ()
    )
