"""The Atari learner (Sec. 4.2.2): hashed SARSA(lambda) over colour-pattern features, one compiled call a step.

The environment side (the ALE and its protocols, the avatar) is in ``envs.ale`` and ``envs.avatar``,
the trial protocol in ``trials.atari``.  Each agent step is one compiled call (``atari_step``) that
updates the per-tile feature cache (``features.atari.update_tiles``), hashes the active features,
computes Q for all 18 actions, picks an epsilon-greedy action and applies the TD step that every
agent shares (``agents.sarsa.learn``).

Hashing is cached: a tile's absolute features are rehashed only when its pixels change, and its
relative features are taken, code by code, from the tile that had the same offset to the avatar
last step, and rehashed only where that tile's code differs (``hashed_state``).  Under SARSA(0),
Q over the 18 actions reads the base weights alone.  Both are bit-identical to the plain kernels
kept beside them (``hashed_state_reference``, ``_q_per_action``), which the tests and
``benchmarks.atari_reference`` check.

Layouts: ``per_action`` (default) keeps one table of m weights per action, bucket-major, so one
hash per feature serves all 18 actions and Q(s, .) reads contiguous rows.  ``shared`` folds the action
into the key (``id * 18 + a``) and so hashes every feature 18 times per step, with no cache; it
exists for memory-matched comparisons and costs several milliseconds a step.

Step size: alpha is divided by k, the number of active features of phi(s_t) (5,000 to 20,000 here),
as it is divided by the number of tilings on Mountain Car and Acrobot.  This is what makes the
paper's values work.  Under tug-of-war hashing ||phi~||^2 = k + sum_{j != l} xi_j xi_l [h(j) = h(l)]
equals k only in expectation: at k = 10^4 and m = 1,000 its ratio to k spans 0.85-1.14
(``benchmarks/norm_spread.py``), so alpha / k moves Q(s, a) by alpha * delta to within about 15%,
whatever the screen.  Under standard hashing ||phi^||^2 is never below k and has mean
k (1 + (k - 1) / m) (11.0 k at k = 10^4, m = 1,000), and the same alpha takes a step that many times
larger.  That is why the paper needs alpha = 0.01,
0.05 and 0.2 at m = 1,000, 5,000 and 20,000: the effective steps come to about 0.11, 0.15 and 0.3
at k = 10,000, all below tug-of-war's 0.5.
"""

from __future__ import annotations

from typing import NamedTuple

import numba as nb
import numpy as np

from agents.borrow import borrow_all
from agents.sarsa import (
    AgentState,
    clear_traces,
    end_episode,
    epsilon_greedy,
    learn,
    make_agent_state,
    set_current,
)
from features import atari as fa
from features.hashing import Hasher, bucket, sign

__all__ = [
    "AtariAgent",
    "AtariBuffers",
    "TileHashes",
    "atari_step",
    "hashed_state",
    "hashed_state_reference",
    "reference_cache",
    "tile_hashes",
]


@nb.njit(cache=True, inline="always")
def _accumulate(h, xi, pos, out_b, out_w, n):
    """Add sign xi at bucket h to the aggregated vector (out_b, out_w)[:n]; returns the new n."""
    p = pos[h]
    if p < 0:
        pos[h] = n
        out_b[n] = h
        out_w[n] = xi
        return n + 1
    out_w[p] += xi
    return n


