"""Theorem 2 measured: exact fixed points of hashed linear SARSA(lambda) on random MDPs, against m.

Bellemare, Veness & Bowling (NIPS 2012), Sec. 3.1, bound the error of SARSA(1) with tug-of-war
hashing (Theorem 2) and never measure the quantity they bound.  On a small MDP it can be computed
exactly, so this module computes it, for every hashing method, over many hash draws:

1. **A random MDP** (``make_mdp``): |S| states, |A| actions, a fixed stochastic policy pi, gamma < 1.
   P(.|s, a) puts weight 1 - ``teleport`` on ``branching`` random successors (Dirichlet weights) and
   ``teleport`` uniformly on all states, so the chain over state-action pairs is irreducible and
   aperiodic by construction (its second eigenvalue has modulus <= 1 - teleport; recorded, and checked).
   pi(a|s) is a Dirichlet draw mixed with 10% uniform, so mu(s, a) > 0 for every pair.
   Features: each pair gets ``active`` = k distinct ids out of n, so phi(s, a) is binary with
   ||phi||_2 = sqrt(k); Phi (|S||A| x n) must have full column rank, which is checked (assumption 3).
   Rewards: R := (I - gamma P_pi)(Phi w + noise z), w ~ N(offset, 1), z ~ N(0, 1) per pair, so that
   Q^pi = (I - gamma P_pi)^-1 R (computed by that solve) is Phi w up to the noise: the features are
   good but not perfect, the setting in which Theorem 2 says something (the full vector's own error
   is small; what hashing adds is what is measured).
2. **Exact fixed points** (``fixed_point``, ``least_squares_fit``).  A hash function is the m x n
   matrix H, H[h(j), j] = xi(j), and the hashed features are Phi~ = Phi H^T.  The TD(lambda) fixed
   point solves A theta = b with (Tsitsiklis & Van Roy 1997, with D = diag(mu))

       A = Phi~^T D (I - gamma lambda P)^-1 (I - gamma P) Phi~,    b = Phi~^T D (I - gamma lambda P)^-1 R,

   i.e. A_hashed = H A_full H^T and b_hashed = H b_full, with A_full, b_full the full vector's system.
   At lambda = 1 this is the mu-weighted least-squares fit argmin ||Phi~ theta - Q^pi||_mu, which
   Theorem 2 is about (A theta = b are then its normal equations).  ``least_squares_fit`` computes
   it a second way, by QR least squares on sqrt(mu)-weighted rows; the tests check that they agree.
   Because Phi has full column rank, rank(Phi H^T) = rank(H^T) = the number of buckets that some
   feature hashes to; the empty buckets are exactly the null space.  Every fixed point is therefore
   solved on the occupied buckets and is 0 on the empty ones: the minimum-norm solution, which is
   also the one the learner reaches from theta_0 = 0 (its updates never touch an empty bucket).
3. **The bound** (``theorem2_epsilon``): with delta' = delta / (6 |S||A|), Theorem 2 needs
   m >= 12 / eps^2 log(1/delta'), i.e. eps(delta, m) = sqrt(12 log(1/delta') / m), valid only while
   eps < 1 (below m = 12 log(1/delta') the theorem says nothing).  The right-hand side is
   ||Phi theta^pi - Q^pi||_mu + eps ||theta^pi||_2 sup ||phi(s, a)||_2.  Beside it: Lemma 2's
   empirical eps* = max_{s,a} |H phi . H theta^pi - phi . theta^pi| / (||phi|| ||theta^pi||) of each
   draw, and the two intermediate quantities of the proof, so that one can see where it loses.
4. **The learner against the theory** (``learner_convergence``): the project's own update kernel
   (``agents.sarsa``, through ``_learner_run`` only) on one trajectory under pi, with a decaying step
   size, and the distance from theta~_t to the fixed point computed in 2.

Everything is seeded: an MDP by its seed, a hash draw by ``hash_seed(mdp_seed, draw)``, which is the
same for every method, so standard, tug-of-war and dependent-sign hashing of one draw share their
buckets h and differ only in their signs (a paired comparison, as in the paper's Sec. 4.1).
numpy/scipy (and numba, through the learner) only; CPU.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numba as nb
import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from features.hashing import Hasher

__all__ = [
    "HASH_METHODS",
    "IDEAL",
    "MDPSpec",
    "RandomMDP",
    "make_mdp",
    "mu_norm",
    "td_system",
    "HashedMap",
    "hashed_map",
    "fixed_point",
    "least_squares_fit",
    "full_fixed_point",
    "theorem2_epsilon",
    "hash_seed",
    "measure",
    "summarise",
    "sample_pairs",
    "learner_convergence",
]

HASH_METHODS = ("standard", "tug_of_war", "dependent_sign")


@dataclass(frozen=True)
class MDPSpec:
    """Sizes and constants of a random MDP (see the module docstring, item 1)."""

    n_states: int = 200
    n_actions: int = 2
    n_features: int = 300
    active: int = 10
    gamma: float = 0.9
    branching: int = 4
    teleport: float = 0.05
    noise: float = 0.5
    offset: float = 0.0

    @property
    def n_pairs(self) -> int:
        return self.n_states * self.n_actions


@dataclass(frozen=True, eq=False)
class RandomMDP:
    """One random MDP under its fixed policy, over state-action pairs i = s * |A| + a."""

    spec: MDPSpec
    seed: int
    policy: np.ndarray  # [S, A], pi(a | s)
    P: np.ndarray  # [N, N], P_pi((s, a) -> (s', a')) = P(s' | s, a) pi(a' | s')
    R: np.ndarray  # [N], R(s, a)
    mu: np.ndarray  # [N], the stationary distribution of P_pi
    Q: np.ndarray  # [N], Q^pi = (I - gamma P_pi)^-1 R
    ids: np.ndarray  # [N, k] int64, the active feature ids of each pair
    Phi: sp.csr_matrix  # [N, n], binary
    second_eigenvalue: float  # |lambda_2(P_pi)|: < 1 means a unique mu and an aperiodic chain

    @property
    def n_pairs(self) -> int:
        return self.spec.n_pairs

    @property
    def gamma(self) -> float:
        return self.spec.gamma


def _rng(*words: int) -> np.random.Generator:
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence([int(w) for w in words])))


# Stream tags, so that the MDP, the hash draws and the trajectories of one seed never share randomness.
_TAG_MDP, _TAG_HASH, _TAG_WALK = 0x6D6470, 0x68617368, 0x77616C6B


def make_mdp(spec: MDPSpec, seed: int) -> RandomMDP:
    """The random MDP of ``seed`` (module docstring, item 1).  Raises ValueError if Phi is rank-deficient."""
    S, A, N, n, k = spec.n_states, spec.n_actions, spec.n_pairs, spec.n_features, spec.active
    if not (1 <= k <= n <= N):
        raise ValueError(f"need 1 <= active ({k}) <= features ({n}) <= states x actions ({N})")
    if not (0.0 <= spec.gamma < 1.0):
        raise ValueError(f"gamma must be in [0, 1), got {spec.gamma}")
    if not (1 <= spec.branching <= S):
        raise ValueError(f"branching must be in [1, {S}], got {spec.branching}")
    if not (0.0 < spec.teleport <= 1.0):
        raise ValueError(f"teleport must be in (0, 1], got {spec.teleport}")
    rng = _rng(_TAG_MDP, seed)
    T = np.full((N, S), spec.teleport / S)
    for i in range(N):
        succ = rng.choice(S, size=spec.branching, replace=False)
        T[i, succ] += (1.0 - spec.teleport) * rng.dirichlet(np.ones(spec.branching))
    policy = 0.9 * rng.dirichlet(np.ones(A), size=S) + 0.1 / A
    P = (T[:, :, None] * policy[None, :, :]).reshape(N, N)
    P /= P.sum(axis=1, keepdims=True)  # rows sum to 1 to round-off already; make it exact-ish

    # mu^T (I - P) = 0 with sum(mu) = 1: replace one (redundant) balance equation by the normalisation.
    M = (np.eye(N) - P).T
    M[-1, :] = 1.0
    rhs = np.zeros(N)
    rhs[-1] = 1.0
    mu = np.linalg.solve(M, rhs)
    if not (mu.min() > 0 and np.allclose(mu @ P, mu, rtol=0, atol=1e-12)):
        raise ValueError("the stationary distribution is not positive: the chain is not irreducible")
    eig = np.sort(np.abs(np.linalg.eigvals(P)))[::-1]
    second = float(eig[1])
    if not second < 1.0 - 1e-9:
        raise ValueError(f"|lambda_2(P_pi)| = {second}: the chain is periodic or reducible")

    ids = np.sort(np.argsort(rng.random((N, n)), axis=1)[:, :k], axis=1).astype(np.int64)
    Phi = sp.csr_matrix((np.ones(N * k), ids.ravel(), np.arange(0, N * k + 1, k)), shape=(N, n))
    rank = np.linalg.matrix_rank(Phi.toarray())
    if rank < n:
        raise ValueError(f"Phi has rank {rank} < n = {n} (assumption 3 fails): use fewer features or more pairs")

    w = spec.offset + rng.standard_normal(n)
    z = rng.standard_normal(N)
    I_gP = np.eye(N) - spec.gamma * P
    R = I_gP @ (Phi @ w + spec.noise * z)
    Q = np.linalg.solve(I_gP, R)
    return RandomMDP(
        spec=spec, seed=int(seed), policy=policy, P=P, R=R, mu=mu, Q=Q, ids=ids, Phi=Phi, second_eigenvalue=second
    )


def mu_norm(x: np.ndarray, mu: np.ndarray) -> float:
    """||x||_mu = sqrt(x^T D x)."""
    return float(np.sqrt(np.dot(mu, np.square(x))))


def td_system(mdp: RandomMDP, lam: float) -> tuple[np.ndarray, np.ndarray]:
    """The full vector's TD(lambda) system (A_full [n, n], b_full [n]); its fixed point solves A theta = b.

    At lambda = 1 the two (I - gamma P) factors cancel exactly, leaving the normal equations of the
    mu-weighted least-squares fit, Phi^T D Phi theta = Phi^T D Q^pi; it is formed that way, without
    the cancellation's round-off.
    """
    Phi = mdp.Phi.toarray()
    DPhi_T = (Phi * mdp.mu[:, None]).T
    if lam == 1.0:
        return DPhi_T @ Phi, DPhi_T @ mdp.Q
    N, g = mdp.n_pairs, mdp.gamma
    X = np.linalg.solve(np.eye(N) - g * lam * mdp.P, np.column_stack([Phi - g * (mdp.P @ Phi), mdp.R]))
    return DPhi_T @ X[:, :-1], DPhi_T @ X[:, -1]


IDEAL = "ideal"
"""Not a project method: h and xi drawn i.i.d. uniform for every feature (numpy, from the draw's seed).
These are the fully random (infinity-universal) families that Lemma 1 assumes; the project's h is the
2-universal ((a x + b) mod p) mod m, whose buckets of consecutive ids are far from independent."""


@dataclass(frozen=True, eq=False)
class HashedMap:
    """One hash function restricted to the n feature ids: H (m x n) as its occupied rows.

    ``occupied``: the buckets some feature hashes to (sorted); ``H``: sparse [len(occupied), n] with
    H[c, j] = xi(j) where occupied[c] = h(j); ``buckets``/``signs``: h and xi of ids 0..n-1.
    """

    method: str
    m: int
    occupied: np.ndarray
    H: sp.csr_matrix
    buckets: np.ndarray
    signs: np.ndarray


def hashed_map(hasher: Hasher | str, n: int, m: int | None = None, seed: int = 0) -> HashedMap:
    """H of a project ``Hasher`` over ids 0..n-1, or of ``IDEAL`` (then give ``m`` and ``seed``)."""
    keys = np.arange(n, dtype=np.int64)
    if isinstance(hasher, Hasher):
        method, m = hasher.method, int(hasher.m)
        buckets, signs = hasher.buckets(keys), hasher.signs(keys)
    elif hasher == IDEAL:
        rng = _rng(_TAG_HASH, seed, 1)
        method, buckets, signs = IDEAL, rng.integers(0, m, n), rng.choice(np.array([-1.0, 1.0]), n)
    else:
        raise ValueError(f"unknown hash {hasher!r}")
    occupied, col = np.unique(buckets, return_inverse=True)
    H = sp.csr_matrix((signs, (col, keys)), shape=(occupied.size, n))
    return HashedMap(method, int(m), occupied, H, buckets, signs)


def _expand(hm: HashedMap, theta_c: np.ndarray) -> np.ndarray:
    theta = np.zeros(hm.m)
    theta[hm.occupied] = theta_c
    return theta


def fixed_point(mdp: RandomMDP, hm: HashedMap, system: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """The TD(lambda) fixed point theta~ in R^m of hashed features Phi H^T, from the full system of ``td_system``.

    Solved on the occupied buckets, where H A_full H^T is nonsingular (Phi H^T has full column rank
    there, and A is then nonsingular for every lambda: Tsitsiklis & Van Roy's Lemma 9); 0 elsewhere.
    """
    A, b = system
    H = hm.H
    A_h = (H @ (H @ A).T).T  # H A H^T, with A not symmetric for lambda < 1
    return _expand(hm, np.linalg.solve(A_h, H @ b))


def least_squares_fit(mdp: RandomMDP, hm: HashedMap) -> np.ndarray:
    """The lambda = 1 solution argmin_theta ||Phi H^T theta - Q^pi||_mu, by least squares on sqrt(mu)-weighted rows."""
    w = np.sqrt(mdp.mu)
    Phi_h = (mdp.Phi @ hm.H.T).toarray()
    # gelsy (QR with column pivoting) rather than numpy's SVD-based gelsd: the same solution here
    # (Phi_h has full column rank on the occupied buckets), in a quarter of the time.
    theta_c = sla.lstsq(Phi_h * w[:, None], mdp.Q * w, lapack_driver="gelsy")[0]
    return _expand(hm, theta_c)


def full_fixed_point(mdp: RandomMDP, lam: float, system: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """The full vector's fixed point theta^pi in R^n: least squares at lambda = 1, else A theta = b."""
    if lam == 1.0:
        w = np.sqrt(mdp.mu)
        return np.linalg.lstsq(mdp.Phi.toarray() * w[:, None], mdp.Q * w, rcond=None)[0]
    A, b = system if system is not None else td_system(mdp, lam)
    return np.linalg.solve(A, b)


def hashed_values(mdp: RandomMDP, hm: HashedMap, theta: np.ndarray) -> np.ndarray:
    """Phi~ theta = Phi (H^T theta): the hashed value function over all pairs."""
    return mdp.Phi @ (hm.signs * theta[hm.buckets])


def theorem2_epsilon(m: int, delta: float, n_pairs: int) -> float:
    """Theorem 2's eps for table size m: sqrt(12 log(1/delta') / m), delta' = delta / (6 |S||A|); NaN once eps >= 1."""
    eps = math.sqrt(12.0 * math.log(6.0 * n_pairs / delta) / m)
    return eps if eps < 1.0 else float("nan")


def nonvacuous_m(mdp: RandomMDP, delta: float, theta_full: np.ndarray, full_error: float) -> float:
    """The least m at which Theorem 2's right-hand side drops below ||Q^pi||_mu, the error of theta~ = 0.

    Any least-squares fit is at least as good as theta~ = 0, so above that level the bound says nothing.
    """
    room = mu_norm(mdp.Q, mdp.mu) - full_error
    scale = np.linalg.norm(theta_full) * math.sqrt(mdp.spec.active)
    return 12.0 * math.log(6.0 * mdp.n_pairs / delta) * (scale / room) ** 2


def hash_seed(mdp_seed: int, draw: int) -> int:
    """The seed of hash draw ``draw`` on MDP ``mdp_seed``: shared by every method (paired draws)."""
    return int(_rng(_TAG_HASH, mdp_seed, draw).integers(0, 2**62))


# Relative tolerance for "beats the full vector": errors are computed to ~1e-12 relative (double
# precision solves of well-conditioned systems of a few hundred unknowns), so a difference below
# 1e-9 of ||Q^pi||_mu is round-off, e.g. an injective hash whose fit equals the full vector's.
BEAT_RTOL = 1e-9


def measure(
    mdp: RandomMDP,
    *,
    ms: Sequence[int],
    draws: int,
    lambdas: Sequence[float],
    delta: float,
    methods: Sequence[str] = HASH_METHODS + (IDEAL,),
    progress: Callable[[int, int], None] | None = None,
) -> tuple[list[dict], dict]:
    """Every hash draw's exact fixed-point error: rows [one per (lambda, method, m, draw)], and the MDP's facts.

    At lambda = 1 a row also has Lemma 2's eps* of its draw and the proof's intermediate quantities:
    ``plugin_error`` = ||Phi~ H theta^pi - Q^pi||_mu (the feasible point the proof compares against),
    ``triangle`` = ||Phi~ H theta^pi - Phi theta^pi||_mu + full error (after the triangle inequality),
    ``rhs_eps_star`` = the right-hand side with the draw's own eps*, and ``rhs_stated`` with eps(delta, m).
    """
    k = mdp.spec.active
    q_norm = mu_norm(mdp.Q, mdp.mu)
    systems = {lam: td_system(mdp, lam) for lam in lambdas}
    full = {}
    for lam in lambdas:
        theta = full_fixed_point(mdp, lam, systems[lam])
        full[lam] = (theta, mu_norm(mdp.Phi @ theta - mdp.Q, mdp.mu))
    theta_pi = full_fixed_point(mdp, 1.0)  # Theorem 2's theta^pi, whatever lambdas are measured
    err_pi = mu_norm(mdp.Phi @ theta_pi - mdp.Q, mdp.mu)
    scale = np.linalg.norm(theta_pi) * math.sqrt(k)  # ||theta^pi||_2 sup ||phi(s, a)||_2, ||phi|| = sqrt(k)
    ip_full = mdp.Phi @ theta_pi
    facts = {
        "mdp_seed": mdp.seed,
        "n_pairs": mdp.n_pairs,
        "n_features": mdp.spec.n_features,
        "active": k,
        "gamma": mdp.gamma,
        "q_norm": q_norm,
        "theta_pi_norm": float(np.linalg.norm(theta_pi)),
        "full_error_lambda1": err_pi,
        "second_eigenvalue": mdp.second_eigenvalue,
        "full_error": {str(lam): full[lam][1] for lam in lambdas},
        "nonvacuous_m": nonvacuous_m(mdp, delta, theta_pi, err_pi),
    }
    rows: list[dict] = []
    total, done = len(ms) * draws * len(methods), 0
    for m in ms:
        eps_stated = theorem2_epsilon(m, delta, mdp.n_pairs)
        for d in range(draws):
            seed = hash_seed(mdp.seed, d)
            for method in methods:
                hasher = method if method == IDEAL else Hasher(method, m, seed)
                hm = hashed_map(hasher, mdp.spec.n_features, m, seed)
                # Lemma 2 on this draw: H phi . H theta^pi = (Phi H^T H theta^pi)(s, a)
                u = hm.H.T @ (hm.H @ theta_pi)
                ip_h = mdp.Phi @ u
                eps_star = float(np.max(np.abs(ip_h - ip_full)) / scale)
                plugin = mu_norm(ip_h - mdp.Q, mdp.mu)
                triangle = mu_norm(ip_h - ip_full, mdp.mu) + err_pi
                for lam in lambdas:
                    # At lambda = 1 too, the system's solve: there it is the least-squares fit's normal
                    # equations (tested equal to ``least_squares_fit``'s QR solution), at a fifth of the cost.
                    theta = fixed_point(mdp, hm, systems[lam])
                    err = mu_norm(hashed_values(mdp, hm, theta) - mdp.Q, mdp.mu)
                    full_err = full[lam][1]
                    row = {
                        "mdp_seed": mdp.seed,
                        "lambda": lam,
                        "method": method,
                        "m": m,
                        "draw": d,
                        "hash_seed": seed,
                        "occupied": int(hm.occupied.size),
                        "error": err,
                        "full_error": full_err,
                        "beats_full": bool(err < full_err - BEAT_RTOL * q_norm),
                        "q_norm": q_norm,
                    }
                    if lam == 1.0:
                        rhs = err_pi + eps_stated * scale  # NaN where the theorem does not apply
                        row |= {
                            "eps_star": eps_star,
                            "eps_stated": eps_stated,
                            "plugin_error": plugin,
                            "triangle": triangle,
                            "rhs_eps_star": err_pi + eps_star * scale,
                            "rhs_stated": rhs,
                            "satisfies_stated": bool(err <= rhs) if rhs == rhs else None,
                        }
                    rows.append(row)
                done += 1
            if progress:
                progress(done, total)
    return rows, facts


def summarise(rows: list[dict], pool: bool = False):
    """Per (mdp_seed, lambda, method, m): mean, sd and quantiles of the error over draws, fraction beating
    the full vector, and at lambda = 1 the bound columns (a pandas DataFrame).

    ``pool=True`` pools the MDPs (``mdp_seed`` = "all"); per-MDP constants (full error, ||Q||_mu, the
    bound's right-hand side) are then averaged.  ``diff_vs_tug_of_war_mean``/``_se``: the mean paired
    difference error(method) - error(tug-of-war) over the same (MDP, draw), i.e. the same buckets h, and
    its standard error; ``corr_error_occupied``: the correlation of a draw's error with its number of
    occupied buckets.
    """
    import pandas as pd

    frame = pd.DataFrame(rows)
    pair = ["mdp_seed", "lambda", "m", "draw"]
    tug = frame[frame["method"] == "tug_of_war"].set_index(pair)["error"]
    frame["diff"] = frame["error"].to_numpy() - tug.reindex(pd.MultiIndex.from_frame(frame[pair])).to_numpy()
    keys = ["lambda", "method", "m"] if pool else ["mdp_seed", "lambda", "method", "m"]
    g = frame.groupby(keys, sort=True)
    out = g.agg(
        draws=("error", "size"),
        mean_error=("error", "mean"),
        sd_error=("error", "std"),
        min_error=("error", "min"),
        max_error=("error", "max"),
        full_error=("full_error", "mean"),
        q_norm=("q_norm", "mean"),
        frac_beats_full=("beats_full", "mean"),
        mean_occupied=("occupied", "mean"),
        diff_vs_tug_of_war_mean=("diff", "mean"),
    )
    out["diff_vs_tug_of_war_se"] = g["diff"].std() / np.sqrt(g["diff"].count())
    out["corr_error_occupied"] = g[["error", "occupied"]].apply(
        lambda x: x["error"].corr(x["occupied"]) if x["occupied"].nunique() > 1 else np.nan
    )
    for q in (0.1, 0.5, 0.9):
        out[f"q{int(q * 100):02d}_error"] = g["error"].quantile(q)
    if "eps_star" in frame:
        one = frame[frame["lambda"] == 1.0]
        gb = one.groupby(keys, sort=True)
        sat = one.assign(sat=one["satisfies_stated"].astype(float)).groupby(keys, sort=True)["sat"].mean()
        bound = pd.DataFrame(
            {
                "eps_stated": gb["eps_stated"].first(),
                "rhs_stated": gb["rhs_stated"].mean(),
                "frac_satisfies_stated": sat,
                "eps_star_mean": gb["eps_star"].mean(),
                "eps_star_max": gb["eps_star"].max(),
                "frac_eps_star_within_stated": (one["eps_star"] <= one["eps_stated"])
                .groupby([one[k] for k in keys], sort=True)
                .mean()
                .where(gb["eps_stated"].first().notna()),
                "rhs_eps_star_mean": gb["rhs_eps_star"].mean(),
                "triangle_mean": gb["triangle"].mean(),
                "plugin_error_mean": gb["plugin_error"].mean(),
            }
        )
        out = out.join(bound)
    out = out.reset_index()
    if pool:
        out.insert(0, "mdp_seed", "all")
    return out


# --------------------------------------------------------------------------------------------------
# Item 4: the learner against the theory.
# --------------------------------------------------------------------------------------------------


@nb.njit(cache=True)
def _walk(cum: np.ndarray, start: int, u: np.ndarray) -> np.ndarray:
    """A trajectory of pair indices: pair t+1 drawn from row pair_t of P_pi (cumulative rows ``cum``)."""
    last = cum.shape[1] - 1
    out = np.empty(u.shape[0] + 1, dtype=np.int64)
    i = start
    out[0] = i
    for t in range(u.shape[0]):
        i = min(np.searchsorted(cum[i], u[t], side="right"), last)  # a row may sum to 1 - 1e-16
        out[t + 1] = i
    return out


def sample_pairs(mdp: RandomMDP, samples: int, seed: int) -> np.ndarray:
    """``samples`` + 1 state-action pairs under pi, started from mu (so the walk is stationary from step 0)."""
    rng = _rng(_TAG_WALK, mdp.seed, seed)
    start = int(min(np.searchsorted(np.cumsum(mdp.mu), rng.random(), side="right"), mdp.n_pairs - 1))
    return _walk(np.cumsum(mdp.P, axis=1), start, rng.random(samples))


# ---- The adapter: the only code here that calls the learner (agents.sarsa). ----------------------
# Feature ids are used as keys directly: one shared table (layout 'shared', n_actions = 1), key j of
# pair (s, a) -> bucket h(j), sign xi(j), exactly the phi~(s, a) = H phi(s, a) of the fixed points.
# The per-step loop runs compiled (a Python call per step would cost more than the step itself).  It
# is built on first use and not cached on disk, so it is always compiled against the current
# agents.sarsa (numba's disk cache does not notice a change in another module's kernels).


@functools.cache
def _segment_kernel():
    from agents.sarsa import q_value, update

    @nb.njit(cache=False)
    def learn_segment(state, pairs, t0, t1, idx, sgn, k, rewards, gamma, alpha0, tau):
        # SARSA(lambda), eq. (5), along pairs[t0 .. t1]: delta_t = r_t + gamma Q(t+1) - Q(t) with the
        # current theta, then e <- gamma lambda e + phi~(t), theta <- theta + (alpha_t / k) delta_t e.
        for t in range(t0, t1):
            i = pairs[t]
            j = pairs[t + 1]
            delta = rewards[i] + gamma * q_value(state, idx[j], sgn[j], 0, k) - q_value(state, idx[i], sgn[i], 0, k)
            update(state, idx[i], sgn[i], 0, k, alpha0 * tau / (tau + t) * delta / k)

    return learn_segment


def _learner_run(
    hasher: Hasher,
    lam: float,
    gamma: float,
    pairs: np.ndarray,
    idx: np.ndarray,
    sgn: np.ndarray,
    rewards: np.ndarray,
    alpha0: float,
    tau: float,
    checkpoints: Sequence[int],
) -> list[np.ndarray]:
    """theta~_t (materialised) at each checkpoint t, from theta~_0 = 0, with exact traces (no cut-off).

    The trajectory is one continuing walk (no episode ends), so ``clear_traces`` is never needed.
    """
    from agents.sarsa import make_agent_state, weights

    learn_segment = _segment_kernel()
    state = make_agent_state(
        1,
        hasher,
        layout="shared",
        alpha=alpha0,
        gamma=gamma,
        lambda_=lam,
        epsilon=0.0,
        replacing=False,
        trace_threshold=0.0,
    )
    out, t = [], 0
    for c in checkpoints:
        learn_segment(state, pairs, t, c, idx, sgn, idx.shape[1], rewards, gamma, alpha0, tau)
        t = c
        out.append(np.array(weights(state), dtype=np.float64, copy=True))
    return out


# ---- end of the adapter. ---------------------------------------------------------------------------


def checkpoints(samples: int, per_decade: int = 6) -> list[int]:
    """Log-spaced sample counts from 10 to ``samples`` (inclusive), distinct integers."""
    if samples < 10:
        return [samples]
    pts = np.unique(np.round(np.logspace(1, math.log10(samples), int(per_decade * math.log10(samples))))).astype(int)
    return sorted(set(pts.tolist()) | {samples})


def learner_convergence(
    mdp: RandomMDP,
    *,
    m: int,
    lambdas: Sequence[float],
    samples: int,
    alpha0: float = 0.5,
    tau: float | None = None,
    draw: int = 0,
    methods: Sequence[str] = ("none",) + HASH_METHODS,
    walk_seed: int = 0,
) -> list[dict]:
    """The learner's distance to its computed fixed point against the number of samples, per method and lambda.

    One trajectory (``sample_pairs``) serves every method and lambda.  Method ``none`` is the full vector
    (m = n).  The hashed methods use draw ``draw``'s hash seed, shared as in ``measure``.  Distances:
    ``dist_value`` = ||Phi~ (theta_t - theta*)||_mu / ||Phi~ theta*||_mu and ``dist_theta`` =
    ||theta_t - theta*||_2 / ||theta*||_2; ``error`` = ||Phi~ theta_t - Q^pi||_mu beside the fixed point's.
    ``gap_to_full`` = ||Phi~ theta* - Phi theta^pi_full(lambda)||_mu / ||Phi~ theta*||_mu is how far this method's
    fixed point is from the full vector's: the scale on which "converges to *its own* fixed point" is visible.
    """
    n = mdp.spec.n_features
    tau = float(samples) / 100.0 if tau is None else float(tau)
    pairs = sample_pairs(mdp, samples, walk_seed)
    cps = checkpoints(samples)
    seed = hash_seed(mdp.seed, draw)
    rows = []
    for lam in lambdas:
        system = td_system(mdp, lam)
        theta_full = full_fixed_point(mdp, lam, system)
        v_full = mdp.Phi @ theta_full
        for method in methods:
            hasher = Hasher("none", n) if method == "none" else Hasher(method, m, seed)
            hm = hashed_map(hasher, n)
            theta_star = least_squares_fit(mdp, hm) if lam == 1.0 else fixed_point(mdp, hm, system)
            idx = hasher.buckets(mdp.ids.ravel()).reshape(mdp.ids.shape)
            sgn = hasher.signs(mdp.ids.ravel()).reshape(mdp.ids.shape)
            v_star = (sgn * theta_star[idx]).sum(axis=1)
            v_norm = mu_norm(v_star, mdp.mu)
            star_error = mu_norm(v_star - mdp.Q, mdp.mu)
            gap = mu_norm(v_star - v_full, mdp.mu) / v_norm
            thetas = _learner_run(hasher, lam, mdp.gamma, pairs, idx, sgn, mdp.R, alpha0, tau, cps)
            for t, theta in zip([0] + cps, [np.zeros_like(theta_star)] + thetas, strict=True):
                v = (sgn * theta[idx]).sum(axis=1)
                rows.append(
                    {
                        "mdp_seed": mdp.seed,
                        "lambda": lam,
                        "method": method,
                        "m": int(hasher.m),
                        "samples": t,
                        "alpha": alpha0 * tau / (tau + t),
                        "dist_value": mu_norm(v - v_star, mdp.mu) / v_norm,
                        "dist_theta": float(np.linalg.norm(theta - theta_star) / np.linalg.norm(theta_star)),
                        "error": mu_norm(v - mdp.Q, mdp.mu),
                        "fixed_point_error": star_error,
                        "gap_to_full": gap,
                    }
                )
    return rows
