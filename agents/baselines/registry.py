"""The one registry of named baselines: ``passive``, ``pid``, ``lqg``.

A baseline is a name, a factory (the rig's nominal machine, or its version, to an SB3-style policy with
``predict``), a label saying what it was designed on and a one-line summary. The command line (``--policy pid``),
the benchmark, the figures (their colours and legend names, passed down as arguments), the residual wrapper (its
bases) and :func:`agents.policy_files.load_policy` (the ``residual_on`` of a record) all read it; the evaluation
layer below takes the names it is given.

Labels (the benchmark's standard, ``DESIGN.md`` section 5): ``"practical"``, designed on the nominal model as a
machine's builder would identify it once (the passive holder, which is designed on nothing, and the cascade PID,
tuned on drawn training machines); ``"oracle"``, designed on the true plant (the scheduled LQG: its model is the
simulator's exact nominal machine).

Factories import their law when called (the LQG's design needs scipy's Riccati solvers), so reading the registry
is light.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Literal

from lathe_env.evaluation.rollout import PassivePolicy, Policy
from lathe_env.params import TurningParams, default_params
from lathe_env.plant.rigs import rig_for

__all__ = [
    "BASELINES",
    "Baseline",
    "Kind",
    "baseline",
    "baseline_names",
    "compared_names",
    "legend_names",
    "make_baseline",
    "palette",
    "residual_bases",
]

#: What a baseline was designed on: the nominal model as identified once, or the true plant.
Kind = Literal["practical", "oracle"]


@dataclass(frozen=True)
class Baseline:
    """A named baseline (module docstring).

    ``factory(params)`` builds the policy for the nominal machine ``params``; ``describe(policy)`` is the longer
    text the reports print beside its name (the gains or weights it runs with). ``compared``: a learned controller
    is measured against the better of the compared baselines (the passive holder is the reference instead);
    ``residual_base``: a residual policy can sit on it. ``color`` and ``legend``: how the figures draw it (a
    colour of its own, else one from the figure's cycle; the legend's name, else ``name``)."""

    name: str
    kind: Kind
    summary: str
    factory: Callable[[TurningParams], Policy]
    describe: Callable[[Any], str]
    compared: bool = True
    residual_base: bool = True
    color: str | None = None
    legend: str | None = None

    def make(self, version: int = 0, params: TurningParams | None = None) -> Policy:
        """The policy on ``params`` (default: the nominal machine of rig ``version``)."""
        return self.factory(default_params(version) if params is None else params)


# ------------------------------------------------------------------------------------------------- factories
def _passive(params: TurningParams) -> Policy:
    return PassivePolicy()


def _pid(params: TurningParams) -> Policy:
    from agents.baselines.pid import CascadePID

    return CascadePID(params)


def _lqg(params: TurningParams) -> Policy:
    from agents.baselines.lqg import LQG  # scipy's Riccati solvers: imported when asked for

    return LQG(params)


def _describe_passive(policy: Any) -> str:
    return "valve voltage 0 at every step (the oil column is a closed hydraulic spring)"


def _describe_pid(policy: Any) -> str:
    from agents.baselines.pid import gains_file

    version = int(policy.params.version)
    path = gains_file(version)
    if not path.exists():
        source = f"built-in default gains ({path.name} not found; run `python train.py tune-pid`)"
    else:
        source = f"tuned gains of agents/{path.name}"
    gains = getattr(policy, "gains", None)
    if gains is not None and dataclasses.is_dataclass(gains) and not isinstance(gains, type):
        source += ": " + ", ".join(f"{k} = {v:.4g}" for k, v in dataclasses.asdict(gains).items())
    call = "CascadePID()" if policy.params == default_params() else f"CascadePID(default_params({version}))"
    return f"`agents.pid.{call}`, the paper's cascade PID with the {source}"


def _describe_lqg(policy: Any) -> str:
    from agents.baselines.lqg import filter_force_noise

    version = int(policy.params.version)
    rig = rig_for(version)
    weights = dataclasses.asdict(policy.weights)
    force_noise = filter_force_noise(policy.params, policy.weights)
    if force_noise != policy.weights.force_noise:
        # the rig's force model gives the filter's force noise (v2): the tuned weight is not used
        del weights["force_noise"]
        noise = (
            "; the filter's force noise from the force model, F0 sigma sqrt(2 / (w_c Ts)) per control period "
            f"({force_noise:.3g} N at the default condition)"
        )
    else:
        noise = ""
    w = ", ".join(f"{k} = {v:.3g}" for k, v in weights.items()) + noise
    sensors = "acceleration, current and stroke" if "stroke" in rig.sensor_names else "acceleration and current"
    return (
        f"`agents.lqg.LQG(default_params({version}))`, a Kalman filter and LQR on the sampled delayed loop from the "
        f"PID's sensors ({sensors}), scheduled on speed, width of cut{' and tool position' if rig.along_bar else ''}; "
        f"weights {w}"
    )


#: The baselines by name, in the order the reports list them.
BASELINES: Mapping[str, Baseline] = MappingProxyType(
    {
        b.name: b
        for b in (
            Baseline(
                "passive",
                "practical",
                "the passive holder: valve closed, the oil column a hydraulic spring (the reference)",
                _passive,
                _describe_passive,
                compared=False,
                residual_base=False,
                color="tab:red",
            ),
            Baseline(
                "pid",
                "practical",
                "the paper's cascade PID with the tuned gains of the rig version (agents.baselines.pid)",
                _pid,
                _describe_pid,
                color="tab:blue",
                legend="PID",
            ),
            Baseline(
                "lqg",
                "oracle",
                "the scheduled LQG designed on the simulator's exact nominal machine (agents.baselines.lqg)",
                _lqg,
                _describe_lqg,
            ),
        )
    }
)


def baseline_names() -> tuple[str, ...]:
    """Every registered name, in the registry's order."""
    return tuple(BASELINES)


def baseline(name: str) -> Baseline:
    """The baseline called ``name``; an unknown name is a one-line ``ValueError`` listing the known ones."""
    try:
        return BASELINES[name]
    except KeyError:
        raise ValueError(f"unknown baseline {name!r}; known: {', '.join(BASELINES)}") from None


def make_baseline(name: str, version: int = 0, params: TurningParams | None = None) -> Policy:
    """The policy of baseline ``name`` on ``params`` (default: the nominal machine of rig ``version``)."""
    return baseline(name).make(version, params)


def compared_names() -> tuple[str, ...]:
    """The baselines a learned controller is measured against (the better of them is the tables' "best
    baseline")."""
    return tuple(b.name for b in BASELINES.values() if b.compared)


def residual_bases() -> tuple[str, ...]:
    """The baselines a residual policy can sit on (:mod:`agents.residual`)."""
    return tuple(b.name for b in BASELINES.values() if b.residual_base)


def palette() -> dict[str, str]:
    """The figures' colour of each baseline that has one of its own (the others take the figure's cycle)."""
    return {b.name: b.color for b in BASELINES.values() if b.color is not None}


def legend_names() -> dict[str, str]:
    """The figures' legend name of each baseline that is not written as its name (``pid`` -> ``PID``)."""
    return {b.name: b.legend for b in BASELINES.values() if b.legend is not None}
