"""Study storage: a SQLite file by default, any SQLAlchemy URL (PostgreSQL) for a shared study.

Opened with heartbeats: a trial whose process stops (killed driver, lost machine) stops beating
and is marked failed by the next ``torchrc tune`` on the study after ``GRACE_S`` seconds
(``optuna.storages.fail_stale_trials``), so a study never keeps a trial "running" forever.
"""

from __future__ import annotations

import time
import warnings
from pathlib import Path
from typing import Any

from torchrc.distributed.extra import require
from torchrc.errors import StorageError

__all__ = ["HEARTBEAT_S", "GRACE_S", "default_storage", "open_storage", "safe_url"]

#: seconds between a running trial's heartbeats, and without one before it counts as dead
HEARTBEAT_S, GRACE_S = 20, 120


def default_storage(out: str | Path) -> str:
    """The default study storage of a folder (created), with an absolute path (workers may run
    in other folders).

    Parameters
    ----------
    out : str or Path
        The folder.

    Returns
    -------
    str
        ``sqlite:///<out>/optuna.db``.
    """
    path = Path(out).expanduser().resolve() / "optuna.db"
    path.parent.mkdir(parents=True, exist_ok=True)
    return f"sqlite:///{path}"


def safe_url(url: str) -> str:
    """A storage URL with any password masked (for logs and the written config).

    Parameters
    ----------
    url : str
        A SQLAlchemy URL.

    Returns
    -------
    str
    """
    try:
        from sqlalchemy.engine import make_url

        return make_url(url).render_as_string(hide_password=True)
    except Exception:
        return url.split("@")[-1] if "@" in url else url


def open_storage(url: str) -> Any:
    """Open a study storage with heartbeats (``HEARTBEAT_S``, ``GRACE_S``).

    Parameters
    ----------
    url : str
        A SQLAlchemy URL; SQLite waits up to 60 s for a lock, a plain ``postgresql://`` URL uses
        psycopg 3 (the driver the extra installs).

    Returns
    -------
    optuna.storages.RDBStorage

    Raises
    ------
    StorageError
        The URL is malformed, its driver is missing, or the database does not answer.
    """
    optuna = require("optuna", "torchrc tune")
    if not isinstance(url, str) or "://" not in url:
        raise StorageError(f"storage must be a SQLAlchemy URL such as sqlite:///study.db or "
                           f"postgresql://user@host/db, got {url!r}")
    if url.startswith(("postgresql://", "postgres://")):   # the driver of the extra: psycopg 3
        url = "postgresql+psycopg://" + url.split("://", 1)[1]
    kw = {"connect_args": {"timeout": 60}} if url.startswith("sqlite") else {
        "pool_pre_ping": True, "connect_args": {"connect_timeout": 10}}
    for attempt in range(CREATE_TRIES):
        try:
            with warnings.catch_warnings():   # heartbeats are "experimental" in Optuna
                warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                return optuna.storages.RDBStorage(url, engine_kwargs=kw,
                                                  heartbeat_interval=HEARTBEAT_S,
                                                  grace_period=GRACE_S)
        except Exception as exc:  # sqlalchemy's OperationalError, ArgumentError, a driver ...
            if _creation_race(exc) and attempt + 1 < CREATE_TRIES:
                time.sleep(0.2 * (attempt + 1))   # the other process has written the schema
                continue
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise StorageError(f"cannot open the study storage {safe_url(url)}: {first}") from None
    raise AssertionError("unreachable")


#: how often a new storage is opened again when another process created its schema meanwhile
CREATE_TRIES = 5


def _creation_race(exc: BaseException) -> bool:
    """Whether opening failed only because another process created the same new storage at the
    same moment (Optuna writes its schema version row once; the loser of the race gets a unique
    constraint error, and a second open finds the schema complete)."""
    text = str(exc)
    return type(exc).__name__ == "IntegrityError" or "UNIQUE constraint failed" in text \
        or "duplicate key value" in text or "already exists" in text
