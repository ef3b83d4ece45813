"""Hash feature maps: none, standard (eq. 3), tug-of-war (eq. 4) and dependent-sign hashing.

Bellemare, Veness & Bowling, *Sketch-Based Linear Value Function Approximation*, NIPS 2012.

A full feature vector phi in R^n is sparse and binary; we represent it by the ids of its
active features.  A hash method maps each id ``x`` to a bucket ``h(x)`` in ``[0, m)`` and a
sign ``xi(x)`` in ``{-1, +1}``; the hashed vector is ``phi_hat_i = sum_j [h(j) = i] xi(j) phi_j``.

Families (all arithmetic exact in GF(p), p = 2^61 - 1, the Mersenne prime):

* ``standard``    h(x) = ((a x + b) mod p) mod m, Carter & Wegman's universal family
  (the paper's Sec. 4.1 uses exactly this form); xi = +1.  Eq. (3).
* ``tug_of_war``  the same h, and an *independent* xi drawn from the 4-wise independent
  family of degree-3 polynomials over GF(p): xi(x) = +1 if (c0 + c1 x + c2 x^2 + c3 x^3 mod p)
  is even, else -1.  Eq. (4).  (p is odd, so P[xi = +1] = (p + 1) / 2p: a bias of 2^-62.)
* ``dependent_sign`` the common practice of scikit-learn's ``FeatureHasher`` and several RL
  codebases: the sign is a bit of the *same* hash value that picks the bucket
  (here bit 60 of v(x) = (a x + b) mod p), not an independent function.  Given for comparison.
  It is *not* correlated with h: v(x) and v(y) of two distinct keys are a pair of distinct uniform
  values of GF(p), so bit 60 and v mod m are nearly independent, and E[xi(x) xi(y) | h(x) = h(y)]
  is 0 up to O(m / p) (tested).  The inner products of Sec. 2.2 are therefore unbiased, as under
  tug-of-war.  What it lacks is 4-wise independence: v is linear in x, so four keys w, x, y, z
  with w + z = x + y (four consecutive keys, for one; tile ids are full of such quadruples) have
  v(w) + v(z) = v(x) + v(y) mod p, and their four signs are dependent:
  E[xi(5) xi(6) xi(7) xi(8)] = 0.33, not 0 (tested).  So the arguments that need fourth moments
  of xi (the variance of the sketch's inner products) do not carry over.
* ``none``        the full vector: h(x) = x, xi = +1.  Needs x < m = n.

Keys must be non-negative and below p; every feature space in this project is far smaller.

The scalar ``bucket``/``sign`` functions are numba-compiled and callable from other
compiled code; ``Hasher`` wraps them with vectorised forms for Python callers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from features.methods import MERSENNE_P, METHODS

__all__ = [
    "METHODS",
    "METHOD_CODES",
    "MERSENNE_P",
    "Hasher",
    "draw_params",
    "with_modulus",
    "mulmod61",
    "bucket",
    "sign",
    "hash_value",
    "sign_value",
    "buckets_array",
    "signs_array",
]

METHOD_CODES = {name: code for code, name in enumerate(METHODS)}
NONE, STANDARD, TUG_OF_WAR, DEPENDENT_SIGN = range(4)

# The arithmetic leaves (``_fold61``, ``mulmod61``, ``_mod``) are plain njit functions, which LLVM inlines
# into their callers, not numba's inline="always": numba copies and re-types an inlined function's IR at
# every call site, and these sit at the bottom of every hot loop's call tree.  Inlined that way they made
# the compiled trial's first compile 131 s of CPU; now it is 68 s, and the generated code is the same (no
# call is left in the loop).  The functions above them take the parameter array and stay inlined by numba:
# as plain functions, their calls kept reference-count calls on that array.
# numba promotes mixed int64/uint64 arithmetic to float64, which would silently lose bits;
# every constant in the kernels is therefore a typed uint64.
_P = np.uint64(MERSENNE_P)
_S3 = np.uint64(3)
_S60 = np.uint64(60)
_S61 = np.uint64(61)
_ONE = np.uint64(1)

# Parameter vector layout, shared with compiled callers: [a, b, c0, c1, c2, c3, floor((2^64 - 1) / m)].
N_PARAMS = 7


@nb.njit(cache=True)
def _fold61(x):
    """Reduce x < 2^64 modulo p = 2^61 - 1 (2^61 = 1 mod p)."""
    r = (x & _P) + (x >> _S61)
    if r >= _P:
        r -= _P
    return r


@intrinsic
def _mul_wide(typingctx, a, b):
    """The full 128-bit product of two uint64 as (high, low) words: one ``mul`` instruction.

    numba has no 128-bit integers; LLVM does, and lowers this to a single widening multiply.
    """
    if a != types.uint64 or b != types.uint64:
        return None
    sig = types.UniTuple(types.uint64, 2)(types.uint64, types.uint64)

    def codegen(context, builder, signature, args):
        wide = ir.IntType(128)
        product = builder.mul(builder.zext(args[0], wide), builder.zext(args[1], wide))
        low = builder.trunc(product, ir.IntType(64))
        high = builder.trunc(builder.lshr(product, ir.Constant(wide, 64)), ir.IntType(64))
        return context.make_tuple(builder, signature.return_type, [high, low])

    return sig, codegen


@nb.njit(cache=True)
def mulmod61(a, b):
    """Exact (a * b) mod (2^61 - 1) for uint64 a, b < 2^61.

    a * b = hi 2^64 + lo with hi < 2^58; mod p, 2^64 = 8 and 2^61 = 1, so
    a * b = 8 hi + (lo >> 61) + (lo & p), a sum below 2^63 that one fold reduces.
    """
    hi, lo = _mul_wide(a, b)
    return _fold61((hi << _S3) + (lo >> _S61) + (lo & _P))


@nb.njit(cache=True)
def _mod(v, m, m_inv):
    """v mod m for v < 2^61 by Barrett reduction, with m_inv = floor((2^64 - 1) / m): no division.

    q = floor(v m_inv / 2^64) undershoots v / m by less than 2, so at most two corrections.
    """
    hi, _ = _mul_wide(v, m_inv)
    r = v - hi * m
    while r >= m:
        r -= m
    return r


@nb.njit(cache=True, inline="always")
def hash_value(params, x):
    """(a x + b) mod p for uint64 key x < p: the universal hash before reduction mod m."""
    return _fold61(mulmod61(params[0], x) + params[1])


@nb.njit(cache=True, inline="always")
def sign_value(params, x):
    """c0 + c1 x + c2 x^2 + c3 x^3 mod p, by Horner's rule: the 4-wise independent polynomial."""
    v = params[5]
    v = _fold61(mulmod61(v, x) + params[4])
    v = _fold61(mulmod61(v, x) + params[3])
    v = _fold61(mulmod61(v, x) + params[2])
    return v


