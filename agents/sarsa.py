"""Linear SARSA(lambda) over hashed sparse binary features: eq. (2), and eq. (5) for tug-of-war.

The update lives here once, as small numba kernels that the compiled episode loops
(``trials.loops``), the Python-facing ``SarsaAgent``, the Atari agent and the Fig. 1 replay all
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

Names: one verb per operation, and two tiers
---------------------------------------------
The kernels (numba functions of an ``AgentState``, ``agent``) are the learner, one per operation:
``hash_features`` (phi~(s, a) of every action), ``q_value`` (Q(s, a) of one action), ``choose`` (Q(s, .)
of every action, then the epsilon-greedy action), ``update`` (e <- c e + phi~, theta += step e), ``learn``
(the TD step along the current phi~(s_t, a_t), after which s_{t+1}, a_{t+1} is current), ``set_current``,
``clear_traces``, ``clear_other_actions`` (replacing traces), and an episode's three, ``begin_episode``,
``step`` and ``end_episode``.  Python calls them as they are; the compiled loops (``trials.loops``, the
Atari step) inline them.  ``SarsaAgent`` is the second tier: its ``begin_episode``, ``step``,
``end_episode`` and ``q_values`` are those kernels over its own buffers.  A leading underscore marks a
helper that only the kernels call.
"""

from __future__ import annotations

from typing import NamedTuple

import numba as nb
import numpy as np

from agents.table import TABULATE_LIMIT, table_size, tabulated_keys
from features.hashing import Hasher, bucket, sign

__all__ = [
    "AgentState",
    "AgentSettings",
    "STATUS",
    "HashTables",
    "SarsaAgent",
    "DIVERGENCE_LIMIT",
    "ORIGIN_SPAN",
    "TABULATE_LIMIT",
    "make_agent_state",
    "tabulate",
    "weights",
    "hash_features",
    "block",
    "q_value",
    "choose",
    "epsilon_greedy",
    "update",
    "learn",
    "set_current",
    "clear_traces",
    "clear_other_actions",
    "begin_episode",
    "step",
    "end_episode",
]

DIVERGENCE_LIMIT = 1e9
ORIGIN_SPAN = float(1 << 12)
"""The origin of the deferred update moves once c^-(t - origin) exceeds this (2^12: every 79 steps at c = 0.9).
The cancellation error in ``P_i G - R_i`` scales with it (about 2^12 * 2^-53 of the weights per move)."""


class AgentSettings(NamedTuple):
    """An agent's fixed settings (scalars only, so that numba passes them for free)."""

    method: int  # features.hashing code
    m: int
    shared: bool  # layout "shared" (one table of m) rather than "per_action"
    n_actions: int
    replacing: bool
    alpha: float
    gamma: float
    decay: float  # c = gamma * lambda
    epsilon: float
    trace_threshold: float  # 0: exact traces; > 0: the opt-in cut-off
    divergence_limit: float
    action_bias: bool = False  # the ablation: one unhashed weight per action, always active (``block``)


STATUS = np.dtype(
    [
        ("g", np.float64),  # G(t) since the origin
        ("scale", np.float64),  # c^-(t - origin), the weight a feature added now gets in P
        ("unscale", np.float64),  # 1 / scale
        ("n_live", np.int64),  # entries of ``live``
        ("n_entries", np.int64),  # entries of cur_idx / cur_sgn in use
        ("n_active", np.int64),  # k, active features of phi(s_t), which alpha is divided by
        ("action", np.int64),  # a_t
        ("q_current", np.float64),  # Q(s_t, a_t) under the current weights
        ("learning", np.bool_),  # alpha > 0, not diverged, not evaluating
        ("diverged", np.bool_),
        ("q_low", np.float64),  # the least Q(s, a) of any action at any state met while learning
        ("q_high", np.float64),  # the greatest
    ]
)
"""The agent's mutable scalars, as the fields of a one-element record array: a numba record is a
plain pointer, mutable by name, and costs nothing to pass."""


