"""Robustness and generalisation: the protocol's policy, unchanged, on a wrong plant and on unseen conditions.

Robustness set (:func:`evaluate_robustness`)
--------------------------------------------
A policy is built (tuned, trained) on the nominal machine. Each :class:`PlantVariation` is a plant error applied to
every run's machine *last*, after the bar's modes at the tool's position and the cutting condition
(:meth:`EvalProtocol.conditions`' ``variation``), so the error is not undone by
:func:`lathe_env.workpiece.bar_at`; the widths of cut stay those of the nominal machine (what a machinist
programmes does not know the error). The policy object is passed as it is to every evaluation: it is never
rebuilt or re-tuned on the varied plant.

The fixed set (:data:`ROBUSTNESS_V0`; :data:`ROBUSTNESS_V1` adds the last two):

* ``k_ws``, ``m_w``, ``k_b`` +-20 % (the bar's stiffness to ground, its modal mass at the cut, the holder body's
  stiffness to the bed); the bar's second mode (``mech.k_ws2``, ``m_w2``, realistic rig at a position) scales
  with its first, as :class:`lathe_env.envs.config.RandomConditions` scales it; the dampings stay as they are;
* the servovalve's bandwidth ``valve.omega_n`` -30 %;
* one more control period of latency (``sim.latency_steps`` + 1: v0 0 -> 1, v1 1 -> 2);
* all three sensor noises x3 (``sensor.acc_noise``, ``current_noise``, ``stroke_noise``);
* realistic rig only: the valve's threshold and hysteresis at the datasheet maxima (0.5 % and 3 % of rated
  current, Moog 760-class catalogue; v1's nominal values are 0.2 % and 2 %);
* realistic rig only: a null bias drawn uniform in +-2 % of rated current (the catalogue's null shift) for each
  run, from the run's seed and its condition (:meth:`PlantVariation.draw`): deterministic, the same for every
  policy, different from run to run.

Held-out grid (:func:`held_out_protocol`)
-----------------------------------------
Speeds and widths of cut that no tuner or trainer sees, seeds and positions other than the protocol's
(:data:`HELD_OUT_RPM`, :data:`HELD_OUT_B_RATIOS`, :data:`HELD_OUT_SEEDS`, :data:`HELD_OUT_POSITIONS_V1`; training
code can assert it never uses them).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lathe_env.envs.config import EnvConfig
from lathe_env.evaluation.protocol import EvalProtocol, default_protocol
from lathe_env.evaluation.rollout import Policy, policy_env_config
from lathe_env.evaluation.scoring import EvalResult, evaluate
from lathe_env.params import VERSIONS, TurningParams, default_params
from lathe_env.plant.rigs import rig_for

__all__ = [
    "HELD_OUT_B_RATIOS",
    "HELD_OUT_POSITIONS_V1",
    "HELD_OUT_RPM",
    "HELD_OUT_SEEDS",
    "ROBUSTNESS_V0",
    "ROBUSTNESS_V1",
    "PlantVariation",
    "RobustnessResult",
    "evaluate_robustness",
    "held_out_protocol",
    "robustness_variations",
]

#: The parameter groups a variation may change (``"group.field"`` paths), those of :class:`TurningParams`.
_GROUPS = ("mech", "valve", "hydraulic", "cut", "sensor", "sim", "bar")


def _check_path(variation: str, path: str) -> None:
    """``ValueError`` unless ``path`` is ``"group.field"`` of a numeric field of :class:`TurningParams`."""
    group, _, name = path.partition(".")
    if group not in _GROUPS:
        raise ValueError(f"PlantVariation {variation!r}: {path!r} must be 'group.field' with group one of {_GROUPS}")
    fields = {f.name: f for f in dataclasses.fields(type(getattr(TurningParams(), group)))}
    if name not in fields or fields[name].metadata.get("check") == "choice":
        raise ValueError(f"PlantVariation {variation!r}: {path!r} is not a numeric field of TurningParams.{group}")


def _get(params: TurningParams, path: str) -> float:
    """The value of the ``"group.field"`` path of ``params``."""
    group, _, name = path.partition(".")
    return float(getattr(getattr(params, group), name))


def _condition_key(params: TurningParams) -> int:
    """A stable 128-bit hash of a run's cutting condition: speed, width of cut and the workpiece at the cut (its
    modal masses and stiffnesses, which stand for the tool's position: a variation sees the machine, not the
    position). Rounded to 9 significant digits, so the last-bit differences of a floor or a bar reduction computed
    on another CPU do not change it."""
    c, m = params.cut, params.mech
    text = "|".join(f"{x:.9g}" for x in (c.rpm, c.b0, m.m_w, m.k_ws, m.m_w2, m.k_ws2))
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:16], "little")


@dataclass(frozen=True)
class PlantVariation:
    """One plant error of the robustness set, applied to a run's machine by :meth:`apply`.

    Fields are named by ``"group.field"`` paths of :class:`~lathe_env.params.TurningParams` (``"mech.k_ws"``),
    each changed by one rule: ``scale`` multiplies it by a factor, ``shift`` adds a step to it (in the field's
    unit), ``assign`` sets it (in the field's unit), ``draw_uniform`` sets it to a value drawn uniform in
    ``[lo, hi]`` (in the field's unit) per run (:meth:`draw`). ``versions``: the rig versions the variation exists
    on (``(1,)``: the realistic rig's valve nonidealities). Everything else of the machine is left as it is; the
    changed machine is validated again (``ValueError`` naming the field when a change leaves its range).
    """

    #: short, table-friendly name, e.g. ``"k_ws +20 %"``
    name: str
    #: what it changes and why, with units
    description: str
    #: ``(path, factor)``: the field multiplied by ``factor`` [1]
    scale: tuple[tuple[str, float], ...] = ()
    #: ``(path, step)``: ``step`` added to the field [its unit]
    shift: tuple[tuple[str, float], ...] = ()
    #: ``(path, value)``: the field set to ``value`` [its unit]
    assign: tuple[tuple[str, float], ...] = ()
    #: ``(path, lo, hi)``: the field drawn uniform in ``[lo, hi]`` [its unit] per run
    draw_uniform: tuple[tuple[str, float, float], ...] = ()
    #: the rig versions it exists on
    versions: tuple[int, ...] = VERSIONS

    def __post_init__(self) -> None:
        if not (isinstance(self.name, str) and self.name.strip()):
            raise ValueError(f"PlantVariation.name must be a non-empty string, got {self.name!r}")
        versions = tuple(self.versions)
        if not versions or any(isinstance(v, bool) or v not in VERSIONS for v in versions):
            raise ValueError(
                f"PlantVariation {self.name!r}: versions must be a non-empty subset of the rig versions {VERSIONS}, "
                f"got {self.versions!r}"
            )
        object.__setattr__(self, "versions", versions)
        seen: set[str] = set()
        for rule in ("scale", "shift", "assign"):
            pairs = tuple((str(path), float(value)) for path, value in getattr(self, rule))
            for path, value in pairs:
                _check_path(self.name, path)
                if not math.isfinite(value):
                    raise ValueError(f"PlantVariation {self.name!r}: {rule} of {path!r} must be finite, got {value!r}")
                self._once(path, seen)
            object.__setattr__(self, rule, pairs)
        draws = tuple((str(path), float(lo), float(hi)) for path, lo, hi in self.draw_uniform)
        for path, lo, hi in draws:
            _check_path(self.name, path)
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
                raise ValueError(
                    f"PlantVariation {self.name!r}: draw of {path!r} needs finite lo <= hi, got {lo}, {hi}"
                )
            self._once(path, seen)
        object.__setattr__(self, "draw_uniform", draws)
        if not seen:
            raise ValueError(f"PlantVariation {self.name!r} changes nothing")

    def _once(self, path: str, seen: set[str]) -> None:
        if path in seen:
            raise ValueError(f"PlantVariation {self.name!r} changes {path!r} twice (one rule per field)")
        seen.add(path)

    @property
    def fields(self) -> tuple[str, ...]:
        """The ``"group.field"`` paths this variation changes, in rule order."""
        rules = (*self.scale, *self.shift, *self.assign)
        return tuple(path for path, _ in rules) + tuple(path for path, _, _ in self.draw_uniform)

    @property
    def drawn(self) -> bool:
        """Whether it draws values per run (then the run's seed matters)."""
        return bool(self.draw_uniform)

    def draw(self, params: TurningParams, seed: int) -> dict[str, float]:
        """The values drawn for one run, ``{path: value}`` (empty when nothing is drawn).

        The generator is ``numpy.random.default_rng`` seeded by the run's ``seed`` (an int >= 0) and a stable
        hash of the run's condition (speed, width of cut, the workpiece at the cut: :func:`_condition_key`) and of
        the drawn paths: deterministic, the same for every policy, different from condition to condition and
        from seed to seed."""
        if not self.draw_uniform:
            return {}
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
            raise ValueError(f"PlantVariation {self.name!r}: seed must be an int >= 0, got {seed!r}")
        paths = "|".join(path for path, _, _ in self.draw_uniform).encode()
        salt = int.from_bytes(hashlib.sha256(paths).digest()[:8], "little")
        rng = np.random.default_rng([int(seed), _condition_key(params), salt])
        return {path: float(rng.uniform(lo, hi)) for path, lo, hi in self.draw_uniform}

    def apply(self, params: TurningParams, seed: int = 0) -> TurningParams:
        """``params`` with this plant error (``seed``: the run's seed, used by drawn variations only).

        ``ValueError`` when ``params`` is of a rig version the variation does not exist on."""
        if params.version not in self.versions:
            raise ValueError(
                f"PlantVariation {self.name!r} exists on rig version(s) {self.versions} only, got parameters of "
                f"version {params.version!r}"
            )
        values = {path: _get(params, path) * factor for path, factor in self.scale}
        values.update({path: _get(params, path) + step for path, step in self.shift})
        values.update(dict(self.assign))
        values.update(self.draw(params, seed))
        by_group: dict[str, dict[str, float]] = {}
        for path, value in values.items():
            group, _, name = path.partition(".")
            by_group.setdefault(group, {})[name] = value
        return params.replace(**{g: getattr(params, g).replace(**kw) for g, kw in by_group.items()})

    def for_seed(self, seed: int = 0) -> Callable[[TurningParams], TurningParams]:
        """:meth:`apply` with a fixed ``seed``: the ``variation`` of :func:`~lathe_env.evaluation.evaluate`."""
        return functools.partial(self.apply, seed=seed)


def _scaled(name: str, what: str, paths: tuple[str, ...], factor: float, note: str = "") -> PlantVariation:
    pct = round((factor - 1.0) * 100)
    desc = f"{what} x{factor:g} ({pct:+d} %){note}"
    return PlantVariation(name=name, description=desc, scale=tuple((p, factor) for p in paths))


_SECOND = "; the bar's second mode at the cut (v1) with it"
#: The robustness set of the paper's rig (module docstring): 9 plant errors.
ROBUSTNESS_V0: tuple[PlantVariation, ...] = (
    _scaled("k_ws +20 %", "bar stiffness to ground mech.k_ws [N/m]", ("mech.k_ws", "mech.k_ws2"), 1.2, _SECOND),
    _scaled("k_ws -20 %", "bar stiffness to ground mech.k_ws [N/m]", ("mech.k_ws", "mech.k_ws2"), 0.8, _SECOND),
    _scaled("m_w +20 %", "workpiece modal mass at the cut mech.m_w [kg]", ("mech.m_w", "mech.m_w2"), 1.2, _SECOND),
    _scaled("m_w -20 %", "workpiece modal mass at the cut mech.m_w [kg]", ("mech.m_w", "mech.m_w2"), 0.8, _SECOND),
    _scaled("k_b +20 %", "holder body stiffness to the bed mech.k_b [N/m]", ("mech.k_b",), 1.2),
    _scaled("k_b -20 %", "holder body stiffness to the bed mech.k_b [N/m]", ("mech.k_b",), 0.8),
    _scaled(
        "valve bandwidth -30 %", "servovalve spool natural frequency valve.omega_n [rad/s]", ("valve.omega_n",), 0.7
    ),
    PlantVariation(
        name="latency +1 step",
        description="one more control period (0.5 ms at 2 kHz) between measurement and actuation, sim.latency_steps",
        shift=(("sim.latency_steps", 1.0),),
    ),
    _scaled(
        "sensor noise x3",
        "sensor noise sensor.acc_noise [m/s^2], current_noise [A], stroke_noise [m]",
        ("sensor.acc_noise", "sensor.current_noise", "sensor.stroke_noise"),
        3.0,
    ),
)
#: The realistic rig's robustness set: :data:`ROBUSTNESS_V0` and the valve's nonidealities, 11 plant errors.
ROBUSTNESS_V1: tuple[PlantVariation, ...] = (
    *ROBUSTNESS_V0,
    PlantVariation(
        name="valve at datasheet max",
        description="servovalve threshold 0.5 % and hysteresis 3 % of rated current (valve.threshold, "
        "valve.hysteresis: the Moog 760-class catalogue's maxima; nominal v1 0.2 %, 2 %)",
        assign=(("valve.threshold", 0.005), ("valve.hysteresis", 0.03)),
        versions=(1, 2),
    ),
    PlantVariation(
        name="null bias +-2 %",
        description="servovalve null shift valve.null_bias drawn uniform in +-2 % of rated current per run (the "
        "Moog 760-class catalogue's null shift), from the run's seed and condition",
        draw_uniform=(("valve.null_bias", -0.02, 0.02),),
        versions=(1, 2),
    ),
)


def robustness_variations(version: int = 0) -> tuple[PlantVariation, ...]:
    """The robustness set of rig ``version``: :data:`ROBUSTNESS_V0` (0) or :data:`ROBUSTNESS_V1` (1, and 2: the
    same machine)."""
    if isinstance(version, bool) or version not in VERSIONS:
        raise ValueError(f"version must be one of {VERSIONS}, got {version!r}")
    return {0: ROBUSTNESS_V0, 1: ROBUSTNESS_V1, 2: ROBUSTNESS_V1}[version]  # the set registered for each rig


# ------------------------------------------------------------------------------------------------------ results
@dataclass
class RobustnessResult:
    """The per-variation results of one policy (:func:`evaluate_robustness`).

    ``results``: one :class:`EvalResult` per variation, by name, in the order run (each run's dict carries the
    ``variation`` name and, for a drawn variation, the drawn values by path, e.g. ``"valve.null_bias"``);
    ``nominal``: the same protocol on the nominal machine (``None`` if not run)."""

    name: str
    results: dict[str, EvalResult] = field(default_factory=dict)
    nominal: EvalResult | None = None
    variations: tuple[PlantVariation, ...] = ()

    @staticmethod
    def _row(variation: str, result: EvalResult, nominal_rms: float) -> dict[str, Any]:
        s = result.summary()
        return {
            "variation": variation,
            "rms_um_mean": s["rms_um_mean"],
            "no_chatter_frac": s["no_chatter_frac"],
            "u_rms_V_mean": s["u_rms_V_mean"],
            "n_runs": int(s["n_runs"]),
            "rms_vs_nominal": s["rms_um_mean"] / nominal_rms if nominal_rms > 0 else float("nan"),
        }

    def rows(self) -> list[dict[str, Any]]:
        """One row per variation: ``variation`` (name), ``rms_um_mean`` [um], ``no_chatter_frac``,
        ``u_rms_V_mean`` [V], ``n_runs`` and ``rms_vs_nominal`` (mean RMS over the nominal's; NaN without it)."""
        ref = float("nan") if self.nominal is None else self.nominal.summary()["rms_um_mean"]
        return [self._row(v, r, ref) for v, r in self.results.items()]

    @property
    def worst(self) -> dict[str, Any]:
        """The worst variations: ``rms_variation`` with the highest mean RMS (``rms_um_mean`` [um]) and
        ``chatter_variation`` with the lowest chatter-free fraction (``no_chatter_frac``; ties: the one of them
        with the highest mean RMS)."""
        rows = self.rows()
        if not rows:
            raise ValueError("RobustnessResult has no variations")
        by_rms = max(rows, key=lambda r: r["rms_um_mean"])
        by_chatter = min(rows, key=lambda r: (r["no_chatter_frac"], -r["rms_um_mean"]))
        return {
            "rms_variation": by_rms["variation"],
            "rms_um_mean": by_rms["rms_um_mean"],
            "chatter_variation": by_chatter["variation"],
            "no_chatter_frac": by_chatter["no_chatter_frac"],
        }

    @property
    def mean(self) -> dict[str, float]:
        """The mean over the variations (nominal excluded) of ``rms_um_mean`` [um], ``no_chatter_frac`` and
        ``u_rms_V_mean`` [V]."""
        rows = self.rows()
        if not rows:
            raise ValueError("RobustnessResult has no variations")
        keys = ("rms_um_mean", "no_chatter_frac", "u_rms_V_mean")
        return {k: float(np.mean([r[k] for r in rows])) for k in keys}

    def summary(self) -> dict[str, Any]:
        """``rows`` (:meth:`rows`), ``worst``, ``mean`` and ``nominal`` (the nominal machine's row, or ``None``)."""
        nominal = None if self.nominal is None else self._row("nominal", self.nominal, float("nan"))
        if nominal is not None:
            nominal["rms_vs_nominal"] = 1.0
        return {"rows": self.rows(), "worst": self.worst, "mean": self.mean, "nominal": nominal}


def _recording(
    variation: PlantVariation, seed: int, sink: list[dict[str, float]]
) -> Callable[[TurningParams], TurningParams]:
    """:meth:`PlantVariation.apply` at ``seed`` that appends each call's drawn values to ``sink``."""

    def vary(params: TurningParams) -> TurningParams:
        sink.append(variation.draw(params, seed))
        return variation.apply(params, seed)

    return vary


def _evaluate_variation(
    policy: Policy,
    proto: EvalProtocol,
    variation: PlantVariation,
    base: TurningParams,
    name: str,
    env_kwargs: EnvConfig | Mapping[str, Any] | None,
    progress: bool,
) -> EvalResult:
    """One variation on every run of ``proto``. A drawn variation is evaluated seed by seed (``evaluate``'s
    ``variation`` sees a run's machine, not its seed; a run's record does not depend on its batch,
    :func:`~lathe_env.evaluation.run_lockstep`), its runs put back in the protocol's order."""
    label = f"{name} [{variation.name}]"
    if not variation.drawn:
        res = evaluate(
            policy,
            proto,
            params=base,
            name=name,
            progress=progress,
            env_kwargs=env_kwargs,
            variation=variation.for_seed(),
        )
        return EvalResult(name=name, runs=[{"variation": variation.name, **r} for r in res.runs])
    per_seed: list[list[dict[str, Any]]] = []
    for seed in proto.seeds:
        drawn: list[dict[str, float]] = []
        sub = dataclasses.replace(proto, seeds=(seed,))
        res = evaluate(
            policy,
            sub,
            params=base,
            name=name,
            progress=progress,
            env_kwargs=env_kwargs,
            variation=_recording(variation, seed, drawn),
        )
        if len(drawn) != len(res.runs):  # one call per (position, speed, width) of a one-seed grid
            raise RuntimeError(f"{label}: {len(drawn)} draws for {len(res.runs)} runs")
        per_seed.append([{"variation": variation.name, **r, **d} for r, d in zip(res.runs, drawn, strict=True)])
    # conditions() lists a condition's seeds innermost: the i-th run of every one-seed grid, seed by seed
    return EvalResult(name=name, runs=[run for group in zip(*per_seed, strict=True) for run in group])


def evaluate_robustness(
    policy: Policy,
    protocol: EvalProtocol | None = None,
    *,
    variations: Iterable[PlantVariation] | None = None,
    params: TurningParams | None = None,
    name: str = "policy",
    env_kwargs: EnvConfig | Mapping[str, Any] | None = None,
    progress: bool = False,
    nominal: bool = True,
) -> RobustnessResult:
    """Score ``policy``, unchanged, on ``protocol`` once per plant variation (and once on the nominal machine).

    ``protocol``: default ``default_protocol(version)`` of the parameters' rig version (without ``params``, of the
    env options' version; a smaller grid or a shorter episode: pass your own :class:`EvalProtocol`); ``params``:
    the nominal machine (default ``default_params(protocol.version)``); ``variations``: default
    :func:`robustness_variations` of that version. ``nominal=False`` skips the nominal run (then
    ``rms_vs_nominal`` is NaN). Deterministic. ``env_kwargs`` default to the policy's own env options (its
    ``env_kwargs``); a caller's other value of one of them is a ``ValueError``
    (:func:`~lathe_env.evaluation.rollout.policy_env_config`).

    ``ValueError`` when a variation does not exist on the rig version of ``params`` or two share a name."""
    cfg = policy_env_config(policy, env_kwargs, "evaluate_robustness")
    if params is None:
        proto = default_protocol(cfg.version) if protocol is None else protocol
        base = default_params(proto.version)
    else:
        base = params
        proto = default_protocol(params.version) if protocol is None else protocol
    cfg = policy_env_config(policy, cfg, "evaluate_robustness", base.version)
    chosen = robustness_variations(base.version) if variations is None else tuple(variations)
    if not chosen:
        raise ValueError("variations must not be empty")
    names = [v.name for v in chosen]
    if len(set(names)) != len(names):
        raise ValueError(f"variation names must be unique, got {names}")
    foreign = [v.name for v in chosen if base.version not in v.versions]
    if foreign:
        raise ValueError(f"variations {foreign} do not exist on rig version {base.version}")
    nom = None
    if nominal:
        nom = evaluate(policy, proto, params=base, name=name, progress=progress, env_kwargs=cfg)
        nom = EvalResult(name=name, runs=[{"variation": "nominal", **r} for r in nom.runs])
    results = {v.name: _evaluate_variation(policy, proto, v, base, name, cfg, progress) for v in chosen}
    return RobustnessResult(name=name, results=results, nominal=nom, variations=chosen)


# ------------------------------------------------------------------------------------------------ held-out grid
#: Held-out spindle speeds [1/min], outside the 1200-2000 rpm that training (``RandomConditions.rpm_range``), the
#: PID tuners (``agents.pid.GAIN_RPM``), training's model selection (``agents.training.HELD_OUT``: 1300, 1700,
#: 1900) and the protocol (1200..2000 step 200) use, on both sides: cutting speeds 126-314 m/min at D = 40 mm,
#: both still carbide on steel. On v0's passive machine 1000 and 2300 rpm lie near lobe troughs (b_lim 0.163,
#: 0.165 mm), 1100 and 2100 rpm on lobe peaks (0.398, 0.630 mm), 2500 rpm between (0.225 mm).
HELD_OUT_RPM: tuple[float, ...] = (1000.0, 1100.0, 2100.0, 2300.0, 2500.0)
#: Held-out widths of cut, multiples of the held-out grid's own passive floor: none on the protocol's grid (0.7,
#: 1.2, 1.6, 2.0) nor on training's model-selection grid (0.9, 1.4, 1.8); 0.8 is passive-stable at every speed
#: (below the floor), 2.4 beyond the 2.0 x b_lim that training draws at the speeds where the floor is reached.
HELD_OUT_B_RATIOS: tuple[float, ...] = (0.8, 1.5, 1.9, 2.4)
#: Held-out seeds (sensor noise): not the protocol's (0, 1, 2) nor training's model selection's (101).
HELD_OUT_SEEDS: tuple[int, ...] = (10, 11, 12)
#: Held-out tool positions of the realistic rig [m from the tailstock end], between the protocol's (0.1, 0.5,
#: 0.8) and inside the bar's working range (0.05-0.95 m).
HELD_OUT_POSITIONS_V1: tuple[float, ...] = (0.3, 0.65)


def held_out_protocol(version: int = 0, *, episode_s: float = 3.0) -> EvalProtocol:
    """The held-out grid of rig ``version``: :data:`HELD_OUT_RPM` x :data:`HELD_OUT_B_RATIOS` x
    :data:`HELD_OUT_SEEDS` (60 runs), on the realistic rig (``version=1``) at each of
    :data:`HELD_OUT_POSITIONS_V1` too (120 runs); ``episode_s`` [s] from tool entry, as the protocol.

    Why each is held out:

    * speeds: outside the 1200-2000 rpm that every tuner and trainer sees (training draws rpm uniform in
      1200-2000, the PID tuners' stability gain is the minimum over 1200-2000 rpm, training's model selection
      runs 1300, 1700, 1900 rpm), below and above it: the policy meets lobes (a regenerative delay of 24-60 ms)
      that it was not fitted on;
    * widths of cut: ``b0 = ratio x b_floor`` with ``b_floor`` the smallest passive limit over *this* grid's own
      speed range, 1000-2500 rpm (:meth:`EvalProtocol.floor`; 0.1491 mm on v0, reached at 2358 rpm, about the
      protocol's 0.1491 mm over 1200-2000 rpm; 0.1496 mm on v1 over 0.3 and 0.65 m, the protocol's 0.1501 mm).
      The ratios are on neither the protocol's nor the model selection's grid; relative to each run's own
      passive limit (``b0 / b_lim``) the widest reaches 2.2 at 1000 and 2300 rpm (v0; 2.4 on v1 at 0.3 m),
      beyond the 0.5-2.0 x b_lim that training draws (``RandomConditions.b_ratio_range``);
    * seeds: other sensor noise than the protocol's and the model selection's;
    * positions (v1): off the protocol's grid. Training on ``TurningRandom-v1`` draws the position uniform over
      the whole working range, so no position is unseen by training; these are held out from the protocol
      (and from anything tuned on its grid) only.

    ``ValueError`` for an unknown ``version``."""
    if isinstance(version, bool) or version not in VERSIONS:
        raise ValueError(f"version must be one of {VERSIONS}, got {version!r}")
    return EvalProtocol(
        rpm_grid=HELD_OUT_RPM,
        b_ratios=HELD_OUT_B_RATIOS,
        seeds=HELD_OUT_SEEDS,
        episode_s=episode_s,
        version=version,
        positions=HELD_OUT_POSITIONS_V1 if rig_for(version).along_bar else (),
    )
