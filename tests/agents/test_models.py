"""The shipped trained models: each loads, carries its record, and reproduces its rows of the committed benchmark
of its rig (results/benchmark_runs.csv.gz for TurningRandom-v0, results/v1/benchmark_runs.csv.gz for TurningRandom-v1,
written by `make demo`) when evaluated again on that rig's default protocol (at two of the four widths; on
TurningRandom-v1 its first seed's runs)."""

from __future__ import annotations

import csv
import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import pytest

from agents.policy_files import env_config_for, load_policy
from lathe_env.evaluation import default_protocol, evaluate
from lathe_env.evaluation.tables import open_runs

ROOT = Path(__file__).resolve().parents[2]
MODELS = sorted((ROOT / "models").rglob("*.zip"))
#: Per rig version: the env id the models are trained on, the benchmark's runs and how many a policy has there.
RIGS = {
    0: ("TurningRandom-v0", ROOT / "results" / "benchmark_runs.csv.gz", 60),
    1: ("TurningRandom-v1", ROOT / "results" / "v1" / "benchmark_runs.csv.gz", 180),
    2: ("TurningRobust-v2", ROOT / "results" / "v2" / "benchmark_runs.csv.gz", 180),
}


def _version(path: Path) -> int:
    return 2 if "_TurningRobust-v2_" in path.stem else 1 if "_TurningRandom-v1_" in path.stem else 0


#: The models whose benchmark rows are reproduced: all of v0 and v1, and of v2 (SBX's JAX models, whose load and
#: first predict cost seconds each) the first seed of each set-up; the others' records are checked all the same.
REPRODUCED = [m for m in MODELS if _version(m) < 2 or m.stem.endswith("_seed0")]


def _name(path: Path) -> str:
    """The benchmark's name of a model: its stem, or under a subfolder of models/ (another set-up of the same
    algorithm and seed, such as condition/) its relative path, as `train.py benchmark` names it."""
    rel = path.relative_to(ROOT / "models").with_suffix("")
    return rel.as_posix() if rel.parent != Path(".") else path.stem


def test_models_are_shipped() -> None:
    # the README's benchmark promises SAC and PPO models, three training seeds of the best
    names = {m.stem for m in MODELS}
    assert any(n.startswith("sac_TurningRandom-v0_seed") for n in names), names
    assert any(n.startswith("ppo_TurningRandom-v0_seed") for n in names), names
    seeds: dict[str, int] = {}
    for n in names:
        if "_TurningRandom-v0_seed" in n:
            algo = n.split("_TurningRandom-v0_seed")[0]
            seeds[algo] = seeds.get(algo, 0) + 1
    assert max(seeds.values()) >= 3, seeds
    # the realistic rig (docs/benchmark.md lists them): SAC, TD3, PPO and RecurrentPPO over three training seeds
    algos = ("sac", "td3", "ppo", "recurrentppo")
    v1_seeds = {a: sum(n.startswith(f"{a}_TurningRandom-v1_seed") for n in names) for a in algos}
    assert min(v1_seeds.values()) >= 3, v1_seeds
    # TD3 as a residual on the scheduled LQG, three seeds, each with its base in the record
    residual = [m for m in MODELS if m.parent.name == "residual_lqg"]
    assert len(residual) >= 3, residual
    for m in residual:
        meta = json.loads(m.with_suffix(".json").read_text())
        assert meta["residual_on"] == "lqg" and meta["residual_volts"] > 0, m
    # the real cut (docs/training.md): SAC and TD3 over three seeds, and TD3 as a residual on the practical LQG,
    # each trained with SBX and chosen by the machinist's score
    v2 = [m for m in MODELS if _version(m) == 2]
    for algo, folder in (("sac", "v2"), ("td3", "v2"), ("td3", "td3_residual_lqg")):
        mine = [m for m in v2 if m.parent.name == folder and m.stem.startswith(f"{algo}_")]
        assert len(mine) >= 3, (algo, folder, mine)
        for m in mine:
            meta = json.loads(m.with_suffix(".json").read_text())
            assert meta["backend"] == "sbx" and meta["train_config"]["selection"] == "machinist", m
            assert (meta["residual_on"] == "lqg") == (folder == "td3_residual_lqg"), m


