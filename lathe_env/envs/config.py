"""One configuration of the environments: every env option in a frozen, validated :class:`EnvConfig`.

The single env, the vector env, their shared batch logic and the rollouts all take an :class:`EnvConfig`;
``gym.make(id, history=8, reward="log")`` and ``TurningEnv(history=8)`` build one from their keyword arguments.
A trained model's record stores :meth:`EnvConfig.to_dict`, so a loaded model carries its options and nothing is
guessed from the shape of its observations.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal, Self, cast

import numpy as np

from lathe_env.analysis.frequency import b_lim
from lathe_env.envs.plant_spread import PlantSpread
from lathe_env.envs.task import REWARDS
from lathe_env.params import VERSIONS, TurningParams
from lathe_env.plant.rigs import plant_for, rig_for
from lathe_env.workpiece import bar_at

__all__ = [
    "CONDITION_SCALES",
    "MAX_PERTURBATION",
    "N_CONDITION",
    "EnvConfig",
    "ObsMode",
    "RandomConditions",
    "RewardKind",
    "StartMode",
    "parse_reset_options",
]

#: Largest initial displacement of the workpiece a steady start accepts [m]: 1 cm, forty times the default
#: damage limit; beyond it a lumped model of the bar means nothing.
MAX_PERTURBATION = 1e-2

#: The programmed condition of ``observe_condition``: the scales of the spindle speed [rpm] and the width of cut
#: [m] (the position is observed as a fraction of the bar's length ``bar.L``)
CONDITION_SCALES = (1000.0, 1e-4)
#: The number of observed condition entries of ``observe_condition``: spindle speed, width of cut, position.
N_CONDITION = 3

#: The observation kinds by name: ``"measured"`` (the rig's sensors with history) or ``"full"`` (the state).
ObsMode = Literal["measured", "full"]
#: The starts of a reset by name: ``"entry"`` (at rest, the tool entering the cut) or ``"steady"`` (steady
#: cutting, optionally perturbed; :meth:`lathe_env.plant.core.TurningCore.reset`).
StartMode = Literal["entry", "steady"]
#: The reward kinds by name (their definitions and codes: :data:`lathe_env.envs.task.REWARDS`).
RewardKind = Literal["quadratic", "log", "pass"]


def _real(value: Any) -> bool:
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool | np.bool_)


#: The bar's second-mode fields of ``params.mech`` and the first-mode field whose drawn factor they take.
_SECOND_MODE = {"m_w2": "m_w", "k_ws2": "k_ws", "h_ws2": "h_ws"}


@dataclass(frozen=True)
class RandomConditions:
    """What an environment draws at each reset when randomised (``lathe_env/TurningRandom-v0``).

    ``rpm`` uniform in ``rpm_range`` [1/min]; with ``position_range``, the tool's position along the bar uniform
    in it [m from the tailstock end] and the workpiece's ``m_w``, ``k_ws``, ``h_ws`` those of the bar there
    (:func:`lathe_env.workpiece.bar_at`); each mass, damping and stiffness of ``params.mech`` scaled by an
    independent uniform factor in ``1 +- modal_spread`` (a second bar mode by its first mode's factors); then the
    width of cut ``b0 = r * b_lim`` with ``r`` uniform in ``b_ratio_range`` and ``b_lim`` the analytic passive
    limit of the drawn machine at the drawn speed (or ``r * b_reference``, a fixed width of cut).
    """

    rpm_range: tuple[float, float] = (1200.0, 2000.0)
    b_ratio_range: tuple[float, float] = (0.5, 2.0)
    modal_spread: float = 0.1
    #: the servovalve's null shift, uniform in this range [fraction of rated current] (realistic rig only:
    #: ``lathe_env/TurningRandom-v1`` draws it in +-2 %, the Moog 760-class catalogue figure)
    null_bias_range: tuple[float, float] = (0.0, 0.0)
    #: the tool's position along the bar, uniform in this range [m from the tailstock end]; ``None``: the
    #: workpiece of the parameters as given (``lathe_env/TurningRandom-v1`` draws over the bar's working length)
    position_range: tuple[float, float] | None = None
    #: the width of cut the drawn ratio multiplies [m]; ``None``: the drawn machine's own analytic limit at the
    #: drawn speed (and position). A fixed reference (a passive floor, as the evaluation protocols use) draws the
    #: depths a pass along the whole bar is programmed with: with the local limit, cuts near the bar's stiff ends
    #: are deep (up to 2 x 1.3 mm) and chatter at the tool's mode above the 1 kHz Nyquist frequency, which no
    #: controller sampled at 2 kHz can suppress
    b_reference: float | None = None
    #: the plant uncertainty drawn too (:class:`lathe_env.envs.plant_spread.PlantSpread`, or its fields as a
    #: mapping; ``lathe_env/TurningRobust-v2``: :data:`lathe_env.envs.plant_spread.ROBUST_V2`); ``None``: none
    plant: PlantSpread | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "plant", PlantSpread.of(self.plant))
        if self.position_range is not None:
            val = self.position_range
            if not (isinstance(val, tuple | list) and len(val) == 2 and all(_real(v) for v in val)):
                raise ValueError(f"randomize.position_range must be a pair of numbers [m] or None, got {val!r}")
            lo, hi = float(val[0]), float(val[1])
            if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo <= hi):
                raise ValueError(f"randomize.position_range must satisfy 0 <= lo <= hi [m], got {val!r}")
            object.__setattr__(self, "position_range", (lo, hi))
        for name in ("rpm_range", "b_ratio_range", "null_bias_range"):
            val = getattr(self, name)
            if not (isinstance(val, tuple | list) and len(val) == 2 and all(_real(v) for v in val)):
                raise ValueError(f"randomize.{name} must be a pair of numbers, got {val!r}")
            object.__setattr__(self, name, (float(val[0]), float(val[1])))
        lo, hi = self.rpm_range
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi):
            raise ValueError(f"randomize.rpm_range must satisfy 0 < lo <= hi, got {self.rpm_range}")
        lo, hi = self.b_ratio_range
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo <= hi):
            raise ValueError(f"randomize.b_ratio_range must satisfy 0 <= lo <= hi, got {self.b_ratio_range}")
        if self.b_reference is not None and not (
            _real(self.b_reference) and math.isfinite(self.b_reference) and self.b_reference > 0
        ):
            raise ValueError(
                f"randomize.b_reference must be a finite width of cut > 0 [m] or None, got {self.b_reference!r}"
            )
        if not (_real(self.modal_spread) and 0 <= self.modal_spread < 1):
            raise ValueError(f"randomize.modal_spread must be in [0, 1), got {self.modal_spread!r}")
        lo, hi = self.null_bias_range
        if not (math.isfinite(lo) and math.isfinite(hi) and -1 < lo <= hi < 1):
            raise ValueError(f"randomize.null_bias_range must satisfy -1 < lo <= hi < 1, got {self.null_bias_range}")

    def draw(
        self, base: TurningParams, rng: np.random.Generator, position: float | None = None
    ) -> tuple[TurningParams, dict[str, Any]]:
        """A new parameter set drawn from ``rng`` around ``base``, and the drawn condition (with ``plant``, the
        drawn plant too: :meth:`lathe_env.envs.plant_spread.PlantSpread.draw`).

        ``position`` [m from the tailstock end] fixes the tool's position instead of drawing it.
        """
        rpm = float(rng.uniform(*self.rpm_range))
        if position is None and self.position_range is not None:
            lo, hi = self.position_range
            if hi > base.bar.L:
                raise ValueError(
                    f"randomize.position_range {self.position_range} reaches beyond the bar (bar.L = {base.bar.L} m)"
                )
            position = float(rng.uniform(lo, hi))
        plant_drawn: dict[str, Any] = {}
        if self.plant is not None:  # before the bar's modes at the position: the supports and damping are the bar's
            base, plant_drawn = self.plant.draw(base, rng)
            if position is None and ("plant_supports" in plant_drawn or "plant_bar_zeta" in plant_drawn):
                raise ValueError(
                    "randomize.plant draws the bar's supports or damping: it needs a tool position (position_range, "
                    "or a reset's position) to take the bar's modes there"
                )
        if position is not None:
            base = bar_at(base, position)
        mech = base.mech
        changes = {}
        factor = {}
        for f in dataclasses.fields(mech):
            if f.name in _SECOND_MODE:
                continue  # drawn with the first mode (below): the stream of draws stays v0's
            factor[f.name] = float(rng.uniform(1 - self.modal_spread, 1 + self.modal_spread))
            changes[f.name] = getattr(mech, f.name) * factor[f.name]
        for name, first in _SECOND_MODE.items():  # the bar's second mode scales with its first
            changes[name] = getattr(mech, name) * factor[first]
        p = base.replace(mech=mech.replace(**changes), cut=base.cut.replace(rpm=rpm))
        limit = float(b_lim(p, rpm, df_hz=0.1))  # 2e-4 relative, 3 ms
        ratio = float(rng.uniform(*self.b_ratio_range))
        b0 = ratio * (limit if self.b_reference is None else float(self.b_reference))
        p = p.replace(cut=p.cut.replace(b0=b0))
        drawn = {"rpm": rpm, "b0": b0, "b_lim": limit, "b_ratio": ratio}
        if position is not None:
            drawn["position"] = position
        drawn.update(plant_drawn)
        if self.null_bias_range != (0.0, 0.0):
            if plant_for(base).valve(base) is None:
                raise ValueError(
                    "randomize.null_bias_range needs the realistic rig (version 1), or another whose valve has an "
                    f"input stage: rig {rig_for(base).name}'s valve is ideal"
                )
            bias = float(rng.uniform(*self.null_bias_range))
            p = p.replace(valve=p.valve.replace(null_bias=bias))
            drawn["null_bias"] = bias
        return p, drawn


@dataclass(frozen=True)
class EnvConfig:
    """Every option of ``lathe_env`` environments (the definitions are on :class:`lathe_env.envs.env.TurningEnv`).

    Invalid values raise ``ValueError`` naming the option. ``action_volts`` is checked against the valve's
    ``u_max`` when the config meets its parameters (:meth:`check_params`).
    """

    #: ``"measured"`` (acceleration and coil current with history) or ``"full"`` (the state)
    obs: ObsMode = "measured"
    #: control steps of the measured history
    history: int = 4
    #: vibration that costs 1 per step in the reward [m]
    d_ref: float = 1e-5
    #: weight of ``(u / u_max)^2`` in the reward
    effort_weight: float = 0.01
    #: vibration that ends an episode [m]
    damage_limit: float = 2.5e-4
    #: what each reset draws (``None``: the fixed condition of ``params``)
    randomize: RandomConditions | None = None
    #: the voltage of action 1.0 [V] (``None``: ``valve.u_max``)
    action_volts: float | None = None
    #: where resets without options start
    start: StartMode = "entry"
    #: the reward kind, one of :data:`lathe_env.envs.task.REWARDS` (``"quadratic"``, ``"log"``)
    reward: RewardKind = "quadratic"
    #: the floor of the log reward
    log_floor: float = 1e-4
    #: rig version (0: the paper's idealised rig, 1: the realistic one); the parameters must be of this version
    version: int = 0
    #: the tool's position along the bar [m from the tailstock end] of resets without a ``position`` option
    #: (``None``: the workpiece of the parameters as given, ``mech.m_w``, ``k_ws``, ``h_ws``)
    position: float | None = None
    #: the tool moves along the bar during the episode at the feed ``cut.a0`` [m/rev] x ``rpm / 60``, toward the
    #: chuck, from the reset's position (``None``: the start of ``params.bar.working_range``); the episode is
    #: truncated at the end of the working range; the workpiece follows in bins of ``traverse_bin``
    traverse: bool = False
    #: the width of the position bins of a traverse [m]: the plant is the bar's at the centre of the bin the tool
    #: is in (a discretisation per bin, cached)
    traverse_bin: float = 1e-3
    #: append the programmed cutting condition to the observation, after the channels above: the spindle speed
    #: [1000 rpm], the width of cut [0.1 mm] and the tool's position along the bar [bar lengths from the tailstock
    #: end]; what the CNC program sets and a gain-scheduled controller (the LQG) is given
    observe_condition: bool = False

    def __post_init__(self) -> None:
        if isinstance(self.version, bool) or self.version not in VERSIONS:
            raise ValueError(f"version must be one of {VERSIONS}, got {self.version!r}")
        object.__setattr__(self, "version", int(self.version))
        if self.obs not in ("measured", "full"):
            raise ValueError(f"obs must be 'measured' or 'full', got {self.obs!r}")
        h = self.history
        if isinstance(h, bool) or not isinstance(h, int | np.integer) or h < 1:
            raise ValueError(f"history must be a whole number >= 1, got {h!r}")
        object.__setattr__(self, "history", int(h))
        for name in ("d_ref", "damage_limit", "log_floor"):
            val = getattr(self, name)
            if not (_real(val) and math.isfinite(val) and val > 0):
                raise ValueError(f"{name} must be finite and > 0, got {val!r}")
            object.__setattr__(self, name, float(val))
        ew = self.effort_weight
        if not (_real(ew) and math.isfinite(ew) and ew >= 0):
            raise ValueError(f"effort_weight must be finite and >= 0, got {ew!r}")
        object.__setattr__(self, "effort_weight", float(ew))
        av = self.action_volts
        if av is not None:
            if not (_real(av) and math.isfinite(av) and av > 0):
                raise ValueError(f"action_volts must be a finite number > 0 or None, got {av!r}")
            object.__setattr__(self, "action_volts", float(av))
        if self.reward not in REWARDS:
            raise ValueError(f"reward must be one of {', '.join(map(repr, REWARDS))}, got {self.reward!r}")
        if self.start not in ("entry", "steady"):
            raise ValueError(f"start must be 'entry' or 'steady', got {self.start!r}")
        pos = self.position
        if pos is not None:
            if not (_real(pos) and math.isfinite(pos) and pos >= 0):
                raise ValueError(
                    f"position must be a finite number >= 0 [m from the tailstock end] or None, got {pos!r}"
                )
            object.__setattr__(self, "position", float(pos))
        if not isinstance(self.traverse, bool | np.bool_):
            raise ValueError(f"traverse must be True or False, got {self.traverse!r}")
        object.__setattr__(self, "traverse", bool(self.traverse))
        if not isinstance(self.observe_condition, bool | np.bool_):
            raise ValueError(f"observe_condition must be True or False, got {self.observe_condition!r}")
        object.__setattr__(self, "observe_condition", bool(self.observe_condition))
        tb = self.traverse_bin
        if not (_real(tb) and math.isfinite(tb) and 1e-6 <= tb <= 0.1):
            raise ValueError(f"traverse_bin must be a number of metres in [1e-6, 0.1], got {tb!r}")
        object.__setattr__(self, "traverse_bin", float(tb))
        if isinstance(self.randomize, Mapping):  # from a hyperparameter file or a JSON record
            fields = {f.name for f in dataclasses.fields(RandomConditions)}
            unknown = sorted(set(self.randomize) - fields)
            if unknown:
                raise ValueError(f"randomize: unknown fields {unknown}; known: {sorted(fields)}")
            rnd = {k: tuple(v) if isinstance(v, list) else v for k, v in self.randomize.items()}
            object.__setattr__(self, "randomize", RandomConditions(**rnd))
        if self.randomize is not None and not isinstance(self.randomize, RandomConditions):
            raise ValueError(
                "randomize must be a RandomConditions, a mapping of its fields or None, got "
                f"{type(self.randomize).__name__}"
            )

    # ------------------------------------------------------------------------------------------ construction
    @classmethod
    def from_kwargs(cls, config: EnvConfig | Mapping[str, Any] | None = None, **options: Any) -> EnvConfig:
        """``config`` (an :class:`EnvConfig`, a mapping of options or ``None``) with ``options`` on top.

        Unknown option names raise ``ValueError`` listing the known ones (a typo must not pass silently).
        """
        if config is None:
            base = cls()
        elif isinstance(config, EnvConfig):
            base = config
        elif isinstance(config, Mapping):
            base = cls.from_dict(config)
        else:
            raise ValueError(f"config must be an EnvConfig, a mapping or None, got {type(config).__name__}")
        return base.replace(**options) if options else base

    def replace(self, **changes: Any) -> Self:
        """A copy with ``changes`` applied (validated again); unknown names raise ``ValueError``."""
        known = {f.name for f in dataclasses.fields(self)}
        unknown = sorted(set(changes) - known)
        if unknown:
            raise ValueError(f"unknown env options {unknown}; known: {sorted(known)}")
        return dataclasses.replace(self, **changes)

    def check_params(self, params: list[TurningParams]) -> None:
        """The checks that need the parameters: their rig version is the config's, ``action_volts <= valve.u_max``
        of every env, and on the realistic rig a history at least as long as the latency (so that the observation
        holds every command not yet applied and the problem stays Markov)."""
        for q in params:
            if not isinstance(q, TurningParams):
                raise ValueError(f"params must be a TurningParams, got {type(q).__name__}")
            if q.version != self.version:
                raise ValueError(
                    f"params are of rig version {q.version} but the env is version {self.version} (pass "
                    f"version={q.version}, or lathe_env.default_params(version={self.version}))"
                )
            rig = rig_for(q)
            if rig.min_history_is_latency and q.sim.latency_steps > self.history:
                raise ValueError(
                    f"history = {self.history} is shorter than sim.latency_steps = {q.sim.latency_steps}: the "
                    "observation must hold every command not yet applied"
                )
            if self.position is not None:
                q.bar.check_position(self.position, "position")
            if self.obs == "full":
                read = {c.a for c in rig.full} | {c.b for c in rig.full}
                unread = [s for s in plant_for(q).state_names if s not in read]
                if unread:
                    raise ValueError(
                        f"obs='full' of rig {rig.name} has no place for the states {unread} of its plant with "
                        f"bar.n_modes = {q.bar.n_modes}: use obs='measured' or a rig that observes them"
                    )
        if self.action_volts is not None:
            u_max = min(q.valve.u_max for q in params)
            if self.action_volts > u_max:
                raise ValueError(f"action_volts must be in (0, valve.u_max = {u_max}] V, got {self.action_volts!r}")

    # ------------------------------------------------------------------------------------------ records
    def to_dict(self) -> dict[str, Any]:
        """Every option as JSON-ready values (``randomize`` as a dict or ``None``): what a model record stores."""
        d = dataclasses.asdict(self)
        if self.randomize is not None:
            d["randomize"] = {k: list(v) if isinstance(v, tuple) else v for k, v in d["randomize"].items()}
        return d

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> EnvConfig:
        """The config of :meth:`to_dict` (or any subset of options: the rest take their defaults)."""
        return cls().replace(**dict(data))  # a randomize mapping becomes RandomConditions in __post_init__

    def to_kwargs(self) -> dict[str, Any]:
        """The options as keyword arguments of ``gym.make`` / ``TurningEnv`` (all of them)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    @property
    def n_signals(self) -> int:
        """Length of the observation without the programmed condition: the measured history or the state."""
        return rig_for(self.version).n_signals(self.obs, self.history)

    @property
    def n_obs(self) -> int:
        """Length of the observation vector (:class:`lathe_env.envs.env.TurningEnv` documents the layouts)."""
        return self.n_signals + (N_CONDITION if self.observe_condition else 0)


def parse_reset_options(
    options: dict[str, Any] | None, default_start: str = "entry"
) -> tuple[StartMode, float, float | None, float | None]:
    """``(start, perturbation, position, at_position)`` from ``reset(options=...)`` (the positions ``None`` when
    not given; at most one of them); unknown keys and bad values raise ``ValueError`` (a position is checked
    against the bar by the env)."""
    options = {} if options is None else options
    known = ("start", "perturbation", "position", "at_position")
    unknown = set(options) - set(known)
    if unknown:
        raise ValueError(f"unknown reset options {sorted(unknown)}; known: {', '.join(map(repr, known))}")
    position, at_position = options.get("position"), options.get("at_position")
    for name, value in (("position", position), ("at_position", at_position)):
        if value is not None and not (_real(value) and math.isfinite(float(value))):
            raise ValueError(f"options[{name!r}] must be a finite number [m from the tailstock end], got {value!r}")
    if position is not None and at_position is not None:
        raise ValueError(
            "options['at_position'] is for fixed parameters that hold the bar's modes there: not with "
            "options['position']"
        )
    start = options.get("start", default_start)
    if start not in ("entry", "steady"):
        raise ValueError(f"options['start'] must be 'entry' or 'steady', got {start!r}")
    raw = options.get("perturbation", 1e-6 if start == "steady" else 0.0)
    if not _real(raw) or not math.isfinite(float(raw)) or abs(float(raw)) > MAX_PERTURBATION:
        raise ValueError(
            f"options['perturbation'] must be a finite number [m] within +-{MAX_PERTURBATION:g}, got {raw!r}"
        )
    return (
        cast(StartMode, start),
        float(raw),
        None if position is None else float(position),
        None if at_position is None else float(at_position),
    )