@nb.njit(cache=True)
def hashed_state_reference(screen, av_row, av_col, ext, cache, method, params, m, pos, out_b, out_w):
    """The plain form of ``hashed_state``, with a per-tile cache (``reference_cache``); the same output.

    The fast form gives bit-identical (k, n, out_b[:n], out_w[:n]) in the same order (tested), which is
    what keeps every Q(s, a) sum, and so every trial, bit-identical.  This form reads the hashes of
    each tile from a row of [1680, 122] arrays, a page or more apart, which cost about 3 times the
    aggregation itself.  ``cache`` is (abs_b, abs_s, rel_b, rel_s, rel_at): the hashed absolute and
    relative codes of each tile, and the avatar tile each tile's relative hashes were computed for
    (-1: stale).
    """
    prev, codes, counts, dirty, scratch = ext
    abs_b, abs_s, rel_b, rel_s, rel_at = cache
    fa.update_tiles(screen, prev, codes, counts, dirty, scratch)
    k = 0
    n = 0
    for t in range(fa.N_TILES):
        if dirty[t]:
            base = np.int64(t) * fa.LOCAL_SIZE
            for i in range(counts[t]):
                key = base + codes[t, i]
                abs_b[t, i] = bucket(method, params, m, key)
                abs_s[t, i] = sign(method, params, key)
            rel_at[t] = -1
        for i in range(counts[t]):
            n = _accumulate(abs_b[t, i], abs_s[t, i], pos, out_b, out_w, n)
        k += counts[t]
    if av_row >= 0:
        atr, atc = fa.avatar_tile(av_row, av_col)
        at = atr * fa.GRID_COLS + atc
        for t in range(fa.N_TILES):
            if rel_at[t] != at:
                base = fa.relative_block(t, atr, atc) * fa.LOCAL_SIZE
                for i in range(counts[t]):
                    key = base + codes[t, i]
                    rel_b[t, i] = bucket(method, params, m, key)
                    rel_s[t, i] = sign(method, params, key)
                rel_at[t] = at
            for i in range(counts[t]):
                n = _accumulate(rel_b[t, i], rel_s[t, i], pos, out_b, out_w, n)
            k += counts[t]
    for i in range(n):
        pos[out_b[i]] = -1
    return k, n


def reference_cache() -> tuple:
    """A fresh per-tile cache for ``hashed_state_reference``."""
    shape = (fa.N_TILES, fa.MAX_CODES_PER_TILE)
    return (
        np.zeros(shape, np.int64),
        np.zeros(shape),
        np.zeros(shape, np.int64),
        np.zeros(shape),
        np.full(fa.N_TILES, -1, np.int64),
    )


_SIGN_BIT = np.int32(1)


@nb.njit(cache=True, inline="always")
def _packed(method, params, m, key):
    """h(key) and xi(key) in one int32: 2 h + [xi < 0] (m < 2^30)."""
    return np.int32(2 * bucket(method, params, m, key) + (sign(method, params, key) < 0.0))


@nb.njit(cache=True, inline="always")
def _add_packed(hs, pos, out_b, out_w, n):
    """``_accumulate`` of a packed hash: the same bucket, and the same sign exactly (+1.0 or -1.0)."""
    return _accumulate(np.int64(hs >> _SIGN_BIT), 1.0 - 2.0 * np.float64(hs & _SIGN_BIT), pos, out_b, out_w, n)


