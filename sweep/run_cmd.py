"""``sweep run FILE``: run every trial of a sweep file on Ray, recording each in MLflow.

Exit codes: 0 every trial has a FINISHED run; 1 some trial failed (its FAILED run holds the
traceback), the store or cluster cannot be reached, or the results are not in the store at the end;
2 the file is invalid, conflicts with what the store holds, or another driver is running the sweep
(nothing was started); 3 drained by SIGUSR1 to the driver: the trials running then finished, the rest did not
start (rerun the same command to resume); 130 interrupted by Ctrl-C or SIGTERM (rerun the same command to resume).
"""

from __future__ import annotations

import argparse
import os
import re
import sys

from sweep.cli import load_spec_or_fail, tracking_uri_or_fail

__all__ = ["add_parser", "main", "LOOPBACK_ONLY", "ray_address_error"]

# Ray (2.61) binds its gRPC services, agents and metrics servers to all interfaces and to the machine's
# address, with no setting to bind them elsewhere.  Off Windows and macOS, this variable makes Ray take
# 127.0.0.1 as the node's address, and then every one of them listens on 127.0.0.1 (measured with ss).
# Ray reads it when it is imported, so it is set before the driver imports Ray, and only for the
# embedded Ray: a Ray cluster must listen where its other nodes can reach it.
LOOPBACK_ONLY = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"


_RAY_ADDRESS = re.compile(r"^(?:ray://)?(?P<host>[A-Za-z0-9][A-Za-z0-9._-]*|\[[0-9A-Fa-f:.]+\]):(?P<port>[0-9]{1,5})$")


def ray_address_error(address: str) -> str | None:
    """Why ``address`` is not a Ray address ``ray.init`` takes, or None: ``auto``, ``local``,
    ``HOST:PORT`` or ``ray://HOST:PORT``.

    Checked before anything starts: Ray itself takes any other text for a host to look up, and fails
    only after its own start-up, with a long traceback.
    """
    if address in ("auto", "local"):
        return None
    match = _RAY_ADDRESS.match(address)
    if match is None or not 1 <= int(match["port"]) <= 65535:
        return f"{address!r} is not a Ray address: give auto, HOST:PORT (the head's GCS port, 6379) or ray://HOST:PORT"
    return None


