"""``sweep trial``: run one trial locally, with no Ray and no MLflow."""

from __future__ import annotations

import argparse
import json
import sys
import time

from agents.config import LAYOUTS, TRACES, ConfigError, TrialConfig
from features.hashing import METHODS

# TrialConfig field -> the flag a user typed, so errors name what the user wrote.
FLAGS = {
    "env_id": "--env", "lambda_": "--lambda", "eval_episodes": "--eval-episodes", "hash_seed": "--hash-seed",
    "max_episode_steps": "--max-episode-steps", "max_steps": "--max-steps", "env_kwargs": "--env-kwarg",
    "max_frames": "--max-frames",
}


def _floats(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None


def _ints(text: str) -> int | tuple[int, ...]:
    try:
        values = tuple(int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer or comma-separated integers, got {text!r}") from None
    return values[0] if len(values) == 1 else values


def _kwarg(text: str) -> tuple[str, object]:
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    try:
        return key, json.loads(value)
    except json.JSONDecodeError:
        return key, value


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "trial", help="run one trial locally (no Ray, no MLflow)",
        description="Train hashed linear SARSA(lambda) on one environment, then evaluate with alpha = 0.",
    )
    p.add_argument("--env", default="MountainCar-v0", help="gymnasium id (default: %(default)s)")
    p.add_argument("--hashing", default="tug_of_war", choices=METHODS, help="hash method (default: %(default)s)")
    p.add_argument("--m", type=int, default=1000, help="hash table size per action table (default: %(default)s)")
    p.add_argument("--alpha", type=float, default=0.5, help="step size / active features (default: %(default)s)")
    p.add_argument("--lambda", dest="lambda_", type=float, default=0.9, help="trace decay (default: %(default)s)")
    p.add_argument("--gamma", type=float, default=1.0, help="discount (default: %(default)s)")
    p.add_argument("--epsilon", type=float, default=0.0, help="exploration rate (default: %(default)s)")
    p.add_argument("--episodes", type=int, default=500, help="training episodes, at most (default: %(default)s)")
    p.add_argument("--eval-episodes", type=int, default=None,
                   help="evaluation episodes with alpha = 0 (default: 100; 0 for Atari, scored on training)")
    p.add_argument("--seed", type=int, default=0, help="trial seed (default: %(default)s)")
    p.add_argument("--hash-seed", type=int, default=None, help="hash seed (default: derived from --seed)")
    p.add_argument("--tilings", type=int, default=None, help="tilings (default: per environment)")
    p.add_argument("--bins", type=_ints, default=None, help="tiles per dimension, N or N1,N2,... (default: per env)")
    p.add_argument("--low", type=_floats, default=None, help="tile lower bounds L1,L2,...")
    p.add_argument("--high", type=_floats, default=None, help="tile upper bounds H1,H2,...")
    p.add_argument("--traces", default="accumulating", choices=TRACES, help="eligibility traces (default: %(default)s)")
    p.add_argument("--layout", default="per_action", choices=LAYOUTS, help="action layout (default: %(default)s)")
    p.add_argument("--max-episode-steps", type=int, default=5000, help="episode cap (default: %(default)s)")
    p.add_argument("--max-steps", type=int, default=None, help="budget of training agent steps")
    p.add_argument("--max-frames", type=int, default=None, help="budget of training emulator frames (Atari)")
    p.add_argument("--protocol", default="paper", choices=("paper", "machado2018"),
                   help="Atari protocol (default: %(default)s)")
    p.add_argument("--path", default="auto", choices=("auto", "compiled", "generic"), help="(default: %(default)s)")
    p.add_argument("--env-kwarg", action="append", type=_kwarg, default=[], metavar="KEY=VALUE",
                   help="extra environment setting, e.g. book_or_nips=book (repeatable)")
    p.add_argument("--json", action="store_true", help="print one JSON summary as the last line")
    p.set_defaults(func=run, _parser=p)


def config_from_args(args: argparse.Namespace) -> TrialConfig:
    return TrialConfig(
        env_id=args.env, hashing=args.hashing, m=args.m, alpha=args.alpha, lambda_=args.lambda_, gamma=args.gamma,
        epsilon=args.epsilon, episodes=args.episodes, eval_episodes=_eval_episodes(args), seed=args.seed,
        hash_seed=args.hash_seed, tilings=args.tilings, bins=args.bins, low=args.low, high=args.high,
        traces=args.traces, layout=args.layout, max_episode_steps=args.max_episode_steps, max_steps=args.max_steps,
        max_frames=args.max_frames, protocol=args.protocol, path=args.path, env_kwargs=dict(args.env_kwarg),
    )


def _eval_episodes(args: argparse.Namespace) -> int:
    if args.eval_episodes is not None:
        return args.eval_episodes
    return 0 if args.env.startswith("ALE/") else 100


def run(args: argparse.Namespace) -> int:
    from agents.trial import run_trial, validate

    try:
        config = config_from_args(args)
        validate(config)
    except ConfigError as err:
        args._parser.error(f"{FLAGS.get(err.key, '--' + err.key.replace('_', '-'))}: {err.reason}")
    bar = None if args.json else _Bar(sys.stderr)
    result = run_trial(config, progress=bar)
    if bar is not None:
        bar.close()
    summary = result.summary()
    if args.json:
        print(json.dumps(summary))
    else:
        width = max(len(k) for k in summary)
        for key, value in summary.items():
            shown = f"{value:.4g}" if isinstance(value, float) else value
            print(f"{key:<{width}}  {shown}")
    return 0


class _Bar:
    """A one-line progress bar on a terminal stream: episodes, agent steps/s, ETA."""

    def __init__(self, stream) -> None:
        self.stream = stream
        self.t0 = time.perf_counter()
        self.tty = stream.isatty()
        self.last = 0.0

    def __call__(self, done: int, total: int, steps: int) -> None:
        now = time.perf_counter()
        if not self.tty and now - self.last < 5 and done < total:
            return
        self.last = now
        elapsed = now - self.t0
        rate = steps / elapsed if elapsed > 0 else 0.0
        eta = elapsed * (total - done) / done if done else float("nan")
        filled = int(30 * done / max(total, 1))
        line = f"[{'#' * filled}{'.' * (30 - filled)}] {done}/{total} episodes  {rate:,.0f} steps/s  ETA {eta:.0f}s"
        self.stream.write(("\r" if self.tty else "") + line + ("" if self.tty else "\n"))
        self.stream.flush()

    def close(self) -> None:
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()
