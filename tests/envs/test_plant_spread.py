"""The plant uncertainty of ``lathe_env/TurningRobust-v2`` (:mod:`lathe_env.envs.plant_spread`): it reaches the
plant, it stays apart from the machinist's held-out plants, and bad input is refused in one line."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from lathe_env import RANDOM_ROBUST_V2, RandomConditions, bar_at, default_params
from lathe_env.envs.plant_spread import ROBUST_V2, PlantSpread, scale_material
from lathe_env.evaluation.machinist import held_out_plants


def _factors(q, p):  # type: ignore[no-untyped-def]
    """The held-out plant ``q``'s factors on the nominal ``p``, by the spread's names."""
    return {
        "kc": q.cut.kc11 / p.cut.kc11,
        "bar_zeta": q.bar.zeta / p.bar.zeta,
        "holder_damping": q.mech.h_b / p.mech.h_b,
        "valve_omega": q.valve.omega_n / p.valve.omega_n,
    }


def test_no_held_out_plant_lies_in_the_training_spread() -> None:
    """Every held-out plant of the machinist's benchmark differs from the nominal one in a quantity the spread
    draws, by more than the spread and the modal spread on top of it (``modal_spread`` scales ``h_b`` and the
    bar's damping at the position by another 1 +- 0.1) reach; pinned-pinned is not among the drawn supports."""
    p = default_params(2)
    ms = RANDOM_ROBUST_V2.modal_spread
    for name, q in held_out_plants(p).items():
        if q.bar.supports != p.bar.supports:
            assert q.bar.supports not in ROBUST_V2.supports, name
            continue
        moved = {k: f for k, f in _factors(q, p).items() if abs(f - 1.0) > 1e-9}
        assert len(moved) == 1, (name, moved)
        ((key, f),) = moved.items()
        lo, hi = getattr(ROBUST_V2, key)
        if key in ("bar_zeta", "holder_damping"):
            lo, hi = lo * (1 - ms), hi * (1 + ms)
        assert not lo <= f <= hi, (name, key, f, (lo, hi))


def test_each_reset_draws_a_plant_inside_the_spread_and_runs_it() -> None:
    """200 resets of ``TurningRobust-v2``: every factor inside its range and in the env's own parameters (the
    valve's bandwidth, the latency, the material, the supports), both supports and both latencies met."""
    env = gym.make("lathe_env/TurningRobust-v2").unwrapped
    p = default_params(2)
    seen_sup, seen_lat = set(), set()
    for seed in range(200):
        _, info = env.reset(seed=seed)
        q = env.params
        for key in ("kc", "bar_zeta", "holder_damping", "valve_omega", "valve_play"):
            lo, hi = getattr(ROBUST_V2, key)
            assert lo <= info[f"plant_{key}"] <= hi
        assert q.valve.omega_n == pytest.approx(info["plant_valve_omega"] * p.valve.omega_n, rel=1e-12)
        assert q.cut.kc11 == pytest.approx(info["plant_kc"] * p.cut.kc11, rel=1e-12)
        assert q.valve.threshold == pytest.approx(info["plant_valve_play"] * p.valve.threshold, rel=1e-12)
        assert q.bar.supports == info["plant_supports"] and q.sim.latency_steps == info["plant_latency_steps"]
        seen_sup.add(q.bar.supports)
        seen_lat.add(q.sim.latency_steps)
    assert seen_sup == set(ROBUST_V2.supports) and seen_lat == set(ROBUST_V2.latency_steps)
    env.close()


def test_the_drawn_supports_move_the_bar_mode_as_beam_theory_says() -> None:
    """Clamped-clamped against clamped-pinned: the Euler-Bernoulli fundamental frequency grows by
    (4.7300 / 3.9266)^2 = 1.4511 at any tool position (the modal stiffness and mass at the position, their ratio
    the same eigenvalue); the draw gives the env that bar."""
    p = default_params(2)
    spread = RandomConditions(
        position_range=(0.3, 0.3), modal_spread=0.0, plant=PlantSpread(supports=("clamped-clamped",))
    )
    q, _ = spread.draw(p, np.random.default_rng(0))
    ref = bar_at(p, 0.3).mech
    ratio = np.sqrt(q.mech.k_ws / q.mech.m_w) / np.sqrt(ref.k_ws / ref.m_w)
    assert ratio == pytest.approx((4.730041 / 3.926602) ** 2, rel=2e-3)


def test_a_run_of_the_robust_id_passes_the_env_checker() -> None:
    check_env(gym.make("lathe_env/TurningRobust-v2").unwrapped, skip_render_check=True)


def test_without_a_spread_the_draws_are_those_of_before() -> None:
    """``plant=None`` and an all-nominal spread draw nothing more: the same parameters from the same seed."""
    p = default_params(2)
    a = RandomConditions(position_range=(0.05, 0.95)).draw(p, np.random.default_rng(3))
    b = RandomConditions(position_range=(0.05, 0.95), plant=PlantSpread()).draw(p, np.random.default_rng(3))
    assert a == b


def test_scale_material_scales_the_force_law_in_use() -> None:
    p2, p1 = default_params(2), default_params(1)
    assert scale_material(p2, 1.1).cut.kc11 == pytest.approx(1.1 * p2.cut.kc11)
    assert scale_material(p1, 1.1).cut.k_s == pytest.approx(1.1 * p1.cut.k_s)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"kc": (1.2, 0.9)}, r"plant\.kc must be a pair of factors 0 < lo <= hi"),
        ({"valve_omega": (0.0, 1.0)}, r"plant\.valve_omega must be"),
        ({"bar_zeta": (1.0, float("nan"))}, r"plant\.bar_zeta must be"),
        ({"supports": ("glued",)}, r"plant\.supports must be some of"),
        ({"latency_steps": (1, -1)}, r"plant\.latency_steps must be whole numbers >= 0"),
    ],
)
def test_bad_spreads_are_refused_in_one_line(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        PlantSpread(**kwargs)


def test_a_mapping_spread_from_a_yaml_file() -> None:
    """A hyperparameter file's ``randomize: {plant: {...}}`` (lists for pairs) is the spread; an unknown field is
    named; without a tool position, drawing the bar's supports is refused."""
    rc = RandomConditions(position_range=(0.1, 0.9), plant={"kc": [0.9, 1.1], "supports": ["clamped-clamped"]})
    assert rc.plant == PlantSpread(kc=(0.9, 1.1), supports=("clamped-clamped",))
    with pytest.raises(ValueError, match=r"unknown fields \['kc11'\]"):
        RandomConditions(plant={"kc11": [0.9, 1.1]})
    with pytest.raises(ValueError, match="needs a tool position"):
        RandomConditions(plant={"supports": ["clamped-clamped"]}).draw(default_params(2), np.random.default_rng(0))


@pytest.mark.parametrize("conf", ["sac", "td3", "td3_residual_lqg", "td3_residual_lqg_fast"])
def test_the_robust_hyperparameters_draw_the_registered_spread(conf: str) -> None:
    """The training entries of ``lathe_env/TurningRobust-v2`` replace the id's draw (wider speeds and depths,
    the condition observed) but must draw the same plants as the id: the spread the held-out plants lie outside."""
    from agents.sb3 import HYPERPARAMS_DIR, read_hyperparams

    hp = read_hyperparams(conf.split("_")[0], "lathe_env/TurningRobust-v2", HYPERPARAMS_DIR / f"{conf}.yml")
    assert PlantSpread.of(hp["env_kwargs"]["randomize"]["plant"]) == ROBUST_V2
    assert hp["env_kwargs"]["observe_condition"] is True
