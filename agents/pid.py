"""The cascade PID where it has always been imported from: the law (:mod:`agents.baselines.pid`) and its tuning
(:mod:`agents.tuning.pid`) under one name, so that ``agents.pid.CascadePID``, ``agents.pid.tune`` and the
``module:attr`` strings of the records keep working."""

from __future__ import annotations

from agents.baselines.pid import (
    CENTRING_RAD_S,
    GAINS_FILE,
    GAINS_FILE_V1,
    GAINS_FILES,
    CascadePID,
    PIDGains,
    centring_gain,
    default_gains,
)
from agents.tuning.pid import (
    CAP,
    GAIN_RPM,
    TuneObjective,
    TuneObjectiveV1,
    score,
    stability_gain,
    stability_ratios,
    training_conditions,
    tune,
    tune_v1,
    valve_sweep,
)

__all__ = [
    "CAP",
    "CENTRING_RAD_S",
    "GAINS_FILE",
    "GAINS_FILES",
    "GAINS_FILE_V1",
    "GAIN_RPM",
    "CascadePID",
    "PIDGains",
    "TuneObjective",
    "TuneObjectiveV1",
    "centring_gain",
    "default_gains",
    "score",
    "stability_gain",
    "stability_ratios",
    "training_conditions",
    "tune",
    "tune_v1",
    "valve_sweep",
]
