"""Checks of a training run's configuration that need no training: the budget's sanity limit, the env options of
the hyperparameter entry and the folders the run will write at its end. They run before the run writes anything,
so a bad value costs a one-line error, not a run (or a run's worth of waiting for an error at its end)."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

__all__ = ["MAX_TIMESTEPS", "check_budget", "check_env_options", "check_writable_folder"]

#: The largest training budget [env steps] taken without ``--force``: 100 times the largest budget of the shipped
#: hyperparameter files (1e6), days of CPU time for the off-policy algorithms. A budget beyond it is far more
#: likely a typo (``1e12`` for ``1e6``) than a plan.
MAX_TIMESTEPS = 100_000_000


def check_budget(n_timesteps: int, force: bool, source: str) -> None:
    """A budget beyond :data:`MAX_TIMESTEPS` is refused unless ``force``; ``source`` says where it came from
    (``--timesteps``, or the hyperparameter file's ``n_timesteps``)."""
    if n_timesteps > MAX_TIMESTEPS and not force:
        raise ValueError(
            f"{source} {n_timesteps:.3g} env steps is beyond the sanity limit of {MAX_TIMESTEPS:.0e} (the shipped "
            "budgets are 1e5 to 1e6; at a few thousand steps per second it would run for days): pass --force to "
            "run it anyway"
        )


def check_env_options(env_id: str, env_kwargs: dict[str, Any], where: str) -> None:
    """The env options of a hyperparameter entry must make a configuration of ``env_id`` (names and values
    checked by :class:`lathe_env.envs.config.EnvConfig`); one line naming ``where`` and ``env_kwargs``."""
    from agents.policy_files import env_config_for

    try:
        env_config_for(env_id, env_kwargs)
    except (ValueError, TypeError) as exc:
        raise ValueError(f"{where}: env_kwargs: {' '.join(str(exc).split())}") from None


def check_writable_folder(folder: Path, option: str) -> None:
    """``folder`` (which need not exist yet) must be one this process can create files in: its nearest existing
    ancestor is a folder where a temporary file can be made (the real test, on a read-only mount and under any
    user, which a look at the permission bits is not). One line naming ``option`` and the path."""
    probe = folder
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if not probe.is_dir():
        raise ValueError(f"{option} {str(folder)!r}: {str(probe)!r} is not a folder")
    try:
        with tempfile.TemporaryFile(dir=probe):
            pass
    except OSError as exc:
        raise ValueError(f"{option} {str(folder)!r}: cannot write in {str(probe)!r} ({exc.strerror or exc})") from None