@nb.njit(cache=True)
def hashed_state(screen, av_row, av_col, ext, cache, method, params, m, pos, out_b, out_w):
    """Update the tile cache to ``screen`` and write phi~(s) aggregated by bucket; returns (k, n).

    k is the number of active features, n the number of distinct buckets they hash to: phi~(s) is
    sum_j xi(j) e_{h(j)} = sum_i out_w[i] e_{out_b[i]} for i < n (eq. 4), so that Q and the update
    touch each bucket once.  Buckets come in the order of their first feature (absolute features
    tile by tile, then relative ones), the order every Q(s, a) is summed in.  ``ext`` is
    (prev, codes, counts, dirty, scratch) of ``features.atari``; ``cache`` is a ``TileHashes``;
    ``pos`` is an int32[m] bucket -> slot map, all -1 between calls.

    The hashes are kept as sequences in feature order, rebuilt every step from the last one: a tile
    that did not change copies its absolute hashes, and its relative ones from the tile that had its
    offset to the avatar last step, wherever the code there is the same (so an avatar moving over a
    uniform background rehashes little).  Everything else is hashed afresh.
    """
    prev, codes, counts, dirty, scratch = ext
    fa.update_tiles(screen, prev, codes, counts, dirty, scratch)
    old = cache.state[0]
    new = 1 - old
    old_code, old_hs, old_start = cache.abs_code[old], cache.abs_hs[old], cache.abs_start[old]
    abs_code, abs_hs, abs_start = cache.abs_code[new], cache.abs_hs[new], cache.abs_start[new]
    k = 0
    n = 0
    for t in range(fa.N_TILES):
        abs_start[t] = k
        if dirty[t]:
            base = np.int64(t) * fa.LOCAL_SIZE
            for i in range(counts[t]):
                code = codes[t, i]
                hs = _packed(method, params, m, base + code)
                abs_code[k] = code
                abs_hs[k] = hs
                n = _add_packed(hs, pos, out_b, out_w, n)
                k += 1
        else:
            src = old_start[t]
            for i in range(counts[t]):
                hs = old_hs[src + i]
                abs_code[k] = old_code[src + i]
                abs_hs[k] = hs
                n = _add_packed(hs, pos, out_b, out_w, n)
                k += 1
    abs_start[fa.N_TILES] = k
    last_at = cache.state[1]
    cache.state[0] = new
    cache.state[1] = -1
    if av_row >= 0:
        atr, atc = fa.avatar_tile(av_row, av_col)
        # Tile (r, c) now has the offset that tile (r - dr, c - dc) had last step.
        dr = atr - last_at // fa.GRID_COLS
        dc = atc - last_at % fa.GRID_COLS
        old_code, old_hs, old_start = cache.rel_code[old], cache.rel_hs[old], cache.rel_start[old]
        rel_code, rel_hs, rel_start = cache.rel_code[new], cache.rel_hs[new], cache.rel_start[new]
        j = 0
        for t in range(fa.N_TILES):
            rel_start[t] = j
            base = fa.relative_block(t, atr, atc) * fa.LOCAL_SIZE
            sr = t // fa.GRID_COLS - dr
            sc = t % fa.GRID_COLS - dc
            src, stop = 0, 0
            if last_at >= 0 and 0 <= sr < fa.GRID_ROWS and 0 <= sc < fa.GRID_COLS:
                src = old_start[sr * fa.GRID_COLS + sc]
                stop = old_start[sr * fa.GRID_COLS + sc + 1]
            a0 = abs_start[t]
            for i in range(counts[t]):
                code = abs_code[a0 + i]
                if src + i < stop and old_code[src + i] == code:
                    hs = old_hs[src + i]
                else:
                    hs = _packed(method, params, m, base + code)
                rel_code[j] = code
                rel_hs[j] = hs
                n = _add_packed(hs, pos, out_b, out_w, n)
                j += 1
        rel_start[fa.N_TILES] = j
        cache.state[1] = atr * fa.GRID_COLS + atc
        k += j
    for i in range(n):
        pos[out_b[i]] = -1
    return k, n


class TileHashes(NamedTuple):
    """``hashed_state``'s cache: the packed hashes (2 h + [xi < 0]) of the absolute (abs_*) and relative
    (rel_*) features in feature order, with their local codes and each tile's start, in two buffers
    (row 0 or 1: the last step's, and this step's)."""

    abs_code: np.ndarray  # int32[2, N_TILES * MAX_CODES_PER_TILE]
    abs_hs: np.ndarray  # int32[2, N_TILES * MAX_CODES_PER_TILE]
    abs_start: np.ndarray  # int32[2, N_TILES + 1]
    rel_code: np.ndarray
    rel_hs: np.ndarray
    rel_start: np.ndarray
    state: np.ndarray  # int64[2]: the buffer of the last step; the avatar tile of its relative part, or -1


def tile_hashes() -> TileHashes:
    """An empty ``TileHashes`` (every tile starts dirty, so nothing stale is read)."""
    seq, start = (2, fa.N_TILES * fa.MAX_CODES_PER_TILE), (2, fa.N_TILES + 1)
    arrays = [np.zeros(shape, np.int32) for shape in (seq, seq, start, seq, seq, start)]
    return TileHashes(*arrays, state=np.array([0, -1], np.int64))


class AtariBuffers(NamedTuple):
    """What one Atari step works in besides the agent state: the feature extractor's arrays
    (``features.atari``), the hash cache, and phi~(s) aggregated by bucket."""

    ext: tuple  # (prev, codes, counts, dirty, scratch) of features.atari.IncrementalExtractor
    cache: TileHashes
    pos: np.ndarray  # int32[m]: bucket -> slot of feat_b, all -1 between calls
    feat_b: np.ndarray  # int64[MAX_ACTIVE]: buckets, then rows of the chosen action
    feat_w: np.ndarray  # float64[MAX_ACTIVE]: the summed signs per bucket
    feat_ids: np.ndarray  # int64[MAX_ACTIVE] feature ids (shared layout), else int64[1]


