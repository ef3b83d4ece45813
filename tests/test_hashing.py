"""Hash families: exact GF(2^61 - 1) arithmetic, universality, 4-wise independence, unbiasedness."""

import random

import numba as nb
import numpy as np
import pytest

from features.hashing import (
    MERSENNE_P,
    METHOD_CODES,
    METHODS,
    STANDARD,
    Hasher,
    bucket,
    draw_params,
    mulmod61,
    sign,
    with_modulus,
)

P = MERSENNE_P
N_SEEDS = 20_000
# |mean| of N independent +-1 variables exceeds 4.5 / sqrt(N) with probability < 1e-5.
SIGN_TOL = 4.5 / np.sqrt(N_SEEDS)


def _edge_and_random_keys(n: int, seed: int) -> list[int]:
    rng = random.Random(seed)
    return [0, 1, 2, P - 2, P - 3, (1 << 60), (1 << 32) - 1, 1 << 32, (1 << 61) - 2] + [
        rng.randrange(P) for _ in range(n)
    ]


def test_mulmod61_matches_python_big_integers():
    keys = _edge_and_random_keys(5000, 1)
    others = _edge_and_random_keys(5000, 2)
    for a in (P - 1, P - 2, 1 << 60, 12345):
        for x in keys[:50]:
            assert int(mulmod61(np.uint64(a), np.uint64(x))) == (a * x) % P
    for a, x in zip(keys, others, strict=True):
        assert int(mulmod61(np.uint64(a), np.uint64(x))) == (a * x) % P


