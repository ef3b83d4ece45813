"""Hash families: exact GF(2^61 - 1) arithmetic, universality, 4-wise independence, unbiasedness."""

import random

import numpy as np
import pytest

from features.hashing import MERSENNE_P, METHODS, Hasher, draw_params, mulmod61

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


def test_every_method_is_listed():
    assert METHODS == ("none", "standard", "tug_of_war", "dependent_sign")
