"""``sweep theory``: Theorem 2 measured: exact fixed-point errors of every hashing method against m.

    sweep theory [--out DIR] [--seeds 0,1,2] [--states 200] [--actions 2] [--features 300] [--active 10]
                 [--gamma 0.9] [--m 25,50,...] [--draws 100] [--lambdas 1,0.9,0] [--delta 0.1]
                 [--noise 0.5] [--offset 0] [--learner-m 100] [--learner-lambdas 1,0] [--samples 1000000]
                 [--alpha 0.5] [--workers 2]

Random MDPs, exact fixed points, Theorem 2's bound and Lemma 2's eps*, and the learner's distance to
the computed fixed point: the protocol is ``experiments.theory``'s docstring and docs/reproduction.md.
Writes under DIR: ``theory_draws.csv`` (one row per MDP, lambda, method, m and hash draw),
``theory_summary.csv`` (per MDP and pooled over MDPs, ``mdp_seed = all``), ``theory_convergence.csv``,
``theory_error_vs_m.png`` and ``theory_convergence.png``; progress on stderr; a JSON summary on stdout.
Work runs in ``--workers`` spawned processes with single-threaded BLAS: small dense solves in many
processes beat threaded BLAS, which thrashes on a loaded machine (``--workers 1`` runs in this process).
Methods: the project's ``standard``, ``tug_of_war`` and ``dependent_sign``, and ``ideal``, fully random
h and xi, the families Lemma 1 assumes (a reference, not a project method).
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

# ``experiments`` is imported only when the command runs: ``sweep.cli`` imports every command module
# to build its parser, and an install without the package must still run the other commands.
METHODS = ("standard", "tug_of_war", "dependent_sign", "ideal")  # experiments.theory: HASH_METHODS + (IDEAL,)

DEFAULT_M = "25,50,100,150,200,300,600,1200,4800"


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "theory",
        help="Theorem 2 measured: exact fixed-point error against m on random MDPs",
        description=__doc__.splitlines()[0],
    )
    a = p.add_argument
    a("--out", default="out/theory", help="output directory (default: %(default)s)")
    a("--seeds", default="0,1,2", help="MDP seeds, comma-separated (default: %(default)s)")
    a("--states", type=int, default=200, help="|S| (default: %(default)s)")
    a("--actions", type=int, default=2, help="|A| (default: %(default)s)")
    a("--features", type=int, default=300, help="n, full feature count; <= |S||A| (default: %(default)s)")
    a("--active", type=int, default=10, help="k, active features per state-action pair (default: %(default)s)")
    a("--gamma", type=float, default=0.9, help="discount, in [0, 1) (default: %(default)s)")
    a("--m", default=DEFAULT_M, help="hash table sizes, comma-separated (default: %(default)s)")
    a("--draws", type=int, default=100, help="hash draws per (MDP, m), shared by the methods (default: %(default)s)")
    a("--lambdas", default="1,0.9,0", help="lambda values of the fixed points (default: %(default)s)")
    a("--delta", type=float, default=0.1, help="Theorem 2's failure probability, in (0, 1) (default: %(default)s)")
    a("--noise", type=float, default=0.5, help="Q^pi = Phi w + noise z: the misfit (default: %(default)s)")
    a("--offset", type=float, default=0.0, help="mean of w, a common offset of Q^pi (default: %(default)s)")
    a("--learner-m", type=int, default=100, help="table size of the learner runs (default: %(default)s)")
    a("--learner-lambdas", default="1,0", help="lambda values of the learner runs (default: %(default)s)")
    a("--samples", type=int, default=1_000_000, help="learner samples per run; 0: no learner (default: %(default)s)")
    a("--alpha", type=float, default=0.5, help="learner step size alpha_0 (divided by k) (default: %(default)s)")
    a("--workers", type=int, default=2, help="worker processes (default: %(default)s)")
    p.set_defaults(func=run, _parser=p)


def _ints(text: str) -> list[int]:
    return [int(x) for x in text.split(",") if x.strip()]


def _floats(text: str) -> list[float]:
    return [float(x) for x in text.split(",") if x.strip()]


def _validate(args: argparse.Namespace) -> None:
    """Every bad argument: one line naming the flag, exit code 2 (through the parser), before any work."""
    err = args._parser.error
    for flag, attr, parse in (
        ("--seeds", "seeds", _ints),
        ("--m", "m", _ints),
        ("--lambdas", "lambdas", _floats),
        ("--learner-lambdas", "learner_lambdas", _floats),
    ):
        try:
            values = parse(getattr(args, attr))
        except ValueError:
            err(f"{flag}: must be a comma-separated list of numbers; got {getattr(args, attr)!r}")
        if not values:
            err(f"{flag}: must not be empty")
        if len(set(values)) != len(values):
            err(f"{flag}: repeated value in {getattr(args, attr)!r}")
        setattr(args, attr + "_list", values)
    n_pairs = args.states * args.actions
    checks = [
        ("--seeds", min(args.seeds_list) >= 0, "seeds must be >= 0"),
        ("--m", min(args.m_list) >= 1, "every m must be >= 1"),
        ("--lambdas", all(0 <= x <= 1 for x in args.lambdas_list), "every lambda must be in [0, 1]"),
        ("--learner-lambdas", all(0 <= x <= 1 for x in args.learner_lambdas_list), "every lambda must be in [0, 1]"),
        ("--states", args.states >= 2, "must be >= 2"),
        ("--actions", args.actions >= 1, "must be >= 1"),
        ("--active", args.active >= 1, "must be >= 1"),
        (
            "--features",
            args.active <= args.features <= n_pairs,
            f"must be in [--active, --states x --actions] = [{args.active}, {n_pairs}] (Phi needs full column rank)",
        ),
        ("--gamma", 0 <= args.gamma < 1, "must be in [0, 1)"),
        ("--draws", args.draws >= 1, "must be >= 1"),
        ("--delta", 0 < args.delta < 1, "must be in (0, 1)"),
        ("--noise", args.noise >= 0 and math.isfinite(args.noise), "must be a finite number >= 0"),
        ("--offset", math.isfinite(args.offset), "must be finite"),
        ("--learner-m", args.learner_m >= 1, "must be >= 1"),
        ("--samples", args.samples >= 0, "must be >= 0"),
        ("--alpha", args.alpha > 0 and math.isfinite(args.alpha), "must be > 0"),
        ("--workers", args.workers >= 1, "must be >= 1"),
    ]
    for flag, ok, reason in checks:
        if not ok:
            err(f"{flag}: {reason}")


def _measure_task(mdp, m, draws, lambdas, delta):
    from experiments.theory import measure

    return "measure", measure(mdp, ms=[m], draws=draws, lambdas=lambdas, delta=delta)


def _learner_task(mdp, m, lambdas, samples, alpha):
    from experiments.theory import learner_convergence

    return "learner", learner_convergence(mdp, m=m, lambdas=lambdas, samples=samples, alpha0=alpha)


def _results(tasks, workers: int):
    """Each task's result, as it completes: in this process for one worker, else in spawned processes.

    Spawned workers read the thread variables at their numpy import: one BLAS thread each (module docstring).
    """
    if workers == 1:
        for fn, task_args in tasks:
            yield fn(*task_args)
        return
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
        os.environ[var] = "1"
    with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        for fut in as_completed([pool.submit(fn, *task_args) for fn, task_args in tasks]):
            yield fut.result()


def run(args: argparse.Namespace) -> int:
    _validate(args)
    try:
        from experiments.theory import MDPSpec, make_mdp
    except ModuleNotFoundError as err:
        if err.name != "experiments":
            raise
        print(
            "sweep theory: the 'experiments' package is not installed: pyproject.toml's packages.find must "
            'include "experiments*" (then pip install -e .); or run python -m sweep.cli theory from the '
            "repository root",
            file=sys.stderr,
        )
        return 1

    out = Path(args.out)
    t0 = time.perf_counter()
    spec = MDPSpec(
        n_states=args.states,
        n_actions=args.actions,
        n_features=args.features,
        active=args.active,
        gamma=args.gamma,
        noise=args.noise,
        offset=args.offset,
    )
    mdps = []
    for seed in args.seeds_list:
        try:
            mdps.append(make_mdp(spec, seed))
        except ValueError as e:  # a rank-deficient Phi: the sizes are at fault, not the code
            args._parser.error(f"--features: MDP seed {seed}: {e}")
    out.mkdir(parents=True, exist_ok=True)
    sys.stderr.write(
        f"sweep theory: {len(mdps)} MDP(s), |S||A| = {spec.n_pairs}, n = {spec.n_features}, "
        f"k = {spec.active}, {len(args.m_list)} m values x {args.draws} draws x {len(METHODS)} "
        f"methods; {args.workers} worker(s)\n"
    )

    tasks = []
    if args.samples > 0:  # the longest single task goes first
        tasks.append((_learner_task, (mdps[0], args.learner_m, args.learner_lambdas_list, args.samples, args.alpha)))
    # large m first: their tasks are the costliest (up to n occupied buckets), so the tail is short
    for m in sorted(args.m_list, reverse=True):
        for mdp in mdps:
            tasks.append((_measure_task, (mdp, m, args.draws, args.lambdas_list, args.delta)))
    rows, facts, conv = [], {}, []
    for done, (kind, result) in enumerate(_results(tasks, args.workers), 1):
        if kind == "learner":
            conv = result
        else:
            rows.extend(result[0])
            facts[result[1]["mdp_seed"]] = result[1]
        sys.stderr.write(f"\r{done}/{len(tasks)} tasks  {time.perf_counter() - t0:.0f}s elapsed")
        sys.stderr.flush()
    sys.stderr.write("\n")
    summary = _write_outputs(args, out, rows, facts, conv, time.perf_counter() - t0)
    print(json.dumps(summary))
    return 0


def _write_outputs(args, out: Path, rows, facts, conv, seconds) -> dict:
    import pandas as pd

    from experiments.theory import summarise

    draws = pd.DataFrame(rows).sort_values(["mdp_seed", "lambda", "method", "m", "draw"])
    draws.to_csv(out / "theory_draws.csv", index=False)
    per_seed = summarise(rows)
    pooled = summarise(rows, pool=True)
    summary_frame = pd.concat([per_seed.astype({"mdp_seed": object}), pooled], ignore_index=True)
    summary_frame.to_csv(out / "theory_summary.csv", index=False)
    conv_frame = pd.DataFrame(conv)
    if len(conv_frame):
        conv_frame.to_csv(out / "theory_convergence.csv", index=False)
    _plot_errors(pooled, facts, args, out / "theory_error_vs_m.png", draws)
    if len(conv_frame):
        _plot_convergence(conv_frame, out / "theory_convergence.png")

    one = pooled[pooled["lambda"] == 1.0] if (pooled["lambda"] == 1.0).any() else None
    result = {
        "seconds": round(seconds, 1),
        "out": str(out),
        "mdp_seeds": args.seeds_list,
        "m": args.m_list,
        "draws": args.draws,
        "lambdas": args.lambdas_list,
        "delta": args.delta,
        "mdp": {str(s): {k: v for k, v in f.items() if k != "mdp_seed"} for s, f in sorted(facts.items())},
        "mean_error": {
            f"lambda={lam:g}": {
                meth: dict(zip(g["m"].tolist(), g["mean_error"].round(4).tolist(), strict=True))
                for meth, g in sub.groupby("method")
            }
            for lam, sub in pooled.groupby("lambda")
        },
        "frac_beats_full": {
            f"lambda={lam:g}": float(sub["frac_beats_full"].max()) for lam, sub in pooled.groupby("lambda")
        },
    }
    if one is not None:
        tow = one[one["method"] == "tug_of_war"]
        result["theorem2_tug_of_war"] = [
            {
                "m": int(r.m),
                "mean_error": round(r.mean_error, 4),
                "eps_stated": _num(r.eps_stated),
                "rhs_stated": _num(r.rhs_stated),
                "frac_satisfies": _num(r.frac_satisfies_stated),
                "eps_star_mean": round(r.eps_star_mean, 4),
                "eps_star_max": round(r.eps_star_max, 4),
                "frac_eps_star_within_stated": _num(r.frac_eps_star_within_stated),
            }
            for r in tow.itertuples()
        ]
    if one is not None:
        result["paired_diff_vs_tug_of_war_lambda1"] = {
            meth: {
                int(r.m): [round(r.diff_vs_tug_of_war_mean, 4), round(r.diff_vs_tug_of_war_se, 4)]
                for r in g.itertuples()
            }
            for meth, g in one.groupby("method")
            if meth != "tug_of_war"
        }
    if len(conv_frame):
        last = conv_frame[conv_frame["samples"] == conv_frame["samples"].max()]
        result["learner_final"] = {
            f"lambda={r['lambda']:g},{r['method']}": {
                "dist_value": round(r["dist_value"], 4),
                "dist_theta": round(r["dist_theta"], 4),
                "gap_to_full": round(r["gap_to_full"], 4),
            }
            for _, r in last.iterrows()
        }
    return result


def _num(x) -> float | None:
    return None if x != x else round(float(x), 4)


STYLES = {
    "standard": dict(color="tab:red", label="standard"),
    "tug_of_war": dict(color="tab:blue", label="tug-of-war"),
    "dependent_sign": dict(color="tab:green", label="dependent sign"),
    "none": dict(color="black", label="full vector (none)"),
    "ideal": dict(color="tab:gray", ls="--", label="ideal: fully random h, xi (Lemma 1's assumption)"),
}


def _plot_errors(pooled, facts, args, path: Path, draws=None) -> None:
    """Row 1: error against m, one panel per lambda.  Row 2: Lemma 2's eps*, the paired difference to
    tug-of-war at the largest lambda, and each draw's error against its occupied buckets at one m."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    lambdas = sorted(pooled["lambda"].unique(), reverse=True)
    cols = max(len(lambdas), 3)
    fig, axes = plt.subplots(2, cols, figsize=(5.2 * cols, 8.6), squeeze=False)
    q_norm = float(np.mean([f["q_norm"] for f in facts.values()]))
    for ax, lam in zip(axes[0], lambdas, strict=False):
        _plot_error_against_m(ax, pooled[pooled["lambda"] == lam], lam, q_norm)
    lo, hi = axes[0][0].get_ylim()
    axes[0][0].set_ylim(lo, hi * 30)  # headroom above the bound's lines, for the legend
    axes[0][0].legend(fontsize=7, loc="upper right", ncol=2)
    top = pooled[pooled["lambda"] == lambdas[0]]
    _plot_eps_star(axes[1][0], top, args.delta)
    _plot_difference_to_tug_of_war(axes[1][1], top, lambdas[0])
    if draws is not None:
        _plot_error_against_occupied(axes[1][2], draws, lambdas[0], args.features)
    for extra in axes[0][len(lambdas) :]:
        extra.axis("off")
    fig.suptitle(
        f"Exact fixed-point error against m: {len(facts)} random MDP(s), |S||A| = "
        f"{args.states * args.actions}, n = {args.features}, k = {args.active}, gamma = {args.gamma:g}, "
        f"{args.draws} hash draws per MDP and m",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _plot_error_against_m(ax, sub, lam: float, q_norm: float) -> None:
    """One lambda's panel: each method's mean error against m with its 10-90% band, the full vector's
    error and ||Q^pi||; at lambda = 1 also Theorem 2's bound, stated and with the measured eps*."""
    for method, g in sub.groupby("method"):
        g = g.sort_values("m")
        ax.plot(g["m"], g["mean_error"], marker="o", ms=3, **STYLES[method])
        ax.fill_between(g["m"], g["q10_error"], g["q90_error"], color=STYLES[method]["color"], alpha=0.12)
    ax.axhline(sub["full_error"].mean(), color="black", ls="--", lw=1, label="full vector")
    ax.axhline(q_norm, color="grey", ls=":", lw=1, label="||Q^pi||_mu (the error of theta = 0)")
    if lam == 1.0:
        tow = sub[sub["method"] == "tug_of_war"].sort_values("m")
        ax.plot(tow["m"], tow["rhs_stated"], color="purple", ls="-.", label="Theorem 2 RHS, eps(delta, m)")
        ax.plot(tow["m"], tow["rhs_eps_star_mean"], color="purple", ls=":", label="RHS with the measured eps*")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("m")
    ax.set_ylabel("||Phi~ theta~ - Q^pi||_mu")
    ax.set_title(
        f"lambda = {lam:g}"
        + (": least squares, Theorem 2's quantity" if lam == 1.0 else ": TD fixed point")
        + " (mean; band: 10-90% of draws)",
        fontsize=9,
    )
    ax.grid(alpha=0.3, which="both")


def _plot_eps_star(ax, top, delta: float) -> None:
    """Lemma 2's measured eps* against m per method (mean, dotted max), beside Theorem 2's eps(delta, m)."""
    if "eps_star_mean" in top:
        for method, g in top.groupby("method"):
            g = g.sort_values("m")
            ax.plot(g["m"], g["eps_star_mean"], marker="o", ms=3, **STYLES[method])
            ax.plot(g["m"], g["eps_star_max"], ls=":", color=STYLES[method]["color"])
        g = top[top["method"] == "tug_of_war"].sort_values("m")
        ax.plot(g["m"], g["eps_stated"], color="purple", ls="-.", label=f"eps(delta = {delta:g}, m), Theorem 2")
        ax.legend(fontsize=7)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("m")
    ax.set_ylabel("eps* (Lemma 2)")
    ax.set_title("eps* = max |H phi.H theta - phi.theta| / (|phi||theta|) (dotted: max)", fontsize=9)
    ax.grid(alpha=0.3, which="both")


def _plot_difference_to_tug_of_war(ax, top, lam: float) -> None:
    """Each other method's error minus tug-of-war's on the same MDP and draw, against m, +- 2 s.e."""
    for method, g in top.groupby("method"):
        if method == "tug_of_war":
            continue
        g = g.sort_values("m")
        ax.errorbar(
            g["m"],
            g["diff_vs_tug_of_war_mean"],
            yerr=2 * g["diff_vs_tug_of_war_se"],
            capsize=2,
            marker="o",
            ms=3,
            color=STYLES[method]["color"],
            label=STYLES[method]["label"],
        )
    ax.axhline(0, color="tab:blue", lw=1)
    ax.set_xscale("log")
    ax.set_xlabel("m")
    ax.set_ylabel("error(method) - error(tug-of-war)")
    ax.set_title(f"lambda = {lam:g}: error - tug-of-war's, same MDP and draw (+- 2 s.e.)", fontsize=9)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, loc="lower right")


