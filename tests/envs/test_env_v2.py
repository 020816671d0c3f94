"""The environments of rig version 2 (the cut as it is): registered, checked by Gymnasium, reproducible from their
seed, the material drawn per episode, the surface in the info."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import lathe_env
from lathe_env.plant.core import TurningCore
from lathe_env.plant.turning import static_equilibrium
from lathe_env.workpiece import DEFAULT_POSITION


def run(env_id: str, seed: int, steps: int = 400, **kwargs: object) -> tuple[np.ndarray, dict[str, float]]:
    env = gym.make(env_id, **kwargs)
    obs, info = env.reset(seed=seed)
    rows = [obs]
    for k in range(steps):
        obs, _, _, _, step_info = env.step(np.array([0.2 * np.sin(0.05 * k)], dtype=np.float32))
        rows.append(np.concatenate([obs, [step_info["vibration"], step_info["surface"], step_info["F_mp"]]]))
    env.close()
    return np.concatenate([np.ravel(r) for r in rows]), info


@pytest.mark.parametrize("env_id", ["lathe_env/Turning-v2", "lathe_env/TurningRandom-v2"])
def test_gymnasiums_checker_passes(env_id: str) -> None:
    check_env(gym.make(env_id).unwrapped, skip_render_check=True)


@pytest.mark.parametrize("env_id", ["lathe_env/Turning-v2", "lathe_env/TurningRandom-v2"])
def test_a_seed_gives_the_same_episode_and_another_seed_another(env_id: str) -> None:
    a, info_a = run(env_id, 3)
    b, info_b = run(env_id, 3)
    c, info_c = run(env_id, 4)
    np.testing.assert_array_equal(a, b)
    assert info_a == info_b
    assert not np.allclose(a, c)
    assert info_a["kc_factor"] != info_c["kc_factor"]  # another bar


def test_the_batch_gives_each_env_its_own_episode() -> None:
    """Env e of a native vector env seeded s + e runs what a single env seeded s + e runs (its force noise and its
    material depend on its own seed)."""
    n = 4
    venv = gym.make_vec("lathe_env/Turning-v2", num_envs=n, vectorization_mode="vector_entry_point")
    obs, _ = venv.reset(seed=10)
    got = [obs[2].copy()]
    for _ in range(200):
        obs, *_ = venv.step(np.zeros((n, 1), np.float32))
        got.append(obs[2].copy())
    venv.close()
    env = gym.make("lathe_env/Turning-v2")
    obs1, _ = env.reset(seed=12)
    want = [obs1]
    for _ in range(200):
        want.append(env.step(np.zeros(1, np.float32))[0])
    np.testing.assert_array_equal(np.array(got), np.array(want))


def test_the_material_and_the_surface() -> None:
    """The reset reports the bar's kc1.1 factor where the tool starts; the core's force law and static deflection
    carry it (the parameters stay nominal, as the programme knows them); the surface the tool leaves is the
    relative displacement where it cuts."""
    env = gym.make("lathe_env/Turning-v2").unwrapped
    _, info = env.reset(seed=0)
    nominal = lathe_env.default_params(2)
    f = info["kc_factor"]
    assert env.params.cut == nominal.cut and info["position"] == DEFAULT_POSITION and 0.9 < f < 1.1 and f != 1.0
    core = env.core
    assert core.kc_factor[0] == f
    assert core.pars[0]["kz_f0"] == pytest.approx(nominal.cut.F0 * f, rel=1e-12)
    assert info["d_eq"] == pytest.approx(static_equilibrium(nominal)[1] * f, rel=1e-12)
    for _ in range(100):
        _, _, _, _, step = env.step(np.zeros(1, np.float32))
    assert step["in_cut"] and step["surface"] == pytest.approx(step["d"], abs=1e-15)
    # the steady cut (no noise) of a bar with that factor is the nominal cut of kc1.1 x factor, to the tangent's
    # explicit share
    quiet = nominal.replace(cut=nominal.cut.replace(force_sigma=0.0, hardness_sigma=0.0, b0=1e-4))  # stable
    harder = quiet.replace(cut=quiet.cut.replace(kc11=quiet.cut.kc11 * f))
    a = TurningCore(1, quiet)
    a.set_kc_factor(0, f)
    b = TurningCore(1, harder)
    outs = []
    for core in (a, b):
        core.reset(0, "entry")
        outs.append(np.array([core.step(np.zeros(1))[0, 0] for _ in range(2000)]))
    assert a.d_eq(0) == pytest.approx(b.d_eq(0), rel=1e-12)
    np.testing.assert_allclose(outs[0], outs[1], rtol=2e-4)  # the tangent's 2 % lagged a sub-step, in a transient


def test_version_2_fields_are_refused_on_v1() -> None:
    p = lathe_env.default_params(1)
    with pytest.raises(ValueError, match=r"cut.force_sigma is modelled by the rig with the real cutting process"):
        p.replace(cut=p.cut.replace(force_sigma=0.05))
    with pytest.raises(ValueError, match=r"cut.k_s = .* is the linear law's coefficient"):
        lathe_env.default_params(2).cut.replace(k_s=1e9)


def test_a_traverse_meets_the_material_of_each_position() -> None:
    """Along a traverse each position bin has the bar's material at the bin's centre."""
    w = 0.001
    env = gym.make("lathe_env/Turning-v2", traverse=True, traverse_bin=w, position=0.2195).unwrapped
    env.reset(seed=5)
    scenario = env._batch.scenario
    material = scenario.material[0]
    assert material is not None
    seen = {}
    for _ in range(1900):  # 0.95 s at 2.5 mm/s: 2.4 mm, three bins
        env.step(np.zeros(1, np.float32))
        j = int(scenario._bin[0])
        seen[j] = (float(env.core.kc_factor[0]), material.factor((j + 0.5) * w))
    assert len(seen) >= 3 and len({got for got, _ in seen.values()}) == len(seen)  # it changes bin to bin
    for got, want in seen.values():
        assert got == want
