"""The driver's process: the signals that stop a sweep, and whether a driver named on a parent run still lives.

A sweep stops cleanly on Ctrl-C, SIGTERM (``ray job stop``, a scheduler) and SIGHUP (a closed terminal).
A driver is known by ``host:pid`` and by its process's boot id and start time, so that a pid the kernel
gave to another process after a crash or a reboot is not taken for it.
"""

from __future__ import annotations

import os
import signal
import socket
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = [
    "STOP_SIGNALS",
    "HELD_SIGNALS",
    "hold_stop_requests",
    "install_sigterm_handler",
    "DRAIN_SIGNAL",
    "install_drain_handler",
    "drain_requests",
    "drain_handler_installed",
    "stop_signal",
    "is_interrupt",
    "process_identity",
    "driver_alive_here",
    "gone_here",
    "kill_if_same",
]

STOP_SIGNALS = (signal.SIGTERM, signal.SIGHUP)
"""Signals that stop a sweep as Ctrl-C does: SIGTERM (``ray job stop``, a scheduler) and SIGHUP (the
terminal was closed, an ssh session dropped), which would otherwise kill the driver with no clean-up."""


HELD_SIGNALS = (signal.SIGINT, *STOP_SIGNALS)
"""Every stop request: what a clean-up holds back (``hold_stop_requests``)."""

_hold: Callable[[], None] | None = None

DRAIN_SIGNAL = signal.SIGUSR1
"""Drain the sweep: start no new trial, let the running ones finish, then stop (``sweep run``'s exit code 3,
resumable).  Sent to the driver's process alone (``kill -USR1 PID``): to a process group it would end every
Ray process in it, whose default action on SIGUSR1 is to exit."""

_drains = 0


def install_drain_handler() -> None:
    """Count each ``DRAIN_SIGNAL`` (``drain_requests``); a driver drains once the count passes the one it started at."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(DRAIN_SIGNAL, _drain_signal)


def _drain_signal(signum: int, frame: Any) -> None:
    global _drains
    _drains += 1


def drain_handler_installed() -> bool:
    return signal.getsignal(DRAIN_SIGNAL) is _drain_signal


def drain_requests() -> int:
    """How many drain requests this process has had (a count, so that a driver started later ignores older ones)."""
    return _drains


def install_sigterm_handler() -> None:
    """Make SIGTERM and SIGHUP (``STOP_SIGNALS``) stop the sweep as Ctrl-C does, and route Ctrl-C
    through the same handler, so that a clean-up can hold all three back (``hold_stop_requests``)."""
    if threading.current_thread() is threading.main_thread():
        for sig in HELD_SIGNALS:
            # Inherited as ignored, SIGINT (a script's background job, POSIX) and SIGHUP (nohup) stay ignored.
            if not (sig in (signal.SIGINT, signal.SIGHUP) and signal.getsignal(sig) is signal.SIG_IGN):
                signal.signal(sig, stop_signal)


def stop_signal(signum: int, frame: Any) -> None:
    """The handler of ``install_sigterm_handler``: KeyboardInterrupt, or only the held note."""
    note = _hold
    if note is not None:
        note()
        return
    raise KeyboardInterrupt


def hold_stop_requests(note: Callable[[], None] | None) -> None:
    """While ``note`` is set, a stop request to ``stop_signal`` only calls it; None ends the hold.

    One assignment, so that no stop request can land half-way.  Swapping the handlers instead lost
    stop requests to a race: ``signal.signal`` first runs the handlers of signals already pending,
    so a SIGTERM that came a moment before the swap raised KeyboardInterrupt from inside it.
    """
    global _hold
    _hold = note


def is_interrupt(err: BaseException) -> bool:
    # ray.init's own SIGTERM handler calls sys.exit(15); a SIGTERM that lands while it is installed
    # is a stop request all the same.
    return isinstance(err, KeyboardInterrupt) or (isinstance(err, SystemExit) and err.code == signal.SIGTERM)


def process_identity(pid: int) -> str:
    """``boot id:start time`` of a process (Linux ``/proc``), or "" where that cannot be read."""
    try:
        boot = Path("/proc/sys/kernel/random/boot_id").read_text().strip()
        fields = _stat_fields(pid)
    except OSError:
        return ""
    return f"{boot}:{fields[19]}"  # field 22 of proc(5): the start time, in clock ticks since boot


def _stat_fields(pid: int) -> list[str]:
    """Fields 3 on of ``/proc/PID/stat`` (proc(5)): after "pid (comm) ", since comm may hold spaces."""
    stat = Path(f"/proc/{pid}/stat").read_text()
    return stat[stat.rindex(")") + 2 :].split()


def driver_alive_here(who: str, identity: str) -> bool | None:
    """Whether the driver ``host:pid`` (started as ``identity``) is a live process of this host; None
    if it ran on another host.  A stopped process (SIGSTOP, Ctrl-Z, a suspended laptop) is alive."""
    host, _, pid = who.rpartition(":")
    if host != socket.gethostname() or not pid.isdigit():
        return None
    if int(pid) == os.getpid():
        return False  # an earlier Driver of this very process, which did not end its parent run
    try:
        os.kill(int(pid), 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass  # another user's process: alive
    now = process_identity(int(pid))
    return not (identity and now and now != identity)  # the pid now names another process


def gone_here(host: str, pid: int) -> bool:
    """Whether process ``pid`` of ``host`` is known to have ended: ``host`` is this host and the pid names
    no process, or a zombie (dead, not yet reaped by its parent).  False for another host's process."""
    if host != socket.gethostname():
        return False
    try:
        return _stat_fields(pid)[0] == "Z"  # field 3: the state
    except FileNotFoundError:
        return True
    except OSError:
        return False


def kill_if_same(pid: int, identity: str) -> bool:
    """SIGKILL process ``pid`` of this host if it is still the process ``identity`` (``process_identity``)
    names; True if the signal was sent.  An empty identity, or a pid now reused, is left alone."""
    if not identity or process_identity(pid) != identity:
        return False
    try:
        os.kill(pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        return False
    return True
