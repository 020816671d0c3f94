"""Gymnasium's ``RecordVideo`` on the env: an episode's frames written as an MP4 (the plot extra has moviepy)."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import lathe_env

pytest.importorskip("moviepy")
pytest.importorskip("matplotlib")


def test_record_video_writes_an_episode(tmp_path: Path) -> None:
    p = lathe_env.default_params(1)
    p = p.replace(sim=p.sim.replace(episode_s=0.1))  # 200 control steps, 200 frames
    env = gym.wrappers.RecordVideo(
        gym.make("lathe_env/Turning-v1", params=p, render_mode="rgb_array"),
        str(tmp_path),
        episode_trigger=lambda _k: True,
        disable_logger=True,
    )
    env.reset(seed=0)
    n = 0
    while True:
        *_, term, trunc, _ = env.step(np.array([0.1], np.float32))
        n += 1
        if term or trunc:
            break
    env.close()
    assert n == 200
    videos = list(tmp_path.glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 10_000