@nb.njit(cache=True, inline="always")
def bucket(method, params, m, key):
    """Bucket h(key) in [0, m) of a non-negative int64 key under ``method`` (a METHOD_CODES value).

    ``params[6]`` holds floor((2^64 - 1) / m), the Barrett constant of this m (``with_modulus``).
    """
    if method == NONE:
        return key
    return np.int64(_mod(hash_value(params, np.uint64(key)), np.uint64(m), params[6]))


@nb.njit(cache=True, inline="always")
def sign(method, params, key):
    """Sign xi(key) as +1.0 or -1.0 under ``method``; +1 for ``none`` and ``standard``."""
    if method == TUG_OF_WAR:
        return 1.0 - 2.0 * np.float64(sign_value(params, np.uint64(key)) & _ONE)
    if method == DEPENDENT_SIGN:
        return 1.0 - 2.0 * np.float64((hash_value(params, np.uint64(key)) >> _S60) & _ONE)
    return 1.0


@nb.njit(cache=True)
def buckets_array(method, params, m, keys):
    out = np.empty(keys.shape[0], dtype=np.int64)
    for i in range(keys.shape[0]):
        out[i] = bucket(method, params, m, keys[i])
    return out


@nb.njit(cache=True)
def signs_array(method, params, keys):
    out = np.empty(keys.shape[0], dtype=np.float64)
    for i in range(keys.shape[0]):
        out[i] = sign(method, params, keys[i])
    return out


