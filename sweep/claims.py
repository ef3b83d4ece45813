"""Who runs a sweep: the claim on its parent run that keeps each trial to one driver (exactly-once).

The driver that runs a sweep writes its ``host:pid``, its process identity, a claim token and a
heartbeat on the parent run.  A second driver is refused while the first one's process exists on the
same host (stopped or not), and elsewhere while its heartbeat is recent (``HEARTBEAT_STALE_SECONDS``).
A driver that wakes to find its claim taken stops, and its workers write no FINISHED run: the commit
rules are ``sweep.tracking.Tracking.check_commit``.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Iterator
from typing import TYPE_CHECKING

from sweep.processes import driver_alive_here
from sweep.tracking import TrackingError, retrying, sqlite_path, store_lock

if TYPE_CHECKING:
    from sweep.tracking import Tracking

__all__ = [
    "TAG_DRIVER",
    "TAG_HEARTBEAT",
    "TAG_DRIVER_PROCESS",
    "HEARTBEAT_SECONDS",
    "HEARTBEAT_STALE_SECONDS",
    "ConflictError",
    "BusyError",
    "ClaimLost",
    "claim_lock",
    "holder",
    "store_identity",
]

TAG_DRIVER = "sweep.driver"  # on the parent run: host:pid of the driver that runs the sweep
TAG_HEARTBEAT = "sweep.heartbeat"  # on the parent run: that driver's last sign of life (epoch s)
# On the parent run: which process the pid names (boot id and start time), so that a pid reused by
# another process after a reboot or a crash is not taken for the driver.
TAG_DRIVER_PROCESS = "sweep.driver_process"
HEARTBEAT_SECONDS = 10.0
# A driver silent for this long is taken for dead (SIGKILL, a lost laptop), and its sweep may be
# resumed.  On the driver's own host a dead pid is known at once, without waiting.
HEARTBEAT_STALE_SECONDS = 4 * HEARTBEAT_SECONDS


class ConflictError(TrackingError):
    """The store already holds FINISHED trials under these keys, recorded with other settings."""


class BusyError(ConflictError):
    """Another live driver is running this sweep (its heartbeat on the parent run is recent)."""


class ClaimLost(TrackingError):
    """Another driver took the sweep over while this one was stopped (its heartbeat went stale)."""


@contextlib.contextmanager
def claim_lock(uri: str) -> Iterator[None]:
    """Serialise the check-and-claim of a sweep between drivers on one SQLite store.

    Its own lock file (``<database>.driver.lock``), because ``Tracking.parent_run``, called inside,
    takes the store's lock.  A tracking server has no such lock: two drivers started within the
    same second may then both run, and the end-of-run deduplication keeps the record right.
    """
    path = sqlite_path(uri)
    if path is None:
        yield
        return
    with store_lock(path.with_name(path.name + ".driver")):
        yield


def store_identity(uri: str) -> tuple[int, ...] | None:
    """The SQLite file's (device, inode), or () if it is gone; None for other stores."""
    path = sqlite_path(uri)
    if path is None:
        return None
    try:
        st = os.stat(path)
    except OSError:
        return ()
    return (st.st_dev, st.st_ino)


def holder(tracking: Tracking, experiment_id: str, name: str) -> str | None:
    """Why a driver may not run sweep ``name`` now, or None: the driver that holds it and what to do.

    Held on this host while that driver's process exists, however long it has been silent: a stopped
    process (a suspended laptop) wakes up and goes on.  On another host, while its heartbeat is
    recent; a driver there that wakes after it was taken for dead finds its claim gone and stops
    (``ClaimLost``), and its workers write no FINISHED run (``Tracking.check_commit``).  Reads only.
    """
    parent = tracking.find_parent(experiment_id)
    if parent is None:
        return None
    run = retrying(tracking.client.get_run, parent)
    tags = run.data.tags
    who, beat = tags.get(TAG_DRIVER, ""), tags.get(TAG_HEARTBEAT, "")
    if run.info.status != "RUNNING" or not who or not beat.replace(".", "", 1).isdigit():
        return None
    age = max(time.time() - float(beat), 0.0)
    alive = driver_alive_here(who, tags.get(TAG_DRIVER_PROCESS, ""))
    if alive is False or (alive is None and age > HEARTBEAT_STALE_SECONDS):
        return None
    if alive and age > HEARTBEAT_STALE_SECONDS:
        state = f"its process exists on this host but has been silent for {age:.0f} s: stopped (Ctrl-Z)?"
        advice = "Resume it (fg, kill -CONT) or stop it (Ctrl-C, kill)."
    else:
        state = f"its last heartbeat was {age:.0f} s ago"
        advice = (
            "Wait for it to finish, or stop it (Ctrl-C, ray job stop). A driver on another host that was killed "
            f"is taken for dead {HEARTBEAT_STALE_SECONDS:.0f} s after its last heartbeat."
        )
    return f"another driver ({who}) is running sweep {name!r} ({state}). {advice}"