class AgentState(NamedTuple):
    """Everything a SARSA(lambda) agent carries between steps.

    theta_i = base_i + trace_i * status.g - trace_g_i over the table of ``size`` = m * n_actions
    (per_action) or m (shared) weights.
    """

    base: np.ndarray  # float64[size]
    trace: np.ndarray  # float64[size]: P_i; the explicit trace under a threshold
    trace_g: np.ndarray  # float64[size]: R_i
    live: np.ndarray  # int64[size]: the buckets whose trace is non-zero, densely
    slot: np.ndarray  # int64[size]: a bucket's position in ``live``, -1 if not live
    cur_idx: np.ndarray  # int64[max_active]: phi~(s_t, a_t), which the next update runs along
    cur_sgn: np.ndarray  # float64[max_active]
    status: np.ndarray  # STATUS[1]
    settings: AgentSettings


class HashTables(NamedTuple):
    """The hash function as the kernels take it: its parameters, and h and xi tabulated (or empty).

    Three names, three things: ``features.hashing.Hasher`` is the hash function (h and xi of one seed),
    this is its arrays for the kernels, and ``hashing`` (a ``TrialConfig`` setting) names the method."""

    params: np.ndarray  # uint64[6]
    buckets: np.ndarray  # int64[n_keys], h of every key, or empty
    signs: np.ndarray  # float64[n_keys], xi of every key, or empty


# How the kernels are written.  Every kernel takes the whole ``AgentState`` (``agent``) and reads its
# fields by name.  numba counts references to every array it takes out of a tuple, and its IR-level
# inlining (``inline="always"``) turns each argument of each inlined kernel into a new variable; in a
# loop that bookkeeping cost more than the arithmetic (measured: 1.6 us of a 2 us step).  So a hot loop
# borrows the state once (``agents.borrow.borrow_all``: every array with a null owner) and passes the
# borrowed state on; the reference counting then folds away, and a state array added to ``AgentState``
# reaches every kernel with no other edit.  Called from Python, the same kernels take an owned state.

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
def _bucket_sign(tabulated, settings, tables, key):
    """h(key) and xi(key): from the tables when the feature space was tabulated, else computed."""
    if tabulated:
        return tables.buckets[key], tables.signs[key]
    return bucket(settings.method, tables.params, settings.m, key), sign(settings.method, tables.params, key)


@nb.njit(cache=True, inline="always")
def _fill(tabulated, settings, tables, ids, k, stride, idx, sgn):
    n_actions = settings.n_actions
    if not settings.shared:
        for j in range(k):
            h, x = _bucket_sign(tabulated, settings, tables, ids[j])
            idx[j] = h * n_actions
            sgn[j] = x
        # then action by action: contiguous runs, which the compiler vectorises
        for a in range(1, n_actions):
            for j in range(k):
                idx[a * stride + j] = idx[j] + a
                sgn[a * stride + j] = sgn[j]
    else:
        for a in range(n_actions):
            for j in range(k):
                idx[a * stride + j], sgn[a * stride + j] = _bucket_sign(
                    tabulated, settings, tables, ids[j] * n_actions + a
                )
    if stride > k:
        # The action-bias ablation: one more entry per action, the unhashed, unsigned weight past the table.
        table = settings.m if settings.shared else settings.m * n_actions
        for a in range(n_actions):
            idx[a * stride + k] = table + a
            sgn[a * stride + k] = 1.0


@nb.njit(cache=True, inline="always")
def block(settings, k):
    """Entries of phi~(s, a) for k active state features: k, plus the action's bias weight under the ablation."""
    return k + 1 if settings.action_bias else k


@nb.njit(cache=True, inline="always")
def hash_features(settings, tables, ids, k, idx, sgn):
    """Hashed features of every action for the k active state-feature ids: fills idx/sgn[a * n + j].

    Eq. (3)/(4): component i of phi~(s, a) is the sum of sgn[a * n + j] over j < n with idx[a * n + j] = i,
    where n = ``block(settings, k)`` (k, or k + 1 under the action-bias ablation, whose last entry is the
    action's own unhashed weight).  The arrays are flat, and every consumer takes an offset (a * n), because a
    row view ``idx[a]`` is a new array whose reference count numba maintains at every step.  Non-empty
    ``tables.buckets``/``tables.signs`` hold h and xi of every key of a small feature space, computed once per
    trial (``tabulate``).
    """
    # The table test is taken once, outside the loops (a constant inside each inlined copy): tested per
    # key, the mere presence of the computed hash in the loop made a per_action step 1.6-1.8x slower.
    stride = block(settings, k)
    if tables.buckets.shape[0] > 0:
        _fill(True, settings, tables, ids, k, stride, idx, sgn)
    else:
        _fill(False, settings, tables, ids, k, stride, idx, sgn)


