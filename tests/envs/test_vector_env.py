"""The native vector env against Gymnasium's SyncVectorEnv over the single env (the oracle: the same seeds must
give the same observations, rewards, flags and infos bit for bit, across autoresets), the registry entry point,
input validation, and the SB3 adapter against SB3's DummyVecEnv."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from stable_baselines3.common.vec_env import DummyVecEnv

import lathe_env
from lathe_env.envs.config import RandomConditions
from lathe_env.envs.env import TurningEnv
from lathe_env.envs.sb3 import TurningSB3VecEnv, make_sb3_vec_env
from lathe_env.envs.vector_env import TurningVectorEnv
from lathe_env.params import TurningParams
from lathe_env.plant import OUT, TurningCore

N = 3


def short(p: TurningParams, episode_s: float = 0.02) -> TurningParams:
    """Episodes of 40 steps, so that a few hundred steps cross several autoresets."""
    return p.replace(sim=p.sim.replace(episode_s=episode_s))


def assert_same_info(a: dict[str, Any], b: dict[str, Any], where: str) -> None:
    """Batched infos equal key by key, masks included (final_obs object arrays element by element)."""
    assert set(a) == set(b), f"{where}: keys differ {set(a) ^ set(b)}"
    for key in a:
        x, y = a[key], b[key]
        if key == "final_obs":
            for e in range(len(x)):
                assert (x[e] is None and y[e] is None) or np.array_equal(x[e], y[e]), f"{where}: final_obs[{e}]"
        elif key == "final_info":
            assert_same_info(x, y, f"{where} final_info")
        else:
            assert x.dtype == y.dtype, f"{where}: {key} dtype {x.dtype} != {y.dtype}"
            assert np.array_equal(x, y), f"{where}: {key} {x} != {y}"


CASES = [
    pytest.param(mode, rnd, obs, id=f"{mode.value}-{'random' if rnd else 'fixed'}-{obs}")
    for mode in AutoresetMode
    for rnd in (False, True)
    for obs in ("measured", "full")
    if obs == "measured" or mode == AutoresetMode.NEXT_STEP
]


@pytest.mark.parametrize(("mode", "randomized", "obs"), CASES)
def test_matches_sync_vector_env_bit_for_bit(p: TurningParams, mode: AutoresetMode, randomized: bool, obs: str) -> None:
    q = short(p)
    # a low damage limit so that some episodes terminate (driven hard) and others are truncated
    kwargs: dict[str, Any] = {
        "obs": obs,
        "damage_limit": 1.5e-4,
        "randomize": RandomConditions() if randomized else None,
    }
    vec = TurningVectorEnv(N, q, autoreset_mode=mode, **kwargs)
    ref = SyncVectorEnv([lambda: TurningEnv(q, **kwargs) for _ in range(N)], autoreset_mode=mode)
    o1, i1 = vec.reset(seed=5)
    o2, i2 = ref.reset(seed=5)
    assert np.array_equal(o1, o2)
    assert_same_info(i1, i2, "reset")
    rng = np.random.default_rng(0)
    n_term = n_trunc = 0
    done = np.zeros(N, dtype=bool)
    for k in range(130):
        if mode == AutoresetMode.DISABLED and done.any():
            o1, i1 = vec.reset(options={"reset_mask": done.copy()})
            o2, i2 = ref.reset(options={"reset_mask": done.copy()})
            assert np.array_equal(o1, o2)
            assert_same_info(i1, i2, f"reset_mask at {k}")
        a = rng.uniform(-1.0, 1.0, (N, 1)).astype(np.float32) * (1.0 if k % 50 < 25 else 1e-4)
        r1 = vec.step(a)
        r2 = ref.step(a)
        for x, y, name in zip(r1[:4], r2[:4], ("obs", "reward", "terminated", "truncated"), strict=True):
            assert x.dtype == y.dtype, name
            assert np.array_equal(x, y), f"step {k}: {name} {x} != {y}"
        assert_same_info(r1[4], r2[4], f"step {k}")
        done = r1[2] | r1[3]
        n_term += int(r1[2].sum())
        n_trunc += int(r1[3].sum())
    assert n_term > 0 and n_trunc > 0, (n_term, n_trunc)  # both kinds of episode end were crossed


def test_make_vec_uses_the_native_env() -> None:
    for env_id in ("lathe_env/Turning-v0", "lathe_env/TurningRandom-v0"):
        envs = gym.make_vec(env_id, num_envs=4, vectorization_mode="vector_entry_point")
        assert isinstance(envs.unwrapped, TurningVectorEnv)
        assert envs.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
        assert envs.observation_space.shape == (4, 8) and envs.action_space.shape == (4, 1)
        obs, info = envs.reset(seed=0)
        assert obs.shape == (4, 8) and obs.dtype == np.float32
        assert envs.observation_space.contains(obs)
        assert info["_rpm"].all()
    rnd = gym.make_vec("lathe_env/TurningRandom-v0", num_envs=4)
    _, info = rnd.reset(seed=0)
    assert len(set(info["rpm"].tolist())) == 4  # each sub-env draws its own condition
    assert np.all((info["rpm"] >= 1200) & (info["rpm"] <= 2000))
    np.testing.assert_allclose(info["b0"], info["b_ratio"] * info["b_lim"], rtol=1e-12)
    fixed = gym.make_vec("lathe_env/Turning-v0", num_envs=2, autoreset_mode="SameStep", obs="full")
    assert fixed.unwrapped.autoreset_mode == AutoresetMode.SAME_STEP
    assert fixed.observation_space.shape == (2, 13)


def test_seed_i_is_the_single_env_with_seed_plus_i(p: TurningParams) -> None:
    vec = TurningVectorEnv(4, randomize=RandomConditions())
    obs, info = vec.reset(seed=100)
    for i in range(4):
        o, inf = TurningEnv(randomize=RandomConditions()).reset(seed=100 + i)
        assert np.array_equal(obs[i], o)
        assert info["rpm"][i] == inf["rpm"] and info["b0"][i] == inf["b0"]


def test_one_params_set_per_sub_env(p: TurningParams) -> None:
    grid = [p.replace(cut=p.cut.replace(rpm=r)) for r in (1300.0, 1500.0, 1900.0)]
    vec = TurningVectorEnv(3, grid)
    _, info = vec.reset(seed=0)
    assert info["rpm"].tolist() == [1300.0, 1500.0, 1900.0]
    a = np.full((3, 1), 1e-4, dtype=np.float32)
    for _ in range(50):
        obs, reward, *_ = vec.step(a)
    for i, q in enumerate(grid):
        env = TurningEnv(q)
        env.reset(seed=i)
        for _ in range(50):
            o, r, *_ = env.step(a[i])
        assert np.array_equal(o, obs[i]) and r == reward[i]


def test_parallel_kernel_is_bitwise_the_serial_one(p: TurningParams) -> None:
    rng = np.random.default_rng(3)
    conds = [
        p.replace(cut=p.cut.replace(rpm=float(r), b0=float(b)))
        for r, b in rng.uniform([1200, 1e-4], [2000, 6e-4], (20, 2))
    ]
    big = TurningCore(len(conds), conds)  # >= PARALLEL_MIN_ENVS: numba threads
    singles = [TurningCore(1, c) for c in conds]
    for e, s in enumerate(singles):
        big.reset(e, "steady", 1e-6)
        s.reset(0, "steady", 1e-6)
    u = rng.normal(scale=1.0, size=(300, len(conds)))  # [V]: hard enough to throw the tool out of the cut
    for j in range(300):
        out = big.step(u[j]).copy()
        for e, s in enumerate(singles):
            assert np.array_equal(s.step(u[j, e : e + 1])[0], out[e])
    assert np.array_equal(big.x, np.vstack([s.x for s in singles]))
    assert out[:, OUT.IN_CUT].min() == 0.0 < out[:, OUT.IN_CUT].max()  # some chatter hard enough to leave the cut


def test_nan_action_of_a_resetting_env_is_ignored(p: TurningParams) -> None:
    vec = TurningVectorEnv(2, short(p, 0.002))  # 4-step episodes
    vec.reset(seed=0)
    for _ in range(4):
        *_, trunc, _ = vec.step(np.zeros((2, 1)))
    assert trunc.all()
    _, reward, term, trunc, info = vec.step(np.full((2, 1), np.nan))  # the autoreset step ignores the action
    assert not (term.any() or trunc.any()) and np.all(reward == 0.0)
    assert "u" not in info and info["_d_eq"].all()  # the reset info only
    with pytest.raises(ValueError, match=r"actions must be finite, got nan for env 1"):
        vec.step(np.array([[0.0], [np.nan]]))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"num_envs": 0}, "num_envs must be a whole number >= 1, got 0"),
        ({"num_envs": 2.5}, "num_envs must be a whole number >= 1"),
        ({"num_envs": 2, "params": [lathe_env.default_params()]}, "got 1 parameter sets for num_envs=2"),
        ({"num_envs": 2, "autoreset_mode": "later"}, "autoreset_mode must be one of"),
        ({"num_envs": 2, "history": 0}, "history must be a whole number >= 1"),
        ({"num_envs": 2, "render_mode": "human"}, "does not render"),
        ({"num_envs": 2, "randomize": "yes"}, "randomize must be a RandomConditions"),
    ],
)
def test_bad_arguments_are_named(kwargs: dict[str, Any], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        TurningVectorEnv(**kwargs)


def test_bad_calls_are_named(p: TurningParams) -> None:
    vec = TurningVectorEnv(2, short(p, 0.002), autoreset_mode=AutoresetMode.DISABLED)
    with pytest.raises(gym.error.ResetNeeded):
        vec.step(np.zeros((2, 1)))
    vec.reset(seed=0)
    with pytest.raises(ValueError, match=r"actions must have shape \(2, 1\) or \(2,\), got \(3,\)"):
        vec.step(np.zeros(3))
    with pytest.raises(ValueError, match="reset_mask"):
        vec.reset(options={"reset_mask": np.array([1, 0])})
    with pytest.raises(ValueError, match="at least one"):
        vec.reset(options={"reset_mask": np.zeros(2, dtype=bool)})
    with pytest.raises(ValueError, match="unknown reset options"):
        vec.reset(options={"begin": "entry"})
    with pytest.raises(ValueError, match="a list must have num_envs=2 entries"):
        vec.reset(seed=[1, 2, 3])
    for _ in range(4):
        vec.step(np.zeros(2))
    with pytest.raises(RuntimeError, match="sub-env 0 ended and autoreset_mode is DISABLED"):
        vec.step(np.zeros(2))


# ------------------------------------------------------------------------------------------------ SB3 adapter
@pytest.mark.parametrize("randomized", [False, True])
def test_adapter_matches_dummy_vec_env(p: TurningParams, randomized: bool) -> None:
    q = short(p)
    kwargs: dict[str, Any] = {"damage_limit": 1.5e-4, "randomize": RandomConditions() if randomized else None}
    ours = TurningSB3VecEnv(num_envs=N, params=q, **kwargs)
    ref = DummyVecEnv([lambda: TurningEnv(q, **kwargs) for _ in range(N)])
    ours.seed(3)
    ref.seed(3)
    assert np.array_equal(ours.reset(), ref.reset())
    assert ours.reset_infos == ref.reset_infos
    rng = np.random.default_rng(1)
    n_done = n_trunc = 0
    for k in range(130):
        a = rng.uniform(-1, 1, (N, 1)).astype(np.float32) * (1.0 if k % 50 < 25 else 1e-4)
        r1 = ours.step(a)
        r2 = ref.step(a)
        for x, y in zip(r1[:3], r2[:3], strict=True):
            assert x.dtype == y.dtype and np.array_equal(x, y), k
        for i1, i2 in zip(r1[3], r2[3], strict=True):
            assert i1.keys() == i2.keys()
            for key in i1:
                assert type(i1[key]) is type(i2[key]) and np.array_equal(i1[key], i2[key]), (k, key)
            n_trunc += i1["TimeLimit.truncated"]
        assert ours.reset_infos == ref.reset_infos
        n_done += int(r1[2].sum())
    assert n_done > n_trunc > 0  # terminations and truncations both crossed


def test_adapter_reset_options_and_attributes(p: TurningParams) -> None:
    venv = TurningSB3VecEnv(num_envs=2, params=p)
    venv.set_options([{"start": "steady"}, {}])
    venv.seed(0)
    venv.reset()
    assert venv.reset_infos[0]["d"] == pytest.approx(venv.reset_infos[0]["d_eq"] + 1e-6, rel=1e-9)
    assert venv.reset_infos[1]["d"] == 0.0  # entry
    assert venv.get_attr("num_envs") == [2, 2]
    assert venv.env_is_wrapped(gym.Wrapper) == [False, False]
    with pytest.raises(ValueError, match="autoreset_mode DISABLED"):
        TurningSB3VecEnv(TurningVectorEnv(2))
    with pytest.raises(ValueError, match="not a lathe_env environment"):
        make_sb3_vec_env("CartPole-v1")


@pytest.mark.parametrize("algo", ["PPO", "SAC"])
def test_sb3_learns_on_the_adapter(algo: str) -> None:
    import stable_baselines3

    venv = make_sb3_vec_env(
        "lathe_env/TurningRandom-v0", n_envs=4, seed=0, env_kwargs={"params": short(lathe_env.default_params(), 0.05)}
    )
    cls = getattr(stable_baselines3, algo)
    extra: dict[str, Any] = (
        {"n_steps": 64, "batch_size": 64} if algo == "PPO" else {"learning_starts": 50, "batch_size": 32}
    )
    model = cls("MlpPolicy", venv, seed=0, policy_kwargs={"net_arch": [16, 16]}, **extra)
    model.learn(400)
    assert model.num_timesteps >= 400
    assert len(model.ep_info_buffer) >= 4  # VecMonitor reported the 100-step episodes
    action, _ = model.predict(venv.reset(), deterministic=True)
    assert action.shape == (4, 1) and np.all(np.isfinite(action))