@pytest.mark.parametrize("path", MODELS, ids=[_name(m) for m in MODELS])
def test_model_record_is_complete(path: Path) -> None:
    meta = json.loads(path.with_suffix(".json").read_text())
    for key in ("algo", "env_id", "env_kwargs", "seed", "num_timesteps", "command", "hyperparams", "normalization"):
        assert key in meta, key
    env = RIGS[_version(path)][0]
    assert meta["env_id"] == f"lathe_env/{env}"
    assert env_config_for(meta["env_id"], meta["env_kwargs"]).version == _version(path)
    assert path.stem == f"{meta['algo']}_{env}_seed{meta['seed']}"
    assert meta["command"].startswith(("python train.py train", "python train.py sweep"))
    assert (path.parent / f"{path.stem}_curve.png").stat().st_size > 10_000
    # small files: SBX stores its train states (parameters, Adam moments, target networks) pickled in the zip's
    # data, 3.5 MB for SAC's two layers of 128
    assert path.stat().st_size < (4_000_000 if meta.get("backend") == "sbx" else 2_000_000)


@pytest.mark.parametrize("path", REPRODUCED, ids=[_name(m) for m in REPRODUCED])
def test_model_reproduces_its_benchmark_rows(path: Path) -> None:
    version = _version(path)
    _, runs_csv, n_rows = RIGS[version]
    with open_runs(runs_csv) as fh:
        recorded = [r for r in csv.DictReader(fh) if r["policy"] == _name(path)]
    assert len(recorded) == n_rows, f"{_name(path)}: {len(recorded)} rows in {runs_csv}; rerun `make demo`"
    protocol = default_protocol(version)
    # a model's whole grid (v1: 180 runs, ~45 s a model; 19 models are shipped) would not fit the suite's budget:
    # two of the four widths of cut (taken in turn along the sorted models, so each width is checked on half of
    # them), and on v1 its first seed's runs at every speed and position (30 runs; v0: every seed, 30 runs).
    # Every run is seeded by its own seed and condition, and the depths are multiples of the grid's passive floor
    # (over its speeds and positions, not its widths), so a subset of widths reproduces as the whole grid
    half = REPRODUCED.index(path) % 2
    ratios = protocol.b_ratios[half::2]
    seeds = protocol.seeds[:1] if version >= 1 else protocol.seeds
    protocol = dataclasses.replace(protocol, seeds=seeds, b_ratios=ratios)
    recorded = [r for r in recorded if int(r["seed"]) in seeds and float(r["b_ratio"]) in ratios]
    policy = load_policy(path)
    result = evaluate(policy, protocol, name=_name(path), env_kwargs=policy.env_kwargs)
    assert len(result.runs) == len(recorded)
    reproduced = []
    for run, row in zip(result.runs, recorded, strict=True):
        assert (run["rpm"], run["b_ratio"], run["seed"]) == (float(row["rpm"]), float(row["b_ratio"]), int(row["seed"]))
        if version >= 1:
            assert run["position"] == float(row["position"])
        # Not bit for bit across machines: numba compiles the kernel for the host CPU (its vector width and fused
        # multiply-adds change the last bits) and the float32 policy networks pass such differences on. Most runs
        # reproduce to 1e-4 on another machine; a wrong model, normaliser or env option moves these metrics by far
        # more than 2e-3 in most runs. A run in a limit cycle amplifies the last bits: the v1 PPO models' rows,
        # written on a machine with AVX-512, differ on one with AVX2 only in 2-5 of the 60 runs, by up to 46 % in
        # a 0.01 um limit cycle at mid-span (and 1 % at 3 um), with every chatter flag the same. So: every chatter
        # flag, 90 % of the runs to 2e-3, and the mean steady RMS to 3 %.
        reproduced.append(
            all(
                math.isclose(run[key], float(row[key]), rel_tol=2e-3, abs_tol=1e-12)
                for key in ("rms_um", "peak_um", "u_rms_V", "settling_s")
            )
        )
        assert run["chatter"] == (row["chatter"] == "True"), (run["rpm"], run["b_ratio"], run.get("position"))
    assert sum(reproduced) >= 0.9 * len(reproduced), f"{len(reproduced) - sum(reproduced)} runs differ by > 2e-3"
    mean_now = sum(r["rms_um"] for r in result.runs) / len(result.runs)
    mean_then = sum(float(r["rms_um"]) for r in recorded) / len(recorded)
    assert math.isclose(mean_now, mean_then, rel_tol=0.03), (mean_now, mean_then)


