"""A real PostgreSQL and a real ``mlflow server`` in a temporary directory, for the ``postgres`` tests
and the logging-load benchmark (``benchmarks.logging_load``).

PostgreSQL refuses to run as root.  Run as root (as CI is), the server runs as the unprivileged
``postgres`` system user (``nobody`` if there is none), from a data directory that user owns; run as
anyone else, as that user.  It listens on no TCP port at all, only on a Unix socket in its own
directory, and clients authenticate as the operating-system user they are (``peer``): no password
exists to leak.  Each server is stopped by the PIDs this module started, never by name.
"""

from __future__ import annotations

import configparser
import glob
import os
import pwd
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from dataclasses import dataclass, field
from pathlib import Path

__all__ = [
    "MlflowServer",
    "Postgres",
    "RayNode",
    "create_user",
    "free_port",
    "kill_session",
    "postgres_bin",
    "session_pids",
    "start_mlflow_server",
    "start_postgres",
]

_PG_PORT = 5432  # names the socket file only: the server opens no TCP port


def postgres_bin() -> Path | None:
    """The directory of PostgreSQL's server binaries (Debian keeps them off PATH), or None."""
    found = shutil.which("pg_ctl")
    if found:
        return Path(found).resolve().parent  # a link on PATH points into the directory of the rest
    dirs = sorted(glob.glob("/usr/lib/postgresql/*/bin"), key=lambda d: int(Path(d).parent.name))
    return Path(dirs[-1]) if dirs else None


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _server_user() -> str | None:
    """The unprivileged user to run PostgreSQL as, or None to run it as ourselves (not root)."""
    if os.geteuid() != 0:
        return None
    for name in ("postgres", "nobody"):
        try:
            pwd.getpwnam(name)
            return name
        except KeyError:
            pass
    raise RuntimeError("running as root, and neither a 'postgres' nor a 'nobody' user exists to run PostgreSQL")


def _as(user: str | None) -> dict:
    if user is None:
        return {}
    entry = pwd.getpwnam(user)
    return {"user": entry.pw_uid, "group": entry.pw_gid, "extra_groups": []}


def session_pids(sid: int) -> list[int]:
    """Every live process of session ``sid`` (a process started with ``start_new_session``)."""
    pids = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                if os.getsid(int(entry)) == sid:
                    pids.append(int(entry))
            except OSError:  # gone meanwhile
                pass
    return pids


def kill_session(sid: int) -> None:
    for pid in session_pids(sid):
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            pass


