"""One writer per run folder, and the temporary files a killed writer left in it.

:func:`hold_run` takes an exclusive lock on ``<run>/.lock`` with :func:`fcntl.flock` (the kernel's advisory
lock: it is released when the holder's file is closed, so also when the holder is killed, even by SIGKILL, and a
stale lock file from a dead run never blocks the next one). The holder writes its pid into the file; a second
``train`` on the same folder gets :class:`RunLocked`, one line naming that pid, before it touches anything. The
lock file is never removed: unlinking it while another process waits on it would let two writers hold locks on
two different files of the same name.

Under the lock, :func:`clean_temporaries` removes what :func:`lathe_env.atomic.atomic_output` of a killed run
left behind (``.<name>.<random>.tmp<suffix>`` beside the file it was writing: a curve, a model, a record).
"""

from __future__ import annotations

import errno
import fcntl
import os
import re
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

__all__ = ["LOCK_NAME", "RunLocked", "clean_temporaries", "hold_run"]

#: The lock file of a run folder, ``<run>/.lock`` (:func:`hold_run`; never removed).
LOCK_NAME = ".lock"
#: The temporary names of :func:`lathe_env.atomic.atomic_output`: ``.`` + target name + ``.`` + mkstemp's random
#: part + ``.tmp`` + the target's suffix (or nothing).
_TEMPORARY = re.compile(r"^\..+\.[A-Za-z0-9_]+\.tmp(\.[A-Za-z0-9]+)?$")


class RunLocked(ValueError):
    """Another process holds the run folder (the message names it and its pid)."""


def _holder(fd: int) -> str:
    """The pid the holder wrote into the lock file (or a note that it wrote none yet)."""
    try:
        text = os.pread(fd, 64, 0).decode("ascii", "replace").strip()
    except OSError:
        text = ""
    return f"pid {text}" if text.isdigit() else "a process that has not written its pid yet"


@contextmanager
def hold_run(run_dir: Path) -> Iterator[Path]:
    """Hold the exclusive lock of ``run_dir`` (which must exist) for the ``with`` block; :class:`RunLocked` when
    another process holds it. Yields the lock file."""
    path = run_dir / LOCK_NAME
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)  # not inherited by programs the run starts (O_CLOEXEC)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise
            raise RunLocked(
                f"{run_dir} is in use by another train process ({_holder(fd)}): wait for it to end, stop it, or "
                "choose another --out or --seed"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode("ascii"), 0)
        yield path
    finally:
        os.close(fd)  # releases the lock


def clean_temporaries(run_dir: Path) -> list[Path]:
    """Remove the temporary files of killed atomic writes in ``run_dir`` and its ``best/`` folder (only under
    :func:`hold_run`: a live writer's temporaries would go too); the removed paths."""
    removed = []
    for folder in (run_dir, run_dir / "best"):
        if not folder.is_dir():
            continue
        for path in folder.iterdir():
            if path.is_file() and path.name != LOCK_NAME and _TEMPORARY.match(path.name):
                path.unlink(missing_ok=True)
                removed.append(path)
    return removed