@pytest.mark.parametrize("seed", [0, 7, 2**40 + 3])
@pytest.mark.parametrize("m", [1, 2, 3, 100, 1000, 2**31 + 11, 2**45 + 7])
def test_buckets_and_signs_match_big_integer_reference(seed, m):
    keys = [k for k in _edge_and_random_keys(2000, seed) if k < P]
    a, b, c0, c1, c2, c3 = (int(v) for v in draw_params(seed))
    # keys whose (a x + b) mod p lands on and around multiples of m, where a Barrett reduction errs first
    inv_a = pow(a, P - 2, P)
    keys += [((t * m + d - b) * inv_a) % P for t in (1, 2, (P - 1) // m) for d in (-1, 0, 1) if 0 <= t * m + d < P]
    hv = [(a * x + b) % P for x in keys]
    poly = [(c0 + c1 * x + c2 * x * x + c3 * x * x * x) % P for x in keys]
    arr = np.array(keys, dtype=np.int64)

    std = Hasher("standard", m, seed)
    assert std.buckets(arr).tolist() == [v % m for v in hv]
    assert std.signs(arr).tolist() == [1.0] * len(keys)

    tow = Hasher("tug_of_war", m, seed)
    assert tow.buckets(arr).tolist() == [v % m for v in hv]
    assert tow.signs(arr).tolist() == [1.0 - 2.0 * (v & 1) for v in poly]

    dep = Hasher("dependent_sign", m, seed)
    assert dep.buckets(arr).tolist() == [v % m for v in hv]
    assert dep.signs(arr).tolist() == [1.0 - 2.0 * ((v >> 60) & 1) for v in hv]


def test_none_is_identity_and_rejects_out_of_range_keys():
    h = Hasher("none", 50, 3)
    keys = np.arange(50)
    assert h.buckets(keys).tolist() == keys.tolist()
    assert np.all(h.signs(keys) == 1.0)
    with pytest.raises(ValueError, match="keys < m"):
        h.buckets([50])


def test_invalid_hasher_arguments_are_refused():
    with pytest.raises(ValueError, match="method"):
        Hasher("murmur", 10, 0)
    with pytest.raises(ValueError, match="m must be"):
        Hasher("standard", 0, 0)
    with pytest.raises(ValueError, match="keys must"):
        Hasher("standard", 10, 0).buckets([-1])


def test_seeds_give_reproducible_and_distinct_functions():
    keys = np.arange(1000)
    assert Hasher("tug_of_war", 100, 5).buckets(keys).tolist() == Hasher("tug_of_war", 100, 5).buckets(keys).tolist()
    assert Hasher("tug_of_war", 100, 5).buckets(keys).tolist() != Hasher("tug_of_war", 100, 6).buckets(keys).tolist()


@pytest.fixture(scope="module")
def hashers_by_seed():
    return [Hasher("tug_of_war", 50, s) for s in range(N_SEEDS)]


@pytest.mark.parametrize("pair", [(0, 1), (17, 18), (5, 5 + 50), (P - 2, P - 3), (123456789, 987654321)])
def test_collision_rate_of_two_keys_is_at_most_one_over_m(hashers_by_seed, pair):
    m = 50
    keys = np.array(pair, dtype=np.int64)
    collisions = sum(int(b[0] == b[1]) for b in (h.buckets(keys) for h in hashers_by_seed))
    p = 1 / m
    tolerance = 4.5 * np.sqrt(p * (1 - p) / N_SEEDS)
    rate = collisions / N_SEEDS
    assert rate <= p + tolerance, f"collision rate {rate:.4f} above 1/m = {p:.4f} + {tolerance:.4f}"


def test_sign_moments_up_to_order_four_vanish(hashers_by_seed):
    keys = np.array([3, 4, 1000, P - 2, 77], dtype=np.int64)
    signs = np.array([h.signs(keys) for h in hashers_by_seed])  # [N, 5]
    moments = {
        "E[xi(i)]": signs[:, 0].mean(),
        "E[xi(i)]'": signs[:, 3].mean(),
        "E[xi(i)xi(j)]": (signs[:, 0] * signs[:, 1]).mean(),
        "E[xi(i)xi(j)]'": (signs[:, 2] * signs[:, 3]).mean(),
        "E[xi(i)xi(j)xi(k)]": (signs[:, 0] * signs[:, 1] * signs[:, 2]).mean(),
        "E[xi(i)xi(j)xi(k)xi(l)]": (signs[:, 0] * signs[:, 1] * signs[:, 2] * signs[:, 3]).mean(),
        "E[xi(i)xi(j)xi(k)xi(l)]'": (signs[:, 1] * signs[:, 2] * signs[:, 3] * signs[:, 4]).mean(),
    }
    for name, value in moments.items():
        assert abs(value) < SIGN_TOL, f"{name} = {value:.4f}, tolerance {SIGN_TOL:.4f}"
    # a sign squared is 1, so the moments above are not trivially zero
    assert np.all(signs * signs == 1.0)


def _sparse_pair(n: int, nnz: int, seed: int):
    rng = np.random.default_rng(seed)
    theta = np.zeros(n)
    phi = np.zeros(n)
    support = rng.choice(n, size=2 * nnz, replace=False)
    theta[support[: nnz + nnz // 2]] = rng.uniform(0.5, 1.5, nnz + nnz // 2)
    phi[support[nnz // 2 : 2 * nnz]] = rng.uniform(0.5, 1.5, 2 * nnz - nnz // 2)
    return theta, phi


def test_tug_of_war_inner_products_are_unbiased_and_standard_ones_are_not():
    """E_{h,xi}[(H theta) . (H phi)] = theta . phi for tug-of-war (Sec. 2.2), not for standard hashing."""
    n, m, trials = 2000, 16, 8000
    theta, phi = _sparse_pair(n, 40, seed=11)
    exact = float(theta @ phi)
    estimates = {"tug_of_war": [], "standard": []}
    for s in range(trials):
        for method in estimates:
            h = Hasher(method, m, s)
            estimates[method].append(float(h.transform(theta) @ h.transform(phi)))
    tow = np.array(estimates["tug_of_war"])
    std = np.array(estimates["standard"])
    tow_err = tow.std(ddof=1) / np.sqrt(trials)
    std_err = std.std(ddof=1) / np.sqrt(trials)
    assert abs(tow.mean() - exact) < 4.5 * tow_err, (tow.mean(), exact, tow_err)
    # standard hashing adds sum_{i != j} theta_i phi_j Pr[h(i) = h(j)] ~ (sum theta sum phi - theta.phi) / m
    assert std.mean() - exact > 10 * std_err, (std.mean(), exact, std_err)
    predicted_bias = (theta.sum() * phi.sum() - exact) / m
    assert abs((std.mean() - exact) - predicted_bias) < 4.5 * std_err + 0.05 * predicted_bias


@nb.njit(cache=True)
def _buckets_and_signs(method, params, m, keys):
    """h and xi of ``keys`` under every row of ``params``: [H, K] each, with the library's own kernels."""
    b = np.empty((params.shape[0], keys.shape[0]), dtype=np.int64)
    s = np.empty((params.shape[0], keys.shape[0]))
    for i in range(params.shape[0]):
        for j in range(keys.shape[0]):
            b[i, j] = bucket(STANDARD, params[i], m, keys[j])
            s[i, j] = sign(method, params[i], keys[j])
    return b, s


@pytest.fixture(scope="module")
def many_functions():
    """200,000 random (a, b, c0..c3), uniform over GF(p) with a >= 1; ~20,000 collisions a pair at m = 10."""
    rng = np.random.default_rng(2012)
    params = rng.integers(0, P, size=(200_000, 6), dtype=np.int64)
    params[:, 0] = rng.integers(1, P, size=200_000, dtype=np.int64)
    return with_modulus(params.astype(np.uint64), 10)


# consecutive keys 5..8 satisfy 5 + 8 = 6 + 7; keys 1000 and 123457 break every such relation
_KEYS = np.array([5, 6, 7, 8, 1000, 123457], dtype=np.int64)


@pytest.mark.parametrize("method", ["dependent_sign", "tug_of_war"])
def test_signs_are_uncorrelated_with_the_bucket(many_functions, method):
    """E[xi(x) xi(y) | h(x) = h(y)] = 0: a colliding pair's signs cancel on average (Sec. 2.2)."""
    b, s = _buckets_and_signs(METHOD_CODES[method], many_functions, 10, _KEYS)
    for i, j in [(0, 1), (0, 4), (4, 5)]:
        hit = b[:, i] == b[:, j]
        n = int(hit.sum())
        assert n > 15_000  # about 1/m of the 200,000 functions collide on each pair
        value = float((s[hit, i] * s[hit, j]).mean())
        # a mean of n independent +-1 products: standard error 1/sqrt(n)
        assert abs(value) < 4.5 / np.sqrt(n), f"E[xi xi | collision] = {value:.4f} over {n} collisions"
        assert abs(float((s[:, i] * s[:, j]).mean())) < 4.5 / np.sqrt(s.shape[0])
    assert abs(float(s[:, 0].mean())) < 4.5 / np.sqrt(s.shape[0])


def test_dependent_sign_is_not_four_wise_independent_and_tug_of_war_is(many_functions):
    """Four consecutive keys: E[xi5 xi6 xi7 xi8] is far from 0 when xi is a bit of the linear (a x + b) mod p."""
    n = many_functions.shape[0]
    tol = 4.5 / np.sqrt(n)  # a mean of n +-1 values, if it were 0
    _, dep = _buckets_and_signs(METHOD_CODES["dependent_sign"], many_functions, 10, _KEYS)
    _, tow = _buckets_and_signs(METHOD_CODES["tug_of_war"], many_functions, 10, _KEYS)
    dep4 = float(dep[:, :4].prod(axis=1).mean())
    tow4 = float(tow[:, :4].prod(axis=1).mean())
    assert dep4 > 0.25, f"dependent_sign E[xi5 xi6 xi7 xi8] = {dep4:.4f}"  # measured 0.33; 0 would be 4-wise
    assert abs(tow4) < tol, f"tug_of_war E[xi5 xi6 xi7 xi8] = {tow4:.4f}"
    # with no additive relation among the keys, dependent_sign's fourth moment vanishes too
    other = float(dep[:, [0, 1, 4, 5]].prod(axis=1).mean())
    assert abs(other) < tol, f"dependent_sign E[xi5 xi6 xi1000 xi123457] = {other:.4f}"


def test_every_method_is_listed():
    assert METHODS == ("none", "standard", "tug_of_war", "dependent_sign")
