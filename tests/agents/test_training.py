"""``python train.py train`` end to end on tiny budgets: run folders, policy files with normalisation sidecars,
TensorBoard, kill and ``--resume``, bad input, residual policies and rl-zoo3 reading our hyperparameter files."""

from __future__ import annotations

import ast
import csv
import json
import signal
import subprocess
import sys
import time
import types
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import yaml
from conftest import load_script

pytest.importorskip("stable_baselines3")

from agents.pid import CascadePID
from agents.policy_files import SB3Policy, load_policy, normalization_stats
from agents.sb3 import make_training_env
from agents.training import HELD_OUT, checkpoint_dirs, latest_checkpoint, run_name
from lathe_env.envs.config import EnvConfig, RandomConditions
from lathe_env.evaluation import record_episode
from lathe_env.params import default_params

ROOT = Path(__file__).resolve().parents[2]
ENV = "lathe_env/TurningRandom-v0"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
NET = "dict(net_arch=[16, 16])"
ENV_KWARGS = {"action_volts": 0.05}  # the default 4-step history: observations of shape (8,)
OBS_DIM = 8

#: Tiny hyperparameter entries (rl-zoo3 format), one per algorithm.
CONFS: dict[str, dict[str, Any]] = {
    "ppo": {"n_steps": 64, "batch_size": 64, "n_epochs": 1, "policy_kwargs": NET},
    "recurrentppo": {
        "policy": "MlpLstmPolicy",
        "n_steps": 64,
        "batch_size": 64,
        "n_epochs": 1,
        "policy_kwargs": "dict(net_arch=[16, 16], lstm_hidden_size=16)",
    },
    "sac": {"learning_starts": 64, "batch_size": 32, "buffer_size": 10_000, "train_freq": 1, "policy_kwargs": NET},
    "td3": {"learning_starts": 64, "batch_size": 32, "buffer_size": 10_000, "policy_kwargs": NET},
}


train = load_script("train.py", "train")


def write_conf(folder: Path, algo: str, env_id: str = ENV, **extra: Any) -> Path:
    """A hyperparameter file with one tiny entry for ``env_id``."""
    entry = {
        "n_envs": 2,
        "policy": "MlpPolicy",
        "normalize": "dict(norm_obs=True, norm_reward=True)",
        "env_kwargs": dict(ENV_KWARGS),
        **CONFS[algo],
        **extra,
    }
    path = folder / f"{algo}_tiny.yml"
    path.write_text(yaml.safe_dump({env_id: entry}))
    return path


def train_args(algo: str, out: Path, conf: Path, timesteps: int, *extra: str) -> list[str]:
    return [
        "train",
        "--algo",
        algo,
        "--env",
        ENV,
        "--timesteps",
        str(timesteps),
        "--seed",
        "0",
        "--out",
        str(out),
        "--conf-file",
        str(conf),
        "--no-progress",
        *extra,
    ]


def read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def raw_observations(n: int = 6, steps: int = 40, env_id: str = ENV, **env_kwargs: Any) -> np.ndarray:
    """A batch of raw observations from running episodes (not the zeros of a reset)."""
    import gymnasium as gym

    rng = np.random.default_rng(1)
    obs = []
    for s in range(n):
        env = gym.make(env_id, **(env_kwargs or ENV_KWARGS))
        o, _ = env.reset(seed=s)
        for _ in range(steps + 7 * s):
            o, *_ = env.step(rng.uniform(-1, 1, size=(1,)).astype(np.float32))
        obs.append(o)
        env.close()
    return np.stack(obs)


def by_hand(obs: np.ndarray, norm: dict[str, Any]) -> np.ndarray:
    """VecNormalize's observation normalisation, written out."""
    mean, var = np.asarray(norm["mean"]), np.asarray(norm["var"])
    x = (obs.astype(np.float64) - mean) / np.sqrt(var + norm["epsilon"])
    return np.clip(x, -norm["clip_obs"], norm["clip_obs"]).astype(np.float32)


