"""Run one trial: train hashed SARSA(lambda) for ``episodes``, then evaluate with alpha = 0.

``run_trial`` is the single entry point that the CLI, the sweep actors and the benchmarks call.  It
needs no Ray and no MLflow.  It runs a ``trials.plan.TrialPlan`` (a config is planned first) and
builds the tile coder, the hash function and the agent from it.  Mountain Car and Acrobot run on
the compiled path (``trials.loops``); any other Box/Discrete gymnasium env runs on the generic path,
which steps the gymnasium env from Python and calls the same compiled agent kernels.  For the same
config both paths give the same episodes.

Seeds: the agent's random stream (exploration, tie-breaking) and the environment's reset stream
derive from ``config.seed``; the hash function from ``config.resolved_hash_seed``.
"""

from __future__ import annotations

import time

import numpy as np

from agents.sarsa import SarsaAgent
from envs import dynamics
from envs.registry import EnvSpec, make_env, observe, reset
from features.hashing import Hasher
from features.tiles import TileCoder
from trials.atari import run_atari_trial
from trials.config import TrialConfig, TrialResult, derive_seed
from trials.episodes import Progress, play_episodes, train_then_evaluate
from trials.loops import run_episodes
from trials.plan import TrialPlan, plan_trial

__all__ = ["run_trial", "make_tile_coder", "make_hasher", "make_agent", "Progress"]

_CHUNK_SECONDS = 0.5  # how long one compiled chunk of episodes should take (and so how often progress comes)


def make_tile_coder(plan: TrialPlan) -> TileCoder:
    """The plan's tile coder (its bounds were checked when it was planned)."""
    return TileCoder(plan.low, plan.high, plan.tilings, plan.bins)


def make_hasher(plan: TrialPlan) -> Hasher:
    """The plan's hash function: method, m (the full vector's under ``none``) and seed."""
    return Hasher(plan.hashing, plan.m, plan.hash_seed)


def make_agent(plan: TrialPlan) -> SarsaAgent:
    """A fresh ``SarsaAgent`` for a tile-coded plan, its table of ``plan.table_weights``."""
    config = plan.config
    return SarsaAgent(
        plan.n_actions,
        make_hasher(plan),
        plan.max_active,
        seed=derive_seed(config.seed, "agent"),
        layout=plan.layout,
        alpha=config.alpha,
        gamma=config.gamma,
        lambda_=config.lambda_,
        epsilon=config.epsilon,
        replacing=config.traces == "replacing",
        trace_threshold=config.trace_threshold,
        action_bias=plan.action_bias,
        n_state_features=plan.n_state_features,
    )


def run_trial(trial: TrialConfig | TrialPlan, progress: Progress | None = None) -> TrialResult:
    """Train for ``episodes`` (or until ``max_steps``/``max_frames``), then evaluate ``eval_episodes``.

    ``trial`` is a plan (``trials.plan.plan_trial``), or a config, which is planned here (raising
    ConfigError if it cannot run).  Returns a TrialResult whose outcome is ``diverged`` if the weights
    blew up (learning stops, evaluation is skipped, and only the episodes before divergence are kept)
    and ``completed`` otherwise.  ``ALE/...`` ids run through ``trials.atari``.
    """
    plan = trial if isinstance(trial, TrialPlan) else plan_trial(trial)
    if plan.loop == "atari":
        return run_atari_trial(plan, progress)
    config, spec = plan.config, plan.env
    coder = make_tile_coder(plan)
    agent = make_agent(plan)
    env_seed = derive_seed(config.seed, "env")
    runner = (
        _Compiled(spec, coder, agent, env_seed, config)
        if plan.loop == "compiled"
        else _Generic(spec, coder, agent, env_seed, config)
    )
    budget = -1 if config.max_steps is None else config.max_steps
    try:
        result = train_then_evaluate(
            runner.run, agent, config, budget, progress, path=plan.loop, n_features=plan.n_state_features
        )
    finally:
        runner.close()
    result.extra.update(value_statistics(agent, spec, coder))
    return result


