"""The Optuna storage of a study: URLs (:func:`default_storage_url`, :func:`hide_password`, the driver and engine
options of :func:`_engine_url_and_kwargs`) and :func:`open_storage`, an RDB storage with heartbeats whose stale
trials are retried."""

from __future__ import annotations

import importlib.util
import os
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np


def hide_password(url: str) -> str:
    """``url`` with its password masked (as SQLAlchemy prints it); the text itself if it does not parse."""
    from sqlalchemy.engine import make_url  # heavy optional dependency: imported when used

    try:
        return make_url(url).render_as_string(hide_password=True)
    except Exception:
        return url


def default_storage_url(out: str | os.PathLike[str], study: str) -> str:
    """``sqlite:///OUT/<study>.db`` (a path relative to the working directory stays relative)."""
    return f"sqlite:///{Path(out) / f'{study}.db'}"


def _engine_url_and_kwargs(url: str, create_dirs: bool = False) -> tuple[str, dict[str, Any]]:
    """The URL to hand to SQLAlchemy (a driver chosen for bare ``postgresql://``) and its engine options; with
    ``create_dirs`` the folder of an SQLite file is created."""
    from sqlalchemy.engine import make_url  # heavy optional dependency: imported when used

    shown = hide_password(url)
    try:
        u = make_url(url)
    except Exception as exc:
        raise ValueError(f"storage URL {shown!r} is malformed: {exc}") from exc
    backend = u.get_backend_name()
    if backend == "sqlite":
        if not u.database or u.database == ":memory:":
            raise ValueError(f"storage URL {shown!r}: an SQLite storage needs a file (sqlite:///path/to/file.db)")
        if create_dirs:
            Path(u.database).expanduser().parent.mkdir(parents=True, exist_ok=True)
        return url, {"connect_args": {"timeout": 60}}
    if backend == "postgresql":
        if u.drivername == "postgresql" and importlib.util.find_spec("psycopg") is None:
            # SQLAlchemy 2.1's default driver is psycopg 3; psycopg2 (psycopg2-binary) serves as well
            u = u.set(drivername="postgresql+psycopg2")
        return u.render_as_string(hide_password=False), {
            "connect_args": {"connect_timeout": 5},
            "pool_pre_ping": True,
        }
    if backend in ("mysql", "mariadb"):
        return url, {"connect_args": {"connect_timeout": 5}, "pool_pre_ping": True}
    raise ValueError(
        f"storage URL {shown!r}: unsupported database {backend!r} (use sqlite:///file.db, postgresql://... or "
        "mysql://...)"
    )


def _retry_stale(inner: Callable[[Any, Any], None]) -> Callable[[Any, Any], None]:
    """Re-queue a heartbeat-stale trial (``inner``), unless it was only waiting for a slot (it evaluated nothing)."""

    def callback(study: Any, trial: Any) -> None:
        if trial.user_attrs.get("standby") or trial.user_attrs.get("not_needed"):
            return
        inner(study, trial)

    return callback


def _serialise_sqlite(engine: Any) -> None:
    """Make every transaction on the SQLite ``engine`` take the database's write lock when it begins.

    Python's ``sqlite3`` driver starts a transaction only at the first write, so Optuna's read-then-write of a
    trial's state (pop a WAITING trial: read that it waits, set it RUNNING) runs its read outside any transaction:
    two workers could both read WAITING and both run the same queued trial, and the slower one then fails with
    "Cannot tell a COMPLETE trial" (on PostgreSQL the row lock, ``SELECT ... FOR UPDATE``, prevents it). This is
    SQLAlchemy's documented pysqlite recipe (driver transactions off, an explicit ``BEGIN`` on each transaction),
    with ``BEGIN IMMEDIATE``: a transaction waits (up to the connection's 60 s timeout) while another one holds
    the lock, instead of failing when two read locks both try to become write locks. A sweep does a few
    transactions per trial, so serialising them costs nothing measurable.
    """
    from sqlalchemy import event  # heavy optional dependency: imported when used

    @event.listens_for(engine, "connect")
    def _no_driver_transactions(dbapi_connection: Any, _record: Any) -> None:
        dbapi_connection.isolation_level = None

    @event.listens_for(engine, "begin")
    def _begin_immediate(connection: Any) -> None:
        connection.exec_driver_sql("BEGIN IMMEDIATE")

    engine.dispose()  # the connections RDBStorage opened before the listeners existed are not reused


def open_storage(url: str, heartbeat: int = 60) -> Any:
    """An :class:`optuna.storages.RDBStorage` on ``url`` with heartbeats and retries of stale trials.

    A malformed, unsupported or unreachable URL raises ``ValueError`` naming it (password hidden) within a few
    seconds (connection timeout 5 s). Workers that create the tables of a new database at the same moment are
    retried a few times.
    """
    # heavy optional dependencies: imported when used
    import optuna
    import sqlalchemy
    from optuna.storages import RDBStorage, RetryHeartbeatStaleTrialCallback

    shown = hide_password(url)
    engine_url, kwargs = _engine_url_and_kwargs(url, create_dirs=True)

    try:  # reachability first, for a clear message (RDBStorage would wrap it in its own words)
        engine = sqlalchemy.create_engine(engine_url, **kwargs)
        with engine.connect():
            pass
        engine.dispose()
    except ModuleNotFoundError as exc:
        pkg = "psycopg2-binary" if "psycopg" in str(exc.name) else str(exc.name or exc)
        raise ValueError(f"storage URL {shown!r} needs the Python package {pkg!r} (pip install {pkg})") from exc
    except Exception as exc:
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ValueError(f"storage URL {shown!r} is not reachable: {msg}") from exc
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        callback = _retry_stale(RetryHeartbeatStaleTrialCallback(max_retry=3))
    last: Exception | None = None
    for attempt in range(5):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                storage = RDBStorage(
                    engine_url,
                    engine_kwargs=kwargs,
                    heartbeat_interval=heartbeat,
                    grace_period=2 * heartbeat,
                    heartbeat_stale_trial_callback=callback,
                )
            if storage.engine.dialect.name == "sqlite":
                _serialise_sqlite(storage.engine)
            return storage
        except (sqlalchemy.exc.SQLAlchemyError, optuna.exceptions.StorageInternalError) as exc:
            last = exc  # another worker creating the same tables at this moment
            time.sleep(0.2 + 0.5 * attempt + 0.3 * np.random.default_rng().random())
    raise ValueError(f"storage URL {shown!r}: cannot set up the Optuna tables: {last}")
