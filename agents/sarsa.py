"""Linear SARSA(lambda) over hashed sparse binary features: eq. (2), and eq. (5) for tug-of-war.

The update lives here once, as small numba kernels that the compiled episode loops
(``agents.loops``), the Python-facing ``SarsaAgent``, the Atari agent and the Fig. 1 replay all
call, so every path runs the same arithmetic.

For a transition (s, a, r, s', a') with hashed features phi~ (eq. 3 or 4):

    delta = r + gamma * Q(s', a') - Q(s, a)          (r - Q(s, a) at a terminal s')
    e     = gamma * lambda * e + phi~(s, a)           (accumulating; replacing sets e_i = phi~_i)
    theta = theta + (alpha / k) * delta * e           (k = active features of phi(s, a), Sec. 4.2.1)

Exact traces at O(k) a step: the deferred update
-------------------------------------------------
Written out, the update touches every bucket with a live trace, and no trace is ever exactly zero:
a direct implementation costs O(live traces) a step, which grows with the episode.  The weight
updates can be deferred instead, exactly.  With c = gamma * lambda, beta_t = alpha_t / k_t and
G(t) = sum_{u<t} beta_u delta_u c^u, unrolling e_t = sum_{j<=t} c^(t-j) phi~_j gives

    theta_i(t) = base_i + sum_{j<t} phi~_i(j) c^(-j) (G(t) - G(j)) = base_i + P_i G(t) - R_i,

with P_i = sum_j phi~_i(j) c^(-j) and R_i = sum_j phi~_i(j) c^(-j) G(j) (``trace`` and
``trace_g`` below).  A step therefore adds phi~(s_t, a_t) to P and R (k buckets), moves the one
number G, and reads theta only where Q needs it (k * n_actions buckets).  Changing alpha / k from
step to step (Atari) is absorbed by G.  c^(-j) grows, so every ``ORIGIN_SPAN`` growth of it, and at
each episode end, the origin moves: the live buckets are materialised into ``base``, and a
bucket's remaining trace c^(t-j)... carries over as its new P_i (with R_i = 0), which keeps the
cancellation in P_i G - R_i below 2^-36 of the weights.  A trace that underflows to exactly 0 is
dropped, so no trace is cut off that float64 could still represent.  Replacing traces materialise
a bucket, and restart its sums, whenever phi~ touches it.  SARSA(0) (c = 0) updates theta directly.

``trace_threshold`` > 0 selects the opt-in approximation of earlier versions (and of Sutton's
tile-coding code): traces are kept explicitly, and those below the threshold are dropped.  Weights
then live in ``base`` alone (G and R stay 0), and the arithmetic is that of those versions.

Action layouts, and what m means under each:

* ``per_action``: one table of m weights per action, memory m * n_actions.  A state feature x of
  action a lives at ``h(x) * n_actions + a`` with sign xi(x): every action sees the same hash
  function, and collisions happen only between state features.  The weights of all actions for one
  bucket are adjacent, so Q(s, .) for every action reads k contiguous rows.
* ``shared``: one table of m weights in all, memory m, as eq. (3) reads.  The key is
  ``x * n_actions + a``, so state features of different actions can collide too.

With ``hashing="none"`` the table is the full vector: m is the number of state features
(per_action) or state features times actions (shared).

Divergence: after every update Q(s', a') is recomputed; a non-finite value, or one beyond
``divergence_limit`` in magnitude, stops learning and flags the trial ``diverged``.
"""

from __future__ import annotations

from typing import NamedTuple

import numba as nb
import numpy as np

from features.hashing import Hasher, bucket, sign

__all__ = [
    "AgentState", "Hashing", "SarsaAgent", "DIVERGENCE_LIMIT", "ORIGIN_SPAN", "TABULATE_LIMIT", "LAYOUT_CODES",
    "make_agent_state", "tabulate", "td_update", "td_step", "end_traces", "q_value", "weight", "weights",
    "begin_episode", "step", "end_episode", "epsilon_greedy", "hash_features",
]

TABULATE_LIMIT = 1 << 22
DIVERGENCE_LIMIT = 1e9
ORIGIN_SPAN = float(1 << 12)
"""The origin of the deferred update moves once c^-(t - origin) exceeds this (2^12: every 79 steps at c = 0.9).
The cancellation error in ``P_i G - R_i`` scales with it (about 2^12 * 2^-53 of the weights per move)."""
LAYOUT_CODES = {"per_action": 0, "shared": 1}