# ------------------------------------------------------------------------------------------ rl-zoo3 smoke
def test_rl_zoo3_enjoy_imports_with_the_sb3_extra() -> None:
    """``python -m rl_zoo3.enjoy`` (rl-zoo3's way to watch a model) needs ``requests``, which rl-zoo3 does not
    declare: the sb3 extra installs it."""
    pytest.importorskip("rl_zoo3")
    out = subprocess.run([sys.executable, "-c", "import rl_zoo3.enjoy"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr


def test_rl_zoo3_trains_from_our_hyperparameter_file(tmp_path: Path) -> None:
    pytest.importorskip("rl_zoo3")
    cmd = [
        sys.executable,
        "-m",
        "rl_zoo3.train",
        "--algo",
        "sac",
        "--env",
        "lathe_env/Turning-v0",
        "--gym-packages",
        "lathe_env",
        "--conf-file",
        "agents/hyperparams/sac.yml",
        "-n",
        "300",
        "--eval-freq",
        "-1",
        "--log-folder",
        str(tmp_path),
        "-params",
        "learning_starts:100",
        "--seed",
        "0",
        "--num-threads",
        "1",
    ]
    proc = subprocess.run(cmd, cwd=ROOT, timeout=240, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    zips = sorted(tmp_path.rglob("*.zip"))
    assert [z.name for z in zips] == ["lathe_env-Turning-v0.zip"]
    assert "Normalization activated" in proc.stdout  # our "dict(...)" normalize string was understood
    # the env options of our entry reached the env (rl-zoo3 prints them as a dict)
    entry = yaml.safe_load((ROOT / "agents/hyperparams/sac.yml").read_text())["lathe_env/Turning-v0"]
    line = next(ln for ln in proc.stdout.splitlines() if ln.startswith("env_kwargs="))
    assert ast.literal_eval(line.removeprefix("env_kwargs=")) == entry["env_kwargs"]

    # the run folder is scored as trained: its env options from config.yml, its normaliser from vecnormalize.pkl
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    run = zips[0].parent
    policy = load_policy(run)
    assert policy.algo == "sac"
    assert policy.env_config == EnvConfig(**entry["env_kwargs"])
    obs = raw_observations(env_id="lathe_env/Turning-v0", **entry["env_kwargs"])
    dummy = DummyVecEnv([lambda: gym.make("lathe_env/Turning-v0", **entry["env_kwargs"])])
    vn = VecNormalize.load(str(run / "lathe_env-Turning-v0" / "vecnormalize.pkl"), dummy)
    np.testing.assert_allclose(policy.normalize(obs), vn.normalize_obs(obs), rtol=1e-6, atol=1e-6)


def test_a_plain_sb3_model_is_scored_through_its_own_normaliser(tmp_path: Path) -> None:
    # trained outside this project: SB3's make_vec_env and VecNormalize, saved the SB3 way (no record)
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    kwargs = {"action_volts": 0.05}
    venv = VecNormalize(make_vec_env("lathe_env/Turning-v0", n_envs=2, seed=0, env_kwargs=kwargs))
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, n_epochs=1, policy_kwargs={"net_arch": [8]})
    model.learn(128)
    model.save(tmp_path / "mine.zip")
    venv.save(str(tmp_path / "vecnormalize.pkl"))
    with pytest.raises(ValueError, match="no model record"):
        load_policy(tmp_path / "mine.zip")  # options and normaliser unknown: refused, not scored wrongly
    policy = load_policy(
        tmp_path / "mine.zip", env_config=EnvConfig(**kwargs), vecnormalize=tmp_path / "vecnormalize.pkl"
    )
    obs = raw_observations(env_id="lathe_env/Turning-v0", **kwargs)
    np.testing.assert_allclose(policy.normalize(obs), venv.normalize_obs(obs), rtol=1e-6, atol=1e-6)
    # and from the command line
    args = ["evaluate", "--policy", str(tmp_path / "mine.zip"), "--reduced", "--out", str(tmp_path / "out"),
            "--env", "lathe_env/Turning-v0", "--env-kwargs", '{"action_volts": 0.05}',
            "--vecnormalize", str(tmp_path / "vecnormalize.pkl")]  # fmt: skip
    assert train.main(args) == 0


# ------------------------------------------------------------------------------------------ kill and resume
def test_kill_and_resume_sac(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    conf = write_conf(tmp_path, "sac")
    out = tmp_path / "runs"
    run_dir = out / run_name("sac", ENV, 0)
    log = tmp_path / "killed.log"
    args = train_args("sac", out, conf, 100_000, "--checkpoint-freq", "400", "--eval-freq", "0", "--no-tensorboard")
    with log.open("w") as fh:
        proc = subprocess.Popen([sys.executable, "train.py", *args], cwd=ROOT, stdout=fh, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 120
        while latest_checkpoint(run_dir) is None:
            assert proc.poll() is None, f"train.py exited with {proc.returncode}: {log.read_text()[-3000:]}"
            assert time.monotonic() < deadline, "no checkpoint after 120 s"
            time.sleep(0.2)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL
    assert not (run_dir / f"{run_name('sac', ENV, 0)}.zip").exists()  # killed long before the end

    ckpt = latest_checkpoint(run_dir)
    assert ckpt is not None
    killed = json.loads((ckpt / "state.json").read_text())
    step = int(killed["num_timesteps"])
    assert ckpt.name == f"step_{step:012d}"
    assert step >= 400 and step % 2 == 0
    assert {"model.zip", "vecnormalize.pkl", "replay_buffer.pkl", "state.json"} <= {p.name for p in ckpt.iterdir()}
    # one transition per env and step; the callback runs before the step's own transitions are stored
    assert killed["replay_buffer_size"] in (step // 2 - 1, step // 2)

    # an incomplete checkpoint (killed while writing: no state.json) is ignored, even a newer one
    partial = run_dir / "checkpoints" / f"step_{step + 100:012d}"
    partial.mkdir(exist_ok=True)
    (partial / "model.zip").write_bytes(b"half a zip")
    assert latest_checkpoint(run_dir) == ckpt
    assert [s for s, _ in checkpoint_dirs(run_dir)] == [step]

    resumed_args = train_args("sac", out, conf, step + 300, "--checkpoint-freq", "400", "--eval-freq", "0")
    assert train.main([*resumed_args, "--no-tensorboard", "--resume"]) == 0
    assert f"resumed from step {step}" in capsys.readouterr().out

    name = run_name("sac", ENV, 0)
    meta = json.loads((run_dir / f"{name}.json").read_text())
    assert meta["resumed_from"] == step
    assert meta["num_timesteps"] == step + 300
    assert meta["train_config"]["resume"] is True
    final = latest_checkpoint(run_dir)
    assert final is not None and final.name == f"step_{step + 300:012d}"
    state = json.loads((final / "state.json").read_text())
    assert state["num_timesteps"] == step + 300
    assert state["replay_buffer_size"] >= killed["replay_buffer_size"]
    # the killed run's transitions were carried over: (step + 300) / 2 env steps in all
    assert state["replay_buffer_size"] - killed["replay_buffer_size"] == 150
    # the newest and the one before are kept (the fallback if the newest is damaged), older ones pruned
    assert [s for s, _ in checkpoint_dirs(run_dir)] == [step, step + 300]
    rows = read_csv(run_dir / "evaluations.csv")
    assert [float(r["step"]) for r in rows] == [step + 300]

    # a fresh run into the same folder would overwrite it: refused
    assert train.main([*train_args("sac", out, conf, 256, "--eval-freq", "0"), "--no-tensorboard"]) == 2
    err = capsys.readouterr().err
    assert "--resume" in err and str(run_dir) in err
    assert latest_checkpoint(run_dir) == final


def test_resumed_checkpointer_waits_for_the_next_multiple(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import agents.training as training

    written: list[int] = []
    monkeypatch.setattr(training, "write_checkpoint", lambda model, *a, **k: written.append(model.num_timesteps))
    model = types.SimpleNamespace(num_timesteps=400, get_env=lambda: None, logger=None)
    _, checkpointer_cls = training._callbacks()
    cb = checkpointer_cls(400, tmp_path, "sac")
    cb.init_callback(model)  # as model.learn(..., reset_num_timesteps=False) after loading step 400
    for step in range(402, 1202, 2):
        model.num_timesteps = step
        cb.on_step()
        cb.on_rollout_start()  # the next rollout (off-policy: of one step): after the transition and the update
    assert written == [800, 1200]


# ------------------------------------------------------------------------------------------ every algorithm
@pytest.mark.parametrize("algo", ["ppo", "sac", "td3", "recurrentppo"])
def test_train_writes_run_and_policy(algo: str, tmp_path: Path) -> None:
    if algo == "recurrentppo":
        pytest.importorskip("sb3_contrib")
    conf = write_conf(tmp_path, algo)
    out = tmp_path / "runs"
    args = train_args(algo, out, conf, 256, "--eval-freq", "0", "--no-tensorboard")
    assert train.main(args) == 0
    name = f"{algo}_TurningRandom-v0_seed0"
    run_dir = out / name
    assert [p.name for p in out.iterdir()] == [name]
    files = {p.name for p in run_dir.iterdir()}
    assert {f"{name}.zip", f"{name}.json", f"{name}_curve.png", "config.json", "evaluations.csv"} <= files
    assert "tb" not in files
    assert not [f for f in files if f.endswith(".tmp") or ".tmp." in f]  # no temporary file left behind
    assert (run_dir / f"{name}_curve.png").read_bytes()[:8] == PNG_MAGIC

    meta = json.loads((run_dir / f"{name}.json").read_text())
    assert meta["algo"] == algo
    assert meta["env_id"] == ENV
    assert meta["env_kwargs"] == ENV_KWARGS
    assert meta["seed"] == 0
    assert meta["n_envs"] == 2
    assert meta["num_timesteps"] >= 256
    assert meta["resumed_from"] is None
    assert meta["command"] == "python train.py " + " ".join(args)
    assert meta["hyperparams"]["policy_kwargs"] == CONFS[algo]["policy_kwargs"]
    norm = meta["normalization"]
    assert np.shape(norm["mean"]) == (OBS_DIM,) and np.shape(norm["var"]) == (OBS_DIM,)
    assert np.all(np.isfinite(norm["mean"])) and np.all(np.asarray(norm["var"]) > 0)
    assert norm["count"] >= 256
    assert norm["clip_obs"] == 10.0 and norm["epsilon"] == 1e-8
    config = json.loads((run_dir / "config.json").read_text())
    assert config["algo"] == algo and config["timesteps"] == 256
    assert config["train_config"]["conf_file"] == str(conf)

    rows = read_csv(run_dir / "evaluations.csv")
    assert len(rows) == 1
    assert float(rows[0]["step"]) == meta["num_timesteps"]
    assert float(rows[0]["rms_um"]) == meta["final_eval"]["rms_um"] > 0
    assert 0.0 <= float(rows[0]["no_chatter"]) <= 1.0
    assert meta["held_out"]["rpm_grid"] == list(HELD_OUT.rpm_grid)

    # the policy file: raw observations in, the model on the normalised ones out
    model_path = run_dir / f"{name}.zip"
    policy = load_policy(model_path)
    assert policy.algo == algo and policy.name == name
    # the record carries every env option: the id's own (TurningRandom-v0 draws conditions) and the run's
    assert policy.env_config == EnvConfig(randomize=RandomConditions(), **ENV_KWARGS)
    assert EnvConfig.from_dict(meta["env_config"]) == policy.env_config
    assert policy.residual_volts is None
    obs = raw_observations()
    assert obs.shape == (6, OBS_DIM)
    obs_n = by_hand(obs, norm)
    assert np.abs(obs_n).max() > 0.1  # not a trivial batch
    np.testing.assert_allclose(policy.normalize(obs), obs_n, rtol=1e-6, atol=1e-6)
    starts = np.ones(len(obs), dtype=bool)
    got, got_state = policy.predict(obs, episode_start=starts, deterministic=True)
    want, want_state = policy.model.predict(obs_n, episode_start=starts, deterministic=True)
    assert got.shape == (6, 1)
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-6)
    # a second step with the carried state (the LSTM's for recurrentppo, None otherwise)
    got2, _ = policy.predict(obs[::-1], got_state, ~starts, deterministic=True)
    want2, _ = policy.model.predict(obs_n[::-1], want_state, ~starts, deterministic=True)
    np.testing.assert_allclose(got2, want2, rtol=1e-5, atol=1e-6)
    if algo == "recurrentppo":
        assert got_state is not None

    # train.py evaluate scores it on the reduced protocol with its env options
    ev = tmp_path / "eval"
    assert train.main(["evaluate", "--policy", str(model_path), "--reduced", "--out", str(ev)]) == 0
    runs = read_csv(ev / f"eval_{name}.csv")
    assert len(runs) == 4
    assert {r["policy"] for r in runs} == {name}
    assert all(float(r["rms_um"]) > 0 for r in runs)


def test_td3_action_noise_keys_of_rl_zoo3(tmp_path: Path) -> None:
    conf = write_conf(tmp_path, "td3", noise_type="normal", noise_std=0.1)
    out = tmp_path / "runs"
    assert train.main(train_args("td3", out, conf, 64, "--eval-freq", "0", "--checkpoint-freq", "0")) == 0
    meta = json.loads((out / run_name("td3", ENV, 0) / f"{run_name('td3', ENV, 0)}.json").read_text())
    assert meta["hyperparams"]["noise_std"] == 0.1


# ------------------------------------------------------------------------------------------------ TensorBoard
def test_tensorboard_logs_held_out_evaluations(tmp_path: Path) -> None:
    ea_mod = pytest.importorskip("tensorboard.backend.event_processing.event_accumulator")
    conf = write_conf(tmp_path, "ppo")
    out = tmp_path / "runs"
    assert train.main(train_args("ppo", out, conf, 256, "--eval-freq", "128", "--checkpoint-freq", "0")) == 0
    run_dir = out / run_name("ppo", ENV, 0)
    assert not (run_dir / "checkpoints").exists()  # --checkpoint-freq 0: none
    rows = read_csv(run_dir / "evaluations.csv")
    assert [float(r["step"]) for r in rows] == [128.0, 256.0]
    events = sorted((run_dir / "tb").rglob("events.out.tfevents.*"))
    assert events
    scalars: dict[str, list[Any]] = {}
    for path in events:
        acc = ea_mod.EventAccumulator(str(path), size_guidance={ea_mod.SCALARS: 0})
        acc.Reload()
        for tag in acc.Tags()["scalars"]:
            scalars.setdefault(tag, []).extend(acc.Scalars(tag))
    assert {"eval/rms_um", "eval/no_chatter", "eval/score", "eval/u_rms_V"} <= set(scalars)
    assert any(t.startswith("train/") for t in scalars)  # SB3's own logs go to the same run
    rms = sorted(scalars["eval/rms_um"], key=lambda e: e.step)
    assert [e.step for e in rms] == [128, 256]
    np.testing.assert_allclose([e.value for e in rms], [float(r["rms_um"]) for r in rows], rtol=1e-6)


# -------------------------------------------------------------------------------------------------- bad input
def test_unknown_algo_exits_2_and_writes_nothing(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "runs"
    conf = write_conf(tmp_path, "ppo")
    assert train.main(train_args("dqn2", out, conf, 256)) == 2
    err = capsys.readouterr().err
    assert "'dqn2'" in err and "error" in err
    assert not out.exists()


def test_unknown_env_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "runs"
    args = train_args("ppo", out, write_conf(tmp_path, "ppo"), 256)
    args[args.index("--env") + 1] = "lathe_env/Milling-v0"
    assert train.main(args) == 2
    assert "lathe_env/Milling-v0" in capsys.readouterr().err
    assert not out.exists()


def test_conf_file_without_the_env_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "runs"
    conf = write_conf(tmp_path, "ppo", env_id="lathe_env/Turning-v0")  # an entry, but not for TurningRandom-v0
    assert train.main(train_args("ppo", out, conf, 256)) == 2
    err = capsys.readouterr().err
    assert str(conf) in err and ENV in err and "lathe_env/Turning-v0" in err
    assert not out.exists()
    missing = tmp_path / "nope.yml"
    assert train.main(train_args("ppo", out, missing, 256)) == 2
    assert str(missing) in capsys.readouterr().err


def test_resume_without_checkpoint_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "runs"
    assert train.main([*train_args("ppo", out, write_conf(tmp_path, "ppo"), 256), "--resume"]) == 2
    err = capsys.readouterr().err
    assert "--resume" in err and "no complete checkpoint" in err
    assert not out.exists()


def test_bad_hyperparameter_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "runs"
    conf = write_conf(tmp_path, "ppo", learning_rate="exp_1e-3")
    assert train.main(train_args("ppo", out, conf, 256)) == 2
    assert "learning_rate" in capsys.readouterr().err
    assert not out.exists()


# --------------------------------------------------------------------------------------------------- residual
def test_residual_policy_with_zero_action_is_the_pid(monkeypatch: pytest.MonkeyPatch) -> None:
    from stable_baselines3 import PPO

    residual = 0.005
    venv = make_training_env("lathe_env/Turning-v0", 2, 0, {}, {"norm_obs": True}, residual_volts=residual)
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, seed=0, device="cpu", policy_kwargs={"net_arch": [16]})
    norm = normalization_stats(venv)
    assert norm is not None
    policy = SB3Policy(model, norm, {}, "residual", "ppo", residual_volts=residual)

    # the action of the trained-from-scratch model is not zero: the residual adds exactly k x action
    pid = CascadePID()
    obs = raw_observations(env_id="lathe_env/Turning-v0", history=4)
    act, _ = model.predict(policy.normalize(obs), deterministic=True)
    base, _ = pid.predict(obs)
    got, _ = policy.predict(obs)
    np.testing.assert_allclose(got, base + residual / pid.u_max * act, rtol=1e-6, atol=1e-9)

    # with a zero action it is the tuned PID, step by step over a whole episode
    calls: list[int] = []

    def zero_predict(observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True) -> Any:
        calls.append(1)
        return np.zeros((np.asarray(observation).shape[0], 1), dtype=np.float32), state

    monkeypatch.setattr(model, "predict", zero_predict)
    p = default_params()
    want = record_episode(CascadePID(), p, seed=3)
    got_rec = record_episode(policy, p, seed=3)
    n = p.sim.max_steps
    assert len(calls) == n and want["u"].shape == (n,)
    assert np.abs(want["u"]).max() > 1e-3  # the PID acts
    np.testing.assert_allclose(got_rec["u"], want["u"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(got_rec["vibration"], want["vibration"], rtol=0, atol=1e-18)
    venv.close()


def test_residual_wrapper_with_zero_action_is_the_pid() -> None:
    from lathe_env.envs.sb3 import make_sb3_vec_env

    venv = make_training_env("lathe_env/Turning-v0", 2, 5, {}, None, residual_volts=0.005)
    ref = make_sb3_vec_env("lathe_env/Turning-v0", n_envs=2, seed=5)
    pid = CascadePID()
    obs_r, obs = venv.reset(), ref.reset()
    np.testing.assert_array_equal(obs_r, obs)
    state, start = None, np.ones(2, dtype=bool)
    u_r, u = [], []
    for _ in range(400):
        act, state = pid.predict(np.asarray(obs), state, start)
        obs, _, dones, infos = ref.step(act)
        start = dones
        obs_r, _, _, infos_r = venv.step(np.zeros((2, 1), dtype=np.float32))
        u.append([i["u"] for i in infos])
        u_r.append([i["u"] for i in infos_r])
    np.testing.assert_array_equal(obs_r, obs)
    assert np.abs(u).max() > 1e-3
    np.testing.assert_allclose(u_r, u, rtol=0, atol=1e-12)
    venv.close()
    ref.close()


def test_a_run_on_the_realistic_rig_is_evaluated_on_it(tmp_path: Path) -> None:
    """A v1 id trains, is evaluated on held-out conditions of v1 (its observations are v1's), and its record
    carries the rig version, so that the model loads and scores on v1."""
    env_id = "lathe_env/Turning-v1"
    conf = write_conf(tmp_path, "ppo", env_id)
    out = tmp_path / "runs"
    args = [*train_args("ppo", out, conf, 256, "--eval-freq", "0", "--no-tensorboard")]
    args[args.index(ENV)] = env_id
    assert train.main(args) == 0
    name = "ppo_Turning-v1_seed0"
    meta = json.loads((out / name / f"{name}.json").read_text())
    assert meta["env_config"]["version"] == 1
    assert meta["final_eval"]["rms_um"] > 0
    policy = load_policy(out / name / f"{name}.zip")
    assert policy.env_config.version == 1


def test_the_best_model_by_the_selection_score_is_kept_and_shipped(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Every evaluation that lowers the model-selection score saves the model as ``best/`` (with that evaluation
    in its record); ``--ship best --save-to`` copies it, not the final one. Scores are faked: 5, 2, 3 (at 256,
    512 and 768 steps)."""
    from agents import training

    scores = iter([5.0, 2.0, 3.0])

    def fake(model: Any, *a: Any, **k: Any) -> dict[str, float]:
        s = next(scores)
        return {"rms_um": s, "no_chatter": 1.0, "u_rms_V": 0.0, "score": s}

    monkeypatch.setattr(training, "held_out_score", fake)
    conf = write_conf(tmp_path, "ppo")
    out, models = tmp_path / "runs", tmp_path / "models"
    args = train_args("ppo", out, conf, 768, "--eval-freq", "256", "--no-tensorboard", "--checkpoint-freq", "0")
    assert train.main([*args, "--ship", "best", "--save-to", str(models)]) == 0
    name = "ppo_TurningRandom-v0_seed0"
    rows = read_csv(out / name / "evaluations.csv")
    assert [float(r["score"]) for r in rows] == [5.0, 2.0, 3.0]
    best = json.loads((out / name / "best" / f"{name}.json").read_text())
    assert best["selected"]["score"] == 2.0 and best["num_timesteps"] == int(float(rows[1]["step"]))
    shipped = json.loads((models / f"{name}.json").read_text())
    assert shipped["selected"]["score"] == 2.0  # the best, not the final (3.0)
    assert json.loads((out / name / f"{name}.json").read_text())["final_eval"]["score"] == 3.0
    assert (models / f"{name}.zip").read_bytes() == (out / name / "best" / f"{name}.zip").read_bytes()
    assert load_policy(models / f"{name}.zip").name == name  # a complete record