@nb.njit(cache=True, inline="always")
def _q_sum(base, trace, trace_g, g, idx, sgn, off, n):
    """theta . phi~ over the n entries of (idx, sgn) from ``off``, with theta = base + trace * g - trace_g."""
    q = 0.0
    for j in range(off, off + n):
        i = idx[j]
        q += sgn[j] * (base[i] + trace[i] * g - trace_g[i])
    return q


@nb.njit(cache=True, inline="always")
def _q_base_sum(base, idx, sgn, off, n):
    """``_q_sum`` when theta = base: the same sum in the same order, reading one array instead of three."""
    q = 0.0
    for j in range(off, off + n):
        q += sgn[j] * base[idx[j]]
    return q


@nb.njit(cache=True, inline="always")
def q_value(agent, idx, sgn, off, n):
    """Q(s, a) = theta . phi~(s, a), summed in order over the n entries of (idx, sgn) from ``off``."""
    if agent.settings.decay == 0.0:
        # SARSA(0) keeps no trace (``update``): both trace arrays stay 0 and so does g, and theta_i = base_i + 0 * 0 - 0
        # is base_i bit for bit (a -0.0 weight may become +0.0, which adds nothing to a sum that starts at +0.0).
        # On Atari those two arrays are each as large as base (2.9 MB at m = 20,000), read cold at every step.
        return _q_base_sum(agent.base, idx, sgn, off, n)
    return _q_sum(agent.base, agent.trace, agent.trace_g, agent.status[0].g, idx, sgn, off, n)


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
def choose(agent, idx, sgn, k, rng, q):
    """Q(s, .) of the hashed features idx/sgn[a * k + j] into q, then the epsilon-greedy action."""
    base, trace, trace_g = agent.base, agent.trace, agent.trace_g
    g = agent.status[0].g
    n_actions = agent.settings.n_actions
    a = 0
    # Three actions at a time: each sum keeps its own order (so the same bits as q_value), and the three
    # independent chains of additions overlap instead of waiting on one another.
    while a + 3 <= n_actions:
        q0, q1, q2 = 0.0, 0.0, 0.0
        o0, o1, o2 = a * k, (a + 1) * k, (a + 2) * k
        for j in range(k):
            i0, i1, i2 = idx[o0 + j], idx[o1 + j], idx[o2 + j]
            q0 += sgn[o0 + j] * (base[i0] + trace[i0] * g - trace_g[i0])
            q1 += sgn[o1 + j] * (base[i1] + trace[i1] * g - trace_g[i1])
            q2 += sgn[o2 + j] * (base[i2] + trace[i2] * g - trace_g[i2])
        q[a], q[a + 1], q[a + 2] = q0, q1, q2
        a += 3
    while a < n_actions:
        q[a] = _q_sum(base, trace, trace_g, g, idx, sgn, a * k, k)
        a += 1
    return epsilon_greedy(q, n_actions, agent.settings.epsilon, rng)


@nb.njit(cache=True, inline="always")
def _drop(live, slot, p, n):
    """Remove entry p of the n live buckets (swap-remove keeps the list dense); returns n - 1."""
    n -= 1
    slot[live[p]] = -1
    if p < n:
        live[p] = live[n]
        slot[live[p]] = p
    return n


