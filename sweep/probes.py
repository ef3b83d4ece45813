"""Before a sweep starts: is the Ray address real, and does the tracking server answer?

Each check ends in one line a person can act on, within seconds, instead of Ray's or MLflow's minutes of
retries; the driver runs them before it touches the store, so that a bad address leaves no run behind.
"""

from __future__ import annotations

import socket
import ssl
import time
import urllib.error
import urllib.request
from collections.abc import Callable
from typing import Any

from sweep.run_cmd import ray_address_error
from sweep.tracking import TrackingError

__all__ = [
    "SERVER_WAIT_SECONDS",
    "REFUSED_SHARE",
    "TrackingUnreachable",
    "check_ray_address",
    "wait_for_tracking_server",
    "embedded_ray_options",
    "any_free_agent_port",
]

SERVER_WAIT_SECONDS = 120.0
"""How long ``sweep run`` waits for a tracking server that does not answer yet (``--tracking-wait``):
``mlflow server`` binds its port long before its workers answer (measured: 27-45 s)."""
REFUSED_SHARE = 0.25
"""The share of that wait a port that refuses connections gets (30 s of the default 120): a fresh
``mlflow server`` opens its port only after importing and creating its database (up to ~20 s on a
loaded 2-core machine; ~45 s with ``--workers 1``, which binds after loading the app)."""
_PROBE_SECONDS = 5.0


class TrackingUnreachable(TrackingError):
    """The tracking server does not answer: nothing listens, or it is not an MLflow server."""


def check_ray_address(address: str | None, timeout: float = 5.0) -> None:
    """Raise ValueError if ``address`` is not a Ray address (``ray_address_error``), and ConnectionError
    at once if nothing listens at a ``HOST:PORT`` one.

    Ray itself retries an unreachable address for minutes before it gives up.  ``auto`` is left to Ray.
    """
    if not address:
        return
    why = ray_address_error(address)
    if why is not None:
        raise ValueError(why)
    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not host or not port.isdigit():
        return
    host = host.strip("[]")
    try:
        with socket.create_connection((host, int(port)), timeout=timeout):
            pass
    except OSError as err:
        reason = err.strerror or type(err).__name__
        raise ConnectionError(
            f"nothing answers at {host}:{port} ({reason}); is the head node up (ray start --head)?"
        ) from None


def _probe(url: str, timeout: float) -> tuple[str, str]:
    """("up" | "starting" | "refused" | "down", why) for one GET of a tracking server's /health."""
    try:
        with urllib.request.urlopen(url, timeout=timeout):  # noqa: S310 - the user's own tracking URI
            return "up", ""
    except urllib.error.HTTPError as err:
        # Any answer below 500 comes from a live server (401: auth, 404: a proxy prefix); MLflow decides.
        return ("starting", f"HTTP {err.code}") if err.code >= 500 else ("up", "")
    except urllib.error.URLError as err:
        reason = err.reason
    except OSError as err:  # a timeout or reset while reading the answer
        reason = err
    if isinstance(reason, ConnectionRefusedError):
        return "refused", "connection refused: nothing listens there"
    if isinstance(reason, ssl.SSLError):
        return "down", f"TLS failed ({getattr(reason, 'reason', None) or reason}); is it an http:// server?"
    if isinstance(reason, TimeoutError | ConnectionResetError | ConnectionAbortedError):
        return "starting", f"no answer within {timeout:g} s"
    if isinstance(reason, socket.gaierror):
        return "down", f"unknown host ({reason.strerror})"
    return "down", str(reason)


def wait_for_tracking_server(
    uri: str, say: Callable[[str], None], wait: float = SERVER_WAIT_SECONDS, probe: float = _PROBE_SECONDS
) -> None:
    """Return once an ``http(s)://`` tracking server answers; other URIs return at once.

    A server that is starting is waited for, saying so: up to ``wait`` seconds while it accepts
    connections without answering, up to ``REFUSED_SHARE * wait`` while its port refuses them.
    A TLS error or an unknown host raise ``TrackingUnreachable`` at once, and the waits end in it:
    one line, instead of MLflow's minutes of retries and chained tracebacks.
    """
    if not uri.startswith(("http://", "https://")):
        return
    url = uri.rstrip("/") + "/health"
    t0 = time.monotonic()
    told: dict[str, float] = {}
    while True:
        state, why = _probe(url, probe)
        waited = time.monotonic() - t0
        limit = REFUSED_SHARE * wait if state == "refused" else wait
        if state == "up":
            return
        if state == "down" or waited >= limit:
            raise TrackingUnreachable(f"the tracking server at {uri} does not answer: {why}")
        if waited - told.get(state, -1e9) >= 15:
            told[state] = waited
            say(f"waiting up to {limit:.0f} s for the tracking server at {uri} ({why}); it may be starting")
        time.sleep(0.5 if state == "refused" else 1.0)


def embedded_ray_options() -> dict[str, Any]:
    """``ray.init`` arguments of the embedded default: a fresh, private local Ray.

    ``address="local"`` never joins a Ray that ``ray start --head`` left on the machine, nor follows a
    stale ``ray_current_cluster`` file (which made ``ray.init()`` retry a dead head for minutes).
    """
    return {"address": "local", "include_dashboard": False}


AGENT_PORT = "dashboard_agent_listen_port"


def any_free_agent_port() -> bool:
    """Let the next local Ray's dashboard agent take any free port, instead of the fixed 52365.

    Every Ray that ``ray.init`` starts asks for 52365. Where another Ray on the machine holds it (a second
    sweep, a head from ``ray start``, the test suite's own), the agent retried the bind for 3.4 s, which
    ``ray.init`` waited out, and then ran without its HTTP server. ``ray start`` takes
    ``--dashboard-agent-listen-port 0``; ``ray.init`` has no such parameter, so the default of Ray's
    parameter class is changed instead. Returns False, and changes nothing, on a Ray whose class no longer
    has that parameter: the Ray then starts as before, only slower.
    """
    try:
        from ray._private.parameter import RayParams
    except ImportError:
        return False
    init = RayParams.__init__
    names = init.__code__.co_varnames[1 : init.__code__.co_argcount]
    defaults = list(init.__defaults__ or ())
    if AGENT_PORT not in names[len(names) - len(defaults) :]:
        return False
    defaults[names.index(AGENT_PORT) - (len(names) - len(defaults))] = 0
    init.__defaults__ = tuple(defaults)
    return True
