"""Linear SARSA(lambda) over hashed sparse binary features: eq. (2), and eq. (5) for tug-of-war.

The update lives here once, as small numba kernels that both the compiled episode loops
(``agents.loops``) and the Python-facing ``SarsaAgent`` call, so every path runs the same arithmetic.

For a transition (s, a, r, s', a') with hashed features phi~ (eq. 3 or 4):

    delta = r + gamma * Q(s', a') - Q(s, a)          (r - Q(s, a) at a terminal s')
    e     = gamma * lambda * e + phi~(s, a)           (accumulating; replacing sets e_i = phi~_i)
    theta = theta + (alpha / k) * delta * e           (k = active features of phi(s, a), Sec. 4.2.1)

Traces are sparse: a list of (bucket, value) pairs plus a bucket -> slot map, so a step costs
O(live traces + k * n_actions), never O(m).  Traces whose magnitude falls below
``TRACE_THRESHOLD`` = 0.01 are dropped, the cut-off of Sutton's reference tile-coding SARSA(lambda)
code (with gamma * lambda = 0.9 a unit trace lives 44 steps); the update pass over live traces is
most of a step's cost, so the cut-off sets the speed.

Action layouts, and what m means under each:

* ``per_action`` (default): one table of m weights per action, memory m * n_actions.  A state
  feature x of action a lives at ``h(x) * n_actions + a`` with sign xi(x): every action sees the
  same hash function, and collisions happen only between state features.  The weights of all
  actions for one bucket are adjacent, so Q(s, .) for every action reads k contiguous rows.
* ``shared``: one table of m weights in all, memory m.  The key is ``x * n_actions + a``, so
  state features of different actions can collide too.

With ``hashing="none"`` the table is the full vector: m is the number of state features
(per_action) or state features times actions (shared).

Divergence: after every update Q(s', a') is recomputed; a non-finite value, or one beyond
``divergence_limit`` in magnitude, stops learning and flags the trial ``diverged``.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from features.hashing import Hasher, bucket, sign

__all__ = ["SarsaAgent", "TRACE_THRESHOLD", "DIVERGENCE_LIMIT", "TABULATE_LIMIT", "make_agent_state", "tabulate"]

TRACE_THRESHOLD = 0.01
TABULATE_LIMIT = 1 << 22
DIVERGENCE_LIMIT = 1e9
LAYOUT_CODES = {"per_action": 0, "shared": 1}

# Slots of the int64 ``ints`` vector of an agent state.
# I_K: entries of the current phi~(s, a) list; I_NORM: active features k of phi(s), which alpha is divided by
# (the two differ where a list aggregates features that share a bucket, as on Atari).
I_METHOD, I_M, I_SHARED, I_ACTIONS, I_K, I_REPLACING, I_ACTION, I_DIVERGED, I_LEARNING, I_NORM = range(10)
# Slots of the float64 ``reals`` vector.
R_ALPHA, R_GAMMA, R_LAMBDA, R_EPSILON, R_QCUR, R_THRESHOLD, R_LIMIT = range(7)

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)
_INV53 = 1.0 / 9007199254740992.0


@nb.njit(cache=True, inline="always")
def rand_u64(rng):
    """splitmix64: one 64-bit draw from the uint64[1] state ``rng`` (the same stream on every path)."""
    rng[0] += _GOLDEN
    z = rng[0]
    z = (z ^ (z >> _S30)) * _MIX1
    z = (z ^ (z >> _S27)) * _MIX2
    return z ^ (z >> _S31)


@nb.njit(cache=True, inline="always")
def rand_uniform(rng):
    """A float64 in [0, 1) with 53 random bits."""
    return np.float64(rand_u64(rng) >> _S11) * _INV53


@nb.njit(cache=True, inline="always")
def rand_below(rng, n):
    """An int in [0, n)."""
    return np.int64(rand_uniform(rng) * n)


@nb.njit(cache=True, inline="always")
def hash_features(ints, hsh, ids, k, idx, sgn):
    """Hashed features of every action for the k active state-feature ids: fills idx[a, :k], sgn[a, :k].

    Eq. (3)/(4): component i of phi~(s, a) is the sum of sgn[a, j] over j with idx[a, j] = i.
    ``hsh`` is (params, table_buckets, table_signs); non-empty tables hold h and xi of every key of a
    small feature space, computed once per trial (``tabulate``), and replace the arithmetic.
    """
    params, tab_b, tab_s = hsh
    method = ints[I_METHOD]
    m = ints[I_M]
    n_actions = ints[I_ACTIONS]
    tabulated = tab_b.shape[0] > 0
    if ints[I_SHARED] == 0:
        for j in range(k):
            if tabulated:
                b = tab_b[ids[j]]
                s = tab_s[ids[j]]
            else:
                b = bucket(method, params, m, ids[j])
                s = sign(method, params, ids[j])
            for a in range(n_actions):
                idx[a, j] = b * n_actions + a
                sgn[a, j] = s
    else:
        for a in range(n_actions):
            for j in range(k):
                key = ids[j] * n_actions + a
                if tabulated:
                    idx[a, j] = tab_b[key]
                    sgn[a, j] = tab_s[key]
                else:
                    idx[a, j] = bucket(method, params, m, key)
                    sgn[a, j] = sign(method, params, key)


@nb.njit(cache=True, inline="always")
def q_value(theta, idx_a, sgn_a, k):
    """Q(s, a) = theta . phi~(s, a), summed over the k active features."""
    q = 0.0
    for j in range(k):
        q += sgn_a[j] * theta[idx_a[j]]
    return q


@nb.njit(cache=True, inline="always")
def select_action(theta, idx, sgn, k, n_actions, epsilon, rng, q):
    """Epsilon-greedy action from Q(s, .) of hashed features idx/sgn [n_actions, k]; fills q."""
    for a in range(n_actions):
        q[a] = q_value(theta, idx[a], sgn[a], k)
    return epsilon_greedy(q, n_actions, epsilon, rng)


@nb.njit(cache=True, inline="always")
def epsilon_greedy(q, n_actions, epsilon, rng):
    """A uniformly random action with probability epsilon, else argmax_a q[a] with ties broken at random."""
    if epsilon > 0.0 and rand_uniform(rng) < epsilon:
        return rand_below(rng, n_actions)
    best = q[0]
    ties = 1
    for a in range(1, n_actions):
        if q[a] > best:
            best = q[a]
            ties = 1
        elif q[a] == best:
            ties += 1
    pick = rand_below(rng, ties) if ties > 1 else 0
    for a in range(n_actions):
        if q[a] == best:
            if pick == 0:
                return a
            pick -= 1
    return 0


@nb.njit(cache=True, inline="always")
def clear_traces(tr_idx, tr_pos, tr_n):
    for i in range(tr_n[0]):
        tr_pos[tr_idx[i]] = -1
    tr_n[0] = 0


@nb.njit(cache=True, inline="always")
def learn(agent, cur_idx, cur_sgn, n, k, delta):
    """One SARSA(lambda) update of eq. (2)/(5) along phi~(s, a) = (cur_idx, cur_sgn)[:n] with TD error delta.

    k is the number of active features of phi(s, a), which alpha is divided by (Sec. 4.2.1).

    e <- gamma lambda e + phi~(s, a) (replacing: e_i <- phi~_i on the buckets phi~ touches), then
    theta <- theta + (alpha / k) delta e.  Decay and the weight update share one pass over the live
    traces, which dominates a step's cost; phi~'s own contribution is added after it.
    """
    theta, tr_idx, tr_val, tr_pos, tr_n, ints, reals = agent
    decay = reals[R_GAMMA] * reals[R_LAMBDA]
    threshold = reals[R_THRESHOLD]
    step_size = reals[R_ALPHA] / k * delta
    live = tr_n[0]
    if decay == 0.0:
        # SARSA(0): e = phi~(s, a) exactly (replacing or not), so no trace list is kept.
        for i in range(live):
            tr_pos[tr_idx[i]] = -1
        tr_n[0] = 0
        for j in range(n):
            theta[cur_idx[j]] += step_size * cur_sgn[j]
        return
    i = 0
    while i < live:
        v = tr_val[i] * decay
        if abs(v) < threshold:
            # swap-remove keeps the live list dense
            tr_pos[tr_idx[i]] = -1
            live -= 1
            if i < live:
                tr_idx[i] = tr_idx[live]
                tr_val[i] = tr_val[live]
                tr_pos[tr_idx[i]] = i
        else:
            tr_val[i] = v
            theta[tr_idx[i]] += step_size * v
            i += 1
    replacing = ints[I_REPLACING] != 0
    for j in range(n):
        b = cur_idx[j]
        p = tr_pos[b]
        if p < 0:
            tr_idx[live] = b
            tr_val[live] = 0.0
            tr_pos[b] = live
            live += 1
        elif replacing:
            # undo the decayed value applied above: the trace becomes phi~_b exactly
            theta[b] -= step_size * tr_val[p]
            tr_val[p] = 0.0
    for j in range(n):
        b = cur_idx[j]
        tr_val[tr_pos[b]] += cur_sgn[j]
        theta[b] += step_size * cur_sgn[j]
    tr_n[0] = live


@nb.njit(cache=True, inline="always")
def begin_episode(agent, hsh, ids, k, idx, sgn, q, cur_idx, cur_sgn, rng):
    """Start an episode at state features ``ids[:k]``: clear traces, pick a_0; returns a_0."""
    ints, reals = agent[5], agent[6]
    clear_traces(agent[1], agent[3], agent[4])
    hash_features(ints, hsh, ids, k, idx, sgn)
    a = select_action(agent[0], idx, sgn, k, ints[I_ACTIONS], reals[R_EPSILON], rng, q)
    _set_current(ints, reals, idx, sgn, q, k, a, cur_idx, cur_sgn)
    return a


@nb.njit(cache=True, inline="always")
def step(agent, hsh, reward, ids, k, idx, sgn, q, cur_idx, cur_sgn, rng):
    """Observe r_t and the non-terminal s_{t+1} (features ``ids[:k]``): choose a_{t+1}, learn; returns it."""
    theta, ints, reals = agent[0], agent[5], agent[6]
    hash_features(ints, hsh, ids, k, idx, sgn)
    a = select_action(theta, idx, sgn, k, ints[I_ACTIONS], reals[R_EPSILON], rng, q)
    if ints[I_LEARNING] != 0:
        delta = reward + reals[R_GAMMA] * q[a] - reals[R_QCUR]
        learn(agent, cur_idx, cur_sgn, ints[I_K], ints[I_NORM], delta)
        # Q(s', a') moved with theta; eq. (2) takes the next delta with theta_{t+1}.
        q[a] = q_value(theta, idx[a], sgn[a], k)
        _check_divergence(ints, reals, q[a], delta)
    _set_current(ints, reals, idx, sgn, q, k, a, cur_idx, cur_sgn)
    return a


@nb.njit(cache=True, inline="always")
def end_episode(agent, reward, cur_idx, cur_sgn):
    """Observe the final reward at a terminal state: delta = r - Q(s, a)."""
    ints, reals = agent[5], agent[6]
    if ints[I_LEARNING] != 0:
        delta = reward - reals[R_QCUR]
        learn(agent, cur_idx, cur_sgn, ints[I_K], ints[I_NORM], delta)
        _check_divergence(ints, reals, q_value(agent[0], cur_idx, cur_sgn, ints[I_K]), delta)


@nb.njit(cache=True, inline="always")
def _set_current(ints, reals, idx, sgn, q, k, a, cur_idx, cur_sgn):
    for j in range(k):
        cur_idx[j] = idx[a, j]
        cur_sgn[j] = sgn[a, j]
    ints[I_K] = k
    ints[I_NORM] = k
    ints[I_ACTION] = a
    reals[R_QCUR] = q[a]


@nb.njit(cache=True, inline="always")
def _check_divergence(ints, reals, qv, delta):
    limit = reals[R_LIMIT]
    if not (abs(qv) <= limit and abs(delta) <= limit):  # also true for NaN
        ints[I_DIVERGED] = 1
        ints[I_LEARNING] = 0


def make_agent_state(
    n_actions: int,
    hasher: Hasher,
    *,
    layout: str = "per_action",
    alpha: float,
    gamma: float,
    lambda_: float,
    epsilon: float,
    replacing: bool = False,
    trace_threshold: float = TRACE_THRESHOLD,
    divergence_limit: float = DIVERGENCE_LIMIT,
) -> tuple:
    """The tuple of arrays (theta, tr_idx, tr_val, tr_pos, tr_n, ints, reals) that the kernels take."""
    shared = LAYOUT_CODES[layout]
    size = int(hasher.m) * (1 if shared else int(n_actions))
    theta = np.zeros(size, dtype=np.float64)
    tr_idx = np.zeros(size, dtype=np.int64)
    tr_val = np.zeros(size, dtype=np.float64)
    tr_pos = np.full(size, -1, dtype=np.int64)
    tr_n = np.zeros(1, dtype=np.int64)
    ints = np.zeros(10, dtype=np.int64)
    ints[I_METHOD] = hasher.code
    ints[I_M] = int(hasher.m)
    ints[I_SHARED] = shared
    ints[I_ACTIONS] = int(n_actions)
    ints[I_REPLACING] = int(bool(replacing))
    ints[I_LEARNING] = int(alpha > 0)
    reals = np.zeros(7, dtype=np.float64)
    reals[R_ALPHA] = alpha
    reals[R_GAMMA] = gamma
    reals[R_LAMBDA] = lambda_
    reals[R_EPSILON] = epsilon
    reals[R_THRESHOLD] = trace_threshold
    reals[R_LIMIT] = divergence_limit
    return (theta, tr_idx, tr_val, tr_pos, tr_n, ints, reals)


def tabulate(hasher: Hasher, n_keys: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The ``hsh`` tuple the kernels take: (params, h of keys 0..n_keys-1, xi of the same).

    A trial's hash function is fixed, so for a small feature space (tile coding: 810 keys on Mountain
    Car, 62,208 on Acrobot) each key is hashed once here rather than at every step.  ``n_keys=0``
    leaves the tables empty and the kernels hash on the fly (e.g. Atari's 569,856,000 features).
    """
    keys = np.arange(n_keys, dtype=np.int64)
    return hasher.params, hasher.buckets(keys), hasher.signs(keys)