@nb.njit(cache=True)
def _move_origin(agent):
    """Materialise every live bucket and restart the clock; each trace carries over as c * e_i(t - 1)."""
    base, trace, trace_g, live, slot = agent.base, agent.trace, agent.trace_g, agent.live, agent.slot
    status = agent.status[0]
    g = status.g
    unscale = status.unscale
    n = status.n_live
    p = 0
    while p < n:
        i = live[p]
        base[i] += trace[i] * g - trace_g[i]
        trace_g[i] = 0.0
        carried = trace[i] * unscale
        trace[i] = carried
        if carried == 0.0:  # underflowed (or cancelled) to exactly zero: no longer a trace
            n = _drop(live, slot, p, n)
        else:
            p += 1
    status.n_live = n
    status.g = 0.0
    status.scale = 1.0
    status.unscale = 1.0


@nb.njit(cache=True)
def clear_traces(agent):
    """Episode end: materialise every live bucket and clear all traces (e = 0)."""
    base, trace, trace_g, live, slot = agent.base, agent.trace, agent.trace_g, agent.live, agent.slot
    status = agent.status[0]
    g = status.g
    for p in range(status.n_live):
        i = live[p]
        base[i] += trace[i] * g - trace_g[i]
        trace_g[i] = 0.0
        trace[i] = 0.0
        slot[i] = -1
    status.n_live = 0
    status.g = 0.0
    status.scale = 1.0
    status.unscale = 1.0


@nb.njit(cache=True, inline="always")
def _materialise(base, trace, trace_g, g, i):
    """Fold bucket i's trace into its weight (theta_i = base_i + P_i g - R_i is kept) and set its trace to 0.

    No test for a zero trace: adding 0 * g - 0 (a zero) leaves every finite base_i as it is, and the branch
    cost more than the arithmetic (replacing traces run 9 to 38% faster without it; the reference trials,
    replacing ones included, are bit-identical).
    """
    base[i] += trace[i] * g - trace_g[i]
    trace_g[i] = 0.0
    trace[i] = 0.0


@nb.njit(cache=True, inline="always")
def _update_deferred(agent, idx, sgn, off, n, step_size):
    """e <- c e + phi~, theta <- theta + step_size e, as the deferred identity (module docstring)."""
    base, trace, trace_g, live, slot = agent.base, agent.trace, agent.trace_g, agent.live, agent.slot
    status = agent.status[0]
    if status.scale > ORIGIN_SPAN:
        _move_origin(agent)
    g = status.g
    scale = status.scale
    if agent.settings.replacing:
        # e_i <- phi~_i on the buckets phi~ touches: fold their past into base and restart their sums.
        for j in range(off, off + n):
            _materialise(base, trace, trace_g, g, idx[j])
    n_live = status.n_live  # a local, not the record field: stores to live/slot would force it to be reloaded
    for j in range(off, off + n):
        i = idx[j]
        if slot[i] < 0:
            live[n_live] = i
            slot[i] = n_live
            n_live += 1
        x = sgn[j] * scale
        trace[i] += x
        trace_g[i] += x * g
    status.n_live = n_live
    status.g = g + step_size * status.unscale
    status.scale = scale / agent.settings.decay
    status.unscale *= agent.settings.decay


@nb.njit(cache=True)
def _update_threshold(agent, idx, sgn, off, n, step_size):
    """The opt-in cut-off of earlier versions: explicit traces (in ``trace``), those below the threshold dropped."""
    base, trace, live, slot = agent.base, agent.trace, agent.live, agent.slot
    status = agent.status[0]
    decay = agent.settings.decay
    threshold = agent.settings.trace_threshold
    n_live = status.n_live
    p = 0
    while p < n_live:
        i = live[p]
        x = trace[i] * decay
        if abs(x) < threshold:
            trace[i] = 0.0
            n_live = _drop(live, slot, p, n_live)
        else:
            trace[i] = x
            base[i] += step_size * x
            p += 1
    for j in range(off, off + n):
        i = idx[j]
        if slot[i] < 0:
            live[n_live] = i
            slot[i] = n_live
            n_live += 1
            trace[i] = 0.0
        elif agent.settings.replacing:
            # undo the decayed value applied above: the trace becomes phi~_i exactly
            base[i] -= step_size * trace[i]
            trace[i] = 0.0
    status.n_live = n_live
    for j in range(off, off + n):
        i = idx[j]
        trace[i] += sgn[j]
        base[i] += step_size * sgn[j]