def _positive(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {n}")
    return n


def _seconds(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from None
    if not x >= 0:  # also refuses nan
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return x


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "run",
        help="run a sweep file on Ray, recording every trial in MLflow (resumable)",
        description=(
            "Run every trial of a sweep file on Ray (a fresh private local Ray, on 127.0.0.1 only, "
            "unless --address or RAY_ADDRESS is given) and record each as an MLflow run.  Running the "
            "same file again runs only the trials that have no FINISHED run."
        ),
    )
    p.add_argument("file", help="the sweep file (YAML); see docs/sweep.md")
    p.add_argument(
        "--address",
        default=None,
        help="Ray cluster to join: 'auto', HOST:PORT (default: RAY_ADDRESS, else start a private local Ray)",
    )
    p.add_argument(
        "--tracking-uri",
        default=None,
        help="MLflow tracking URI (default: MLFLOW_TRACKING_URI, else sqlite:///mlflow.db here)",
    )
    p.add_argument(
        "--max-concurrent", type=_positive, default=None, help="most trials at once (default: the cluster's CPUs)"
    )
    p.add_argument(
        "--tracking-wait",
        type=_seconds,
        default=None,
        metavar="SECONDS",
        help="how long to wait for a tracking server that is still starting (default: 120; a port where "
        "nothing listens gets a quarter of it)",
    )
    p.add_argument(
        "--only",
        action="append",
        default=[],
        metavar="KEY=V[,V...]",
        help="run only the trials whose KEY (a name in the trial keys: env_id, hashing, m, alpha, ..., and trial, "
        "the trial index) has one of these values; repeat for more keys (all must match). The trials keep the "
        "sweep's name, keys and seeds, so the rest of the grid can run later; e.g. --only m=100,153,235 or "
        "--only trial=0,1",
    )
    p.add_argument(
        "--trials-csv",
        action="append",
        default=[],
        metavar="CSV",
        help="trials done elsewhere: a trials.csv that a report wrote (repeatable), e.g. committed from another "
        "machine's store; its trials are not run here (each row is checked against this file's trials and "
        "seeds).  Report them with the store's by giving sweep report the same --trials-csv",
    )
    p.add_argument(
        "--dry-run",
        action="store_true",
        help="validate the file and list its trials, with what the store holds of each (FINISHED, RUNNING) and "
        "what sweep run would do; start nothing, write nothing",
    )
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from sweep.spec import SpecError, select_trials

    spec = load_spec_or_fail(args.file)
    try:
        trials = select_trials(spec, args.only)
    except SpecError as err:
        print(f"sweep run: {err}", file=sys.stderr)
        return 2
    carried: set[str] = set()
    if args.trials_csv:
        from sweep.report.carried import CarriedError, carried_keys

        try:
            carried = carried_keys(spec, args.trials_csv)
        except CarriedError as err:
            print(f"sweep run: --trials-csv: {err}", file=sys.stderr)
            return 2
        selected = len(trials)
        trials = tuple(t for t in trials if t.key not in carried)
        print(
            f"--trials-csv: {selected - len(trials)} of the {selected} selected trials are done elsewhere; not run here"
        )
        if not trials:
            return 0
    if args.dry_run:
        done, running, where, held, read = _stock(spec.name, tracking_uri_or_fail(args.tracking_uri))
        for t in trials:
            mark = "  FINISHED" if t.key in done else "  RUNNING" if t.key in running else ""
            print(f"{t.key}  seed={t.config.seed}  hash_seed={t.config.resolved_hash_seed}{mark}")
        cells = len(dict.fromkeys(t.cell for t in trials))
        part = f" (of {len(spec.trials)}, selected by --only)" if args.only else ""
        part += " besides those of --trials-csv" if carried else ""
        print(f"{len(trials)} trials in {cells} cells{part}; sweep (MLflow experiment) {spec.name!r}")
        n_done = sum(t.key in done for t in trials)
        n_running = sum(t.key in running for t in trials)  # _stock leaves FINISHED keys out of running
        if read is None:
            print(f"{where}: what sweep run would do is not known")
        elif not read:
            print(f"{where}: sweep run would run all {len(trials)}")
        elif held is not None:
            print(f"{where}: {n_done} of them FINISHED, {n_running} RUNNING; sweep run would be refused: {held}")
        else:
            # RUNNING runs with no live driver are a stopped driver's: sweep run marks them FAILED and reruns them.
            stale = f", {n_running} RUNNING from a driver that has stopped" if n_running else ""
            print(f"{where}: {n_done} of them FINISHED{stale}; sweep run would run {len(trials) - n_done}")
        return 0

    from sweep.cli import UsageError

    # RAY_ADDRESS is honoured, not ignored: `ray job submit` sets it to tell the job's driver its cluster.
    # So it is checked as --address is, before the store is touched.
    for given, source in ((args.address, "--address"), (os.environ.get("RAY_ADDRESS"), "RAY_ADDRESS")):
        if given:
            why = ray_address_error(given)
            if why is not None:
                raise UsageError(f"{source}: {why}")
            break
    _embedded_ray_on_loopback(args.address)
    from sweep.claims import ConflictError
    from sweep.driver import Driver
    from sweep.probes import TrackingUnreachable
    from sweep.processes import install_drain_handler, install_sigterm_handler
    from sweep.tracking import TrackingError

    uri = tracking_uri_or_fail(args.tracking_uri)
    install_sigterm_handler()  # the driver puts it back after ray.init, which replaces it
    install_drain_handler()
    try:
        wait = {} if args.tracking_wait is None else {"tracking_wait": args.tracking_wait}
        driver = Driver(
            spec,
            uri,
            address=args.address,
            max_concurrent=args.max_concurrent,
            only=args.only,
            carried=carried,
            trials_csv=args.trials_csv,
            **wait,
        )
        stats = driver.run()
    except ConflictError as err:  # also BusyError: another driver is running this sweep
        print(f"sweep run: {args.file}: name: {err}", file=sys.stderr)
        return 2
    except TrackingUnreachable as err:
        print(f"sweep run: --tracking-uri: {err}", file=sys.stderr)
        return 1
    except TrackingError as err:
        print(f"sweep run: {err}", file=sys.stderr)
        return 1
    except ConnectionError as err:
        print(f"sweep run: --address: cannot join the Ray cluster: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:  # before any trial started: nothing to clean up
        print("sweep run: interrupted", file=sys.stderr)
        return 130
    _detach_if_hung_up()
    return stats.exit_code


def _stock(name: str, uri: str) -> tuple[set[str], set[str], str, str | None, bool | None]:
    """What the store holds of sweep ``name``, for ``--dry-run``: (FINISHED keys, RUNNING keys, where, held,
    read).

    ``read``: True when the sweep's runs were read, False when there is no store or no such sweep (nothing
    is done), None when the store could not be read.  ``held`` says which driver runs the sweep now
    (``sweep.claims.holder``), None if none.  Reads only: a SQLite file that does not exist is not created
    (``where`` says so), and a server that does not answer within seconds is named, not waited for.
    """
    from sweep.store_uri import TrackingError, sqlite_path

    path = sqlite_path(uri)
    if path is not None and not path.is_file():
        return set(), set(), f"no store at {path} yet", None, False
    from sweep.probes import TrackingUnreachable, wait_for_tracking_server

    try:
        wait_for_tracking_server(uri, say=lambda _: None, wait=5.0)
        from sweep.claims import holder
        from sweep.tracking import TAG_KEY, Tracking, finished

        tr = Tracking(uri)
        exp = tr.experiment_id(name, create=False)
        if exp is None:
            return set(), set(), f"the store {uri} has no sweep named {name!r}", None, False
        runs = tr.trial_runs(exp)
        held = holder(tr, exp, name)
    except (TrackingUnreachable, TrackingError) as err:
        return set(), set(), f"the store {uri} could not be read ({err})", None, None
    except Exception as err:  # a missing database driver, a server's error page: the listing still stands
        return set(), set(), f"the store {uri} could not be read ({type(err).__name__}: {err})", None, None
    done = set(finished(runs))
    running = {r.data.tags.get(TAG_KEY, "") for r in runs if r.info.status == "RUNNING"} - done
    return done, running, f"in the store {uri}", held, True


def _detach_if_hung_up() -> None:
    """After SIGHUP the terminal is gone: point stdout and stderr at /dev/null, or the interpreter's
    final flush fails and turns the exit status into 120."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except OSError:
            os.dup2(os.open(os.devnull, os.O_WRONLY), stream.fileno())


def _embedded_ray_on_loopback(address: str | None) -> None:
    if address or os.environ.get("RAY_ADDRESS") or "ray" in sys.modules:
        return  # joining a cluster, or too late: Ray has read its settings already
    os.environ.setdefault(LOOPBACK_ONLY, "0")