class AgentState(NamedTuple):
    """Everything a SARSA(lambda) agent carries between steps; the kernels take it whole.

    The weight table (``size`` = m * n_actions per_action, m shared): theta_i = base_i + trace_i * g - trace_g_i.
    One-element arrays are the mutable scalars (numba tuples are immutable).
    """

    # The table: theta = base + trace * g - trace_g, elementwise (see the module docstring).
    base: np.ndarray  # float64[size]
    trace: np.ndarray  # float64[size]: P_i; the explicit trace under a threshold
    trace_g: np.ndarray  # float64[size]: R_i
    live: np.ndarray  # int64[size]: the buckets whose trace is non-zero, densely
    slot: np.ndarray  # int64[size]: a bucket's position in ``live``, -1 if not live
    n_live: np.ndarray  # int64[1]
    # The deferred update's clock: g = G(t) since the origin, scale = c^-(t - origin), unscale = 1 / scale.
    g: np.ndarray  # float64[1]
    scale: np.ndarray  # float64[1]
    unscale: np.ndarray  # float64[1]
    # phi~(s_t, a_t), the features the next update runs along, aggregated or not.
    cur_idx: np.ndarray  # int64[max_active]
    cur_sgn: np.ndarray  # float64[max_active]
    n_entries: np.ndarray  # int64[1]: entries of cur_idx/cur_sgn in use
    n_active: np.ndarray  # int64[1]: k, active features of phi(s_t), which alpha is divided by
    action: np.ndarray  # int64[1]: a_t
    q_current: np.ndarray  # float64[1]: Q(s_t, a_t) under the current weights
    learning: np.ndarray  # bool[1]: alpha > 0, not diverged, not evaluating
    diverged: np.ndarray  # bool[1]
    # Settings, fixed for a trial.
    method: int
    m: int
    shared: bool
    n_actions: int
    replacing: bool
    alpha: float
    gamma: float
    decay: float  # c = gamma * lambda
    epsilon: float
    trace_threshold: float
    divergence_limit: float


class Hashing(NamedTuple):
    """The hash function as the kernels take it: its parameters, and h and xi tabulated (or empty)."""

    params: np.ndarray  # uint64[6]
    buckets: np.ndarray  # int64[n_keys], h of every key, or empty
    signs: np.ndarray  # float64[n_keys], xi of every key, or empty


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
def hash_features(agent, hsh, ids, k, idx, sgn):
    """Hashed features of every action for the k active state-feature ids: fills idx[a, :k], sgn[a, :k].

    Eq. (3)/(4): component i of phi~(s, a) is the sum of sgn[a, j] over j with idx[a, j] = i.
    Non-empty ``hsh`` tables hold h and xi of every key of a small feature space, computed once per
    trial (``tabulate``), and replace the arithmetic.
    """
    n_actions = agent.n_actions
    tabulated = hsh.buckets.shape[0] > 0
    if not agent.shared:
        for j in range(k):
            if tabulated:
                b = hsh.buckets[ids[j]]
                s = hsh.signs[ids[j]]
            else:
                b = bucket(agent.method, hsh.params, agent.m, ids[j])
                s = sign(agent.method, hsh.params, ids[j])
            row = b * n_actions
            for a in range(n_actions):
                idx[a, j] = row + a
                sgn[a, j] = s
    else:
        for a in range(n_actions):
            for j in range(k):
                key = ids[j] * n_actions + a
                if tabulated:
                    idx[a, j] = hsh.buckets[key]
                    sgn[a, j] = hsh.signs[key]
                else:
                    idx[a, j] = bucket(agent.method, hsh.params, agent.m, key)
                    sgn[a, j] = sign(agent.method, hsh.params, key)


@nb.njit(cache=True, inline="always")
def weight(agent, i):
    """theta_i under the deferred update."""
    return agent.base[i] + agent.trace[i] * agent.g[0] - agent.trace_g[i]


@nb.njit(cache=True, inline="always")
def q_value(agent, idx, sgn, n):
    """Q(s, a) = theta . phi~(s, a), summed over the n entries of (idx, sgn)."""
    g = agent.g[0]
    q = 0.0
    for j in range(n):
        i = idx[j]
        q += sgn[j] * (agent.base[i] + agent.trace[i] * g - agent.trace_g[i])
    return q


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
def _materialise(agent, i, g):
    """Fold bucket i's deferred updates into base; its trace is left to the caller."""
    agent.base[i] += agent.trace[i] * g - agent.trace_g[i]
    agent.trace_g[i] = 0.0