@nb.njit(cache=True, inline="always")
def update(agent, idx, sgn, off, n, step_size):
    """One eq. (2)/(5) update along phi~ = (idx, sgn)[off:off + n]: e <- c e + phi~, then theta += step_size e.

    ``step_size`` is (alpha / k) * delta.  Replacing traces set e_i = phi~_i on the buckets phi~ touches.
    """
    settings = agent.settings
    if settings.decay == 0.0:
        # SARSA(0): e = phi~ exactly, replacing or not, so no trace is kept.
        base = agent.base
        for j in range(off, off + n):
            base[idx[j]] += step_size * sgn[j]
    elif settings.trace_threshold > 0.0:
        _update_threshold(agent, idx, sgn, off, n, step_size)
    else:
        _update_deferred(agent, idx, sgn, off, n, step_size)


@nb.njit(cache=True, inline="always")
def _check_divergence(status, settings, q, delta):
    limit = settings.divergence_limit
    if not (abs(q) <= limit and abs(delta) <= limit):  # also true for NaN
        status.diverged = True
        status.learning = False


@nb.njit(cache=True, inline="always")
def set_current(agent, idx, sgn, off, n, k, a, qa):
    """phi~(s_t, a_t) = (idx, sgn)[off:off + n] with k active features, a_t = a and Q(s_t, a_t) = qa."""
    cur_idx, cur_sgn = agent.cur_idx, agent.cur_sgn
    for j in range(n):
        cur_idx[j] = idx[off + j]
        cur_sgn[j] = sgn[off + j]
    status = agent.status[0]
    status.n_entries = n
    status.n_active = k
    status.action = a
    status.q_current = qa


@nb.njit(cache=True, inline="always")
def clear_other_actions(agent, idx, n, a):
    """Replacing traces, Sutton's rule: e_i = 0 on every bucket that phi~(s_t, a') touches, for a' != a_t.

    Called when s_t becomes current, before the update along phi~(s_t, a_t): the traces are then e_{t-1},
    whose part on these buckets the next update would decay and use, so zeroing them now is the dense
    rule's "clear, then replace".  A bucket that phi~(s_t, a_t) touches too is replaced right after.
    Materialising (base += P g - R) keeps theta_i; the bucket stays in ``live`` with a zero trace.
    """
    base, trace, trace_g = agent.base, agent.trace, agent.trace_g
    g = agent.status[0].g
    for other in range(agent.settings.n_actions):
        if other == a:
            continue
        for j in range(other * n, other * n + n):
            _materialise(base, trace, trace_g, g, idx[j])


@nb.njit(cache=True, inline="always")
def _track_range(status, q, n_actions):
    """Widen [q_low, q_high] to Q(s, .) of a state met while learning (the range reading of divergence)."""
    for a in range(n_actions):
        x = q[a]
        if x < status.q_low:
            status.q_low = x
        if x > status.q_high:
            status.q_high = x


@nb.njit(cache=True, inline="always")
def learn(agent, reward, idx, sgn, off, n, k, a, qa):
    """The TD step of every agent: r_t observed and a_{t+1} chosen at the non-terminal s_{t+1}.

    (idx, sgn)[off:off + n] is phi~(s_{t+1}, a_{t+1}) with k active features and qa = Q(s_{t+1}, a_{t+1}) under
    theta_t.  Learns along phi~(s_t, a_t), then makes s_{t+1}, a_{t+1} current; returns Q(s_{t+1}, a_{t+1})
    under the weights now in force.
    """
    status, settings = agent.status[0], agent.settings
    if status.learning:
        delta = reward + settings.gamma * qa - status.q_current
        update(agent, agent.cur_idx, agent.cur_sgn, 0, status.n_entries, settings.alpha / status.n_active * delta)
        # Q(s', a') moved with theta; eq. (2) takes the next delta with theta_{t+1}.
        qa = q_value(agent, idx, sgn, off, n)
        _check_divergence(status, settings, qa, delta)
    set_current(agent, idx, sgn, off, n, k, a, qa)
    return qa


