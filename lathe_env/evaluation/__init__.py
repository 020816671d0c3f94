"""The evaluation layer: protocol, rollouts, metrics, scores, simulated stability maps and tables.

* :mod:`~lathe_env.evaluation.protocol`: the fixed grid of cutting conditions and seeds (:class:`EvalProtocol`);
* :mod:`~lathe_env.evaluation.rollout`: any policy with SB3's ``predict`` on many lathes at once, with its own
  env options (:func:`policy_env_config`, which every function here that takes a policy uses);
* :mod:`~lathe_env.evaluation.metrics`: RMS, peak, growth rate, envelope, dominant frequency, settling time;
* :mod:`~lathe_env.evaluation.scoring`: :func:`evaluate`, the per-run metrics and the chatter rule;
* :mod:`~lathe_env.evaluation.robustness`: the robustness set (plant errors, the policy unchanged) and the held-out
  grid;
* :mod:`~lathe_env.evaluation.stability_maps`: the simulated stability boundary of any policy;
* :mod:`~lathe_env.evaluation.tables`: the benchmark's Markdown tables and CSV;
* :mod:`~lathe_env.evaluation.productivity`: the productivity score, the deepest chatter-free whole pass at
  each speed (:func:`pass_limit`, many at once: :func:`pass_limits`) and the material removal rate it allows;
* :mod:`~lathe_env.evaluation.machinist`: the machinist's benchmark, chatter-free removal rate over the whole
  bar against choosing the speed, on nominal and held-out plants (:func:`machinist_score`);
* :mod:`~lathe_env.evaluation.headroom`: where a policy's steady RMS comes from (noise fed back, vibration held,
  chatter), read from the per-run tables.
"""

from lathe_env.evaluation.bar_pass import PassResult, simulate_pass, simulate_passes
from lathe_env.evaluation.machinist import (
    Entry,
    MachinistConfig,
    MachinistResult,
    PolicyScore,
    held_out_plants,
    lobe_speed,
    machinist_score,
)
from lathe_env.evaluation.productivity import (
    PassLimit,
    best_speed,
    material_removal_rate,
    pass_limit,
    pass_limits,
    productivity_curve,
)
from lathe_env.evaluation.protocol import EvalProtocol, default_protocol
from lathe_env.evaluation.robustness import (
    HELD_OUT_B_RATIOS,
    HELD_OUT_POSITIONS_V1,
    HELD_OUT_RPM,
    HELD_OUT_SEEDS,
    ROBUSTNESS_V0,
    ROBUSTNESS_V1,
    PlantVariation,
    RobustnessResult,
    evaluate_robustness,
    held_out_protocol,
    robustness_variations,
)
from lathe_env.evaluation.rollout import (
    RUN_OPTIONS,
    EnvOptionConflict,
    PassivePolicy,
    Policy,
    PolicyBatch,
    policy_env_config,
    record_episode,
    run_lockstep,
)
from lathe_env.evaluation.scoring import CHATTER_GROWTH, CHATTER_RMS_UM, METRICS, EvalResult, evaluate
from lathe_env.evaluation.stability_maps import (
    StabilityGain,
    StabilityMap,
    simulated_growth_rate,
    stability_gain,
    stability_map,
)
from lathe_env.evaluation.tables import runs_csv, seed_table, summary_table

__all__ = [
    "CHATTER_GROWTH",
    "CHATTER_RMS_UM",
    "HELD_OUT_B_RATIOS",
    "HELD_OUT_POSITIONS_V1",
    "HELD_OUT_RPM",
    "HELD_OUT_SEEDS",
    "METRICS",
    "ROBUSTNESS_V0",
    "ROBUSTNESS_V1",
    "RUN_OPTIONS",
    "Entry",
    "EnvOptionConflict",
    "EvalProtocol",
    "EvalResult",
    "MachinistConfig",
    "MachinistResult",
    "PassLimit",
    "PassResult",
    "PassivePolicy",
    "PlantVariation",
    "Policy",
    "PolicyBatch",
    "PolicyScore",
    "RobustnessResult",
    "StabilityGain",
    "StabilityMap",
    "best_speed",
    "default_protocol",
    "evaluate",
    "evaluate_robustness",
    "held_out_plants",
    "held_out_protocol",
    "lobe_speed",
    "machinist_score",
    "material_removal_rate",
    "pass_limit",
    "pass_limits",
    "policy_env_config",
    "productivity_curve",
    "record_episode",
    "robustness_variations",
    "run_lockstep",
    "runs_csv",
    "seed_table",
    "simulate_pass",
    "simulate_passes",
    "simulated_growth_rate",
    "stability_gain",
    "stability_map",
    "summary_table",
]
