"""SARSA(lambda) kernels against a dense, textbook implementation of eq. (2) / eq. (5)."""

import numpy as np
import pytest

from agents.sarsa import SarsaAgent
from features.hashing import METHODS, Hasher

N_IDS = 40


def _random_episodes(n_episodes: int, length: int, k: int, seed: int):
    rng = np.random.default_rng(seed)
    return [
        [(rng.choice(N_IDS, size=k, replace=False), float(rng.normal())) for _ in range(length)]
        for _ in range(n_episodes)
    ]


def _dense_phi(hasher: Hasher, ids, a: int, n_actions: int, layout: str) -> tuple[np.ndarray, np.ndarray]:
    """phi~(s, a) as a dense vector of the whole table, and the buckets it touches."""
    m = hasher.m
    size = m * n_actions if layout == "per_action" else m
    keys = np.asarray(ids) if layout == "per_action" else np.asarray(ids) * n_actions + a
    buckets = hasher.buckets(keys) * n_actions + a if layout == "per_action" else hasher.buckets(keys)
    phi = np.zeros(size)
    np.add.at(phi, buckets, hasher.signs(keys))
    return phi, np.unique(buckets)


def _dense_sarsa(episodes, actions, hasher, n_actions, layout, alpha, gamma, lam, replacing):
    m = hasher.m
    theta = np.zeros(m * n_actions if layout == "per_action" else m)
    for ep, acts in zip(episodes, actions, strict=True):
        e = np.zeros_like(theta)
        for t, ((ids, r), a) in enumerate(zip(ep, acts, strict=True)):
            phi, touched = _dense_phi(hasher, ids, a, n_actions, layout)
            q = theta @ phi
            if t + 1 < len(ep):
                phi_next, _ = _dense_phi(hasher, ep[t + 1][0], acts[t + 1], n_actions, layout)
                delta = r + gamma * theta @ phi_next - q
            else:
                delta = r - q
            e *= gamma * lam
            if replacing:
                e[touched] = phi[touched]
            else:
                e += phi
            theta += alpha / len(ids) * delta * e
    return theta


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("layout", ["per_action", "shared"])
@pytest.mark.parametrize("replacing", [False, True])
@pytest.mark.parametrize("tabulated", [False, True])
def test_kernels_match_dense_sarsa_lambda(method, layout, replacing, tabulated):
    n_actions, k = 3, 4
    m = N_IDS * (n_actions if layout == "shared" else 1) if method == "none" else 7
    hasher = Hasher(method, m, seed=5)
    alpha, gamma, lam = 0.3, 0.95, 0.8
    agent = SarsaAgent(n_actions, hasher, k, seed=9, layout=layout, alpha=alpha, gamma=gamma, lambda_=lam,
                       epsilon=0.3, replacing=replacing, trace_threshold=0.0,
                       n_state_features=N_IDS if tabulated else None)
    assert (agent.hsh[1].size > 0) == tabulated
    episodes = _random_episodes(4, 12, k, seed=2)
    actions = []
    for ep in episodes:
        acts = [agent.begin_episode(ep[0][0])]
        for t in range(1, len(ep)):
            acts.append(agent.step(ep[t - 1][1], ep[t][0]))
        agent.end_episode(ep[-1][1])
        actions.append(acts)
    expected = _dense_sarsa(episodes, actions, hasher, n_actions, layout, alpha, gamma, lam, replacing)
    assert np.abs(expected).max() > 0.01  # the comparison is not between two zero vectors
    np.testing.assert_allclose(agent.theta, expected, rtol=0, atol=1e-12)


def test_greedy_action_follows_q_and_ties_are_broken_at_random():
    hasher = Hasher("none", N_IDS, 0)
    agent = SarsaAgent(4, hasher, 2, seed=1, alpha=0.5, gamma=1.0, lambda_=0.0, epsilon=0.0)
    picks = {agent.begin_episode(np.array([1, 2])) for _ in range(200)}
    assert picks == {0, 1, 2, 3}  # all-zero weights: every action ties
    agent.theta[1 * 4 + 2] = 1.0  # feature 1, action 2
    assert {agent.begin_episode(np.array([1, 2])) for _ in range(50)} == {2}
    np.testing.assert_array_equal(agent.q_values(np.array([1, 2])), [0.0, 0.0, 1.0, 0.0])


def test_traces_stay_sparse_and_bounded():
    """With gamma*lambda = 0.9 and threshold 0.01 a unit trace lives 44 steps (0.9^44 < 0.01), so about 44 k
    traces are live.  A bucket hit twice holds at most ~2 and lives <= 51 steps, hence the bound 51 k."""
    k = 5
    hasher = Hasher("tug_of_war", 100_000, 1)
    agent = SarsaAgent(3, hasher, k, seed=0, alpha=0.01, gamma=1.0, lambda_=0.9, epsilon=0.1)
    rng = np.random.default_rng(0)
    agent.begin_episode(rng.choice(10**6, k, replace=False))
    most = 0
    for _ in range(2000):
        agent.step(-1.0, rng.choice(10**6, k, replace=False))
        most = max(most, agent.live_traces)
    assert 0 < most <= 51 * k
    assert most >= 40 * k  # with fresh random features nearly every step adds k new traces


def test_divergence_stops_learning_without_nans():
    hasher = Hasher("standard", 5, 0)
    agent = SarsaAgent(2, hasher, 3, seed=0, alpha=1e6, gamma=1.0, lambda_=0.9, epsilon=0.0)
    agent.begin_episode(np.array([0, 1, 2]))
    for _ in range(200):
        agent.step(-1.0, np.array([0, 1, 2]))
    assert agent.diverged
    assert np.all(np.isfinite(agent.theta))


def test_evaluation_mode_leaves_weights_unchanged():
    hasher = Hasher("tug_of_war", 20, 0)
    agent = SarsaAgent(2, hasher, 2, seed=0, alpha=0.5, gamma=1.0, lambda_=0.9, epsilon=0.2)
    agent.begin_episode(np.array([0, 1]))
    agent.step(-1.0, np.array([1, 2]))
    before = agent.theta.copy()
    assert np.any(before != 0)
    agent.set_learning(False)
    agent.begin_episode(np.array([0, 1]))
    for _ in range(20):
        agent.step(-1.0, np.array([3, 4]))
    agent.end_episode(-1.0)
    np.testing.assert_array_equal(agent.theta, before)