def _plot_error_against_occupied(ax, draws, lam: float, features: int) -> None:
    """At lambda and the m nearest 2n, each tug-of-war and ideal draw's error against its occupied buckets."""
    ms = sorted(draws["m"].unique())
    m_show = min(ms, key=lambda m: abs(m - 2 * features))  # collisions common, but not everywhere
    d = draws[(draws["lambda"] == lam) & (draws["m"] == m_show)]
    for method in ("tug_of_war", "ideal"):
        g = d[d["method"] == method]
        ax.scatter(
            g["occupied"], g["error"], s=6, alpha=0.5, color=STYLES[method]["color"], label=STYLES[method]["label"]
        )
    ax.set_yscale("log")
    ax.set_xlabel(f"occupied buckets of the n = {features} features (m = {m_show})")
    ax.set_ylabel("||Phi~ theta~ - Q^pi||_mu")
    ax.set_title(f"lambda = {lam:g}, m = {m_show}: each draw, against its occupied buckets", fontsize=9)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)


def _plot_convergence(conv, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lambdas = sorted(conv["lambda"].unique(), reverse=True)
    fig, axes = plt.subplots(1, len(lambdas), figsize=(5.5 * len(lambdas), 4.2), squeeze=False)
    for ax, lam in zip(axes[0], lambdas, strict=True):
        sub = conv[(conv["lambda"] == lam) & (conv["samples"] > 0)]
        for method, g in sub.groupby("method"):
            ax.plot(g["samples"], g["dist_value"], **STYLES[method])
            if method != "none":
                ax.axhline(g["gap_to_full"].iloc[0], color=STYLES[method]["color"], ls=":", lw=1)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("samples t")
        ax.set_ylabel("||Phi~(theta_t - theta*)||_mu / ||Phi~ theta*||_mu")
        ax.set_title(
            f"lambda = {lam:g}, m = {int(sub[sub['method'] != 'none']['m'].iloc[0])}"
            " (dotted: its fixed point's distance to the full vector's)",
            fontsize=8,
        )
        ax.grid(alpha=0.3, which="both")
    axes[0][0].legend(fontsize=7)
    fig.suptitle("The learner (agents.sarsa kernel) against the computed fixed point", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