@nb.njit(cache=True, inline="always")
def _drop(agent, p):
    """Remove live entry p (swap-remove keeps the list dense)."""
    n = agent.n_live[0] - 1
    agent.slot[agent.live[p]] = -1
    if p < n:
        agent.live[p] = agent.live[n]
        agent.slot[agent.live[p]] = p
    agent.n_live[0] = n


@nb.njit(cache=True)
def move_origin(agent):
    """Materialise every live bucket and restart the clock; each trace carries over as c * e_i(t - 1)."""
    g = agent.g[0]
    unscale = agent.unscale[0]
    p = 0
    while p < agent.n_live[0]:
        i = agent.live[p]
        _materialise(agent, i, g)
        carried = agent.trace[i] * unscale
        agent.trace[i] = carried
        if carried == 0.0:  # underflowed (or cancelled) to exactly zero: no longer a trace
            _drop(agent, p)
        else:
            p += 1
    agent.g[0] = 0.0
    agent.scale[0] = 1.0
    agent.unscale[0] = 1.0


@nb.njit(cache=True)
def end_traces(agent):
    """Episode end: materialise every live bucket and clear all traces (e = 0)."""
    g = agent.g[0]
    for p in range(agent.n_live[0]):
        i = agent.live[p]
        _materialise(agent, i, g)
        agent.trace[i] = 0.0
        agent.slot[i] = -1
    agent.n_live[0] = 0
    agent.g[0] = 0.0
    agent.scale[0] = 1.0
    agent.unscale[0] = 1.0


@nb.njit(cache=True, inline="always")
def _go_live(agent, i):
    if agent.slot[i] < 0:
        n = agent.n_live[0]
        agent.live[n] = i
        agent.slot[i] = n
        agent.n_live[0] = n + 1


@nb.njit(cache=True, inline="always")
def _update_deferred(agent, idx, sgn, n, step_size):
    """e <- c e + phi~, theta <- theta + step_size e, as the deferred identity (module docstring)."""
    if agent.scale[0] > ORIGIN_SPAN:
        move_origin(agent)
    g = agent.g[0]
    scale = agent.scale[0]
    if agent.replacing:
        # e_i <- phi~_i on the buckets phi~ touches: fold their past into base and restart their sums.
        for j in range(n):
            i = idx[j]
            if agent.trace[i] != 0.0 or agent.trace_g[i] != 0.0:
                _materialise(agent, i, g)
                agent.trace[i] = 0.0
    for j in range(n):
        i = idx[j]
        _go_live(agent, i)
        s = sgn[j] * scale
        agent.trace[i] += s
        agent.trace_g[i] += s * g
    agent.g[0] = g + step_size * agent.unscale[0]
    agent.scale[0] = scale / agent.decay
    agent.unscale[0] *= agent.decay


@nb.njit(cache=True, inline="always")
def _update_threshold(agent, idx, sgn, n, step_size):
    """The opt-in cut-off of earlier versions: explicit traces, those below the threshold dropped."""
    decay = agent.decay
    threshold = agent.trace_threshold
    theta = agent.base
    tr_val = agent.trace
    p = 0
    while p < agent.n_live[0]:
        i = agent.live[p]
        v = tr_val[i] * decay
        if abs(v) < threshold:
            tr_val[i] = 0.0
            _drop(agent, p)
        else:
            tr_val[i] = v
            theta[i] += step_size * v
            p += 1
    for j in range(n):
        i = idx[j]
        if agent.slot[i] < 0:
            _go_live(agent, i)
            tr_val[i] = 0.0
        elif agent.replacing:
            # undo the decayed value applied above: the trace becomes phi~_i exactly
            theta[i] -= step_size * tr_val[i]
            tr_val[i] = 0.0
    for j in range(n):
        i = idx[j]
        tr_val[i] += sgn[j]
        theta[i] += step_size * sgn[j]


@nb.njit(cache=True, inline="always")
def td_update(agent, idx, sgn, n, step_size):
    """One eq. (2)/(5) update along phi~ = (idx, sgn)[:n]: e <- c e + phi~, then theta <- theta + step_size e.

    ``step_size`` is (alpha / k) * delta.  Replacing traces set e_i = phi~_i on the buckets phi~ touches.
    """
    if agent.decay == 0.0:
        # SARSA(0): e = phi~ exactly, replacing or not, so no trace is kept.
        for j in range(n):
            agent.base[idx[j]] += step_size * sgn[j]
    elif agent.trace_threshold > 0.0:
        _update_threshold(agent, idx, sgn, n, step_size)
    else:
        _update_deferred(agent, idx, sgn, n, step_size)


