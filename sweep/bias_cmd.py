"""``sweep bias``: Figure 1, the bias and MSE of hashed value estimates along one trajectory (Sec. 4.1).

    sweep bias --env MountainCar-v0 [--hash-functions 1000000] [--steps 1000] [--m 100] [--alpha 0.01]
               [--replay-alpha A] [--layout shared|per_action] [--out DIR] [--address ADDR] [--tracking-uri URI]

``--env`` is ``MountainCar-v0`` (the paper's fixed start), ``Acrobot-v1`` (gymnasium's Acrobot: one RK4
step of 0.2 s, random start, ``book_or_nips="book"``) or ``AcrobotBook-v0`` (the book's whole system,
Sutton & Barto 1998, Fig. 11.5: 4 Euler sub-steps of 0.05 s, start at rest; ``docs/acrobot.md``).

Three hashed methods share each hash function h: standard, tug-of-war and dependent-sign hashing.
``--layout shared`` (the default, eq. 3 read literally) hashes the action into the key of one table
of m weights; ``per_action`` gives each action its own table of m (m x |A| weights).
``--replay-alpha`` replays the trajectory generated at ``--alpha`` with another step size (the full
vector and the hashed vectors alike), to change the scale of the values without changing the data.

Hash functions run in chunks of ``experiments.bias.CHUNK``. Without ``--address`` every chunk runs in this
process on all cores (numba threads). With ``--address`` (or ``RAY_ADDRESS``) the chunks are Ray tasks
on that cluster. Writes ``DIR/bias.csv`` (step, method, bias, mse, n) and ``DIR/bias.png``, and logs
both to MLflow when a tracking URI is given (``--tracking-uri`` or ``MLFLOW_TRACKING_URI``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from sweep.cli import add_tracking_uri, tracking_uri_or_fail
from trials.config import ConfigError
from trials.plan import TrialPlan

if TYPE_CHECKING:
    from experiments.bias import Trajectory

# experiments.bias is imported where the work starts, not here: it loads numba (about 0.35 s of CPU), and
# the CLI imports every command's module to build its parser, so each sweep command would pay for it.

BIAS_ENVS = ("MountainCar-v0", "Acrobot-v1", "AcrobotBook-v0")  # Figure 1's environments


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "bias", help="Figure 1: bias and MSE of hashed value estimates", description=__doc__.splitlines()[0]
    )
    p.add_argument(
        "--env",
        default="MountainCar-v0",
        help="MountainCar-v0; Acrobot-v1 (gymnasium's Acrobot: RK4, 0.2 s, random start); or AcrobotBook-v0 "
        "(the book's Acrobot, Sutton & Barto Fig. 11.5: Euler, 4 x 0.05 s, start at rest) (default: %(default)s)",
    )
    p.add_argument("--hash-functions", type=int, default=1_000_000, help="random hash functions (default: %(default)s)")
    p.add_argument("--steps", type=int, default=1000, help="trajectory length (default: %(default)s)")
    p.add_argument(
        "--m",
        type=int,
        default=100,
        help="hash table size: all the weights (shared) or per action (per_action) (default: %(default)s)",
    )
    p.add_argument("--alpha", type=float, default=0.01, help="step size / active features (default: %(default)s)")
    p.add_argument(
        "--replay-alpha",
        type=float,
        default=None,
        help="replay the trajectory at this step size instead of --alpha (default: --alpha)",
    )
    p.add_argument("--gamma", type=float, default=1.0, help="discount (default: %(default)s)")
    p.add_argument("--epsilon", type=float, default=0.1, help="exploration of the trajectory (default: %(default)s)")
    p.add_argument(
        "--layout",
        default="shared",
        choices=("shared", "per_action"),
        help="one table of m weights, or one of m per action (default: %(default)s)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the trajectory and hash functions (default: 0)")
    p.add_argument("--out", default="out/bias", help="output directory (default: %(default)s)")
    p.add_argument("--address", default=os.environ.get("RAY_ADDRESS"), help="Ray cluster address (default: local)")
    add_tracking_uri(p, store_required=False)
    p.set_defaults(func=run, _parser=p)


def _validate(args: argparse.Namespace) -> None:
    checks = [
        ("--hash-functions", args.hash_functions >= 1, "must be >= 1"),
        ("--steps", args.steps >= 1, "must be >= 1"),
        ("--m", args.m >= 1, "must be >= 1"),
        ("--alpha", args.alpha >= 0, "must be >= 0"),
        ("--replay-alpha", args.replay_alpha is None or args.replay_alpha >= 0, "must be >= 0"),
        ("--gamma", 0 <= args.gamma <= 1, "must be in [0, 1]"),
        ("--epsilon", 0 <= args.epsilon <= 1, "must be in [0, 1]"),
        ("--env", args.env in BIAS_ENVS, f"must be one of {', '.join(BIAS_ENVS)}"),
    ]
    for flag, ok, reason in checks:
        if not ok:
            args._parser.error(f"{flag}: {reason}")


def compute(
    traj: Trajectory, plan: TrialPlan, q_full: np.ndarray, args: argparse.Namespace, progress=None
) -> np.ndarray:
    """Sums [3 methods, 2, T] over all hash functions of the hashed replay ``plan``, chunk by chunk, locally or
    on Ray."""
    from experiments.bias import BIAS_METHODS, CHUNK, run_chunk

    n_chunks = (args.hash_functions + CHUNK - 1) // CHUNK
    chunks = [(c, min(CHUNK, args.hash_functions - c * CHUNK)) for c in range(n_chunks)]
    total = np.zeros((len(BIAS_METHODS), 2, traj.steps))
    done = 0
    if args.address:
        import ray

        if not ray.is_initialized():
            ray.init(address=args.address, log_to_driver=False)
        task = ray.remote(num_cpus=1)(_ray_chunk)
        traj_ref, plan_ref, q_ref = ray.put(traj), ray.put(plan), ray.put(q_full)
        pending = {task.remote(traj_ref, plan_ref, args.seed, c, n, q_ref): n for c, n in chunks}
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            total += ray.get(ready[0])
            done += pending.pop(ready[0])
            if progress:
                progress(done, args.hash_functions)
        return total
    for c, n in chunks:
        total += run_chunk(traj, plan, args.seed, c, n, q_full)
        done += n
        if progress:
            progress(done, args.hash_functions)
    return total


def _replay_alpha(args: argparse.Namespace) -> float:
    """The step size of the replays: ``--replay-alpha`` if given, else the trajectory's ``--alpha``."""
    value = getattr(args, "replay_alpha", None)
    return args.alpha if value is None else value