@nb.njit(cache=True, inline="always")
def end_episode(agent, reward):
    """Observe the final reward at a terminal state (delta = r - Q(s, a)), then clear the traces."""
    status, settings = agent.status[0], agent.settings
    if status.learning:
        delta = reward - status.q_current
        update(agent, agent.cur_idx, agent.cur_sgn, 0, status.n_entries, settings.alpha / status.n_active * delta)
        _check_divergence(status, settings, q_value(agent, agent.cur_idx, agent.cur_sgn, 0, status.n_entries), delta)
    clear_traces(agent)


@nb.njit(cache=True, inline="always")
def _observe(agent, tables, ids, k, idx, sgn, q, rng):
    """A state met: hash its features for every action, Q(s, .) and the epsilon-greedy action, and, while
    learning, widen the range of Q met; returns (a, n), n being the entries of phi~(s, a)."""
    settings = agent.settings
    hash_features(settings, tables, ids, k, idx, sgn)
    n = block(settings, k)
    a = choose(agent, idx, sgn, n, rng, q)
    status = agent.status[0]
    if status.learning:
        _track_range(status, q, settings.n_actions)
    return a, n


@nb.njit(cache=True, inline="always")
def begin_episode(agent, tables, ids, k, idx, sgn, q, rng):
    """Start an episode at state features ``ids[:k]``: clear traces, pick a_0; returns a_0."""
    clear_traces(agent)  # a cut (not terminal) episode leaves traces behind
    a, n = _observe(agent, tables, ids, k, idx, sgn, q, rng)
    set_current(agent, idx, sgn, a * n, n, k, a, q[a])
    return a


@nb.njit(cache=True, inline="always")
def step(agent, tables, reward, ids, k, idx, sgn, q, rng):
    """Observe r_t and the non-terminal s_{t+1} (features ``ids[:k]``): choose a_{t+1}, learn; returns it."""
    a, n = _observe(agent, tables, ids, k, idx, sgn, q, rng)
    q[a] = learn(agent, reward, idx, sgn, a * n, n, k, a, q[a])
    settings = agent.settings
    if settings.replacing and settings.decay > 0.0 and agent.status[0].learning:
        # after the update along phi~(s_t, a_t): s_{t+1} is current now, and its other actions' traces go
        clear_other_actions(agent, idx, n, a)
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
    action_bias: bool = False,
) -> AgentState:
    """A fresh ``AgentState``: zero weights, no traces; ``max_active`` bounds the active state features.

    ``action_bias`` is the ablation of one unhashed, unsigned weight per action, always active: the
    table then has ``n_actions`` more weights, after the hashed ones, and phi~(s, a) one more entry.
    """
    if not np.isfinite(divergence_limit) or divergence_limit <= 0:
        # The kernels rely on learning stopping before any value is infinite (``_materialise`` adds 0 * g).
        raise ValueError(f"divergence_limit must be a positive finite number, not {divergence_limit!r}")
    size = table_size(hasher.m, n_actions, layout, action_bias)  # refuses a layout not in agents.table.LAYOUTS
    shared = layout == "shared"
    max_active += 1 if action_bias else 0
    status = np.zeros(1, dtype=STATUS)
    status[0]["scale"] = status[0]["unscale"] = 1.0
    status[0]["n_active"] = 1
    status[0]["learning"] = alpha > 0
    status[0]["q_low"] = np.inf
    status[0]["q_high"] = -np.inf
    settings = AgentSettings(
        method=int(hasher.code),
        m=int(hasher.m),
        shared=shared,
        n_actions=int(n_actions),
        replacing=bool(replacing),
        alpha=float(alpha),
        gamma=float(gamma),
        decay=float(gamma) * float(lambda_),
        epsilon=float(epsilon),
        trace_threshold=float(trace_threshold),
        divergence_limit=float(divergence_limit),
        action_bias=bool(action_bias),
    )
    return AgentState(
        base=np.zeros(size),
        trace=np.zeros(size),
        trace_g=np.zeros(size),
        live=np.zeros(size, dtype=np.int64),
        slot=np.full(size, -1, dtype=np.int64),
        cur_idx=np.zeros(max_active, dtype=np.int64),
        cur_sgn=np.zeros(max_active),
        status=status,
        settings=settings,
    )