@nb.njit(cache=True)
def _q_per_action(base, trace, trace_g, g, n_actions, out_b, out_w, n, q):
    """Q(s, .) of phi~(s) aggregated by bucket, theta = base + trace g - trace_g: the reference of ``_q_base``."""
    for a in range(n_actions):
        q[a] = 0.0
    for j in range(n):
        row = out_b[j] * n_actions
        w = out_w[j]
        for a in range(n_actions):
            i = row + a
            q[a] += w * (base[i] + trace[i] * g - trace_g[i])


@nb.njit(cache=True)
def _q_base(base, n_actions, out_b, out_w, n, q):
    """``_q_per_action`` when theta = base (SARSA(0): no trace, G = 0), bit for bit (base + 0 * 0 - 0 is base).

    Q(s, a) for all actions is one pass over the n rows, each action's sum in the reference's order.
    For the full 18-action set the sums are 18 locals: kept in q[], every addition was a load and a
    store, and the three weight arrays tripled the memory read (together 7 times this form's time).
    """
    if n_actions != 18:
        for a in range(n_actions):
            q[a] = 0.0
        for j in range(n):
            row = out_b[j] * n_actions
            w = out_w[j]
            for a in range(n_actions):
                q[a] += w * base[row + a]
        return
    q0 = q1 = q2 = q3 = q4 = q5 = q6 = q7 = q8 = q9 = q10 = q11 = q12 = q13 = q14 = q15 = q16 = q17 = 0.0
    for j in range(n):
        i = out_b[j] * 18
        w = out_w[j]
        q0 += w * base[i]
        q1 += w * base[i + 1]
        q2 += w * base[i + 2]
        q3 += w * base[i + 3]
        q4 += w * base[i + 4]
        q5 += w * base[i + 5]
        q6 += w * base[i + 6]
        q7 += w * base[i + 7]
        q8 += w * base[i + 8]
        q9 += w * base[i + 9]
        q10 += w * base[i + 10]
        q11 += w * base[i + 11]
        q12 += w * base[i + 12]
        q13 += w * base[i + 13]
        q14 += w * base[i + 14]
        q15 += w * base[i + 15]
        q16 += w * base[i + 16]
        q17 += w * base[i + 17]
    q[0], q[1], q[2], q[3], q[4], q[5] = q0, q1, q2, q3, q4, q5
    q[6], q[7], q[8], q[9], q[10], q[11] = q6, q7, q8, q9, q10, q11
    q[12], q[13], q[14], q[15], q[16], q[17] = q12, q13, q14, q15, q16, q17


@nb.njit(cache=True)
def _q_shared(base, trace, trace_g, g, settings, params, ids, k, q):
    for a in range(settings.n_actions):
        acc = 0.0
        for j in range(k):
            key = ids[j] * settings.n_actions + a
            i = bucket(settings.method, params, settings.m, key)
            acc += sign(settings.method, params, key) * (base[i] + trace[i] * g - trace_g[i])
        q[a] = acc


@nb.njit(cache=True)
def atari_step(agent, params, buf, first, reward, screen, av_row, av_col, q, rng):
    """Observe s_{t+1} (and r_t unless ``first``): choose a_{t+1} epsilon-greedily, learn; returns it.

    The TD step is ``agents.sarsa.learn``, the same as on every other path; phi~(s, a) is
    aggregated by bucket (n entries for k active features), and alpha is divided by k.
    """
    agent = borrow_all(agent)  # the caller holds the state for the call: no reference counting inside
    base, trace, trace_g, settings = agent.base, agent.trace, agent.trace_g, agent.settings
    g = agent.status[0].g
    n_actions = settings.n_actions
    method, m = settings.method, settings.m
    feat_b, feat_w = buf.feat_b, buf.feat_w
    if settings.shared:
        prev, codes, counts, dirty, scratch = buf.ext
        fa.update_tiles(screen, prev, codes, counts, dirty, scratch)
        k = fa.emit_ids(codes, counts, av_row, av_col, buf.feat_ids)
        n = k
        _q_shared(base, trace, trace_g, g, settings, params, buf.feat_ids, k, q)
    else:
        k, n = hashed_state(screen, av_row, av_col, buf.ext, buf.cache, method, params, m, buf.pos, feat_b, feat_w)
        if settings.decay == 0.0:
            _q_base(base, n_actions, feat_b, feat_w, n, q)
        else:
            _q_per_action(base, trace, trace_g, g, n_actions, feat_b, feat_w, n, q)
    a = epsilon_greedy(q, n_actions, settings.epsilon, rng)
    for j in range(n):
        if settings.shared:
            key = buf.feat_ids[j] * n_actions + a
            feat_b[j] = bucket(method, params, m, key)
            feat_w[j] = sign(method, params, key)
        else:
            feat_b[j] = feat_b[j] * n_actions + a
    if first:
        clear_traces(agent)  # a cut (not terminal) episode leaves traces behind
        set_current(agent, feat_b, feat_w, 0, n, k, a, q[a])
    else:
        q[a] = learn(agent, reward, feat_b, feat_w, 0, n, k, a, q[a])
    return a


