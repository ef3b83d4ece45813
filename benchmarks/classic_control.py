"""Agent steps per CPU second on Mountain Car and Acrobot, side by side in one run, with a breakdown.

    python -m benchmarks.classic_control [--seconds S] [--rounds R]

Setting: m = 1,000, lambda = 0.9, alpha = 0.1, for standard and tug-of-war hashing; Mountain Car
with 10 tilings of 9 x 9 from the fixed start, Acrobot (gymnasium's, and the book's, ``AcrobotBook-v0``)
with 48 tilings of 6^4.  Each measurement is
repeated ``--rounds`` times, interleaved, and the median is reported.  Time is the process's CPU
time, so that other work on a shared machine skews the ratios less (every path is single-threaded).

1. **Paths**: ``run_trial`` on the compiled path (exact accumulating traces, the default; exact replacing
   traces; replacing traces in one shared table of m weights, the setting of Figure 2's runs (a) and (b);
   and the opt-in 0.01 cut-off), on the generic gymnasium path, and,
   on Mountain Car only, the minimal independent kernel (``benchmarks.minimal_kernel``, the ceiling) and
   the pure-Python baseline.
2. **Breakdown** (compiled, Mountain Car and Acrobot, tug-of-war): the per-step cost of one kernel
   that does progressively more of a step, along a fixed trajectory of the energy-pumping policy
   (Mountain Car) or alternating torques (Acrobot): dynamics; + tile coding; + hash look-up; + Q of
   every action and the greedy choice; + the SARSA(lambda) update.  Differences between rows are each
   component's cost; the last line, the full ``run_episodes`` per step, adds the bookkeeping
   (episode starts, trace clearing, budget and divergence checks) on the agent's own trajectory.

Prints tables, then one JSON line with the ratios the learner issue sets targets for:
``compiled_over_python`` (>= 500), ``tug_of_war_cost_over_standard`` (<= 1.1) and the Acrobot rate.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numba as nb
import numpy as np

from agents.borrow import borrow, borrow_all
from agents.sarsa import SarsaAgent, choose, hash_features, learn
from benchmarks.minimal_kernel import minimal_sarsa
from benchmarks.pure_python import PurePythonSarsa
from envs import dynamics
from envs.dynamics import ACROBOT, ACROBOT_BOOK, MOUNTAIN_CAR
from features.tiles import tile_ids
from trials.config import TrialConfig
from trials.loops import Scratch, run_episodes
from trials.plan import plan_trial
from trials.trial import make_hasher, make_tile_coder, run_trial

METHODS = ("standard", "tug_of_war")
ENVS = {"MountainCar-v0": MOUNTAIN_CAR, "Acrobot-v1": ACROBOT, "AcrobotBook-v0": ACROBOT_BOOK}
STAGES = ("dynamics", "+ tile coding", "+ hash look-up", "+ Q and action", "+ update")


def _config(env_id: str, hashing: str, **kw) -> TrialConfig:
    return TrialConfig(env_id=env_id, hashing=hashing, m=1000, alpha=0.1, lambda_=0.9, eval_episodes=0, **kw)


def _trial_rate(env_id: str, hashing: str, seconds: float, **kw) -> float:
    """Steps per CPU second of ``run_trial``, growing the episode count until a run lasts ``seconds``."""
    episodes = 20
    while True:
        t0 = time.process_time()
        result = run_trial(_config(env_id, hashing, episodes=episodes, **kw))
        cpu = time.process_time() - t0
        if cpu >= seconds:
            return result.steps / cpu
        episodes = int(episodes * min(10.0, 1.5 * seconds / max(cpu, 1e-3)))


def _minimal_rate(hashing: str, seconds: float) -> float:
    """Steps per CPU second of the minimal independent kernel (``benchmarks.minimal_kernel``)."""
    plan = plan_trial(_config("MountainCar-v0", hashing))
    hasher = make_hasher(plan)
    keys = np.arange(plan.n_state_features, dtype=np.int64)
    buckets, signs = hasher.buckets(keys), hasher.signs(keys).astype(np.float64)
    episodes = 20
    while True:
        t0 = time.process_time()
        steps = minimal_sarsa(episodes, buckets, signs, 1000, 0.1, 0.9, 1)
        cpu = time.process_time() - t0
        if cpu >= seconds:
            return steps / cpu
        episodes = int(episodes * min(10.0, 1.5 * seconds / max(cpu, 1e-3)))


def _python_rate(hashing: str, seconds: float) -> float:
    agent = PurePythonSarsa(hashing, 1000)
    steps = 0
    t0 = time.process_time()
    while time.process_time() - t0 < seconds:
        steps += agent.episode()
    return steps / (time.process_time() - t0)


@nb.njit(cache=True)
def _stage(level, env, start, n_steps, agent, tables, tiles, rng):
    """``level`` 1..5 of STAGES for ``n_steps`` steps along a fixed policy; returns a checksum."""
    k = tiles.offsets.shape[1]
    n_actions = agent.settings.n_actions
    # scratch owned here, borrowed by the loop, as in trials.loops
    scratch = Scratch(
        obs=np.zeros(tiles.low.shape[0]),
        ids=np.zeros(k, np.int64),
        idx=np.zeros(n_actions * k, np.int64),
        sgn=np.zeros(n_actions * k),
        q=np.zeros(n_actions),
        state=start.copy(),
    )
    return _stage_loop(level, env, n_steps, agent, tables, tiles, rng, scratch)


@nb.njit(cache=True)
def _stage_loop(level, env, n_steps, agent, tables, tiles, rng, scratch):
    agent, tables, tiles, scratch = borrow_all(agent), borrow_all(tables), borrow_all(tiles), borrow_all(scratch)
    rng = borrow(rng)
    obs, ids, idx, sgn, q, state = scratch.obs, scratch.ids, scratch.idx, scratch.sgn, scratch.q, scratch.state
    k = tiles.offsets.shape[1]
    start = state.copy()
    check = 0
    t = 0
    for i in range(n_steps):
        if env == MOUNTAIN_CAR:
            a = 2 if state[1] >= 0.0 else 0
        else:
            a = 2 * ((i // 8) % 2)
        done, _ = dynamics.step(env, False, state, a)
        t += 1
        if done or t >= 5000:
            state[:] = start
            t = 0
        if level >= 2:
            dynamics.observe(env, state, obs, False)
            tile_ids(obs, tiles, ids)
            check += ids[0]
        if level >= 3:
            hash_features(agent.settings, tables, ids, k, idx, sgn)
        if level >= 4:
            check += choose(agent, idx, sgn, k, rng, q)
        if level >= 5:
            q[a] = learn(agent, -1.0, idx, sgn, a * k, k, k, a, q[a])
    return check


def _agent(env_id: str, hashing: str):
    plan = plan_trial(_config(env_id, hashing))
    spec, coder = plan.env, make_tile_coder(plan)
    agent = SarsaAgent(
        spec.n_actions,
        make_hasher(plan),
        coder.tilings,
        seed=1,
        alpha=0.1,
        gamma=1.0,
        lambda_=0.9,
        epsilon=0.0,
        n_state_features=coder.n_features,
    )
    start = np.asarray(spec.fixed_start if spec.fixed_start is not None else (0.05, -0.03, 0.02, 0.04), np.float64)
    return agent, coder, start


def _stage_ns(env_id: str, hashing: str, level: int, seconds: float) -> float:
    agent, coder, start = _agent(env_id, hashing)
    n = 10_000
    while True:
        t0 = time.process_time()
        _stage(level, ENVS[env_id], start, n, agent.state, agent.tables, coder.kernel_args, agent.rng)
        cpu = time.process_time() - t0
        if cpu >= seconds / 4:
            return cpu / n * 1e9
        n = int(n * min(10.0, 1.5 * seconds / 4 / max(cpu, 1e-4)))


def _loop_ns(env_id: str, hashing: str, seconds: float) -> float:
    """Full run_episodes, per step, on the agent's own trajectory (with learning)."""
    agent, coder, start = _agent(env_id, hashing)
    episodes = 50
    while True:
        starts = np.tile(start, (episodes, 1))
        r, ln = np.zeros(episodes), np.zeros(episodes, np.int64)
        t0 = time.process_time()
        _, steps, _ = run_episodes(
            ENVS[env_id], False, starts, 5000, -1, agent.state, agent.tables, coder.kernel_args, agent.rng, r, ln
        )
        cpu = time.process_time() - t0
        if cpu >= seconds / 4:
            return cpu / steps * 1e9
        episodes = int(episodes * min(10.0, 1.5 * seconds / 4 / max(cpu, 1e-4)))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=2.0, help="CPU seconds per measurement (default: %(default)s)")
    parser.add_argument("--rounds", type=int, default=3, help="interleaved rounds (default: %(default)s)")
    args = parser.parse_args(argv)
    for env_id in ENVS:  # compile everything before anything is timed
        for method in METHODS:
            run_trial(_config(env_id, method, episodes=2))
            run_trial(_config(env_id, method, episodes=2, trace_threshold=0.01))
            run_trial(_config(env_id, method, episodes=2, traces="replacing"))
            run_trial(_config(env_id, method, episodes=2, traces="replacing", layout="shared"))
            _minimal_rate(method, 0.0)
            for level in range(1, 6):
                agent, coder, start = _agent(env_id, method)
                _stage(level, ENVS[env_id], start, 10, agent.state, agent.tables, coder.kernel_args, agent.rng)
    paths = {
        "compiled": lambda env_id, m: _trial_rate(env_id, m, args.seconds),
        "compiled, 0.01 cut-off": lambda env_id, m: _trial_rate(env_id, m, args.seconds, trace_threshold=0.01),
        "compiled, replacing": lambda env_id, m: _trial_rate(env_id, m, args.seconds, traces="replacing"),
        "compiled, replacing, shared": lambda env_id, m: _trial_rate(
            env_id, m, args.seconds, traces="replacing", layout="shared"
        ),
        "generic": lambda env_id, m: _trial_rate(env_id, m, args.seconds / 2, path="generic"),
    }
    rates: dict[tuple[str, str, str], list[float]] = {}
    stages: dict[tuple[str, int], list[float]] = {}
    for r in range(args.rounds):
        for env_id in ENVS:
            for method in METHODS:
                for name, fn in paths.items():
                    rates.setdefault((env_id, method, name), []).append(fn(env_id, method))
            for level in range(1, 6):
                stages.setdefault((env_id, level), []).append(_stage_ns(env_id, "tug_of_war", level, args.seconds))
            stages.setdefault((env_id, 6), []).append(_loop_ns(env_id, "tug_of_war", args.seconds))
        for method in METHODS:
            mc_rates = ("MountainCar-v0", method)
            rates.setdefault((*mc_rates, "minimal kernel"), []).append(_minimal_rate(method, args.seconds))
            rates.setdefault((*mc_rates, "pure python"), []).append(_python_rate(method, args.seconds))
        print(f"round {r + 1}/{args.rounds} done", flush=True)
    med = {key: statistics.median(v) for key, v in rates.items()}
    print("\nsteps per CPU second (median of rounds)")
    names = [*paths, "minimal kernel", "pure python"]
    print(f"{'env':<16}{'hashing':<12}" + "".join(f"{n:>29}" for n in names))
    for env_id in ENVS:
        for method in METHODS:
            cells = [med.get((env_id, method, n)) for n in names]
            print(f"{env_id:<16}{method:<12}" + "".join(f"{c:>29,.0f}" if c else f"{'-':>29}" for c in cells))
    print("\nper-step cost, compiled, tug-of-war (ns per step, median; each row adds one component)")
    breakdown = {}
    for env_id in ENVS:
        prev = 0.0
        print(f"{env_id}")
        for level, name in enumerate([*STAGES, "full run_episodes (+ bookkeeping)"], start=1):
            ns = statistics.median(stages[(env_id, level)])
            print(f"  {name:<36}{ns:>9.1f}{ns - prev:>+9.1f}")
            breakdown[f"{env_id} {name}"] = round(ns, 1)
            prev = ns
    mc = "MountainCar-v0"
    summary = {
        "steps_per_cpu_second": {f"{e} {m} {n}": round(v) for (e, m, n), v in med.items()},
        "compiled_over_python": {m: med[(mc, m, "compiled")] / med[(mc, m, "pure python")] for m in METHODS},
        "compiled_over_minimal_kernel": {m: med[(mc, m, "compiled")] / med[(mc, m, "minimal kernel")] for m in METHODS},
        "tug_of_war_cost_over_standard": {
            e: med[(e, "standard", "compiled")] / med[(e, "tug_of_war", "compiled")] for e in ENVS
        },
        "exact_over_cut_off": {
            f"{e} {m}": med[(e, m, "compiled")] / med[(e, m, "compiled, 0.01 cut-off")] for e in ENVS for m in METHODS
        },
        "replacing_over_accumulating": {
            f"{e} {m}": med[(e, m, "compiled, replacing")] / med[(e, m, "compiled")] for e in ENVS for m in METHODS
        },
        "ns_per_step": breakdown,
        "rounds": args.rounds,
    }
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
