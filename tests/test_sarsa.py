"""SARSA(lambda) kernels against a dense, textbook implementation of eq. (2) / eq. (5)."""

import numpy as np
import pytest

from agents.sarsa import SarsaAgent
from features.hashing import METHODS, Hasher

N_IDS = 40


def _random_episodes(n_episodes: int, length: int, k: int, seed: int, n_ids: int = N_IDS):
    """Episodes of (state-feature ids, reward); with n_ids small, features recur many times per episode."""
    rng = np.random.default_rng(seed)
    return [
        [(rng.choice(n_ids, size=k, replace=False), float(rng.normal())) for _ in range(length)]
        for _ in range(n_episodes)
    ]


def _dense_phi(
    hasher: Hasher, ids, a: int, n_actions: int, layout: str, bias: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """phi~(s, a) as a dense vector of the whole table, and the buckets it touches.

    ``bias``: the action-bias ablation, one more weight per action after the hashed table, always 1.
    """
    m = hasher.m
    size = m * n_actions if layout == "per_action" else m
    keys = np.asarray(ids) if layout == "per_action" else np.asarray(ids) * n_actions + a
    buckets = hasher.buckets(keys) * n_actions + a if layout == "per_action" else hasher.buckets(keys)
    phi = np.zeros(size + (n_actions if bias else 0))
    np.add.at(phi, buckets, hasher.signs(keys))
    if bias:
        phi[size + a] = 1.0
        buckets = np.append(buckets, size + a)
    return phi, np.unique(buckets)


def _dense_sarsa(episodes, actions, hasher, n_actions, layout, alpha, gamma, lam, replacing, threshold=0.0, bias=False):
    """Textbook eq. (2)/(5) over the whole table; returns theta and Q(s_t, a_t) before each update.

    ``replacing``: Sutton's replacing traces on phi~ (``docs/learner.md``): the traces of every bucket that
    phi~(s_t, a') touches, a' != a_t, are set to 0, then those of the buckets phi~(s_t, a_t) touches to
    phi~_i(s_t, a_t) (which is 0 where tug-of-war signs cancel, and 2 where two features collide).
    ``threshold`` > 0 is the opt-in cut-off: a decayed trace below it is dropped before phi~ is added.
    """
    m = hasher.m
    theta = np.zeros((m * n_actions if layout == "per_action" else m) + (n_actions if bias else 0))
    qs = []
    for ep, acts in zip(episodes, actions, strict=True):
        e = np.zeros_like(theta)
        following = _dense_phi(hasher, ep[0][0], acts[0], n_actions, layout, bias)
        for t, ((ids, r), a) in enumerate(zip(ep, acts, strict=True)):
            phi, touched = following  # phi~(s_t, a_t): the previous step's phi~(s', a'), which depends not on theta
            q = theta @ phi
            qs.append(q)
            if t + 1 < len(ep):
                following = _dense_phi(hasher, ep[t + 1][0], acts[t + 1], n_actions, layout, bias)
                delta = r + gamma * theta @ following[0] - q
            else:
                delta = r - q
            e *= gamma * lam
            if threshold > 0:
                e[np.abs(e) < threshold] = 0.0
            if replacing:
                for other in range(n_actions):
                    if other != a:
                        e[_dense_phi(hasher, ids, other, n_actions, layout, bias)[1]] = 0.0
                e[touched] = phi[touched]
            else:
                e += phi
            theta += alpha / len(ids) * delta * e
    return theta, np.asarray(qs)


def _play(agent, episodes):
    """Drive the agent along the episodes; returns its actions and its Q(s_t, a_t) at each step."""
    actions, qs = [], []
    for ep in episodes:
        acts = [agent.begin_episode(ep[0][0])]
        qs.append(agent.state.status[0]["q_current"])
        for t in range(1, len(ep)):
            acts.append(agent.step(ep[t - 1][1], ep[t][0]))
            qs.append(agent.state.status[0]["q_current"])
        agent.end_episode(ep[-1][1])
        actions.append(acts)
    return actions, np.asarray(qs)


# Two (gamma, lambda) pairs: c = 0.76 moves the deferred update's origin every 30 steps; c = 0.9801 every 412.
DECAYS = [(0.95, 0.8), (0.99, 0.99)]


# Two feature regimes: 40 state features in a table of 7 (every bucket is touched nearly every step), and
# 400 in 61 (a feature recurs every ~100 steps, after its trace has decayed far below a 0.01 cut-off).
REGIMES = {"crowded": (40, 7), "sparse": (400, 61)}


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("layout", ["per_action", "shared"])
@pytest.mark.parametrize("replacing", [False, True])
@pytest.mark.parametrize("gamma,lam", DECAYS)
@pytest.mark.parametrize("regime", REGIMES)
def test_default_agent_is_exact_eq2_over_long_episodes(method, layout, replacing, gamma, lam, regime):
    """No cut-off: the deferred O(k) update equals the dense textbook update, step by step, to 1e-9 in Q.

    Episodes of 1,500 steps in which every feature recurs (15 to 150 times), so traces recur, collide,
    and carry over many origin moves.
    """
    n_actions, k = 3, 4
    n_ids, m_hashed = REGIMES[regime]
    m = n_ids * (n_actions if layout == "shared" else 1) if method == "none" else m_hashed
    hasher = Hasher(method, m, seed=5)
    alpha = 0.05
    kwargs = dict(
        seed=9,
        layout=layout,
        alpha=alpha,
        gamma=gamma,
        lambda_=lam,
        epsilon=0.3,
        replacing=replacing,
        n_state_features=n_ids,
    )
    agent = SarsaAgent(n_actions, hasher, k, **kwargs)
    episodes = _random_episodes(2, 1500, k, seed=2, n_ids=n_ids)
    actions, q_agent = _play(agent, episodes)
    assert not agent.diverged
    theta, q_dense = _dense_sarsa(episodes, actions, hasher, n_actions, layout, alpha, gamma, lam, replacing)
    scale = np.abs(theta).max()
    assert scale > 0.1  # the comparison is not between two zero vectors
    np.testing.assert_allclose(q_agent, q_dense, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(agent.theta, theta, rtol=0, atol=1e-9 * scale)
    if regime == "sparse" and gamma * lam < 0.9:
        # There (0.76^100 = 1e-12) a 0.01 cut-off gives other numbers: this test can tell exact from approximate.
        cut = SarsaAgent(n_actions, hasher, k, trace_threshold=0.01, **kwargs)
        cut_actions, _ = _play(cut, episodes)
        exact, _ = _dense_sarsa(episodes, cut_actions, hasher, n_actions, layout, alpha, gamma, lam, replacing)
        assert np.abs(cut.theta - exact).max() > 1e-6 * scale


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("layout", ["per_action", "shared"])
@pytest.mark.parametrize("replacing", [False, True])
@pytest.mark.parametrize("tabulated", [False, True])
def test_opt_in_threshold_is_the_dense_cut_off(method, layout, replacing, tabulated):
    n_actions, k = 3, 4
    m = N_IDS * (n_actions if layout == "shared" else 1) if method == "none" else 7
    hasher = Hasher(method, m, seed=5)
    alpha, gamma, lam = 0.3, 0.95, 0.8
    agent = SarsaAgent(
        n_actions,
        hasher,
        k,
        seed=9,
        layout=layout,
        alpha=alpha,
        gamma=gamma,
        lambda_=lam,
        epsilon=0.3,
        replacing=replacing,
        trace_threshold=0.05,
        n_state_features=N_IDS if tabulated else None,
    )
    assert (agent.tables.buckets.size > 0) == tabulated
    episodes = _random_episodes(4, 40, k, seed=2)
    actions, q_agent = _play(agent, episodes)
    expected, q_dense = _dense_sarsa(
        episodes, actions, hasher, n_actions, layout, alpha, gamma, lam, replacing, threshold=0.05
    )
    assert np.abs(expected).max() > 0.01
    np.testing.assert_allclose(agent.theta, expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(q_agent, q_dense, rtol=0, atol=1e-12)


def test_exact_traces_stay_as_long_as_float64_can_hold_them():
    """Without a cut-off every touched bucket keeps its trace until it underflows to 0 (c^n < 1e-308 or so)."""
    k = 5
    hasher = Hasher("tug_of_war", 100_000, 1)
    agent = SarsaAgent(3, hasher, k, seed=0, alpha=0.01, gamma=1.0, lambda_=0.9, epsilon=0.1)
    rng = np.random.default_rng(0)
    agent.begin_episode(rng.choice(10**6, k, replace=False))
    counts = []
    for _ in range(12_000):
        agent.step(-1.0, rng.choice(10**6, k, replace=False))
        counts.append(agent.live_traces)
    # 0.9^n underflows (below the smallest subnormal, 4.9e-324) after about 7,070 steps.
    horizon = int(np.ceil(np.log(4.9e-324) / np.log(0.9)))
    # After 2,000 steps all ~10,000 touched (bucket, action) pairs are alive, but for hash collisions
    # (10,000 keys in 100,000 buckets: about 5% share a bucket).
    assert 0.9 * k * 2001 <= counts[2000] <= k * 2001
    assert max(counts) <= k * (horizon + 200)
    assert counts[-1] < k * (horizon + 200) and counts[-1] > k * (horizon - 500)
    agent.end_episode(-1.0)
    assert agent.live_traces == 0


def test_greedy_action_follows_q_and_ties_are_broken_at_random():
    hasher = Hasher("none", N_IDS, 0)
    agent = SarsaAgent(4, hasher, 2, seed=1, alpha=0.5, gamma=1.0, lambda_=0.0, epsilon=0.0)
    picks = {agent.begin_episode(np.array([1, 2])) for _ in range(200)}
    assert picks == {0, 1, 2, 3}  # all-zero weights: every action ties
    agent.state.base[1 * 4 + 2] = 1.0  # feature 1, action 2 (no traces live: base is theta)
    assert {agent.begin_episode(np.array([1, 2])) for _ in range(50)} == {2}
    np.testing.assert_array_equal(agent.q_values(np.array([1, 2])), [0.0, 0.0, 1.0, 0.0])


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


@pytest.mark.parametrize("method", ["standard", "tug_of_war"])
@pytest.mark.parametrize("layout", ["per_action", "shared"])
@pytest.mark.parametrize("replacing", [False, True])
@pytest.mark.parametrize("threshold", [0.0, 0.05])
def test_action_bias_ablation_is_the_dense_update_with_one_constant_feature_per_action(
    method, layout, replacing, threshold
):
    """The ablation adds one unhashed weight per action, always 1; alpha is still divided by the k tiles."""
    n_actions, k = 3, 4
    hasher = Hasher(method, 7, seed=5)
    alpha, gamma, lam = 0.05, 0.95, 0.8
    agent = SarsaAgent(
        n_actions,
        hasher,
        k,
        seed=9,
        layout=layout,
        alpha=alpha,
        gamma=gamma,
        lambda_=lam,
        epsilon=0.3,
        replacing=replacing,
        trace_threshold=threshold,
        action_bias=True,
        n_state_features=N_IDS,
    )
    episodes = _random_episodes(2, 400, k, seed=2)
    actions, q_agent = _play(agent, episodes)
    theta, q_dense = _dense_sarsa(
        episodes, actions, hasher, n_actions, layout, alpha, gamma, lam, replacing, threshold=threshold, bias=True
    )
    scale = np.abs(theta).max()
    assert np.abs(theta[-n_actions:]).min() > 1e-3  # the bias weights learned something
    np.testing.assert_allclose(q_agent, q_dense, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(agent.theta, theta, rtol=0, atol=1e-9 * scale)


def test_replacing_traces_clear_the_other_actions_traces():
    """Sutton's rule: after a step, no bucket of phi~(s_t, a') for a' != a_t keeps a trace (unhashed, so no overlap)."""
    n_actions, k = 3, 4
    agent = SarsaAgent(
        n_actions, Hasher("none", N_IDS, 0), k, seed=3, alpha=0.1, gamma=1.0, lambda_=0.9, epsilon=1.0, replacing=True
    )
    rng = np.random.default_rng(4)
    ids = rng.choice(N_IDS, k, replace=False)
    agent.begin_episode(ids)
    for _ in range(200):
        ids = rng.choice(N_IDS, k, replace=False)
        a = agent.step(-1.0, ids)
        # s_{t+1} is current: the next update adds phi~(s_{t+1}, a_{t+1}), after the others were cleared
        trace, trace_g = agent.state.trace, agent.state.trace_g
        others = np.concatenate([ids * n_actions + other for other in range(n_actions) if other != a])
        assert np.all(trace[others] == 0.0) and np.all(trace_g[others] == 0.0)
        assert np.count_nonzero(trace) >= k  # the last update's trace, at least, is live


def test_q_range_covers_every_action_met_while_learning_and_nothing_after():
    hasher = Hasher("tug_of_war", 13, 0)
    agent = SarsaAgent(3, hasher, 4, seed=1, alpha=0.3, gamma=1.0, lambda_=0.9, epsilon=0.2)
    rng = np.random.default_rng(0)
    seen = []
    agent.begin_episode(rng.choice(N_IDS, 4, replace=False))
    for _ in range(300):
        ids = rng.choice(N_IDS, 4, replace=False)
        seen.append(agent.q_values(ids))  # Q(s', .) under the weights the step chooses a' with
        agent.step(-1.0, ids)
    low, high = agent.q_range
    assert (low, high) == (min(q.min() for q in seen), max(q.max() for q in seen))
    assert low < -0.5 < high or high > low  # a real range, not the initial (inf, -inf)
    agent.set_learning(False)
    for _ in range(50):
        agent.step(-1.0, rng.choice(N_IDS, 4, replace=False))
    assert agent.q_range == (low, high)


def test_bytes_per_weight_covers_every_array_the_size_of_the_table():
    """The memory check (trials.config.BYTES_PER_WEIGHT) must count every table-sized array of AgentState."""
    from agents.sarsa import make_agent_state
    from trials.config import BYTES_PER_WEIGHT

    m = 1000
    state = make_agent_state(3, Hasher("standard", m, 0), layout="shared", alpha=0.1, gamma=1.0, lambda_=0.9,
                             epsilon=0.0, max_active=10)  # fmt: skip
    per_weight = sum(a.itemsize for a in state if isinstance(a, np.ndarray) and a.shape == (m,))
    assert per_weight == 40  # base, trace, trace_g (float64), live, slot (int64)
    assert per_weight <= BYTES_PER_WEIGHT


@pytest.mark.parametrize("limit", [np.inf, np.nan, 0.0, -1.0])
def test_a_divergence_limit_that_is_not_a_positive_finite_number_is_refused(limit):
    from agents.sarsa import make_agent_state

    with pytest.raises(ValueError, match="divergence_limit"):
        make_agent_state(
            3, Hasher("standard", 50, 0), alpha=0.1, gamma=1.0, lambda_=0.9, epsilon=0.0, divergence_limit=limit
        )
    assert (
        make_agent_state(
            3, Hasher("standard", 50, 0), alpha=0.1, gamma=1.0, lambda_=0.9, epsilon=0.0, divergence_limit=1e9
        ).settings.divergence_limit
        == 1e9
    )


@pytest.mark.parametrize("method", ["standard", "tug_of_war"])
def test_sarsa0_q_reads_the_base_weights_alone_bit_for_bit(method):
    """Under SARSA(0) ``q_value`` sums base alone: the sum of theta = base + trace * g - trace_g, bit for bit.

    The agent learns first, so the weights are not zero; two of them are set to -0.0, which theta's form turns
    into +0.0, and a NaN, which both forms keep.
    """
    from agents.sarsa import _q_sum, q_value

    n_actions, k = 3, 4
    agent = SarsaAgent(n_actions, Hasher(method, 7, seed=3), k, seed=4, alpha=0.3, gamma=0.9, lambda_=0.0, epsilon=0.2)
    _play(agent, _random_episodes(2, 300, k, seed=6))
    s = agent.state
    assert s.settings.decay == 0.0 and not s.trace.any() and not s.trace_g.any() and s.status[0]["g"] == 0.0
    assert np.count_nonzero(s.base) > 10  # it learned
    rng = np.random.default_rng(1)
    n = 12
    idx = rng.integers(0, s.base.shape[0], n)
    sgn = rng.choice([-1.0, 1.0], n)
    s.base[idx[:2]] = -0.0
    for base in (s.base.copy(), np.where(np.arange(s.base.shape[0]) == idx[5], np.nan, s.base)):
        s.base[:] = base
        for off in (0, 4):
            fast = q_value(s, idx, sgn, off, n - off)
            full = _q_sum(s.base, s.trace, s.trace_g, s.status[0]["g"], idx, sgn, off, n - off)
            assert np.array_equal(np.float64(fast), np.float64(full), equal_nan=True)
            assert np.signbit(fast) == np.signbit(full)
