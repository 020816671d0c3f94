"""The machinist's benchmark: how much metal per minute a holder lets you remove over the whole bar, against
choosing the spindle speed.

A machinist's first remedy for chatter is the speed: read the stability lobes and run where the bar holds the
deepest cut. This benchmark asks what an active holder adds to that, on v2 (the cutting process as it is: force
noise, Kienzle law, hardness along the bar):

* **The productivity curve** of each policy: at every speed of a grid over the machine's range, the deepest
  depth of cut at which a whole pass (tool entry to the end of the working length, real feed, process noise on)
  does not chatter (:func:`~lathe_env.evaluation.productivity.pass_limits`), and the removal rate it allows,
  ``MRR = pi D n a0 b0`` (:func:`~lathe_env.evaluation.productivity.material_removal_rate`). The grid is refined
  around each policy's best speed (the lobes' peaks are 50 rpm wide), and the policy's best speed and MRR read off.
* **Speed selection** (a practical baseline): the passive holder at the speed the *nominal* analytic lobes
  recommend for the whole bar (:func:`lobe_speed`), scored by simulation on the true plant, where the lobes may
  have moved.
* **Held-out plants** (:func:`held_out_plants`): bar supports, cutting coefficient, dampings, valve bandwidth
  changed, none of them in any tuning or training set. Each policy is scored at the speed it was given on the
  nominal plant (what a user who read the nominal benchmark would programme); a practical policy is the same
  object on every plant, an oracle one is designed again on each (``Entry.make``).
* **Do no harm**: on every plant, at the speed a policy runs, a pass at the passive holder's own pass limit there
  (a depth it cuts clean): a policy that chatters there harms.
* **The surface at a common depth**: every policy cuts ``common_fraction`` (0.8) of the speed-selection limit at the
  lobe speed; roundness, Ra and the coil current of that pass.

The chatter rule is ``chatter_um = 5`` um of window RMS: above the forced vibration the 5 % force noise causes at
stable depths (about 2.5 um RMS per mm of depth at mid-span, so up to 1.2 um at the deepest stable cuts here) and
below chatter's growth, so the limit is the stability limit and the passive holder's matches the analytic whole-bar
limit (``tests/evaluation/test_machinist.py``); what the noise does to the part is the surface columns' job.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from lathe_env.analysis.along_bar import lobes_along_bar
from lathe_env.envs.plant_spread import scale_material
from lathe_env.evaluation.bar_pass import PassResult, simulate_passes
from lathe_env.evaluation.parallel_search import pass_limits_parallel
from lathe_env.evaluation.productivity import PassLimit, _is_clean
from lathe_env.evaluation.rollout import Policy
from lathe_env.params import TurningParams

__all__ = [
    "Entry",
    "MachinistConfig",
    "MachinistResult",
    "PolicyScore",
    "held_out_mrr",
    "held_out_plants",
    "lobe_speed",
    "machinist_score",
    "mrr_gain",
    "whole_bar_limit",
]

#: The chatter rule of the benchmark [um of window RMS] (module docstring).
CHATTER_UM = 5.0


def held_out_plants(p: TurningParams) -> dict[str, TurningParams]:
    """The plants the benchmark scores on besides the nominal ``p``: what a controller designed on the nominal
    model does not know, each off by as much as a shop's knowledge of its machine is (and outside every range of
    :data:`lathe_env.envs.plant_spread.ROBUST_V2`, which learned controllers train on).

    * ``pinned-pinned``: the bar between centres instead of in the chuck (its mode 40 % lower at the same mass);
    * ``kc1.1 +20 %`` / ``kc1.1 -20 %``: a harder or softer batch of material (the cutting force and its tangent);
    * ``bar zeta -50 %``: the bar's modal damping halved (0.75 % instead of 1.5 %);
    * ``holder damping -50 %``: the holder body's and the jaws' dampings ``h_b``, ``h_w`` halved;
    * ``valve omega_n -30 %``: a slower servovalve (105 Hz instead of 150 Hz).
    """
    m, v = p.mech, p.valve
    return {
        "pinned-pinned": p.replace(bar=p.bar.replace(supports="pinned-pinned")),
        "kc1.1 +20 %": scale_material(p, 1.2),
        "kc1.1 -20 %": scale_material(p, 0.8),
        "bar zeta -50 %": p.replace(bar=p.bar.replace(zeta=0.5 * p.bar.zeta)),
        "holder damping -50 %": p.replace(mech=m.replace(h_b=0.5 * m.h_b, h_w=0.5 * m.h_w)),
        "valve omega_n -30 %": p.replace(valve=v.replace(omega_n=0.7 * v.omega_n)),
    }


def whole_bar_limit(p: TurningParams, speeds: Sequence[float], positions: int = 41) -> NDArray[np.float64]:
    """The passive holder's analytic whole-bar limit [m] on ``p`` at each of ``speeds`` [1/min]: the smallest
    over ``positions`` along the working length (:func:`~lathe_env.analysis.along_bar.lobes_along_bar`)."""
    x0, x1 = p.bar.working_range
    return np.asarray(lobes_along_bar(p, np.linspace(x0, x1, positions), list(speeds)).whole_bar, dtype=float)


def _best(speeds: Sequence[float], whole: NDArray[np.float64]) -> tuple[float, float]:
    """The speed of the largest removal rate ``n b`` and its limit."""
    grid = np.asarray(speeds, dtype=float)
    k = int(np.argmax(grid * whole))
    return float(grid[k]), float(whole[k])


def lobe_speed(p: TurningParams, speeds: Sequence[float], positions: int = 41) -> tuple[float, float]:
    """The speed of ``speeds`` [1/min] where the analytic whole-bar limit of the passive holder on ``p`` removes
    the most metal, and that limit [m]: what a machinist reads off the lobes (``positions`` along the working
    length, :func:`whole_bar_limit`)."""
    return _best(speeds, whole_bar_limit(p, speeds, positions))


@dataclass(frozen=True)
class Entry:
    """A policy of the benchmark: its name, ``kind`` (``"passive"``, ``"practical"``: designed on the nominal
    model, or ``"oracle"``: designed on the plant it runs on) and ``make(plant)``, the policy for a plant
    (a practical policy returns the same object for every plant). ``nominal_as``: the name of an entry that is
    the same controller on the nominal plant (an oracle designed on it is the practical design there), whose
    nominal results it takes instead of simulating them again. ``reach``: how far above the passive holder's
    analytic limit its first bracket on the nominal plant reaches (x 1.2; default 1 for the passive holder,
    :data:`ACTIVE_REACH` for the others): a bracket too short costs passes (the search walks), never the result."""

    name: str
    kind: str
    make: Callable[[TurningParams], Policy]
    nominal_as: str = ""
    reach: float | None = None

    def __post_init__(self) -> None:
        if self.reach is not None and not (isinstance(self.reach, int | float) and math.isfinite(self.reach)
                                           and self.reach >= 1.0):  # fmt: skip
            raise ValueError(f"Entry {self.name!r}: reach must be a number >= 1, got {self.reach!r}")


@dataclass(frozen=True)
class MachinistConfig:
    """What the benchmark simulates (:func:`machinist_score`)."""

    #: the coarse speed grid [1/min] (the machine's range) and the refinement steps around the best speed
    speeds: tuple[float, ...] = tuple(float(r) for r in range(1000, 2501, 100))
    refine: tuple[float, ...] = (50.0, 25.0)
    #: the speed the part is programmed at [1/min] (v2's default)
    programmed_rpm: float = 1500.0
    #: the lobe chart's speed grid step [1/min] for speed selection
    lobe_step: float = 10.0
    #: the held-out plants scored (names of :func:`held_out_plants`; empty: none)
    plants: tuple[str, ...] = ()
    #: the bisection's relative tolerance, the cutting time of each segment of a pass [s] (10 s: 25 mm at 1500 rpm,
    #: 36 segments on the whole bar; 54 at 1000 rpm, 22 at 2500) or, with ``segment_s = None``, the segments of
    #: every pass, the workpiece's bins [m], the chatter rule [um of window RMS], the common depth as a fraction
    #: of the speed-selection limit, the seed of every pass's noise
    rtol: float = 2e-2
    segment_s: float | None = 10.0
    segments: int = 36
    traverse_bin: float = 5e-3
    chatter_um: float = CHATTER_UM
    common_fraction: float = 0.8
    seed: int = 0
    #: processes the searches of a stage are dealt to (:mod:`lathe_env.evaluation.parallel_search`: the same
    #: results; 1: all in this process)
    workers: int = 2

    def __post_init__(self) -> None:
        grid = np.asarray(self.speeds, dtype=float)
        if grid.ndim != 1 or grid.size == 0 or not np.all(np.isfinite(grid) & (grid > 0)):
            raise ValueError(f"MachinistConfig.speeds must be speeds > 0 [1/min], got {self.speeds!r}")
        for name in ("programmed_rpm", "lobe_step", "rtol", "traverse_bin", "chatter_um", "common_fraction"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ValueError(f"MachinistConfig.{name} must be a finite number > 0, got {v!r}")
        if not all(isinstance(r, int | float) and math.isfinite(r) and r > 0 for r in self.refine):
            raise ValueError(f"MachinistConfig.refine must be steps > 0 [1/min], got {self.refine!r}")
        if self.segment_s is not None and not (
            isinstance(self.segment_s, int | float) and math.isfinite(self.segment_s) and self.segment_s > 0
        ):
            raise ValueError(f"MachinistConfig.segment_s must be a duration > 0 [s] or None, got {self.segment_s!r}")
        if isinstance(self.segments, bool) or not isinstance(self.segments, int) or self.segments < 1:
            raise ValueError(f"MachinistConfig.segments must be a whole number >= 1, got {self.segments!r}")
        if isinstance(self.workers, bool) or not isinstance(self.workers, int) or self.workers < 1:
            raise ValueError(f"MachinistConfig.workers must be a whole number >= 1, got {self.workers!r}")

    @classmethod
    def full(cls, p: TurningParams) -> MachinistConfig:
        """Every held-out plant, the whole grid."""
        return cls(plants=tuple(held_out_plants(p)))

    @classmethod
    def quick(cls, p: TurningParams) -> MachinistConfig:
        """The programmed speed and the nominal lobes' peak, no refinement, one held-out plant: for the demo."""
        return cls(speeds=(1500.0, 2050.0), refine=(), plants=("pinned-pinned",))


