"""``max_episode_steps`` on every registered spec (Gymnasium's ``TimeLimit``, the horizon libraries read) and the
envs' own truncation after ``params.sim.episode_s``: they agree on the defaults; a longer parameter set is told
(a warning naming the keyword that makes it whole) and runs whole with that keyword."""

from __future__ import annotations

import re
import warnings

import gymnasium as gym
import numpy as np
import pytest

import lathe_env
from lathe_env.envs.vector_env import TurningVectorEnv

IDS = [
    "lathe_env/Turning-v1",
    "lathe_env/TurningRandom-v1",
    "lathe_env/Turning-v0",
    "lathe_env/TurningRandom-v0",
    "lathe_env/TurningRL-v0",
]


def _episode_length(env: gym.Env) -> tuple[int, bool]:  # type: ignore[type-arg]
    n = 0
    while True:
        *_, term, trunc, _ = env.step(np.zeros(1, dtype=np.float32))
        n += 1
        if term or trunc:
            return n, bool(trunc)


@pytest.mark.parametrize("env_id", IDS)
def test_every_spec_has_the_default_episode_as_its_limit(env_id: str) -> None:
    spec = gym.spec(env_id)
    version = int(spec.kwargs.get("version", 0))
    assert spec.max_episode_steps == lathe_env.default_params(version).sim.max_steps == 2000
    env = gym.make(env_id)
    assert isinstance(env, gym.wrappers.TimeLimit)


def test_the_limit_and_the_env_end_the_default_episode_together() -> None:
    env = gym.make("lathe_env/Turning-v1", start="steady")
    env.reset(seed=0)
    assert _episode_length(env) == (2000, True)
    assert env.unwrapped._batch.steps[0] == 2000  # type: ignore[attr-defined]  # the env's own count agrees


def test_a_longer_episode_is_told_and_runs_whole_with_the_keyword() -> None:
    p = lathe_env.default_params(1)
    p = p.replace(sim=p.sim.replace(episode_s=1.5))
    env = gym.make("lathe_env/Turning-v1", params=p, start="steady")
    with pytest.warns(UserWarning, match=re.escape("max_episode_steps=2000 ends this env's episode of 3000")):
        env.reset(seed=0)
    assert _episode_length(env) == (2000, True)  # what the warning said: the registered TimeLimit cut it
    whole = gym.make("lathe_env/Turning-v1", params=p, start="steady", max_episode_steps=3000)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the TimeLimit it has is long enough: no warning
        whole.reset(seed=0)
    assert _episode_length(whole) == (3000, True)


def test_the_vector_env_takes_max_episode_steps() -> None:
    p = lathe_env.default_params(1)
    p = p.replace(sim=p.sim.replace(episode_s=1.5))
    kw = {"vectorization_mode": "vector_entry_point", "params": p, "start": "steady"}
    with pytest.warns(UserWarning, match=re.escape("pass max_episode_steps=3000")):
        venv = gym.make_vec("lathe_env/Turning-v1", num_envs=2, **kw)  # make_vec passes the registered 2000
    assert list(venv.unwrapped.batch.max_steps) == [2000, 2000]
    venv = gym.make_vec("lathe_env/Turning-v1", num_envs=2, max_episode_steps=3000, **kw)
    assert list(venv.unwrapped.batch.max_steps) == [3000, 3000]
    venv.reset(seed=0)
    n = 0
    while True:
        *_, term, trunc, _ = venv.step(np.zeros((2, 1), dtype=np.float32))
        n += 1
        if trunc.any() or term.any():
            break
    assert n == 3000 and trunc.all()
    with pytest.raises(ValueError, match="max_episode_steps"):
        TurningVectorEnv(2, max_episode_steps=0)
