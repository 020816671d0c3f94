"""Model selection by the machinist's score: a checkpoint is kept for the metal it lets a lathe remove on plants
it may meet, with the rig's limits as constraints, not for its vibration RMS alone.

**The selection set** (:func:`selection_set`): the speeds :attr:`SelectionConfig.speeds` (the programmed speed
and the nominal lobes' peak) on the nominal plant and on :attr:`SelectionConfig.draws` plants drawn from
:data:`lathe_env.envs.plant_spread.ROBUST_V2` (the spread ``lathe_env/TurningRobust-v2`` trains on) with the seed
:attr:`SelectionConfig.seed`. It is disjoint from the machinist's held-out plants
(:func:`lathe_env.evaluation.machinist.held_out_plants`), which lie outside every range of ``ROBUST_V2``
(``tests/envs/test_plant_spread.py``), so choosing a model never sees the plants it is reported on.

**The score** (:func:`pass_selection_score`): at each condition the pass limit (the deepest chatter-free whole
pass, :func:`lathe_env.evaluation.productivity.pass_limits`, the benchmark's chatter rule of 5 um), and its
removal rate ``MRR = pi D n f a_p`` [cm^3/min]; the score is their mean. **The constraints**, on a pass at the
common depth of each condition (``common_fraction`` x the passive holder's analytic whole-bar limit there, a
depth the passive holder cuts clean):

* the pass is chatter-free (do no harm);
* its coil current RMS is at most ``i_rms_max`` [A] (default 2.3 mA: 1.2 x the practical LQG's 1.91 mA at the
  benchmark's common depth, ``results/v2/machinist.md``, the issue's limit on a learned controller);
* its roundness is at most ``roundness_factor`` x the passive holder's on the same pass (the part no worse).

A result that breaks one ranks below every one that keeps them all (:attr:`SelectionScore.key`).

**The baselines on the default set** (``pass_selection_score(entries(p)[k].make(p), p)``, measured): the passive
holder 7.30 cm^3/min, feasible; the cascade PID 8.00, 1.39 mA, roundness 0.99 x passive, feasible; the LQG
designed on the nominal model 8.71, infeasible: on both drawn plants its current is 2.9-3.6 mA and its roundness
1.2-2.2 x the passive holder's, and on draw 0 at 1500 rpm its limit (0.187 mm) is below the passive holder's
(0.233 mm). The current limit comes from the LQG's current on the nominal plant; on plants it was not designed
on the practical LQG itself breaks it, so a residual on it must do better than its base to be feasible.

Cost: one search of about 7 passes and one pass at the common depth per condition, every condition in one batch
(about a minute for the default 6 conditions with segments of 10 s of cutting on 2 cores).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np

from lathe_env.envs.plant_spread import ROBUST_V2
from lathe_env.evaluation.bar_pass import simulate_passes
from lathe_env.evaluation.machinist import ACTIVE_REACH, CHATTER_UM, whole_bar_limit
from lathe_env.evaluation.productivity import PassLimit, _is_clean, pass_limits
from lathe_env.evaluation.rollout import PassivePolicy, Policy
from lathe_env.params import TurningParams

__all__ = ["SelectionConfig", "SelectionScore", "pass_selection_score", "selection_set"]


@dataclass(frozen=True)
class SelectionConfig:
    """The selection set and its rules (module docstring)."""

    #: spindle speeds [1/min]: v2's programmed speed and the nominal lobes' peak
    speeds: tuple[float, ...] = (1500.0, 2050.0)
    #: plants drawn from ROBUST_V2 besides the nominal one, and the seed of the draws
    draws: int = 2
    seed: int = 2027
    #: the constraints: coil current RMS [A], roundness against the passive holder's, the common depth
    i_rms_max: float = 2.3e-3
    roundness_factor: float = 1.0
    common_fraction: float = 0.8
    #: the passes: segments of this much cutting [s], workpiece bins [m], the bisection's tolerance
    segment_s: float = 10.0
    traverse_bin: float = 5e-3
    rtol: float = 2e-2

    def __post_init__(self) -> None:
        if not self.speeds or not all(isinstance(r, int | float) and math.isfinite(r) and r > 0 for r in self.speeds):
            raise ValueError(f"SelectionConfig.speeds must be speeds > 0 [1/min], got {self.speeds!r}")
        if isinstance(self.draws, bool) or not isinstance(self.draws, int) or self.draws < 0:
            raise ValueError(f"SelectionConfig.draws must be a whole number >= 0, got {self.draws!r}")
        for name in ("i_rms_max", "roundness_factor", "common_fraction", "segment_s", "traverse_bin", "rtol"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ValueError(f"SelectionConfig.{name} must be a finite number > 0, got {v!r}")


@dataclass
class SelectionScore:
    """What :func:`pass_selection_score` measured (one entry per condition, in the order of :func:`selection_set`)."""

    conditions: list[tuple[str, float]]
    limits: list[PassLimit]
    #: at the common depth: chatter-free, coil current RMS [A], roundness [um] and the passive holder's
    clean: list[bool]
    i_rms: list[float]
    roundness_um: list[float]
    passive_roundness_um: list[float]
    config: SelectionConfig = field(default_factory=SelectionConfig)

    @property
    def mrr(self) -> float:
        """The mean removal rate over the conditions [cm^3/min]."""
        return float(np.mean([lim.mrr for lim in self.limits]))

    @property
    def broken(self) -> list[str]:
        """The constraints broken, one line each (empty: all kept)."""
        out = []
        for (plant, rpm), ok, i, r, r0 in zip(self.conditions, self.clean, self.i_rms, self.roundness_um,
                                              self.passive_roundness_um, strict=True):  # fmt: skip
            where = f"{plant} at {rpm:.0f} rpm"
            if not ok:
                out.append(f"chatters at the common depth ({where})")
            if not i <= self.config.i_rms_max:
                out.append(f"coil current {i * 1e3:.2f} mA RMS > {self.config.i_rms_max * 1e3:.2f} mA ({where})")
            if not r <= self.config.roundness_factor * r0:
                out.append(f"roundness {r:.3g} um > {self.config.roundness_factor:g} x passive {r0:.3g} um ({where})")
        return out

    @property
    def feasible(self) -> bool:
        return not self.broken

    @property
    def key(self) -> tuple[bool, float]:
        """The ranking key, larger is better: every constraint kept, then the removal rate."""
        return (self.feasible, self.mrr)

    def row(self) -> dict[str, float]:
        """The numbers of an evaluations.csv row."""
        return {
            "mrr": self.mrr,
            "i_rms_mA": 1e3 * max(self.i_rms),
            "roundness_ratio": max(r / r0 for r, r0 in zip(self.roundness_um, self.passive_roundness_um, strict=True)),
            "feasible": float(self.feasible),
        }


def selection_set(p: TurningParams, cfg: SelectionConfig | None = None) -> list[tuple[str, TurningParams]]:
    """The plants of the selection set, named: ``("nominal", p)`` and ``("draw k", ...)`` from ``ROBUST_V2``."""
    cfg = cfg or SelectionConfig()
    rng = np.random.default_rng(cfg.seed)
    return [("nominal", p)] + [(f"draw {k}", ROBUST_V2.draw(p, rng)[0]) for k in range(cfg.draws)]


@functools.lru_cache(maxsize=32)
def _passive_reference(p: TurningParams, cfg: SelectionConfig) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The passive holder's analytic whole-bar limit [m] and its roundness at the common depth [um] at each
    condition of the set (cached: the same for every checkpoint)."""
    limits, runs = [], []
    for _name, q in selection_set(p, cfg):
        for r, b in zip(cfg.speeds, whole_bar_limit(q, cfg.speeds), strict=True):
            limits.append(float(b))
            runs.append(q.replace(cut=q.cut.replace(rpm=float(r), b0=cfg.common_fraction * float(b))))
    res = simulate_passes(PassivePolicy(), runs, segment_s=cfg.segment_s, env_kwargs={"traverse_bin": cfg.traverse_bin},
                          surface=True)  # fmt: skip
    rnd = [one.surface.roundness_um if one.surface is not None else math.nan for one in res]
    return tuple(limits), tuple(rnd)