@dataclass
class PolicyScore:
    """One policy's results (:func:`machinist_score`)."""

    name: str
    kind: str
    #: the pass limit at each simulated speed of the nominal plant, in order of speed
    curve: list[PassLimit]
    #: the speed the policy is scored at on the held-out plants [1/min] (its best, or the lobe speed)
    chosen_rpm: float
    #: on each held-out plant at ``chosen_rpm``
    held_out: dict[str, PassLimit] = field(default_factory=dict)
    #: the plants (``"nominal"`` and the held-out names) where it chatters at the passive holder's clean limit
    harm: list[str] = field(default_factory=list)
    #: the pass at the common depth (surface and coil current)
    common: PassResult | None = None

    def at(self, rpm: float) -> PassLimit:
        """The limit at ``rpm`` (a simulated speed)."""
        return next(lim for lim in self.curve if abs(lim.rpm - rpm) < 1e-6)

    @property
    def best(self) -> PassLimit:
        """The simulated speed of the largest removal rate."""
        return max(self.curve, key=lambda lim: lim.mrr)


@dataclass
class MachinistResult:
    """Everything :func:`machinist_score` measured."""

    config: MachinistConfig
    params: TurningParams
    lobe_rpm: float
    lobe_b_lim: float
    common_b0: float
    scores: dict[str, PolicyScore]
    #: the passive holder's limit on each plant at each speed some policy runs there: (plant, rpm) -> PassLimit
    passive_at: dict[tuple[str, float], PassLimit]
    wall_s: float = 0.0