@dataclass
class Postgres:
    """A running PostgreSQL: ``uri(database)`` is the SQLAlchemy URI MLflow takes."""

    proc: subprocess.Popen
    root: Path
    role: str
    log: Path

    def uri(self, database: str) -> str:
        # No host: libpq uses the Unix socket in ``host=``; peer authentication, so no password.
        return f"postgresql+psycopg2://{self.role}@/{database}?host={self.root}&port={_PG_PORT}"

    def createdb(self, name: str) -> None:
        cmd = [str(postgres_bin() / "createdb"), "-h", str(self.root), "-p", str(_PG_PORT), "-U", self.role, name]
        subprocess.run(cmd, check=True, capture_output=True, timeout=60)

    def stop(self) -> None:
        """Fast shutdown (SIGINT to the postmaster, which stops its children), then SIGKILL."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                kill_session(self.proc.pid)
                self.proc.wait(timeout=10)
        shutil.rmtree(self.root, ignore_errors=True)


def start_postgres(databases: tuple[str, ...] = ("mlflow", "mlflow_auth"), timeout: float = 120) -> Postgres:
    """initdb a fresh cluster in a new directory under /tmp, start it, and create ``databases``.

    /tmp, not pytest's per-user directory: the server user must reach its data directory, and the
    socket path must stay under the 107 bytes a Unix socket name may have.
    """
    bindir = postgres_bin()
    if bindir is None:
        raise RuntimeError("PostgreSQL's binaries (initdb, postgres) are not installed")
    user = _server_user()
    role = pwd.getpwuid(os.geteuid()).pw_name  # the clients' OS user: peer authentication maps it to this role
    root = Path(tempfile.mkdtemp(prefix="hs-pg-", dir="/tmp"))
    log = root / "postgres.log"
    if user is not None:
        entry = pwd.getpwnam(user)
        os.chown(root, entry.pw_uid, entry.pw_gid)
    try:
        initdb = [str(bindir / "initdb"), "-D", str(root / "data"), "-U", role, "--auth-local=peer",
                  "--auth-host=reject", "-E", "UTF8", "--locale=C.UTF-8"]  # fmt: skip
        p = subprocess.run(initdb, cwd=root, capture_output=True, text=True, timeout=timeout, **_as(user))
        if p.returncode != 0:
            raise RuntimeError(f"initdb failed: {p.stderr.strip() or p.stdout.strip()}")
        cmd = [str(bindir / "postgres"), "-D", str(root / "data"), "-p", str(_PG_PORT),
               "-c", "listen_addresses=", "-c", f"unix_socket_directories={root}",
               "-c", "unix_socket_permissions=0700", "-c", "max_connections=300"]  # fmt: skip
        with open(log, "wb") as out:
            proc = subprocess.Popen(cmd, cwd=root, stdout=out, stderr=subprocess.STDOUT, start_new_session=True,
                                    **_as(user))  # fmt: skip
    except BaseException:
        shutil.rmtree(root, ignore_errors=True)
        raise
    pg = Postgres(proc, root, role, log)
    try:
        deadline = time.monotonic() + timeout
        ready = [str(bindir / "pg_isready"), "-q", "-h", str(root), "-p", str(_PG_PORT), "-U", role]
        while subprocess.run(ready, timeout=30).returncode != 0:
            if proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"PostgreSQL did not start:\n{log.read_text(errors='replace')[-2000:]}")
            time.sleep(0.3)
        for name in databases:
            pg.createdb(name)
    except BaseException:
        pg.stop()
        raise
    return pg


@dataclass
class MlflowServer:
    """A running ``mlflow server`` on 127.0.0.1; ``admin`` holds (user, password) under basic-auth."""

    proc: subprocess.Popen
    uri: str
    log: Path
    admin: tuple[str, str] | None = None
    env: dict[str, str] = field(default_factory=dict)

    def stop(self) -> None:
        """SIGTERM the server's session (uvicorn and its workers), then SIGKILL what is left."""
        for pid in session_pids(self.proc.pid):
            try:
                os.kill(pid, signal.SIGTERM)
            except OSError:
                pass
        try:
            self.proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            pass
        kill_session(self.proc.pid)
        if self.proc.poll() is None:
            self.proc.wait(timeout=10)