@nb.njit(cache=True, inline="always")
def _check_divergence(agent, qv, delta):
    limit = agent.divergence_limit
    if not (abs(qv) <= limit and abs(delta) <= limit):  # also true for NaN
        agent.diverged[0] = True
        agent.learning[0] = False


@nb.njit(cache=True, inline="always")
def set_current(agent, idx, sgn, n, k, a, qa):
    """phi~(s_t, a_t) = (idx, sgn)[:n] with k active features, a_t = a and Q(s_t, a_t) = qa."""
    for j in range(n):
        agent.cur_idx[j] = idx[j]
        agent.cur_sgn[j] = sgn[j]
    agent.n_entries[0] = n
    agent.n_active[0] = k
    agent.action[0] = a
    agent.q_current[0] = qa


@nb.njit(cache=True, inline="always")
def td_step(agent, reward, idx, sgn, n, k, a, qa):
    """The TD step of every agent: r_t observed and a_{t+1} chosen at the non-terminal s_{t+1}.

    (idx, sgn)[:n] is phi~(s_{t+1}, a_{t+1}) with k active features and qa = Q(s_{t+1}, a_{t+1}) under
    theta_t.  Learns along phi~(s_t, a_t), then makes s_{t+1}, a_{t+1} current; returns Q(s_{t+1}, a_{t+1})
    under the weights now in force.
    """
    if agent.learning[0]:
        delta = reward + agent.gamma * qa - agent.q_current[0]
        td_update(agent, agent.cur_idx, agent.cur_sgn, agent.n_entries[0], agent.alpha / agent.n_active[0] * delta)
        # Q(s', a') moved with theta; eq. (2) takes the next delta with theta_{t+1}.
        qa = q_value(agent, idx, sgn, n)
        _check_divergence(agent, qa, delta)
    set_current(agent, idx, sgn, n, k, a, qa)
    return qa


@nb.njit(cache=True, inline="always")
def end_episode(agent, reward):
    """Observe the final reward at a terminal state (delta = r - Q(s, a)), then clear the traces."""
    if agent.learning[0]:
        delta = reward - agent.q_current[0]
        td_update(agent, agent.cur_idx, agent.cur_sgn, agent.n_entries[0], agent.alpha / agent.n_active[0] * delta)
        _check_divergence(agent, q_value(agent, agent.cur_idx, agent.cur_sgn, agent.n_entries[0]), delta)
    end_traces(agent)


@nb.njit(cache=True, inline="always")
def _greedy(agent, idx, sgn, k, rng, q):
    for a in range(agent.n_actions):
        q[a] = q_value(agent, idx[a], sgn[a], k)
    return epsilon_greedy(q, agent.n_actions, agent.epsilon, rng)


@nb.njit(cache=True, inline="always")
def begin_episode(agent, hsh, ids, k, idx, sgn, q, rng):
    """Start an episode at state features ``ids[:k]``: clear traces, pick a_0; returns a_0."""
    end_traces(agent)  # a cut (not terminal) episode leaves traces behind
    hash_features(agent, hsh, ids, k, idx, sgn)
    a = _greedy(agent, idx, sgn, k, rng, q)
    set_current(agent, idx[a], sgn[a], k, k, a, q[a])
    return a


@nb.njit(cache=True, inline="always")
def step(agent, hsh, reward, ids, k, idx, sgn, q, rng):
    """Observe r_t and the non-terminal s_{t+1} (features ``ids[:k]``): choose a_{t+1}, learn; returns it."""
    hash_features(agent, hsh, ids, k, idx, sgn)
    a = _greedy(agent, idx, sgn, k, rng, q)
    q[a] = td_step(agent, reward, idx[a], sgn[a], k, k, a, q[a])
    return a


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
    trace_threshold: float = 0.0,
    divergence_limit: float = DIVERGENCE_LIMIT,
    max_active: int = 1,
) -> AgentState:
    """A fresh ``AgentState``: zero weights, no traces; ``max_active`` bounds the entries of phi~(s, a)."""
    shared = LAYOUT_CODES[layout] == 1
    size = int(hasher.m) * (1 if shared else int(n_actions))
    return AgentState(
        base=np.zeros(size), trace=np.zeros(size), trace_g=np.zeros(size),
        live=np.zeros(size, dtype=np.int64), slot=np.full(size, -1, dtype=np.int64), n_live=np.zeros(1, np.int64),
        g=np.zeros(1), scale=np.ones(1), unscale=np.ones(1),
        cur_idx=np.zeros(max_active, dtype=np.int64), cur_sgn=np.zeros(max_active),
        n_entries=np.zeros(1, np.int64), n_active=np.ones(1, np.int64), action=np.zeros(1, np.int64),
        q_current=np.zeros(1), learning=np.array([alpha > 0]), diverged=np.zeros(1, np.bool_),
        method=int(hasher.code), m=int(hasher.m), shared=shared, n_actions=int(n_actions), replacing=bool(replacing),
        alpha=float(alpha), gamma=float(gamma), decay=float(gamma) * float(lambda_), epsilon=float(epsilon),
        trace_threshold=float(trace_threshold), divergence_limit=float(divergence_limit),
    )