#: How far above the passive holder's limit an active holder's first bracket reaches (x 1.2): the analytic
#: whole-bar limits of the PID and the scheduled LQG are 1-4 x the passive one over the speed grid (v1's bar map),
#: so one bracket holds them and no search walks.
ACTIVE_REACH = 4.0
#: The first bracket of an active holder on a held-out plant: ``[0.67, 1.44] x`` its nominal limit at that speed
#: times the ratio of the passive holder's analytic whole-bar limits on that plant and on the nominal one (the
#: plants lower the limit more often than they raise it); beside the best speed the same, times the best limit.
#: The passive holder's is its analytic whole-bar limit on that plant, as on the nominal plant.
HELD_OUT_GUESS, HELD_OUT_REACH = 0.8, 1.5


def _search(
    conds: Sequence[tuple[Policy, TurningParams, float, float, float]], cfg: MachinistConfig, on_round: Any
) -> list[PassLimit]:
    """:func:`pass_limits` of each ``(policy, plant, rpm, guess, reach)``, all in one batch (or one per worker)."""
    if not conds:
        return []
    return pass_limits_parallel(
        [c[0] for c in conds], [c[1].replace(cut=c[1].cut.replace(rpm=c[2])) for c in conds], [c[3] for c in conds],
        reach=[c[4] for c in conds], workers=cfg.workers,
        rtol=cfg.rtol, chatter_um=cfg.chatter_um, segments=cfg.segments, segment_s=cfg.segment_s, seed=cfg.seed,
        env_kwargs={"traverse_bin": cfg.traverse_bin}, on_round=on_round,
    )  # fmt: skip


