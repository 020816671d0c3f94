"""A trained policy's linearised law where it has always been imported from (:mod:`agents.baselines.linearise`)."""

from __future__ import annotations

from agents.baselines.linearise import (
    LinearisedPolicy,
    LinearisedResidual,
    base_law,
    linearise,
    operating_point,
    steady_state,
)

__all__ = ["LinearisedPolicy", "LinearisedResidual", "base_law", "linearise", "operating_point", "steady_state"]
