"""Atari trials on real ROMs: the cached, aggregated phi~ is eq. (4) exactly, and the paper's alphas hold."""

import numpy as np
import pytest
from scipy import stats

from agents.atari import (
    AtariAgent,
    _q_base,
    _q_per_action,
    hashed_state,
    hashed_state_reference,
    reference_cache,
)
from envs.ale import make_ale, rom_name
from envs.avatar import AvatarLocator
from features import atari as fa
from features.hashing import Hasher
from trials.config import ConfigError, TrialConfig
from trials.episodes import training_share
from trials.plan import plan_trial
from trials.trial import run_trial

TRAINING_GAMES = ("Asterix", "BeamRider", "Freeway", "Seaquest", "SpaceInvaders")
# The paper's step sizes (Sec. 4.2.2), here at its smallest and largest table.
PAPER_ALPHAS = [
    ("standard", 1000, 0.01),
    ("standard", 20000, 0.2),
    ("tug_of_war", 1000, 0.5),
    ("tug_of_war", 20000, 0.5),
]


def _atari(game: str, **kwargs) -> TrialConfig:
    base = dict(env_id=f"ALE/{game}-v5", gamma=0.999, epsilon=0.05, lambda_=0.0, episodes=1000, eval_episodes=0)
    return TrialConfig(**{**base, **kwargs})


def test_cached_aggregated_features_equal_eq4_on_real_frames():
    ale = make_ale("ALE/Breakout-v5", "paper", 3)
    actions = ale.getLegalActionSet()
    locator = AvatarLocator(ale, actions)
    hasher = Hasher("tug_of_war", 997, 5)
    agent = AtariAgent(
        len(actions), hasher, seed=0, layout="per_action", alpha=0.5, gamma=0.99, lambda_=0.0, epsilon=0.0
    )
    rng = np.random.default_rng(0)
    screen = np.zeros((210, 160), np.uint8)
    ale.reset_game()
    checked_with_avatar = 0
    for step in range(60):
        ale.act(actions[rng.integers(len(actions))])
        ale.getScreen(screen)
        avatar = locator.locate(step, screen=screen)
        row, col = avatar if avatar is not None else (-1, -1)
        k, n = hashed_state(
            screen,
            row,
            col,
            agent.buffers.ext,
            agent.buffers.cache,
            hasher.code,
            hasher.params,
            hasher.m,
            agent.buffers.pos,
            agent.buffers.feat_b,
            agent.buffers.feat_w,
        )
        ids = fa.extract(screen, avatar)
        expected = np.bincount(hasher.buckets(ids), weights=hasher.signs(ids), minlength=hasher.m)
        got = np.zeros(hasher.m)
        np.add.at(got, agent.buffers.feat_b[:n], agent.buffers.feat_w[:n])
        assert k == ids.size
        assert len(set(agent.buffers.feat_b[:n].tolist())) == n  # each bucket once
        np.testing.assert_array_equal(got, expected)
        checked_with_avatar += avatar is not None
    assert checked_with_avatar > 20
    assert np.all(agent.buffers.pos == -1)


def _played(game: str, steps: int, seed: int) -> tuple[list, list]:
    """Screens and located avatars of random play, in play order."""
    ale = make_ale(f"ALE/{game}-v5", "paper", seed)
    actions = ale.getLegalActionSet()
    locator = AvatarLocator(ale, actions)
    rng = np.random.default_rng(seed)
    screens, avatars = [], []
    ale.reset_game()
    for step in range(steps):
        ale.act(actions[rng.integers(len(actions))])
        screen = np.zeros((210, 160), np.uint8)
        ale.getScreen(screen)
        screens.append(screen)
        avatars.append(locator.locate(step, screen=screen))
    return screens, avatars


@pytest.mark.parametrize("method", ["standard", "tug_of_war"])
def test_hashed_state_equals_its_reference_bit_for_bit_in_order(method):
    """The sequence cache gives the reference's buckets in the reference's order, so every Q sum is the same.

    Seaquest's avatar moves and is lost now and then; the jumps at the end move it across the screen,
    past its edges (where a tile has no source for its new offset), and back onto the same tile."""
    screens, avatars = _played("Seaquest", 90, 4)
    jumps = [(0, 0), (209, 159), (209, 159), (5, 150), (100, 3), None, (100, 3), (60, 80), (61, 81)]
    screens += [screens[-1 - i % 3] for i in range(len(jumps))]
    avatars += jumps
    hasher = Hasher(method, 1009, 3)
    fast = AtariAgent(18, hasher, seed=0, layout="per_action", alpha=0.5, gamma=0.99, lambda_=0.0, epsilon=0.0)
    slow = fa.IncrementalExtractor()
    slow_ext, slow_cache = (slow.prev, slow.codes, slow.counts, slow.dirty, slow.scratch), reference_cache()
    slow_pos, slow_b, slow_w = (
        np.full(hasher.m, -1, np.int64),
        np.zeros(fa.MAX_ACTIVE, np.int64),
        np.zeros(fa.MAX_ACTIVE),
    )
    moved = 0
    for i, (screen, avatar) in enumerate(zip(screens, avatars, strict=True)):
        row, col = avatar if avatar is not None else (-1, -1)
        args = (screen, row, col)
        got = hashed_state(
            *args,
            fast.buffers.ext,
            fast.buffers.cache,
            hasher.code,
            hasher.params,
            hasher.m,
            fast.buffers.pos,
            fast.buffers.feat_b,
            fast.buffers.feat_w,
        )
        want = hashed_state_reference(
            *args, slow_ext, slow_cache, hasher.code, hasher.params, hasher.m, slow_pos, slow_b, slow_w
        )
        assert got == want, i
        n = got[1]
        np.testing.assert_array_equal(fast.buffers.feat_b[:n], slow_b[:n])
        np.testing.assert_array_equal(fast.buffers.feat_w[:n].view(np.int64), slow_w[:n].view(np.int64))
        moved += i > 0 and avatar is not None and avatars[i - 1] is not None and avatar != avatars[i - 1]
    assert moved > 20
    assert np.all(fast.buffers.pos == -1)