def with_modulus(params: np.ndarray, m: int) -> np.ndarray:
    """Append the Barrett constant floor((2^64 - 1) / m) to [..., 6] parameter rows for table size m."""
    params = np.asarray(params, dtype=np.uint64)
    const = np.full(params.shape[:-1] + (1,), ((1 << 64) - 1) // int(m), dtype=np.uint64)
    return np.concatenate([params[..., :6], const], axis=-1)


def draw_params(seed: int) -> np.ndarray:
    """Draw (a, b, c0, c1, c2, c3) uniformly from GF(p) for one hash function, from ``seed``.

    ``a`` is drawn from [1, p) so that h is not constant; the sign coefficients come from the
    same stream after (a, b), so h and xi are independent draws.
    """
    rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(int(seed))))
    a = rng.integers(1, MERSENNE_P, dtype=np.int64)
    rest = rng.integers(0, MERSENNE_P, size=5, dtype=np.int64)
    return np.concatenate([[a], rest]).astype(np.uint64)


@dataclass(frozen=True)
class Hasher:
    """One hash function of a family, fixed by ``seed``.

    :param method: one of ``METHODS``.
    :param m: hash table size (for ``none``, the full feature count n).
    :param seed: the hash seed; the same seed gives the same h (and xi) in every method, so
        ``standard`` and ``tug_of_war`` with one seed share their buckets, as in Sec. 4.1.
    """

    method: str
    m: int
    seed: int = 0

    def __post_init__(self) -> None:
        if self.method not in METHOD_CODES:
            raise ValueError(f"hashing method must be one of {METHODS}, got {self.method!r}")
        if int(self.m) < 1:
            raise ValueError(f"m must be >= 1, got {self.m}")
        object.__setattr__(self, "_params", with_modulus(draw_params(self.seed), int(self.m)))

    @property
    def code(self) -> int:
        """The integer code that compiled kernels take for this method."""
        return METHOD_CODES[self.method]

    @property
    def params(self) -> np.ndarray:
        """The uint64 vector [a, b, c0, c1, c2, c3, m's Barrett constant] that compiled kernels take."""
        return self._params  # type: ignore[attr-defined]

    def _keys(self, keys) -> np.ndarray:
        k = np.ascontiguousarray(keys, dtype=np.int64).reshape(-1)
        if k.size and (k.min() < 0 or k.max() >= MERSENNE_P):
            raise ValueError("keys must lie in [0, 2^61 - 1)")
        if self.method == "none" and k.size and k.max() >= self.m:
            raise ValueError(f"method 'none' needs keys < m = {self.m}, got {int(k.max())}")
        return k

    def buckets(self, keys) -> np.ndarray:
        """h(keys): int64 array in [0, m), eq. (3)."""
        return buckets_array(self.code, self.params, int(self.m), self._keys(keys))

    def signs(self, keys) -> np.ndarray:
        """xi(keys): float64 array of +-1, eq. (4); all +1 for ``standard`` and ``none``."""
        return signs_array(self.code, self.params, self._keys(keys))

    def transform(self, theta: np.ndarray) -> np.ndarray:
        """The hashed vector H theta in R^m of a dense full vector theta in R^n."""
        theta = np.asarray(theta, dtype=np.float64)
        keys = np.arange(theta.shape[0], dtype=np.int64)
        return np.bincount(self.buckets(keys), weights=self.signs(keys) * theta, minlength=int(self.m))
