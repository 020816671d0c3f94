"""SB3 against SBX (the JAX port of SB3 by its authors): SAC's training speed and the score it reaches at equal
steps on ``lathe_env/TurningRandom-v2``, with the same settings.

Run ``.venv/bin/python bench/backends.py --backend sb3|sbx [--steps 100000] [--seed 0] [--out DIR]`` once per
backend (one process each: torch and JAX do not share one); each writes ``DIR/<backend>_seed<seed>.json`` and
prints one line. ``--table`` prints the markdown table of every file in ``DIR``. SBX needs ``pip install
sbx-rl`` (not a dependency of the package).

The settings are ``agents/hyperparams/sac.yml``'s ``TurningRandom-v1`` entry (4 envs, VecNormalize of the
observation and the reward, lr 6.79e-4, batch 512, tau 0.03, gamma 0.99, target entropy -4.8, two layers of 128,
4000 learning starts, one gradient step per vector step) with its env options, on v2's rig and process; both
backends get ``net_arch`` only (SBX's actor has no ``log_std_init``). torch runs on one thread (on 2 cores about
7 x faster beside the simulation than its default, measured on ``evaluate``); JAX on its default.

Reported: the wall time per 100k steps after the learning starts (the rate over the steps after them, so that
the warm-up without gradient steps does not flatter either), and the score at the end: the mean undiscounted
return and the mean steady vibration RMS (last half of the episode) of the deterministic policy on eight fixed
episodes (seeds 1000-1007) of the same env, the observation normalised by the training statistics. Machines are
shared and noisy: the two runs are sequential processes, so their ratio carries that noise.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

ENV_ID = "lathe_env/TurningRandom-v2"
ENV_KWARGS: dict[str, Any] = {"history": 16, "start": "entry", "reward": "log", "effort_weight": 0.00707,
                              "log_floor": 1.0e-8}  # fmt: skip
SAC_KWARGS: dict[str, Any] = {
    "learning_rate": 6.79e-4, "buffer_size": 300_000, "batch_size": 512, "tau": 0.03, "gamma": 0.99,
    "train_freq": 1, "gradient_steps": 1, "learning_starts": 4000, "target_entropy": -4.8,
    "policy_kwargs": {"net_arch": [128, 128]},
}  # fmt: skip
EVAL_SEEDS = tuple(range(1000, 1008))


def _sac(backend: str) -> Any:
    if backend == "sb3":
        import torch
        from stable_baselines3 import SAC

        torch.set_num_threads(1)
        return SAC
    try:
        from sbx import SAC as SBX_SAC
    except ImportError as exc:  # pragma: no cover - depends on the host
        raise SystemExit(f"backend sbx needs the package sbx-rl (pip install sbx-rl): {exc}") from exc
    return SBX_SAC


class _Clock:
    """The wall time at which the learning starts are over (a callback of either backend)."""

    def __init__(self, starts: int) -> None:
        from stable_baselines3.common.callbacks import BaseCallback

        clock = self

        class Cb(BaseCallback):
            def _on_step(self) -> bool:
                if clock.t_start is None and self.num_timesteps >= starts:
                    clock.t_start, clock.step_start = time.perf_counter(), self.num_timesteps
                return True

        self.t_start: float | None = None
        self.step_start = 0
        self.callback = Cb()


def _score(model: Any, venv: Any) -> tuple[float, float]:
    """Mean return and mean steady RMS [um] of the deterministic policy on :data:`EVAL_SEEDS`."""
    import gymnasium as gym

    import lathe_env  # noqa: F401  (registers the ids)

    returns, rms = [], []
    for s in EVAL_SEEDS:
        env = gym.make(ENV_ID, **ENV_KWARGS)
        obs, _ = env.reset(seed=s)
        total, vib, done = 0.0, [], False
        while not done:
            act, _ = model.predict(venv.normalize_obs(obs[None, :]), deterministic=True)
            obs, r, term, trunc, info = env.step(np.asarray(act)[0])
            total += float(r)
            vib.append(float(info["vibration"]))
            done = term or trunc
        half = np.asarray(vib[len(vib) // 2 :])
        returns.append(total)
        rms.append(float(np.sqrt(np.mean(half**2))) * 1e6)
        env.close()
    return float(np.mean(returns)), float(np.mean(rms))


def run(backend: str, steps: int, seed: int, out: Path) -> dict[str, Any]:
    """Train SAC of ``backend`` for ``steps`` and score it; writes and returns the record."""
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    import lathe_env  # noqa: F401

    cls = _sac(backend)
    venv = VecNormalize(make_vec_env(ENV_ID, n_envs=4, seed=seed, env_kwargs=ENV_KWARGS), clip_reward=10.0)
    model = cls("MlpPolicy", venv, seed=seed, verbose=0, **SAC_KWARGS)
    clock = _Clock(SAC_KWARGS["learning_starts"])
    t0 = time.perf_counter()
    model.learn(steps, callback=clock.callback)
    wall = time.perf_counter() - t0
    venv.training = False
    ret, rms = _score(model, venv)
    learning = wall - (clock.t_start - t0) if clock.t_start is not None else float("nan")
    per_100k = learning / max(steps - clock.step_start, 1) * 1e5
    rec = {"backend": backend, "seed": seed, "steps": steps, "wall_s": wall, "wall_per_100k_s": per_100k,
           "eval_return": ret, "eval_rms_um": rms, "omp_threads": os.environ.get("OMP_NUM_THREADS", "")}  # fmt: skip
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{backend}_seed{seed}.json").write_text(json.dumps(rec, indent=1) + "\n")
    return rec


def table(out: Path) -> str:
    """The markdown table of the records in ``out``."""
    rows = [json.loads(f.read_text()) for f in sorted(out.glob("*_seed*.json"))]
    lines = ["| backend | seed | steps | wall [s] | wall per 100k steps [s] | eval return | eval steady RMS [um] |",
             "|---|---:|---:|---:|---:|---:|---:|"]  # fmt: skip
    for r in rows:
        lines.append(f"| {r['backend']} | {r['seed']} | {r['steps']} | {r['wall_s']:.0f} | "
                     f"{r['wall_per_100k_s']:.0f} | {r['eval_return']:.1f} | {r['eval_rms_um']:.3g} |")  # fmt: skip
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--backend", choices=("sb3", "sbx"))
    ap.add_argument("--steps", type=int, default=100_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("results/backends"))
    ap.add_argument("--table", action="store_true", help="print the table of the records in --out")
    a = ap.parse_args(argv)
    if a.table:
        print(table(a.out))
        return
    if a.backend is None:
        ap.error("--backend is required (or --table)")
    if a.steps <= SAC_KWARGS["learning_starts"]:
        ap.error(f"--steps must exceed the learning starts ({SAC_KWARGS['learning_starts']})")
    rec = run(a.backend, a.steps, a.seed, a.out)
    print(json.dumps(rec))


if __name__ == "__main__":
    main()
