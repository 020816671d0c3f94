"""Checkpoints of a training run that survive a kill at any moment, and the resume that checks them.

Layout: ``<run>/checkpoints/step_<N>/`` holds ``model.zip``, ``vecnormalize.pkl`` (runs with an observation
normaliser), ``replay_buffer.pkl`` (SAC, TD3) and ``state.json``, which lists every file of the checkpoint with
its size and SHA-256. Writing (:func:`write_checkpoint`):

1. every file goes into a temporary folder ``.step_<N>.partial`` (fsynced), ``state.json`` last;
2. the folder is renamed to ``step_<N>`` in one ``os.rename`` (atomic on POSIX): a checkpoint folder is either
   complete or absent;
3. only then are the complete checkpoints beyond the newest :data:`KEEP` removed, each first renamed to
   ``.deleting.step_<N>`` so that a half-removed folder never looks like a checkpoint; leftovers of a killed write
   or prune (``.step_*.partial``, ``.deleting.*``) are removed when the next write starts.

A kill at any moment therefore leaves the previous complete checkpoint in place. Resuming
(:func:`load_newest`) verifies the newest checkpoint against its ``state.json`` (every part present, sizes and
hashes, the step of its name) and loads it; a damaged one is reported in one line and the one before is tried (a
``step_<N>`` folder without ``state.json``, which no write leaves, is reported and skipped).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

from agents.sb3 import OFF_POLICY

__all__ = [
    "KEEP",
    "CheckpointError",
    "checkpoint_dirs",
    "clean_orphans",
    "incomplete_dirs",
    "latest_checkpoint",
    "load_newest",
    "verify",
    "write_checkpoint",
]

T = TypeVar("T")

#: Complete checkpoints kept: the newest and the one before it (the fallback when the newest is damaged).
KEEP = 2
_PREFIX = "step_"
_PARTIAL = ".partial"
_DELETING = ".deleting."

#: ``stage(name)`` hooks: called between the steps of writing and pruning (tests inject kills there).
Stage = Callable[[str], None]


class CheckpointError(ValueError):
    """No usable checkpoint: the message names the folder and what is wrong with each checkpoint tried."""


def _no_stage(name: str) -> None:
    """The default stage hook: nothing."""


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _step_of(folder: Path) -> int | None:
    name = folder.name
    if not name.startswith(_PREFIX):
        return None
    try:
        return int(name[len(_PREFIX) :])
    except ValueError:
        return None


def checkpoint_dirs(run_dir: Path) -> list[tuple[int, Path]]:
    """Checkpoint folders of ``run_dir`` that were renamed into place (so written whole), oldest first."""
    root = run_dir / "checkpoints"
    found = []
    if root.is_dir():
        for d in root.iterdir():
            step = _step_of(d)
            if step is not None and d.is_dir() and (d / "state.json").is_file():
                found.append((step, d))
    return sorted(found)


def incomplete_dirs(run_dir: Path) -> list[Path]:
    """Folders named like a checkpoint (``step_<N>``) without a ``state.json``: never a whole checkpoint (the rename
    comes after it is written), so damaged or made by hand; :func:`load_newest` names them, oldest first."""
    root = run_dir / "checkpoints"
    if not root.is_dir():
        return []
    found = [(s, d) for d in root.iterdir() if (s := _step_of(d)) is not None and d.is_dir()
             and not (d / "state.json").is_file()]  # fmt: skip
    return [d for _, d in sorted(found)]


def latest_checkpoint(run_dir: Path) -> Path | None:
    """The newest checkpoint folder of ``run_dir``, or None (not verified: :func:`verify` does that)."""
    dirs = checkpoint_dirs(run_dir)
    return dirs[-1][1] if dirs else None


def clean_orphans(run_dir: Path) -> list[Path]:
    """Remove what killed writes and prunes left behind (``.step_*.partial``, ``.deleting.*``); the removed paths."""
    root = run_dir / "checkpoints"
    removed = []
    if root.is_dir():
        for d in root.iterdir():
            if d.name.startswith(_DELETING) or (d.name.startswith("." + _PREFIX) and d.name.endswith(_PARTIAL)):
                shutil.rmtree(d, ignore_errors=True)
                removed.append(d)
    return removed


def _write_file(path: Path, write: Callable[[Path], Any]) -> Path:
    """``write`` the file ``path`` in the temporary folder (its name has the suffix SB3 would add) and fsync it."""
    write(path)
    with path.open("rb+") as fh:
        os.fsync(fh.fileno())
    return path


def write_checkpoint(
    model: Any, run_dir: Path, algo: str, extra: dict[str, Any] | None = None, stage: Stage = _no_stage
) -> Path:
    """Write ``checkpoints/step_<N>/`` whole or not at all (module docstring), then prune; the folder.

    A complete checkpoint of the same step is kept as it is: it holds the same state, because a checkpoint is only
    ever written after the gradient update of the rollout that ended at its step (the periodic ones when the next
    rollout starts, the end-of-run one after ``learn``), and keeping it means the end-of-run write never has to
    remove a complete checkpoint first.
    """
    from stable_baselines3.common.vec_env import VecNormalize, unwrap_vec_wrapper  # the sb3 extra: when used

    step = int(model.num_timesteps)
    root = run_dir / "checkpoints"
    root.mkdir(parents=True, exist_ok=True)
    clean_orphans(run_dir)
    final = root / f"{_PREFIX}{step:012d}"
    if (final / "state.json").is_file() and verify(final) is None:
        return final
    tmp = root / f".{final.name}{_PARTIAL}"
    tmp.mkdir()
    stage("folder")
    files = [_write_file(tmp / "model.zip", lambda p: model.save(p))]
    stage("model.zip")
    vn = unwrap_vec_wrapper(model.get_env(), VecNormalize)
    if vn is not None:
        files.append(_write_file(tmp / "vecnormalize.pkl", lambda p: vn.save(str(p))))
        stage("vecnormalize.pkl")
    state: dict[str, Any] = {"num_timesteps": step, **(extra or {})}
    if algo in OFF_POLICY:
        files.append(_write_file(tmp / "replay_buffer.pkl", lambda p: model.save_replay_buffer(p)))
        state["replay_buffer_size"] = int(model.replay_buffer.size())
        stage("replay_buffer.pkl")
    state["files"] = {f.name: {"bytes": f.stat().st_size, "sha256": _sha256(f)} for f in files}
    with (tmp / "state.json").open("w", encoding="utf-8") as fh:
        json.dump(state, fh, indent=2)
        fh.flush()
        os.fsync(fh.fileno())
    stage("state.json")
    if final.exists():  # a damaged folder of the same step (verify failed above): out of the way first
        final.rename(root / f"{_DELETING}{final.name}")
    os.rename(tmp, final)
    _fsync_dir(root)
    stage("renamed")
    for _, old in checkpoint_dirs(run_dir)[:-KEEP]:
        doomed = root / f"{_DELETING}{old.name}"
        old.rename(doomed)  # first out of sight, then removed: a kill here leaves no half checkpoint
        stage("prune-renamed")
        shutil.rmtree(doomed, ignore_errors=True)  # what stays (a kill, a busy file) the next write removes
        stage("pruned")
    return final


def verify(folder: Path) -> str | None:
    """What is wrong with the checkpoint ``folder`` (one line), or None when it is whole: its ``state.json`` reads,
    names the step of the folder, and lists files that are all there with their sizes and hashes."""
    try:
        state = json.loads((folder / "state.json").read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        return f"state.json unreadable ({type(exc).__name__})"
    if not isinstance(state, dict):
        return "state.json is not an object"
    step = _step_of(folder)
    if state.get("num_timesteps") != step:
        return f"state.json says step {state.get('num_timesteps')!r}, the folder {step}"
    files = state.get("files")
    if not isinstance(files, dict) or "model.zip" not in files:
        return "state.json lists no files (written before checkpoints were verified, or edited)"
    for name, meta in files.items():
        path = folder / name
        if not path.is_file():
            return f"{name} is missing"
        listed = meta.get("bytes") if isinstance(meta, dict) else meta
        if path.stat().st_size != listed:
            return f"{name} has {path.stat().st_size} bytes, state.json says {listed!r}"
        if not isinstance(meta, dict) or _sha256(path) != meta.get("sha256"):
            return f"{name} does not match its SHA-256 in state.json"
    return None


def load_newest(run_dir: Path, load: Callable[[Path], T], warn: Callable[[str], None]) -> tuple[Path, T]:
    """``(folder, load(folder))`` of the newest checkpoint that verifies and loads; each damaged one on the way is
    reported through ``warn`` in one line. :class:`CheckpointError` (naming every checkpoint tried and why)
    when none does."""
    tried = []
    for folder in incomplete_dirs(run_dir):
        tried.append(f"{folder.name}: no state.json")
        warn(f"checkpoint {folder} has no state.json (damaged, or not written by a run): skipped")
    for _, folder in reversed(checkpoint_dirs(run_dir)):
        why = verify(folder)
        if why is None:
            try:
                return folder, load(folder)
            except Exception as exc:  # unpickling a damaged file fails in many ways
                first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
                why = f"does not load ({type(exc).__name__}: {first})"
        tried.append(f"{folder.name}: {why}")
        warn(f"checkpoint {folder} is damaged ({why}); trying the one before")
    where = run_dir / "checkpoints"
    raise CheckpointError(
        f"--resume: no complete checkpoint with all its parts in {where}"
        + (" (" + "; ".join(tried) + ")" if tried else "")
    )
