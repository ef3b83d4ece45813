"""A minimal, independent numba kernel of exact O(k) SARSA(lambda) on Mountain Car: the speed ceiling.

One function, local arrays, no project kernels: gymnasium's Mountain Car dynamics, 10 tilings of 9 x 9
(the project's offsets), a tabulated hash of the 810 state features, one table per action, and the
deferred-update identity of ``agents.sarsa`` written out.  It is what ``benchmarks.classic_control``
compares the compiled trial with, on the same CPU clock in the same run; its episodes are not meant
to equal the project's (its tie-breaking and random stream differ).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np


@nb.njit(cache=True)
def minimal_sarsa(episodes, buckets, signs, m, alpha, lam, seed):
    """``episodes`` episodes from (-0.5, 0); returns the total number of agent steps."""
    n_actions, tilings, bins = 3, 10, 9
    size = m * n_actions
    base = np.zeros(size)
    p = np.zeros(size)
    r = np.zeros(size)
    live = np.zeros(size, np.int64)
    seen = np.zeros(size, np.bool_)
    rows = np.zeros((tilings,), np.int64)
    sg = np.zeros(tilings)
    cur_rows = np.zeros(tilings, np.int64)
    cur_sg = np.zeros(tilings)
    q = np.zeros(n_actions)
    inv_w0, inv_w1 = (bins - 1) / 1.8, (bins - 1) / 0.14
    step_size = alpha / tilings
    c = lam
    state = np.uint64(seed) | np.uint64(1)
    total = 0
    for _ in range(episodes):
        pos, vel = -0.5, 0.0
        g, scale, unscale, n_live = 0.0, 1.0, 1.0, 0
        q_cur = 0.0
        a = 0
        t = 0
        first = True
        while True:
            # observe and tile-code (float32 observation, as gymnasium's)
            x0 = (np.float64(np.float32(pos)) + 1.2) * inv_w0
            x1 = (np.float64(np.float32(vel)) + 0.07) * inv_w1
            for tl in range(tilings):
                c0 = min(int(x0 + (tl % tilings) / tilings), bins - 1)
                c1 = min(int(x1 + ((3 * tl) % tilings) / tilings), bins - 1)
                key = tl * bins * bins + c0 * bins + c1
                rows[tl] = buckets[key] * n_actions
                sg[tl] = signs[key]
            for b in range(n_actions):
                acc = 0.0
                for j in range(tilings):
                    i = rows[j] + b
                    acc += sg[j] * (base[i] + p[i] * g - r[i])
                q[b] = acc
            best = 0
            for b in range(1, n_actions):
                if q[b] > q[best]:
                    best = b
            if q[0] == q[1] == q[2]:
                state ^= state << np.uint64(13)
                state ^= state >> np.uint64(7)
                state ^= state << np.uint64(17)
                best = np.int64(state % np.uint64(3))
            if not first:
                delta = -1.0 + q[best] - q_cur
                if scale > 4096.0:
                    for e in range(n_live):
                        i = live[e]
                        base[i] += p[i] * g - r[i]
                        r[i] = 0.0
                        p[i] *= unscale
                    g, scale, unscale = 0.0, 1.0, 1.0
                for j in range(tilings):
                    i = cur_rows[j]
                    if not seen[i]:
                        seen[i] = True
                        live[n_live] = i
                        n_live += 1
                    p[i] += cur_sg[j] * scale
                    r[i] += cur_sg[j] * scale * g
                g += step_size * delta * unscale
                scale /= c
                unscale *= c
                acc = 0.0
                for j in range(tilings):
                    i = rows[j] + best
                    acc += sg[j] * (base[i] + p[i] * g - r[i])
                q[best] = acc
            first = False
            a = best
            q_cur = q[a]
            for j in range(tilings):
                cur_rows[j] = rows[j] + a
                cur_sg[j] = sg[j]
            # gymnasium's MountainCarEnv.step
            vel += (a - 1) * 0.001 + math.cos(3 * pos) * (-0.0025)
            vel = min(max(vel, -0.07), 0.07)
            pos += vel
            pos = min(max(pos, -1.2), 0.6)
            if pos == -1.2 and vel < 0:
                vel = 0.0
            t += 1
            if pos >= 0.5 and vel >= 0:
                delta = -1.0 - q_cur
                for j in range(tilings):
                    i = cur_rows[j]
                    if not seen[i]:
                        seen[i] = True
                        live[n_live] = i
                        n_live += 1
                    p[i] += cur_sg[j] * scale
                    r[i] += cur_sg[j] * scale * g
                g += step_size * delta * unscale
                break
            if t >= 5000:
                break
        for e in range(n_live):
            i = live[e]
            base[i] += p[i] * g - r[i]
            p[i] = 0.0
            r[i] = 0.0
            seen[i] = False
        total += t
    return total