class SarsaAgent:
    """Hashed linear SARSA(lambda) with a Dopamine-style interface over sparse feature ids.

    The caller turns observations into active state-feature ids (e.g. ``TileCoder.ids``); the agent
    hashes them (eq. 3 or 4), acts epsilon-greedily and learns (eq. 2 / eq. 5)::

        a = agent.begin_episode(ids)
        while not done:
            a = agent.step(reward, ids)     # non-terminal next state
        agent.end_episode(reward)           # only when the episode terminated

    :param n_actions: number of discrete actions.
    :param hasher: the hash function (method, m, seed).
    :param max_active: the largest number of active features per state.
    :param seed: seed of the agent's own random stream (exploration and tie-breaking).
    :param n_state_features: size of the state-feature space, if finite; when the keys it implies
        number at most ``TABULATE_LIMIT``, h and xi are tabulated once instead of computed per step.
    """

    def __init__(
        self,
        n_actions: int,
        hasher: Hasher,
        max_active: int,
        *,
        seed: int,
        layout: str = "per_action",
        alpha: float,
        gamma: float,
        lambda_: float,
        epsilon: float,
        replacing: bool = False,
        trace_threshold: float = TRACE_THRESHOLD,
        n_state_features: int | None = None,
    ) -> None:
        self.hasher = hasher
        self.n_actions = int(n_actions)
        n_keys = None if n_state_features is None else n_state_features * (n_actions if layout == "shared" else 1)
        self.hsh = tabulate(hasher, n_keys if n_keys is not None and n_keys <= TABULATE_LIMIT else 0)
        self.state = make_agent_state(
            n_actions, hasher, layout=layout, alpha=alpha, gamma=gamma, lambda_=lambda_,
            epsilon=epsilon, replacing=replacing, trace_threshold=trace_threshold,
        )
        self.rng = np.array([seed], dtype=np.uint64)
        self.idx = np.zeros((n_actions, max_active), dtype=np.int64)
        self.sgn = np.zeros((n_actions, max_active), dtype=np.float64)
        self.q = np.zeros(n_actions, dtype=np.float64)
        self.cur_idx = np.zeros(max_active, dtype=np.int64)
        self.cur_sgn = np.zeros(max_active, dtype=np.float64)

    @property
    def theta(self) -> np.ndarray:
        """The weight table: m * n_actions weights (per_action) or m (shared)."""
        return self.state[0]

    @property
    def diverged(self) -> bool:
        return bool(self.state[5][I_DIVERGED])

    def set_learning(self, on: bool) -> None:
        """Evaluation mode is ``set_learning(False)``: alpha = 0, epsilon unchanged."""
        self.state[5][I_LEARNING] = int(on and self.state[6][R_ALPHA] > 0 and not self.diverged)

    def begin_episode(self, ids: np.ndarray) -> int:
        ids = np.ascontiguousarray(ids, dtype=np.int64)
        return int(begin_episode(self.state, self.hsh, ids, ids.shape[0], self.idx, self.sgn,
                                 self.q, self.cur_idx, self.cur_sgn, self.rng))

    def step(self, reward: float, ids: np.ndarray) -> int:
        ids = np.ascontiguousarray(ids, dtype=np.int64)
        return int(step(self.state, self.hsh, float(reward), ids, ids.shape[0], self.idx, self.sgn,
                        self.q, self.cur_idx, self.cur_sgn, self.rng))

    def end_episode(self, reward: float) -> None:
        end_episode(self.state, float(reward), self.cur_idx, self.cur_sgn)

    @property
    def live_traces(self) -> int:
        """How many eligibility traces are currently above the threshold."""
        return int(self.state[4][0])

    def q_values(self, ids: np.ndarray) -> np.ndarray:
        """Q(s, .) for state-feature ids, without acting or learning."""
        ids = np.ascontiguousarray(ids, dtype=np.int64)
        k = ids.shape[0]
        idx = np.zeros((self.n_actions, k), dtype=np.int64)
        sgn = np.zeros((self.n_actions, k), dtype=np.float64)
        hash_features(self.state[5], self.hsh, ids, k, idx, sgn)
        return np.array([q_value(self.theta, idx[a], sgn[a], k) for a in range(self.n_actions)])
