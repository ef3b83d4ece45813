"""The Atari trial (Sec. 4.2.2): train on one game for ``episodes`` or ``max_frames``, then evaluate."""

from __future__ import annotations

from agents.atari import AtariAgent
from envs.ale import PROTOCOLS, AtariEpisodes, make_ale
from envs.avatar import AvatarLocator
from features.hashing import Hasher
from trials.config import TrialResult, derive_seed
from trials.episodes import play_episodes, train_then_evaluate
from trials.plan import TrialPlan

__all__ = ["run_atari_trial"]


def run_atari_trial(plan: TrialPlan, progress=None) -> TrialResult:
    """Train on one Atari game for ``episodes`` or until ``max_frames``, then evaluate ``eval_episodes``.

    ``plan`` is an Atari plan (``trials.plan.plan_trial``, which checks the game and the hashing).
    Frames count emulator frames of the agent's own steps (5 per step); avatar probes are extra and
    are not counted.  An episode cut by ``max_frames`` is not recorded.
    """
    config = plan.config
    settings = PROTOCOLS[config.protocol]
    ale = make_ale(config.env_id, config.protocol, derive_seed(config.seed, "env"))
    actions = ale.getLegalActionSet()
    if len(actions) != plan.n_actions:
        raise RuntimeError(f"{config.env_id}: the ALE gives {len(actions)} actions; the plan has {plan.n_actions}")
    agent = AtariAgent(
        plan.n_actions,
        Hasher(plan.hashing, plan.m, plan.hash_seed),
        seed=derive_seed(config.seed, "agent"),
        layout=plan.layout,
        alpha=config.alpha,
        gamma=config.gamma,
        lambda_=config.lambda_,
        epsilon=config.epsilon,
        replacing=config.traces == "replacing",
        trace_threshold=config.trace_threshold,
    )
    locator = AvatarLocator(ale, actions)
    sticky = settings["repeat_action_probability"] > 0
    frame_skip = settings["frame_skip"]
    game = AtariEpisodes(ale, actions, locator, sticky, config.env_id)
    # A frame budget is a step budget: (steps * frame_skip >= max_frames) <=> steps >= ceil(max_frames / frame_skip).
    budget = -1 if config.max_frames is None else -(-config.max_frames // frame_skip)
    result = train_then_evaluate(
        lambda episodes, steps, report: play_episodes(game.start(), agent, episodes, steps, report),
        agent,
        config,
        budget,
        progress,
        path=plan.loop,
        n_features=plan.n_state_features,
    )
    result.extra = {"frames": result.steps * frame_skip, "probe_frames": locator.probe_frames}
    return result