def pass_selection_score(policy: Policy, p: TurningParams, cfg: SelectionConfig | None = None) -> SelectionScore:
    """The selection score of ``policy`` on the selection set of the nominal plant ``p`` (module docstring):
    every search and every pass at the common depth in one batch each."""
    cfg = cfg or SelectionConfig()
    plants = selection_set(p, cfg)
    guesses, passive_rnd = _passive_reference(p, cfg)
    conds = [(name, float(r)) for name, _ in plants for r in cfg.speeds]
    runs = [q.replace(cut=q.cut.replace(rpm=float(r))) for _, q in plants for r in cfg.speeds]
    env = {"traverse_bin": cfg.traverse_bin}
    limits = pass_limits(policy, runs, [max(g, 1e-5) for g in guesses], reach=ACTIVE_REACH, rtol=cfg.rtol,
                         chatter_um=CHATTER_UM, segment_s=cfg.segment_s, env_kwargs=env)  # fmt: skip
    common = [q.replace(cut=q.cut.replace(b0=cfg.common_fraction * g)) for q, g in zip(runs, guesses, strict=True)]
    res = simulate_passes(policy, common, segment_s=cfg.segment_s, env_kwargs=env, surface=True)
    return SelectionScore(
        conditions=conds,
        limits=limits,
        clean=[_is_clean(one, CHATTER_UM) for one in res],
        i_rms=[one.i_rms for one in res],
        roundness_um=[one.surface.roundness_um if one.surface is not None else math.inf for one in res],
        passive_roundness_um=list(passive_rnd),
        config=cfg,
    )