def value_statistics(agent: SarsaAgent, spec: EnvSpec, coder: TileCoder) -> dict[str, float]:
    """What the value estimates did (docs/reproduction.md, "what diverge means"): finite numbers only.

    * ``q_min`` / ``q_max``: the least and greatest Q(s, a), over every action of every state met while
      learning (``SarsaAgent.q_range``); ``q_abs_max`` the larger magnitude of the two.
    * ``q_start``: max_a Q(s_0, a) after training (evaluation leaves the weights as they are), at the fixed
      start state, or for an env with a drawn start (Acrobot-v1) at the centre of its start distribution
      (all zeros).  Generic environments have no known start, and no ``q_start``.
    """
    out: dict[str, float] = {}
    low, high = agent.q_range
    if np.isfinite(low) and np.isfinite(high):
        out.update(q_min=low, q_max=high, q_abs_max=max(abs(low), abs(high)))
    if spec.compiled is not None:
        start = spec.compiled.starts(np.random.default_rng(0), 1)[0]
        if spec.fixed_start is None:
            start = np.zeros_like(start)
        obs = np.zeros(spec.low.shape[0], dtype=np.float64)
        dynamics.observe(spec.compiled.code, start, obs, True)
        q_start = float(agent.q_values(coder.ids(obs)).max())
        if np.isfinite(q_start):
            out["q_start"] = q_start
    return out


class _Compiled:
    """Chunks of episodes inside ``trials.loops.run_episodes``; chunk sizes adapt to ~0.5 s."""

    def __init__(self, spec: EnvSpec, coder: TileCoder, agent: SarsaAgent, env_seed: int, config: TrialConfig):
        self.spec, self.coder, self.agent, self.config = spec, coder, agent, config
        self.env = spec.compiled
        self.variant = self.env.variant(spec.env_kwargs)
        # The same stream gymnasium's env draws its reset states from after reset(seed=env_seed).
        self.reset_rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(env_seed)))

    def run(self, episodes: int, budget: int, progress: Progress | None) -> tuple[np.ndarray, np.ndarray, int]:
        returns = np.zeros(episodes)
        lengths = np.zeros(episodes, dtype=np.int64)
        done, steps, chunk = 0, 0, min(episodes, 8)
        a = self.agent
        while done < episodes:
            n = min(chunk, episodes - done)
            t0 = time.perf_counter()
            remaining = -1 if budget < 0 else budget - steps
            starts = self.env.starts(self.reset_rng, n)
            ran, took, _ = run_episodes(
                self.env.code,
                self.variant,
                starts,
                self.config.max_episode_steps,
                remaining,
                a.state,
                a.tables,
                self.coder.kernel_args,
                a.rng,
                returns[done : done + n],
                lengths[done : done + n],
            )
            done += ran
            steps += took
            if progress is not None:
                progress(done, episodes, steps, budget)
            if ran < n or a.diverged or (budget >= 0 and steps >= budget):
                break
            elapsed = time.perf_counter() - t0
            chunk = int(min(max(1, chunk * _CHUNK_SECONDS / max(elapsed, 1e-6)), 4 * chunk))
        return returns[:done], lengths[:done], steps

    def close(self) -> None:
        pass


class _Generic:
    """Steps a gymnasium env from Python; every agent decision is one compiled kernel call."""

    def __init__(self, spec: EnvSpec, coder: TileCoder, agent: SarsaAgent, env_seed: int, config: TrialConfig):
        self.spec, self.coder, self.agent, self.config = spec, coder, agent, config
        self.env = make_env(spec, config.max_episode_steps)
        self.next_seed: int | None = env_seed
        self.obs = None

    # The three EpisodeEnv methods (trials.episodes).
    def reset(self) -> tuple:
        obs = reset(self.env, self.spec, self.next_seed)
        self.next_seed = None
        return (self.coder.ids(obs),)

    def act(self, action: int) -> tuple[float, bool, bool]:
        self.obs, reward, terminated, truncated, _ = self.env.step(action)
        return float(reward), bool(terminated), bool(truncated)

    def observe(self) -> tuple:
        return (self.coder.ids(observe(self.spec, self.obs)),)

    def run(self, episodes: int, budget: int, progress: Progress | None) -> tuple[np.ndarray, np.ndarray, int]:
        return play_episodes(self, self.agent, episodes, budget, progress)

    def close(self) -> None:
        self.env.close()
