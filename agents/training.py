r"""Training runs: one configuration, seeding in one place, TensorBoard, held-out evaluation, atomic checkpoints
and ``--resume``.

A run lives in ``<out>/<algo>_<env>_seed<S>/`` (the name says algorithm, env and seed, so ``--resume`` finds
it)::

    config.json                 the TrainConfig, the hyperparameters and the command line
    tb/                         TensorBoard logs (rollout/*, train/*, eval/*)
    evaluations.csv             held-out evaluation after every ``eval_freq`` steps
    checkpoints/step_<N>/       model.zip, vecnormalize.pkl, replay_buffer.pkl (off-policy), state.json
    <algo>_<env>_seed<S>.zip    the final model, with .json (config, normalisation, evaluation) and _curve.png
    best/<algo>_<env>_seed<S>.zip  the model of the lowest model-selection score so far, with its .json
                                (``selected``: that evaluation); ``--ship best --save-to models`` copies it

Checkpoints (:mod:`agents.checkpoints`): every ``checkpoint_freq`` steps a ``step_<N>/`` folder is written
whole or not at all (into a temporary folder, renamed into place; ``state.json`` lists every file with its size
and SHA-256), the previous one is kept, older ones are removed after. A killed run therefore loses at most one
checkpoint interval, and ``--resume`` restarts from the newest checkpoint that verifies and loads, with its step
counter, its observation normaliser and (for SAC and TD3) its replay buffer, falling back to the one before with
a one-line warning, and refusing (naming each checkpoint and what is wrong) when none is whole. A finished run is
not started anew without ``--force``. The resumed run draws fresh episodes (its env seeds are offset by the step
count), so it is not bit-identical to an uninterrupted one.

A checkpoint of step ``N`` holds the weights after the gradient update of the rollout that ended at ``N`` (PPO and
SAC alike update after their rollout): the periodic ones are written when the next rollout starts, the last one
after ``learn`` and before the final model. So the final model and the final checkpoint are the same weights, a run
killed while writing its model resumes to them, and ``--resume`` of a finished run does nothing and says so.

One process writes a run folder: :func:`agents.run_folder.hold_run` locks it (a second writer is refused naming
the holder's pid), and under the lock the temporaries of a killed run's atomic writes are removed. Everything that
needs no training is checked before the folder is touched: the hyperparameters against the algorithm's constructor
(:mod:`agents.hyperparam_checks`), the env options, the budget's sanity limit (:data:`MAX_TIMESTEPS`, ``--force``
past it), the ``--save-to`` folder, and the algorithm is built.

Evaluation during training runs the policy deterministically on held-out conditions (:data:`HELD_OUT`: speeds
and widths of cut between those of the benchmark grid, other seeds) and logs ``eval/rms_um`` (mean RMS
vibration over the second half of each run), ``eval/no_chatter`` and ``eval/score`` (the RMS, plus 100 um for
every run with chatter: lower is better) to TensorBoard and to ``evaluations.csv``.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import io
import json
import math
import platform
import shutil
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from agents.checkpoints import CheckpointError, checkpoint_dirs, latest_checkpoint, load_newest, write_checkpoint
from agents.policy_files import SB3Policy, atomic_json, env_config_for, normalization_stats, read_record, save_policy
from agents.run_checks import MAX_TIMESTEPS, check_budget, check_env_options, check_writable_folder
from agents.run_folder import clean_temporaries, hold_run
from agents.sb3 import (
    OFF_POLICY,
    Setup,
    algo_class,
    hyperparams_path,
    make_training_env,
    read_hyperparams,
    setup_from_hyperparams,
)
from agents.selection import HELD_OUT, HELD_OUT_POSITIONS_V1, held_out
from agents.train_config import TrainConfig, TrainResult, run_name, validate
from lathe_env.atomic import atomic_output, atomic_write
from lathe_env.evaluation import evaluate
from lathe_env.figures import plot_learning_curve
from lathe_env.plant.rigs import rig_for

__all__ = [
    "HELD_OUT",
    "HELD_OUT_POSITIONS_V1",
    "MAX_TIMESTEPS",
    "CheckpointError",
    "TrainConfig",
    "TrainResult",
    "check_budget",
    "checkpoint_dirs",
    "latest_checkpoint",
    "run_name",
    "train",
    "write_checkpoint",
]

#: Score penalty per run with chatter [um], so that a policy that chatters never scores better than one that does
#: not.
CHATTER_PENALTY_UM = 100.0
#: Score penalty of a machinist's selection that breaks a constraint [cm^3/min], more than any removal rate here.
CONSTRAINT_PENALTY = 1000.0


# -------------------------------------------------------------------------------------------------- callbacks
def _callbacks() -> tuple[Any, Any]:
    """The callback classes (defined lazily: SB3 is an optional dependency of the package)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class HeldOutEval(BaseCallback):
        """Evaluate on :data:`HELD_OUT` every ``freq`` steps; log, record, keep the best model."""

        def __init__(
            self,
            freq: int,
            env_kwargs: dict[str, Any],
            residual: tuple[float | None, str],
            algo: str,
            run_dir: Path,
            history: list[dict[str, float]],
            on_eval: Callable[[int, float], None] | None,
            config: dict[str, Any] | None = None,
        ) -> None:
            super().__init__()
            self.freq = freq
            self.env_kwargs = env_kwargs
            self.residual = residual  # (residual_volts, residual_on): see agents.residual
            self.algo = algo
            self.run_dir = run_dir
            self.history = history
            self.on_eval = on_eval
            self.config = config
            self.selection = (config or {}).get("train_config", {}).get("selection", "rms")
            # a resumed run's best so far (its best/ model was saved then)
            self.best = min((h["score"] for h in history), default=math.inf)
            self._next: float = 0

        def _init_callback(self) -> None:
            done = [h["step"] for h in self.history]
            last = int(max(done)) if done else 0
            self._next = (last // self.freq + 1) * self.freq if self.freq else math.inf

        def _on_step(self) -> bool:
            if self.num_timesteps >= self._next:
                self._next += self.freq * max(1, (self.num_timesteps - self._next) // self.freq + 1)
                self.evaluate_now()
            return True

        def evaluate_now(self) -> dict[str, float]:
            row = held_out_score(self.model, self.env_kwargs, self.algo, *self.residual, selection=self.selection)
            row["step"] = float(self.num_timesteps)
            self.history.append(row)
            for key in row:
                if key != "step":
                    self.logger.record(f"eval/{key}", row[key])
            self.logger.dump(self.num_timesteps)
            write_evaluations(self.run_dir / "evaluations.csv", self.history)
            if self.config is not None and row["score"] < self.best:
                self.best = row["score"]
                path = best_model_path(self.run_dir)
                path.parent.mkdir(exist_ok=True)
                meta = {**self.config, "num_timesteps": int(self.num_timesteps), "selected": dict(row)}
                save_policy(self.model, path, meta, self.model.get_env())
            if self.on_eval is not None:
                self.on_eval(self.num_timesteps, row["score"])
            return row

    class Checkpointer(BaseCallback):
        """Write a checkpoint every ``freq`` steps."""

        def __init__(self, freq: int, run_dir: Path, algo: str) -> None:
            super().__init__()
            self.freq = freq
            self.run_dir = run_dir
            self.algo = algo
            self._next: float = 0

        def _init_callback(self) -> None:
            # the model's counter: a resumed run starts at its checkpoint, not at 0
            start = int(self.model.num_timesteps)
            self._next = (start // self.freq + 1) * self.freq if self.freq else math.inf
            self._due = False

        def _on_step(self) -> bool:
            if self.num_timesteps >= self._next:
                self._next = (self.num_timesteps // self.freq + 1) * self.freq
                self._due = True
            return True

        def _on_rollout_start(self) -> None:
            # written when the next rollout starts, not in _on_step or at the end of the rollout: by then SB3 has
            # stored the last step's transition (off-policy: after calling _on_step) and made the gradient update
            # of the rollout that ended (PPO and SAC alike), so the checkpoint of step N holds the weights trained
            # on N steps. The last rollout's update is saved by train() itself, after learn().
            if self._due:
                self._due = False
                write_checkpoint(self.model, self.run_dir, self.algo)

    return HeldOutEval, Checkpointer


def held_out_score(
    model: Any,
    env_kwargs: dict[str, Any],
    algo: str,
    residual_volts: float | None = None,
    residual_on: str = "pid",
    selection: str = "rms",
) -> dict[str, float]:
    """Deterministic evaluation of ``model`` (with its env's current normaliser) on :data:`HELD_OUT`, on the
    rig its env runs (``env_kwargs`` are the env's full options, the id's registered ones included).
    ``selection="machinist"``: also the machinist's selection score (:mod:`agents.pass_selection`), which then
    sets ``score``: minus the mean removal rate [cm^3/min], plus :data:`CONSTRAINT_PENALTY` when a constraint
    is broken (so that a model that keeps them always ranks first)."""
    policy = SB3Policy(
        model, normalization_stats(model.get_env()), env_kwargs, "eval", algo, residual_volts, residual_on
    )
    s = evaluate(policy, held_out(policy.env_config.version), env_kwargs=env_kwargs).summary()
    chatter = (1.0 - s["no_chatter_frac"]) * s["n_runs"]
    score = (s["rms_um_mean"] * s["n_runs"] + CHATTER_PENALTY_UM * chatter) / s["n_runs"]
    row = {"rms_um": s["rms_um_mean"], "no_chatter": s["no_chatter_frac"], "u_rms_V": s["u_rms_V_mean"], "score": score}
    if selection == "machinist":
        from agents.pass_selection import pass_selection_score
        from lathe_env.params import default_params

        sel = pass_selection_score(policy, default_params(policy.env_config.version))
        row.update(sel.row())
        row["score"] = -sel.mrr + (0.0 if sel.feasible else CONSTRAINT_PENALTY)
    return row


def write_evaluations(path: Path, rows: list[dict[str, float]]) -> None:
    """``evaluations.csv``: one row per evaluation (step, rms_um, no_chatter, u_rms_V, score, and with the
    machinist's selection mrr, i_rms_mA, roundness_ratio, feasible)."""
    buf = io.StringIO()
    fields = ["step", "rms_um", "no_chatter", "u_rms_V", "score"]
    fields += [k for k in dict.fromkeys(k for r in rows for k in r) if k not in fields]
    w = csv.DictWriter(buf, fieldnames=fields, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: r.get(k, "") for k in w.fieldnames})  # a resumed run's rows may lack a later column
    text = buf.getvalue()
    atomic_write(path, text)


def read_evaluations(path: Path) -> list[dict[str, float]]:
    """The rows of an ``evaluations.csv`` (empty if there is none)."""
    if not path.is_file():
        return []
    with path.open() as fh:
        return [{k: float(v) if v != "" else math.nan for k, v in row.items()} for row in csv.DictReader(fh)]


# ------------------------------------------------------------------------------------------------------ train
def resolve_setup(cfg: TrainConfig) -> Setup:
    """The hyperparameter entry of ``cfg.algo`` on ``cfg.env`` with the config's overrides applied, every key
    checked against the algorithm (:mod:`agents.hyperparam_checks`)."""
    path = hyperparams_path(cfg.algo, cfg.conf_file)
    hp = read_hyperparams(cfg.algo, cfg.env, path, cfg.backend)
    setup = setup_from_hyperparams(cfg.algo, cfg.env, hp, source=str(path), backend=cfg.backend)
    if cfg.n_envs is not None:
        setup.n_envs = cfg.n_envs
    if cfg.timesteps is not None:
        setup.n_timesteps = cfg.timesteps
    if setup.n_timesteps < 1:
        raise ValueError("no training budget: give --timesteps or n_timesteps in the hyperparameter file")
    return setup


def _checked_setup(cfg: TrainConfig, setup: Setup | None) -> Setup:
    """The run's set-up with every check that needs no training done (nothing is written before they pass)."""
    validate(cfg)
    path = hyperparams_path(cfg.algo, cfg.conf_file)
    setup = resolve_setup(cfg) if setup is None else setup
    check_budget(setup.n_timesteps, cfg.force, "--timesteps" if cfg.timesteps is not None else f"{path}: n_timesteps")
    check_env_options(cfg.env, setup.env_kwargs, f"{path}: entry {cfg.env!r}")
    version = env_config_for(cfg.env, setup.env_kwargs).version
    if cfg.selection == "machinist" and not rig_for(version).cutting_process:
        raise ValueError(f"--selection machinist scores passes of v2's cutting process; {cfg.env} runs rig v{version}")
    if cfg.save_to:
        check_writable_folder(Path(cfg.save_to), "--save-to")
    return setup


def _refuse_overwrite(cfg: TrainConfig, run_dir: Path) -> None:
    """A fresh run into a folder that holds one needs ``--force``."""
    if (latest_checkpoint(run_dir) is not None or (run_dir / f"{run_dir.name}.zip").exists()) and not cfg.force:
        raise ValueError(
            f"{run_dir} already holds a run; pass --resume to continue it, --force to start it anew (its "
            "checkpoints and model are replaced), or choose another --out"
        )


def _new_model(cfg: TrainConfig, setup: Setup, run_dir: Path) -> tuple[Any, Any]:
    """``(venv, model)`` of a fresh run; the algorithm's own checks of its arguments (SB3 asserts some) become a
    one-line ``ValueError``, before anything is written."""
    venv = make_training_env(
        cfg.env, setup.n_envs, cfg.seed, setup.env_kwargs, setup.normalize, setup.residual_volts, setup.residual_on
    )
    try:
        model = algo_class(cfg.algo, cfg.backend)(
            setup.policy,
            venv,
            seed=cfg.seed,
            device="cpu",
            verbose=cfg.verbose,
            tensorboard_log=str(run_dir / "tb") if cfg.tensorboard else None,
            **setup.algo_kwargs,
        )
    except (TypeError, ValueError, AssertionError) as exc:  # e.g. PPO's "batch_size must be greater than 1"
        venv.close()
        where = f"{hyperparams_path(cfg.algo, cfg.conf_file)}: entry {cfg.env!r}"
        raise ValueError(f"{where}: {cfg.algo.upper()} refuses its hyperparameters: {_one_line(exc)}") from None
    return venv, model


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def train(
    cfg: TrainConfig,
    command: str = "",
    on_eval: Callable[[int, float], None] | None = None,
    setup: Setup | None = None,
) -> TrainResult:
    """Run (or resume) one training run as configured; see the module docstring for what it writes.

    ``on_eval(step, score)`` is called after every held-out evaluation (Optuna's pruning hooks in here; it may
    raise to stop the run). ``setup`` replaces the hyperparameter file (sweeps pass sampled ones).

    Everything that can be checked without training is checked before the run folder is touched; the folder is
    then held by one process (:func:`agents.run_folder.hold_run`) until the run ends.
    """
    import torch
    from stable_baselines3.common.utils import set_random_seed

    setup = _checked_setup(cfg, setup)
    run_dir = Path(cfg.out) / run_name(cfg.algo.lower(), cfg.env, cfg.seed)
    torch.set_num_threads(cfg.torch_threads)
    set_random_seed(cfg.seed)  # python, numpy, torch: the one place where the run is seeded
    with contextlib.ExitStack() as stack:
        fresh = None
        if not cfg.resume:
            _refuse_overwrite(cfg, run_dir)  # early, and again under the lock
            fresh = _new_model(cfg, setup, run_dir)
            stack.callback(fresh[0].close)
            run_dir.mkdir(parents=True, exist_ok=True)
        if run_dir.is_dir():  # a resume needs the run's folder: a wrong --out must not create one
            stack.enter_context(hold_run(run_dir))
            clean_temporaries(run_dir)
        return _run(cfg, setup, run_dir, command, on_eval, fresh, stack)
    raise AssertionError("unreachable")  # for mypy: the with block returns


def _run(
    cfg: TrainConfig,
    setup: Setup,
    run_dir: Path,
    command: str,
    on_eval: Callable[[int, float], None] | None,
    fresh: tuple[Any, Any] | None,
    stack: contextlib.ExitStack,
) -> TrainResult:
    """The run in ``run_dir``, which this process holds: ``fresh`` (venv, model) for a new run, or the newest
    checkpoint's for a resume (its env closed by ``stack``)."""
    from stable_baselines3.common.vec_env import VecNormalize

    cls = algo_class(cfg.algo, cfg.backend)
    algo = cfg.algo.lower()
    name = run_dir.name
    model_path = run_dir / f"{name}.zip"
    if fresh is not None:
        _refuse_overwrite(cfg, run_dir)
        if cfg.force:
            shutil.rmtree(run_dir / "checkpoints", ignore_errors=True)
            shutil.rmtree(best_model_path(run_dir).parent, ignore_errors=True)
    history: list[dict[str, float]] = read_evaluations(run_dir / "evaluations.csv") if cfg.resume else []
    resumed_from: int | None = None
    tb = str(run_dir / "tb") if cfg.tensorboard else None
    ckpt: Path | None = None
    if fresh is None:

        def load(folder: Path) -> Any:
            """The run's model and env from checkpoint ``folder``; every part its state.json lists is required
            (a normaliser or replay buffer that went missing is a damaged checkpoint, never silently dropped)."""
            state = json.loads((folder / "state.json").read_text())
            step = int(state["num_timesteps"])
            if setup.normalize is not None and "vecnormalize.pkl" not in state["files"]:
                raise ValueError("the run normalises observations but the checkpoint has no vecnormalize.pkl")
            if algo in OFF_POLICY and "replay_buffer.pkl" not in state["files"]:
                raise ValueError("an off-policy run's checkpoint without replay_buffer.pkl")
            # fresh episodes after the resume: offset the env seeds by the step count
            env = make_training_env(
                cfg.env,
                setup.n_envs,
                cfg.seed + step,
                setup.env_kwargs,
                None,
                setup.residual_volts,
                setup.residual_on,
            )
            try:
                if "vecnormalize.pkl" in state["files"]:
                    env = VecNormalize.load(str(folder / "vecnormalize.pkl"), env)
                    env.training = True
                m = cls.load(folder / "model.zip", env=env, device="cpu", tensorboard_log=tb)
                if algo in OFF_POLICY:
                    m.load_replay_buffer(folder / "replay_buffer.pkl")
            except BaseException:
                env.close()
                raise
            return step, env, m

        ckpt, (resumed_from, venv, model) = load_newest(run_dir, load, lambda msg: print(msg, file=sys.stderr))
        stack.callback(venv.close)
        history = [h for h in history if h["step"] <= resumed_from]
        if _finished(model_path, resumed_from, setup.n_timesteps):
            # the model of this step was saved after the checkpoint was written: nothing to train or to rewrite
            _ship(cfg, run_dir)
            return TrainResult(run_dir, model_path, resumed_from, 0.0, history, resumed_from, already_finished=True)
    else:
        venv, model = fresh
    config = {
        "algo": algo,
        "backend": cfg.backend,
        "env_id": cfg.env,
        "env_kwargs": setup.env_kwargs,
        "env_config": env_config_for(cfg.env, setup.env_kwargs).to_dict(),
        "residual_volts": setup.residual_volts,
        "residual_on": setup.residual_on if setup.residual_volts is not None else None,
        "seed": cfg.seed,
        "timesteps": setup.n_timesteps,
        "n_envs": setup.n_envs,
        "hyperparams": setup.hyperparams,
        "train_config": dataclasses.asdict(cfg),
        "command": command,
        "versions": _versions(),
    }
    atomic_json(run_dir / "config.json", config)

    HeldOutEval, Checkpointer = _callbacks()
    # the held-out evaluation sees every option of the env, the id's registered ones (its rig version) included
    full_kwargs = env_config_for(cfg.env, setup.env_kwargs).to_kwargs()
    residual = (setup.residual_volts, setup.residual_on)
    evaluator = HeldOutEval(cfg.eval_freq, full_kwargs, residual, algo, run_dir, history, on_eval, config)
    callbacks = [evaluator]
    if cfg.checkpoint_freq:
        callbacks.append(Checkpointer(cfg.checkpoint_freq, run_dir, algo))
    remaining = setup.n_timesteps - int(model.num_timesteps)
    t0 = time.perf_counter()
    if remaining > 0:
        model.learn(
            remaining,
            callback=callbacks,
            reset_num_timesteps=ckpt is None,
            progress_bar=sys.stderr.isatty() if cfg.progress is None else cfg.progress,
            tb_log_name="run",
        )
    if not history or history[-1]["step"] < model.num_timesteps:
        evaluator.model = model
        evaluator.evaluate_now()
    wall = time.perf_counter() - t0
    if cfg.checkpoint_freq:
        # after the last update and before the final model: a run killed while writing its model resumes to
        # these same weights (and a resume of the finished run finds the model of this step: nothing to do)
        write_checkpoint(model, run_dir, algo)
    final = {
        **config,
        "num_timesteps": int(model.num_timesteps),
        "wall_s_this_session": round(wall, 1),
        "resumed_from": resumed_from,
        "final_eval": history[-1],
        "held_out": dataclasses.asdict(held_out(int(full_kwargs["version"]))),
    }
    save_policy(model, model_path, final, model.get_env())
    best_step = min(history, key=lambda h: h["score"])["step"] if history else None
    plot_learning_curve(
        history,
        run_dir / f"{name}_curve.png",
        f"{name}: model-selection grid ({held_out(int(full_kwargs['version'])).n_runs} runs)",
        selected=best_step if cfg.ship == "best" else None,
    )
    _ship(cfg, run_dir)
    return TrainResult(run_dir, model_path, int(model.num_timesteps), wall, history, resumed_from)


def _finished(model_path: Path, step: int, budget: int) -> bool:
    """Whether the run's final model is the one of checkpoint ``step`` at the end of the budget (its record says
    that step): a resume has nothing to train or to write. A record that does not read is not finished."""
    if step < budget or not model_path.is_file():
        return False
    try:
        record = read_record(model_path.with_suffix(".json"))
    except ValueError:
        return False
    return record.get("num_timesteps") == step


def _ship(cfg: TrainConfig, run_dir: Path) -> None:
    """``--save-to``: copy the chosen model (final or best), its record and the learning curve, each atomically."""
    if not cfg.save_to:
        return
    dest = Path(cfg.save_to)
    dest.mkdir(parents=True, exist_ok=True)
    chosen = best_model_path(run_dir) if cfg.ship == "best" else run_dir / f"{run_dir.name}.zip"
    for src in (chosen, chosen.with_suffix(".json"), run_dir / f"{run_dir.name}_curve.png"):
        _copy_atomic(src, dest / src.name)


def best_model_path(run_dir: Path) -> Path:
    """``<run>/best/<name>.zip``: the model with the lowest model-selection score so far (its record's ``selected``
    holds that evaluation), saved at each evaluation that improves on it."""
    return run_dir / "best" / f"{run_dir.name}.zip"


def _copy_atomic(src: Path, dest: Path) -> None:
    """Copy ``src`` to ``dest`` through a temporary file and a rename."""
    atomic_output(dest, lambda tmp: shutil.copyfile(src, tmp), suffix=src.suffix)


def _versions() -> dict[str, str]:
    import gymnasium
    import stable_baselines3
    import torch

    import lathe_env

    return {
        "python": platform.python_version(),
        "lathe_env": lathe_env.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "torch": torch.__version__,
        "gymnasium": gymnasium.__version__,
    }