def weights(agent: AgentState) -> np.ndarray:
    """theta, materialised: base + trace * g - trace_g (a new array)."""
    return agent.base + agent.trace * agent.status[0]["g"] - agent.trace_g


def tabulate(hasher: Hasher, n_keys: int) -> HashTables:
    """The ``HashTables`` the kernels take: the parameters, and h and xi of keys 0..n_keys-1.

    A trial's hash function is fixed, so for a small feature space (tile coding: 810 keys on Mountain
    Car, 62,208 on Acrobot) each key is hashed once here rather than at every step.  ``n_keys=0``
    leaves the tables empty and the kernels hash on the fly (e.g. Atari's 569,856,000 features).
    """
    keys = np.arange(n_keys, dtype=np.int64)
    return HashTables(hasher.params, hasher.buckets(keys), hasher.signs(keys).astype(np.float64))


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
    :param action_bias: the labelled ablation: one unhashed, unsigned weight per action, always active.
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
        action_bias: bool = False,
        n_state_features: int | None = None,
    ) -> None:
        self.hasher = hasher
        self.n_actions = int(n_actions)
        self.tables = tabulate(hasher, tabulated_keys(n_state_features, n_actions, layout))
        self.state = make_agent_state(
            n_actions,
            hasher,
            layout=layout,
            alpha=alpha,
            gamma=gamma,
            lambda_=lambda_,
            epsilon=epsilon,
            replacing=replacing,
            trace_threshold=trace_threshold,
            max_active=max_active,
            action_bias=action_bias,
        )
        self.rng = np.array([seed], dtype=np.uint64)
        entries = self.state.cur_idx.shape[0]  # phi~(s, a) at most, the bias entry included
        self.idx = np.zeros(n_actions * entries, dtype=np.int64)
        self.sgn = np.zeros(n_actions * entries, dtype=np.float64)
        self.q = np.zeros(n_actions, dtype=np.float64)

    @property
    def theta(self) -> np.ndarray:
        """The weights (a materialised copy): m * n_actions weights (per_action) or m (shared)."""
        return weights(self.state)

    @property
    def diverged(self) -> bool:
        return bool(self.state.status[0]["diverged"])

    def set_learning(self, on: bool) -> None:
        """Evaluation mode is ``set_learning(False)``: alpha = 0, epsilon unchanged."""
        self.state.status[0]["learning"] = on and self.state.settings.alpha > 0 and not self.diverged

    def begin_episode(self, ids: np.ndarray) -> int:
        ids = np.ascontiguousarray(ids, dtype=np.int64)
        return int(begin_episode(self.state, self.tables, ids, ids.shape[0], self.idx, self.sgn, self.q, self.rng))

    def step(self, reward: float, ids: np.ndarray) -> int:
        ids = np.ascontiguousarray(ids, dtype=np.int64)
        return int(
            step(self.state, self.tables, float(reward), ids, ids.shape[0], self.idx, self.sgn, self.q, self.rng)
        )

    def end_episode(self, reward: float) -> None:
        end_episode(self.state, float(reward))

    @property
    def live_traces(self) -> int:
        """How many buckets currently hold a non-zero eligibility trace."""
        return int(self.state.status[0]["n_live"])

    def q_values(self, ids: np.ndarray) -> np.ndarray:
        """Q(s, .) for state-feature ids, without acting or learning."""
        ids = np.ascontiguousarray(ids, dtype=np.int64)
        k = ids.shape[0]
        n = block(self.state.settings, k)  # k, or k + 1 under the action-bias ablation
        idx = np.zeros(self.n_actions * n, dtype=np.int64)
        sgn = np.zeros(self.n_actions * n, dtype=np.float64)
        hash_features(self.state.settings, self.tables, ids, k, idx, sgn)
        return np.array([q_value(self.state, idx, sgn, a * n, n) for a in range(self.n_actions)])

    @property
    def q_range(self) -> tuple[float, float]:
        """(least, greatest) Q(s, a) over every action of every state met while learning; (inf, -inf) if none."""
        v = self.state.status[0]
        return float(v["q_low"]), float(v["q_high"])