@pytest.mark.parametrize("n_actions", [18, 5])
def test_q_of_the_sarsa0_weights_equals_the_reference_bit_for_bit(n_actions):
    rng = np.random.default_rng(1)
    m = 3000
    b = rng.standard_normal(m * n_actions) * 10.0 ** rng.integers(-8, 8, m * n_actions)
    zeros = np.zeros_like(b)
    rows = rng.permutation(m)[:2500].astype(np.int64)
    w = rng.integers(-4, 5, rows.size).astype(np.float64)
    want, got = np.zeros(n_actions), np.zeros(n_actions)
    _q_per_action(b, zeros, zeros, 0.0, n_actions, rows, w, rows.size, want)
    _q_base(b, n_actions, rows, w, rows.size, got)
    np.testing.assert_array_equal(got.view(np.int64), want.view(np.int64))


@pytest.mark.parametrize("game", TRAINING_GAMES)
def test_paper_alphas_do_not_diverge_on_the_training_games(game):
    for hashing, m, alpha in PAPER_ALPHAS:
        r = run_trial(_atari(game, hashing=hashing, m=m, alpha=alpha, max_frames=2500))
        assert r.outcome == "completed", (game, hashing, m, alpha)
        assert r.steps == 500


def test_an_oversized_standard_alpha_does_diverge():
    """The control for the test above: standard hashing at m = 1,000 cannot take tug-of-war's 0.5."""
    r = run_trial(_atari("Seaquest", hashing="standard", m=1000, alpha=0.5, max_frames=2500))
    assert r.outcome == "diverged"
    assert np.all(np.isfinite(r.episode_returns))


def test_atari_trial_is_reproducible_and_reports_frames():
    config = _atari("Pong", hashing="tug_of_war", m=2000, alpha=0.5, max_frames=1500, seed=2)
    a, b = run_trial(config), run_trial(config)
    assert a.steps == b.steps == 300
    summary = a.summary()
    assert summary["frames"] == 1500 and summary["path"] == "atari" and summary["steps_per_second"] > 0
    assert a.extra == b.extra


def test_rom_names_and_refusals():
    assert rom_name("ALE/SpaceInvaders-v5") == "space_invaders"
    assert rom_name("ALE/MontezumaRevenge-v5") == "montezuma_revenge"
    with pytest.raises(ConfigError) as err:
        plan_trial(_atari("NoSuchGame"))
    assert err.value.key == "env_id"
    with pytest.raises(ConfigError) as err:
        plan_trial(_atari("Pong", hashing="none"))
    assert err.value.key == "hashing"


@pytest.mark.parametrize("game", ["Carnival", "Pooyan", "JourneyEscape"])
def test_games_with_taller_screens_run_on_their_top_210_rows(game):
    r = run_trial(_atari(game, hashing="tug_of_war", m=5000, alpha=0.5, max_frames=1000))
    assert r.outcome == "completed" and r.steps == 200


def test_frame_budget_counts_agent_steps_and_drops_the_cut_episode():
    """max_frames = 2,501 is 501 agent steps of 5 frames (the step that crosses it completes); a Pong
    episode is far longer, so the one cut episode is not recorded."""
    reports = []
    r = run_trial(_atari("Pong", hashing="tug_of_war", m=1000, alpha=0.5, max_frames=2501),
                  progress=lambda *report: reports.append(report))  # fmt: skip
    assert r.steps == 501 and r.extra["frames"] == 2505
    assert r.episode_returns.size == 0
    assert r.extra["probe_frames"] > 0
    # Progress is told the step budget, by which training ended: done in full, though no episode was.
    assert reports[-1] == (0, 1000, 501, 501)  # (episodes done, planned, agent steps, step budget)
    assert training_share(*reports[-1]) == 1.0


@pytest.mark.parametrize("method", ["standard", "tug_of_war"])
def test_until_its_first_reward_the_agent_keeps_zero_weights_and_plays_uniformly(method):
    """What ``benchmarks.first_point`` rests on: from zero weights, every delta is 0 while every reward is,
    so the weights stay 0, every Q ties, and the agent's play is uniformly random play, under either method."""
    ale = make_ale("ALE/Freeway-v5", "paper", 5)
    actions = ale.getLegalActionSet()
    locator = AvatarLocator(ale, actions)
    agent = AtariAgent(
        len(actions),
        Hasher(method, 1000, 7),
        seed=3,
        layout="per_action",
        alpha=0.5,
        gamma=0.999,
        lambda_=0.0,
        epsilon=0.05,
    )
    agent.set_learning(True)
    screen = np.zeros((210, 160), np.uint8)
    ale.reset_game()
    ale.getScreen(screen)
    counts = np.zeros(len(actions), np.int64)
    action = agent.begin_episode(screen, locator.locate(0, screen=screen))
    for step in range(1, 720):
        counts[action] += 1
        reward = ale.act(actions[action])
        assert reward == 0  # a crossing takes far longer than random play's first 720 steps here
        ale.getScreen(screen)
        action = agent.step(reward, screen, locator.locate(step, screen=screen))
        assert not agent.q.any()
    assert not agent.state.base.any() and not agent.state.trace_g.any()
    # Uniform over the 18 actions: 40 expected each; a greedy first-index tie-break would put 95% on one.
    assert stats.chisquare(counts).pvalue > 1e-3, counts
