"""Where a sweep's MLflow store is: the tracking URI resolved and checked, without importing MLflow.

Every command resolves ``--tracking-uri`` before it opens a store, and some never open one (``sweep run
--dry-run`` with no store yet); MLflow's import alone costs about 1.8 s.  ``sweep.tracking`` re-exports
these names.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["DEFAULT_TRACKING_URI", "TRACKING_SCHEMES", "TrackingError", "resolve_tracking_uri", "sqlite_path"]

DEFAULT_TRACKING_URI = "sqlite:///mlflow.db"


class TrackingError(RuntimeError):
    """The tracking store refused a request, or holds a state the sweep cannot go on from."""


# The store schemes MLflow 3 accepts (a database dialect may carry a driver: postgresql+psycopg2).
TRACKING_SCHEMES = frozenset({"sqlite", "file", "http", "https", "postgresql", "mysql", "mssql", "databricks"})


def resolve_tracking_uri(uri: str | None = None) -> str:
    """``uri``, else ``MLFLOW_TRACKING_URI``, else ``sqlite:///mlflow.db``; SQLite paths made absolute.

    Absolute, because Ray workers need not share the driver's working directory.
    """
    uri = uri or os.environ.get("MLFLOW_TRACKING_URI") or DEFAULT_TRACKING_URI
    _refuse_memory_sqlite(uri)
    if uri.startswith("sqlite:///") and not uri.startswith("sqlite:////"):
        path = uri[len("sqlite:///") :]
        if path and path != ":memory:":
            uri = "sqlite:///" + str(Path(path).resolve())
    elif "://" not in uri:
        raise TrackingError(f"tracking URI {uri!r} is not a URI: use sqlite:///PATH or http://HOST:PORT")
    scheme = uri.split("://", 1)[0].split("+", 1)[0].lower()
    if scheme not in TRACKING_SCHEMES:
        raise TrackingError(
            f"tracking URI {uri!r}: MLflow has no store for scheme {scheme!r}; use sqlite:///PATH, "
            "http://HOST:PORT, or one of " + ", ".join(sorted(TRACKING_SCHEMES))
        )
    return uri


def _refuse_memory_sqlite(uri: str) -> None:
    """Refuse an SQLite URI that names no file: an in-memory database is private to each process.

    Every Ray worker would open an empty store of its own (``sqlite://``, ``sqlite:///:memory:``,
    ``mode=memory``), where its trial cannot find the sweep's experiment: each trial fails and retries,
    and nothing is kept.
    """
    if not uri.lower().startswith("sqlite:"):
        return
    path = uri[len("sqlite:///") :] if uri.startswith("sqlite:///") else ""
    bare = path.split("?", 1)[0]
    if not bare or ":memory:" in path or "mode=memory" in path.lower():
        raise TrackingError(
            f"tracking URI {uri!r} is an in-memory (or nameless) SQLite database, which each worker process "
            "would see empty; give a file: sqlite:///PATH (sqlite:////ABSOLUTE/PATH)"
        )


def sqlite_path(uri: str) -> Path | None:
    return Path(uri[len("sqlite:///") :]) if uri.startswith("sqlite:///") else None