def weights(agent: AgentState) -> np.ndarray:
    """theta, materialised: base + trace * g - trace_g (a new array)."""
    return agent.base + agent.trace * agent.g[0] - agent.trace_g


def tabulate(hasher: Hasher, n_keys: int) -> Hashing:
    """The ``Hashing`` the kernels take: the parameters, and h and xi of keys 0..n_keys-1.

    A trial's hash function is fixed, so for a small feature space (tile coding: 810 keys on Mountain
    Car, 62,208 on Acrobot) each key is hashed once here rather than at every step.  ``n_keys=0``
    leaves the tables empty and the kernels hash on the fly (e.g. Atari's 569,856,000 features).
    """
    keys = np.arange(n_keys, dtype=np.int64)
    return Hashing(hasher.params, hasher.buckets(keys), hasher.signs(keys).astype(np.float64))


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
    :param trace_threshold: 0 (default) for exact traces; > 0 drops traces below it (an approximation).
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
        trace_threshold: float = 0.0,
        n_state_features: int | None = None,
    ) -> None:
        self.hasher = hasher
        self.n_actions = int(n_actions)
        n_keys = None if n_state_features is None else n_state_features * (n_actions if layout == "shared" else 1)
        self.hsh = tabulate(hasher, n_keys if n_keys is not None and n_keys <= TABULATE_LIMIT else 0)
        self.state = make_agent_state(
            n_actions, hasher, layout=layout, alpha=alpha, gamma=gamma, lambda_=lambda_, epsilon=epsilon,
            replacing=replacing, trace_threshold=trace_threshold, max_active=max_active,
        )
        self.rng = np.array([seed], dtype=np.uint64)
        self.idx = np.zeros((n_actions, max_active), dtype=np.int64)
        self.sgn = np.zeros((n_actions, max_active), dtype=np.float64)
        self.q = np.zeros(n_actions, dtype=np.float64)

    @property
    def theta(self) -> np.ndarray:
        """The weights (a materialised copy): m * n_actions weights (per_action) or m (shared)."""
        return weights(self.state)

    @property
    def diverged(self) -> bool:
        return bool(self.state.diverged[0])

    def set_learning(self, on: bool) -> None:
        """Evaluation mode is ``set_learning(False)``: alpha = 0, epsilon unchanged."""
        self.state.learning[0] = on and self.state.alpha > 0 and not self.diverged

    def begin_episode(self, ids: np.ndarray) -> int:
        ids = np.ascontiguousarray(ids, dtype=np.int64)
        return int(begin_episode(self.state, self.hsh, ids, ids.shape[0], self.idx, self.sgn, self.q, self.rng))

    def step(self, reward: float, ids: np.ndarray) -> int:
        ids = np.ascontiguousarray(ids, dtype=np.int64)
        return int(step(self.state, self.hsh, float(reward), ids, ids.shape[0], self.idx, self.sgn, self.q, self.rng))

    def end_episode(self, reward: float) -> None:
        end_episode(self.state, float(reward))

    @property
    def live_traces(self) -> int:
        """How many buckets currently hold a non-zero eligibility trace."""
        return int(self.state.n_live[0])

    def q_values(self, ids: np.ndarray) -> np.ndarray:
        """Q(s, .) for state-feature ids, without acting or learning."""
        ids = np.ascontiguousarray(ids, dtype=np.int64)
        k = ids.shape[0]
        idx = np.zeros((self.n_actions, k), dtype=np.int64)
        sgn = np.zeros((self.n_actions, k), dtype=np.float64)
        hash_features(self.state, self.hsh, ids, k, idx, sgn)
        return np.array([q_value(self.state, idx[a], sgn[a], k) for a in range(self.n_actions)])