def start_mlflow_server(
    backend_uri: str,
    workdir: Path,
    *,
    auth_db_uri: str | None = None,
    workers: int = 2,
    auth_cache_seconds: int = 0,
    timeout: float = 600,
    extra_args: tuple[str, ...] = (),
) -> MlflowServer:
    """``python -m mlflow server`` on 127.0.0.1 and a free port, artifacts served from ``workdir``.

    With ``auth_db_uri`` it runs MLflow's basic-auth app, its user database at that URI, and an admin
    whose password is made here and kept in memory (the server reads it from its environment).
    Waits until ``/health`` answers.
    """
    workdir.mkdir(parents=True, exist_ok=True)
    port = free_port()
    # The interpreter's own mlflow (a venv need not be on PATH).
    cmd = [sys.executable, "-m", "mlflow", "server", "--host", "127.0.0.1", "--port", str(port),
           "--workers", str(workers), "--backend-store-uri", backend_uri,
           "--serve-artifacts", "--artifacts-destination", str(workdir / "artifacts"),
           # uvicorn restarts a worker that does not answer its health check within 5 s; on a loaded
           # machine a worker still importing MLflow does not, and was restarted for minutes.
           "--uvicorn-opts", "--timeout-worker-healthcheck 120", *extra_args]  # fmt: skip
    env = dict(os.environ)
    for key in ("MLFLOW_TRACKING_URI", "MLFLOW_TRACKING_USERNAME", "MLFLOW_TRACKING_PASSWORD"):
        env.pop(key, None)
    # MLflow 3's job runner (GenAI scoring, trace archival: nothing a sweep uses) is seven more
    # processes, each importing MLflow while the server starts.
    env.setdefault("MLFLOW_SERVER_ENABLE_JOB_EXECUTION", "false")
    env.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")  # as cluster.yaml's server (sweep/__init__ says why)
    admin = None
    if auth_db_uri is not None:
        ini = configparser.ConfigParser(interpolation=None)
        ini["mlflow"] = {
            "default_permission": "READ",
            "database_uri": auth_db_uri,
            "admin_username": "admin",
            "authorization_function": "mlflow.server.auth:authenticate_request_basic_auth",
            # 0 (MLflow's default): every request pays a PBKDF2 check of its password.
            "auth_cache_ttl_seconds": str(auth_cache_seconds),
        }
        path = workdir / "basic_auth.ini"
        with open(path, "w") as f:
            ini.write(f)
        admin = ("admin", secrets.token_urlsafe(18))
        # The CSRF key of the auth app's forms: made fresh, as on the cluster's head, and never stored.
        env.update(MLFLOW_AUTH_CONFIG_PATH=str(path), MLFLOW_AUTH_ADMIN_PASSWORD=admin[1],
                   MLFLOW_FLASK_SERVER_SECRET_KEY=secrets.token_hex(32))  # fmt: skip
        cmd += ["--app-name", "basic-auth"]
    log = workdir / "server.log"
    with open(log, "wb") as out:
        proc = subprocess.Popen(cmd, env=env, cwd=workdir, stdout=out, stderr=subprocess.STDOUT,
                                start_new_session=True)  # fmt: skip
    server = MlflowServer(proc, f"http://127.0.0.1:{port}", log, admin)
    deadline = time.monotonic() + timeout
    while True:
        try:
            # A long timeout: a worker answers its first request only after loading much of MLflow.
            with urllib.request.urlopen(f"{server.uri}/health", timeout=60) as r:
                if r.status == 200:
                    return server
        except OSError:
            pass
        if proc.poll() is not None or time.monotonic() > deadline:
            server.stop()
            raise RuntimeError(f"mlflow server did not start:\n{log.read_text(errors='replace')[-3000:]}")
        time.sleep(0.5)


def create_user(server: MlflowServer, username: str) -> str:
    """Create a user through the basic-auth API (as the admin); returns the password it was given."""
    from mlflow.server import get_app_client

    password = secrets.token_urlsafe(18)
    env = {"MLFLOW_TRACKING_USERNAME": server.admin[0], "MLFLOW_TRACKING_PASSWORD": server.admin[1]}
    saved = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    try:
        get_app_client("basic-auth", tracking_uri=server.uri).create_user(username=username, password=password)
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    return password


class RayNode:
    """One ``ray start`` (head or worker node), run in a session of its own: the node's processes
    (GCS, raylet, agents, workers) are exactly that session's, and are stopped by those PIDs.

    Ray gives a node 30 s to register with the GCS (fixed in Ray 2.61); with a load average above 20
    on 2 cores it can take longer, and ``ray start`` fails.  That is the machine, not the code under
    test: such a start is cleaned up and tried again, ``attempts`` times in all.
    """

    def __init__(self, args: list[str], env: dict[str, str], attempts: int = 5) -> None:
        cmd = [sys.executable, "-m", "ray.scripts.scripts", "start", *args]  # this interpreter's Ray, not PATH's
        for attempt in range(attempts):
            self.proc = subprocess.Popen(cmd, env=env, start_new_session=True, stdout=subprocess.PIPE,
                                         stderr=subprocess.STDOUT, text=True)  # fmt: skip
            out, _ = self.proc.communicate(timeout=300)
            self.sid = self.proc.pid
            if self.proc.returncode == 0:
                return
            kill_session(self.sid)
            if "timed out during startup" not in out or attempt == attempts - 1:
                raise RuntimeError(f"ray start failed:\n{out[-3000:]}")

    def pids(self) -> set[int]:
        return set(session_pids(self.sid))

    def kill(self) -> set[int]:
        """SIGKILL every process of the node at once (a machine losing power); returns their PIDs."""
        pids = self.pids()
        kill_session(self.sid)
        return pids
