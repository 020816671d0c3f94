"""``python train.py train``: train one Stable-Baselines3 agent (:func:`agents.training.train`; ``--resume``
continues the run)."""

from __future__ import annotations

from collections.abc import Sequence

from agents.training import TrainConfig, train
from lathe_env.cli.common import CLIError, command_line, require_extra, show_progress

#: The options of the command are the fields of :class:`agents.training.TrainConfig`.
Args = TrainConfig


def run(cfg: TrainConfig, argv: Sequence[str]) -> int:
    """One training run; print where the model is and its last held-out evaluation (a resume of a finished run
    says that it had nothing to do)."""
    needs = ["stable_baselines3", "torch", "yaml"]  # the algorithm, its network, the hyperparameter file
    if cfg.tensorboard:
        needs.append("tensorboard")
    if show_progress(cfg.progress):
        needs += ["tqdm", "rich"]  # SB3's progress bar
    require_extra("train", *needs)
    try:
        res = train(cfg, command=command_line(argv))
    except ValueError as exc:
        raise CLIError(str(exc)) from exc
    print()
    if res.already_finished:
        print(
            f"{res.model_path}: the run already finished at step {res.num_timesteps}; nothing was trained or "
            "rewritten (a larger --timesteps continues it)"
        )
    else:
        resumed = f", resumed from step {res.resumed_from}" if res.resumed_from is not None else ""
        print(f"{res.model_path} ({res.num_timesteps} steps, {res.wall_s:.0f} s{resumed})")
    if res.evaluations:
        last = res.evaluations[-1]
        print(
            f"held-out evaluation: RMS {last['rms_um']:.3f} um, no chatter {100 * last['no_chatter']:.0f} %, "
            f"u_rms {last['u_rms_V']:.4f} V (all evaluations: {res.run_dir / 'evaluations.csv'})"
        )
    return 0