class AtariAgent:
    """Hashed linear SARSA over Atari colour-pattern features: ``begin_episode(screen, avatar)``,
    ``step(reward, screen, avatar)``, ``end_episode(reward)``, as ``agents.sarsa.SarsaAgent``."""

    def __init__(
        self,
        n_actions: int,
        hasher: Hasher,
        *,
        seed: int,
        layout: str,
        alpha: float,
        gamma: float,
        lambda_: float,
        epsilon: float,
        replacing: bool = False,
        trace_threshold: float = 0.0,
    ) -> None:
        if hasher.method == "none":
            raise ValueError("Atari needs a hashed table: 'none' would be 569,856,000 weights per action")
        if hasher.m >= 1 << 30:
            raise ValueError(f"m must be below 2^30 (the hash cache packs 2 h + [xi < 0] in 32 bits), got {hasher.m}")
        self.n_actions = n_actions
        self.hasher = hasher
        self.shared = layout == "shared"
        self.state: AgentState = make_agent_state(
            n_actions,
            hasher,
            layout=layout,
            alpha=alpha,
            gamma=gamma,
            lambda_=lambda_,
            epsilon=epsilon,
            replacing=replacing,
            trace_threshold=trace_threshold,
            max_active=fa.MAX_ACTIVE,
        )
        self.rng = np.array([seed], dtype=np.uint64)
        self.extractor = fa.IncrementalExtractor()
        e = self.extractor
        self.buffers = AtariBuffers(
            ext=(e.prev, e.codes, e.counts, e.dirty, e.scratch),
            cache=tile_hashes(),
            pos=np.full(hasher.m, -1, np.int32),
            feat_b=np.zeros(fa.MAX_ACTIVE, np.int64),
            feat_w=np.zeros(fa.MAX_ACTIVE),
            feat_ids=np.zeros(fa.MAX_ACTIVE if self.shared else 1, np.int64),
        )
        self.q = np.zeros(n_actions)
        # The compiled step for these argument types, looked up once: numba's dispatcher types the nested
        # NamedTuples of arguments anew on every call, which cost more than the rest of the call (~40 us).
        args = (self.state, hasher.params, self.buffers, False, 0.0, e.prev, 0, 0, self.q, self.rng)
        self._atari_step = atari_step.compile(tuple(nb.typeof(x) for x in args))

    @property
    def diverged(self) -> bool:
        return bool(self.state.status[0]["diverged"])

    def set_learning(self, on: bool) -> None:
        self.state.status[0]["learning"] = on and self.state.settings.alpha > 0 and not self.diverged

    def _call(self, first: bool, reward: float, screen: np.ndarray, avatar: tuple[int, int] | None) -> int:
        row, col = avatar if avatar is not None else (-1, -1)
        if screen.dtype != np.uint8 or not screen.flags.c_contiguous:
            screen = np.ascontiguousarray(screen, np.uint8)  # the one array type the compiled step takes
        return int(
            self._atari_step(
                self.state,
                self.hasher.params,
                self.buffers,
                first,
                float(reward),
                screen,
                int(row),
                int(col),
                self.q,
                self.rng,
            )
        )

    def begin_episode(self, screen: np.ndarray, avatar: tuple[int, int] | None) -> int:
        return self._call(True, 0.0, screen, avatar)

    def step(self, reward: float, screen: np.ndarray, avatar: tuple[int, int] | None) -> int:
        return self._call(False, reward, screen, avatar)

    def end_episode(self, reward: float) -> None:
        end_episode(self.state, float(reward))