def _ray_chunk(traj, plan, seed, chunk, count, q_full):
    import numba

    from experiments.bias import run_chunk

    numba.set_num_threads(1)  # one Ray CPU per task
    return run_chunk(traj, plan, seed, chunk, count, q_full, threads=1)


def to_frame(sums: np.ndarray, n: int):
    import pandas as pd

    from experiments.bias import BIAS_METHODS

    frames = []
    steps = np.arange(sums.shape[2])
    for i, method in enumerate(BIAS_METHODS):
        frames.append(
            pd.DataFrame(
                {"step": steps, "method": method, "bias": np.abs(sums[i, 0] / n), "mse": sums[i, 1] / n, "n": n}
            )
        )
    return pd.concat(frames, ignore_index=True)


def plot(frame, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from experiments.bias import BIAS_METHODS

    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharex=True)
    from sweep.report.style import METHOD_COLOURS  # the one method-to-colour mapping of every figure

    styles = {
        method: dict(color=METHOD_COLOURS[method], label=f"{method.replace('_', '-')} hashing")
        for method in BIAS_METHODS
    }
    for ax, col, label in zip(axes, ("bias", "mse"), ("|E[Q^ - Q]| (bias)", "E[(Q^ - Q)^2] (MSE)"), strict=True):
        for method, sub in frame.groupby("method"):
            sub = sub[sub[col] > 0]  # step 0 is exact (all weights zero), and log scale cannot show 0
            ax.plot(sub["step"], sub[col], **styles[method])
            if col == "bias":
                # below its standard error a |mean| cannot be told apart from zero
                se = np.sqrt(np.maximum(sub["mse"] - sub["bias"] ** 2, 0) / sub["n"])
                ax.plot(
                    sub["step"],
                    se,
                    ls=":",
                    lw=1,
                    color=styles[method]["color"],
                    label=f"{styles[method]['label']}: standard error",
                )
        ax.set_yscale("log")
        ax.set_xlabel("step")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3, which="both")
    axes[0].legend()
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def run(args: argparse.Namespace) -> int:
    from experiments.bias import full_vector_values, generate_trajectory, replay_plan

    _validate(args)
    uri = tracking_uri_or_fail(args.tracking_uri, store_required=False)  # a bad URI is refused before the work
    if args.address:
        from sweep.probes import check_ray_address

        try:
            check_ray_address(args.address)
        except ConnectionError as err:
            print(f"sweep bias: --address: cannot join the Ray cluster: {err}", file=sys.stderr)
            return 1
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    try:
        traj = generate_trajectory(
            args.env, args.steps, alpha=args.alpha, gamma=args.gamma, epsilon=args.epsilon, seed=args.seed
        )
        full = replay_plan(traj, args.layout, _replay_alpha(args), args.gamma)
        hashed = replay_plan(traj, args.layout, _replay_alpha(args), args.gamma, m=args.m)
    except ConfigError as err:
        args._parser.error(f"--{err.key}: {err.reason}")
    q_full = full_vector_values(traj, full)

    def progress(done: int, total: int) -> None:
        rate = done / max(time.perf_counter() - t0, 1e-9)
        sys.stderr.write(f"\r{done:,}/{total:,} hash functions  {rate:,.0f}/s  ETA {(total - done) / rate:.0f}s")
        sys.stderr.flush()

    sums = compute(traj, hashed, q_full, args, progress)
    sys.stderr.write("\n")
    frame = to_frame(sums, args.hash_functions)
    frame.to_csv(out / "bias.csv", index=False)
    memory = f"{args.m} weights in one table" if args.layout == "shared" else f"{args.m} weights per action"
    replay = "" if args.replay_alpha is None else f", replayed at alpha = {args.replay_alpha}"
    title = (
        f"{args.env}: {args.steps} steps, m = {args.m} ({memory}), alpha = {args.alpha}{replay}, "
        f"{args.hash_functions:,} hash functions"
    )
    plot(frame, out / "bias.png", title)
    means = frame.groupby("method")[["bias", "mse"]].mean()
    summary = {
        "env": args.env,
        "hash_functions": args.hash_functions,
        "steps": args.steps,
        "m": args.m,
        "layout": args.layout,
        "weights": hashed.table_weights,
        "alpha": args.alpha,
        "replay_alpha": _replay_alpha(args),
        "seconds": round(time.perf_counter() - t0, 2),
        "final_full_value": float(q_full[-1]),
        "mean_bias": means["bias"].to_dict(),
        "mean_mse": means["mse"].to_dict(),
        "bias_ratio_standard_over_tug_of_war": float(means.loc["standard", "bias"] / means.loc["tug_of_war", "bias"]),
        "bias_ratio_standard_over_dependent_sign": float(
            means.loc["standard", "bias"] / means.loc["dependent_sign", "bias"]
        ),
        "out": str(out),
    }
    if uri:
        _log_mlflow(uri, args, out, summary)
    print(json.dumps(summary))
    return 0


def _log_mlflow(uri: str, args: argparse.Namespace, out: Path, summary: dict) -> None:
    import mlflow

    mlflow.set_tracking_uri(uri)
    mlflow.set_experiment("bias")
    with mlflow.start_run(run_name=f"bias-{args.env}"):
        mlflow.log_params(
            {
                k: getattr(args, k)
                for k in ("env", "hash_functions", "steps", "m", "alpha", "gamma", "epsilon", "layout", "seed")
            }
            | {"replay_alpha": summary["replay_alpha"]}
        )
        mlflow.log_metrics(
            {f"mean_bias_{k}": v for k, v in summary["mean_bias"].items()}
            | {f"mean_mse_{k}": v for k, v in summary["mean_mse"].items()}
            | {"bias_ratio": summary["bias_ratio_standard_over_tug_of_war"]}
        )
        mlflow.log_artifact(str(out / "bias.csv"))
        mlflow.log_artifact(str(out / "bias.png"))