def _passes(
    runs: Sequence[tuple[Policy, TurningParams]], cfg: MachinistConfig, surface: bool = False
) -> list[PassResult]:
    """One pass of each ``(policy, plant at its depth and speed)``, all in one batch."""
    if not runs:
        return []
    return simulate_passes(
        [r[0] for r in runs], [r[1] for r in runs], segments=cfg.segments, segment_s=cfg.segment_s, seed=cfg.seed,
        env_kwargs={"traverse_bin": cfg.traverse_bin}, surface=surface,
    )  # fmt: skip


def _at(q: TurningParams, rpm: float, b0: float | None = None) -> TurningParams:
    return q.replace(cut=q.cut.replace(rpm=rpm) if b0 is None else q.cut.replace(rpm=rpm, b0=b0))


def machinist_score(
    entries: Sequence[Entry],
    p: TurningParams,
    cfg: MachinistConfig | None = None,
    *,
    speed_selection: bool = True,
    on_round: Any = None,
    log: Callable[[str], None] | None = None,
) -> MachinistResult:
    """The machinist's benchmark of ``entries`` on the nominal plant ``p`` and its held-out plants (module
    docstring). The first entry must be the passive holder (``kind == "passive"``): speed selection and do-no-harm
    are its. ``speed_selection``: add the row "speed selection" (the passive holder at :func:`lobe_speed`).
    Every stage runs all policies side by side in one batch (:func:`~lathe_env.evaluation.productivity.pass_limits`
    with one policy per condition). ``on_round(k, n_open)`` after every batch of passes, ``log(line)`` after every
    stage (a progress report)."""
    cfg = MachinistConfig.full(p) if cfg is None else cfg
    if not entries or entries[0].kind != "passive":
        raise ValueError("machinist_score: the first entry must be the passive holder (kind 'passive')")
    if any(e.kind not in ("passive", "practical", "oracle") for e in entries):
        raise ValueError("machinist_score: an entry's kind is 'passive', 'practical' or 'oracle'")
    plants_all = held_out_plants(p)
    unknown = [n for n in cfg.plants if n not in plants_all]
    if unknown:
        raise ValueError(f"machinist_score: unknown held-out plants {unknown}; known: {list(plants_all)}")
    plants = {n: plants_all[n] for n in cfg.plants}
    say = log or (lambda _line: None)
    t0 = time.perf_counter()
    lo, hi = min(cfg.speeds), max(cfg.speeds)
    lobe_grid = np.arange(lo, hi + 0.5 * cfg.lobe_step, cfg.lobe_step)
    analytic = whole_bar_limit(p, list(lobe_grid))
    lobe_rpm, lobe_b = _best(list(lobe_grid), analytic)  # lobe_speed, from the limits computed once

    def guess(r: float) -> float:  # the passive holder's analytic whole-bar limit: every search's first bracket
        return float(np.interp(r, lobe_grid, analytic))

    nominal = {e.name: e.make(p) for e in entries}
    passive_name = entries[0].name
    # the coarse grid (the passive holder also at the lobe speed and the programmed speed)
    grids = {e.name: sorted(set(cfg.speeds)) for e in entries}
    grids[passive_name] = sorted(set(cfg.speeds) | {lobe_rpm, cfg.programmed_rpm})
    twins = {e.name: e.nominal_as for e in entries if e.nominal_as}
    if any(t not in grids or t in twins for t in twins.values()):
        raise ValueError("machinist_score: an entry's nominal_as must name another entry without one")
    searched = [e for e in entries if e.name not in twins]
    conds = [(e.name, r) for e in searched for r in grids[e.name]]
    reach = {e.name: e.reach or (1.0 if e.kind == "passive" else ACTIVE_REACH) for e in entries}
    got = _search([(nominal[n], p, r, guess(r), reach[n]) for n, r in conds], cfg, on_round)
    curves: dict[str, list[PassLimit]] = {e.name: [] for e in entries}
    for (n, _), lim in zip(conds, got, strict=True):
        curves[n].append(lim)
    say(f"coarse grid: {len(conds)} searches, {time.perf_counter() - t0:.0f} s")
    for step in cfg.refine:  # around each policy's best speed so far
        conds, gs = [], []
        for e in searched:
            best = max(curves[e.name], key=lambda lim: lim.mrr)
            done = {round(lim.rpm, 6) for lim in curves[e.name]}
            for r in (best.rpm - step, best.rpm + step):
                if lo <= r <= hi and round(r, 6) not in done:
                    conds.append((e.name, r))
                    gs.append(max(best.b0, 2e-6))
        # a lobe's flank falls fast beside its peak: the held-out bracket, below the best limit (the passive
        # holder's own analytic limit, as on the coarse grid)
        got = _search(
            [(nominal[n], p, r, guess(r), 1.0) if n == passive_name else
             (nominal[n], p, r, HELD_OUT_GUESS * g, HELD_OUT_REACH) for (n, r), g in zip(conds, gs, strict=True)],
            cfg, on_round,
        )  # fmt: skip
        for (n, _), lim in zip(conds, got, strict=True):
            curves[n].append(lim)
        say(f"refined by {step:g} rpm: {len(conds)} searches, {time.perf_counter() - t0:.0f} s")
    scores = {
        e.name: PolicyScore(e.name, e.kind, sorted(curves[twins.get(e.name, e.name)], key=lambda lim: lim.rpm), 0.0)
        for e in entries
    }
    passive = scores[passive_name]
    passive.chosen_rpm = cfg.programmed_rpm
    for e in entries[1:]:
        scores[e.name].chosen_rpm = scores[e.name].best.rpm
    if speed_selection:
        scores["speed selection"] = PolicyScore("speed selection", "practical", [passive.at(lobe_rpm)], lobe_rpm)

    # the passive holder on the nominal plant at every speed a policy runs that it has not cut yet
    needed = sorted({sc.chosen_rpm for sc in scores.values()})
    missing = [r for r in needed if not any(abs(lim.rpm - r) < 1e-6 for lim in passive.curve)]
    passive.curve = sorted(
        passive.curve + _search([(nominal[passive_name], p, r, guess(r), 1.0) for r in missing], cfg, on_round),
        key=lambda lim: lim.rpm,
    )
    # the held-out plants: the passive holder at every speed a policy runs, each active policy at its own
    passive_at: dict[tuple[str, float], PassLimit] = {("nominal", r): passive.at(r) for r in needed}
    jobs: list[tuple[str, str, float]] = [(passive_name, n, r) for n in plants for r in needed]
    jobs += [(e.name, n, scores[e.name].chosen_rpm) for e in entries[1:] for n in plants]
    kinds = {e.name: e for e in entries}
    # the passive holder's analytic whole-bar limit on each plant (the lobes move with the plant: pinned-pinned
    # halves it), its first bracket there as on the nominal plant; an active holder's is its nominal limit moved
    # by as much as the passive holder's analytic one moves (the plant's change of the bar's compliance)
    held_analytic = {n: whole_bar_limit(q, needed) for n, q in plants.items()}
    nominal_analytic = whole_bar_limit(p, needed)

    def policy_on(name: str, plant: str) -> Policy:
        e = kinds[name]
        return e.make(plants[plant]) if e.kind == "oracle" else nominal[name]

    def first_bracket(name: str, plant: str, r: float) -> tuple[float, float]:
        here = float(held_analytic[plant][needed.index(r)])
        if name == passive_name:
            return max(here, 1e-5), 1.0
        moved = here / float(nominal_analytic[needed.index(r)])
        # inside pass_limits' depths (1 um to 5 mm: a guess beyond them is refused)
        return min(max(HELD_OUT_GUESS * moved * scores[name].at(r).b0, 1e-5), 4e-3), HELD_OUT_REACH

    got = _search(
        [(policy_on(name, n), plants[n], r, *first_bracket(name, n, r)) for name, n, r in jobs], cfg, on_round
    )
    for (name, n, r), lim in zip(jobs, got, strict=True):
        if name == passive_name:
            passive_at[(n, r)] = lim
        else:
            scores[name].held_out[n] = lim
    passive.held_out = {n: passive_at[(n, passive.chosen_rpm)] for n in plants}
    if speed_selection:
        scores["speed selection"].held_out = {n: passive_at[(n, lobe_rpm)] for n in plants}
    say(f"held-out plants: {len(jobs)} searches, {time.perf_counter() - t0:.0f} s")

    # do no harm: each active policy at the passive holder's clean limit on every plant, at its own speed
    qs = {"nominal": p, **plants}
    harm_runs = [(e.name, n) for e in entries[1:] for n in qs if passive_at[(n, scores[e.name].chosen_rpm)].b0 > 0
                 and not (n == "nominal" and e.name in twins)]  # fmt: skip
    res = _passes(
        [(nominal[name] if n == "nominal" else policy_on(name, n),
          _at(qs[n], scores[name].chosen_rpm, passive_at[(n, scores[name].chosen_rpm)].b0)) for name, n in harm_runs],
        cfg,
    )  # fmt: skip
    for (name, n), one in zip(harm_runs, res, strict=True):
        if not _is_clean(one, cfg.chatter_um):
            scores[name].harm.append(n)
    for name, twin in twins.items():
        if "nominal" in scores[twin].harm:
            scores[name].harm.insert(0, "nominal")
    # the surface at the common depth: every policy at the lobe speed
    common_b0 = cfg.common_fraction * passive.at(lobe_rpm).b0
    res = _passes([(nominal[e.name], _at(p, lobe_rpm, common_b0)) for e in searched], cfg, surface=True)
    for e, one in zip(searched, res, strict=True):
        scores[e.name].common = one
    for name, twin in twins.items():
        scores[name].common = scores[twin].common
    if speed_selection:
        scores["speed selection"].common = passive.common
    say(f"do no harm and the common depth: {time.perf_counter() - t0:.0f} s")
    return MachinistResult(cfg, p, lobe_rpm, lobe_b, common_b0, scores, passive_at, time.perf_counter() - t0)


def mrr_gain(score: PolicyScore, reference: PolicyScore) -> float:
    """The best-speed removal rate of ``score`` over that of ``reference``, minus one."""
    ref = reference.best.mrr
    return score.best.mrr / ref - 1.0 if ref > 0 else math.nan


def held_out_mrr(score: PolicyScore) -> float:
    """The mean removal rate over the held-out plants at the policy's chosen speed [cm^3/min] (NaN: none)."""
    vals = [lim.mrr for lim in score.held_out.values()]
    return float(np.mean(vals)) if vals else math.nan