def test_a_bare_model_file_needs_its_env_options(tmp_path: Path) -> None:
    # without its record the env options are not guessed from the observation shape: a clear error, or the
    # options passed explicitly
    from lathe_env.envs.config import EnvConfig

    src = next(m for m in MODELS if m.stem.startswith("sac_TurningRandom-v0_"))
    bare = tmp_path / src.name
    bare.write_bytes(src.read_bytes())
    with pytest.raises(ValueError, match="no model record"):
        load_policy(bare)
    record = json.loads(src.with_suffix(".json").read_text())
    policy = load_policy(bare, env_config=EnvConfig(**record["env_kwargs"]))
    assert policy.env_config.history == record["env_kwargs"]["history"]
    assert policy.normalization is None


def _copy_with_record(tmp_path: Path, edit: Any) -> Path:
    """A copy of the shipped SAC model whose record went through ``edit`` (dict -> dict, or a raw string)."""
    src = next(m for m in MODELS if m.stem.startswith("sac_TurningRandom-v0_"))
    dst = tmp_path / src.name
    dst.write_bytes(src.read_bytes())
    record = json.loads(src.with_suffix(".json").read_text())
    out = edit(record)
    dst.with_suffix(".json").write_text(out if isinstance(out, str) else json.dumps(out))
    return dst


def _set(record: dict[str, Any], path: str, value: Any) -> dict[str, Any]:
    *keys, last = path.split(".")
    d = record
    for k in keys:
        d = d[k]
    d[last] = value
    return record


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda r: "{not json", "unreadable model record"),
        (lambda r: "[1, 2]", "must be a JSON object"),
        (lambda r: {}, "no model record"),
        (lambda r: {"algo": "sac"}, "without env options"),
        (lambda r: _set(r, "env_kwargs.history", 4), r"observations of shape \(8,\)"),
        (lambda r: _set(r, "env_kwargs.histroy", 4), r"unknown env options \['histroy'\]"),
        (lambda r: _set(r, "env_kwargs.action_volts", -1.0), "action_volts must be"),
        (lambda r: _set(r, "normalization.var", [-1.0] * 32), "normalization.var must be > 0"),
        (lambda r: _set(r, "normalization.mean", [0.0] * 8), r"normalization.mean has shape \(8,\)"),
        (lambda r: _set(r, "normalization.clip_obs", float("nan")), "normalization.clip_obs must be"),
        (lambda r: _set(r, "algo", "dqn"), "algo must be one of"),
        (lambda r: _set(r, "residual_volts", "big"), "residual_volts must be"),
    ],
)
def test_bad_model_records_are_refused_by_name(tmp_path: Path, edit: Any, message: str) -> None:
    # each one scored as a lathe policy before (266.8 um RMS with `{}`), or gave a traceback
    path = _copy_with_record(tmp_path, edit)
    with pytest.raises(ValueError, match=message) as err:
        load_policy(path)
    assert str(path.parent) in str(err.value) and "\n" not in str(err.value)
