"""Grid tile coding over a box [low, high] in R^d (Sutton 1996; Sutton & Barto, Sec. 8.3.2).

There are ``tilings`` grids of ``bins[0] x ... x bins[d-1]`` tiles each.  Tile widths are
``w_d = (high_d - low_d) / (bins_d - 1)``, so that one grid of ``bins_d`` tiles covers the box
with one tile width to spare, and every displaced grid still covers the whole box with exactly
``bins_d`` tiles per dimension and no clipping.

Offset scheme (asymmetric displacement, Sutton & Barto Sec. 9.5.4): tiling ``t`` is shifted,
in dimension ``d``, by ``((t * u_d) mod tilings) / tilings`` of a tile width, with the
displacement vector ``u = displacements(tilings, dims)``.  Sutton & Barto's odd numbers
(1, 3, 5, 7, ...) keep the tilings from shifting along the diagonal together, but ``t * u_d mod T``
takes only ``T / gcd(u_d, T)`` values: with Acrobot's 48 tilings, u = 3 gives theta2 16 distinct
offsets instead of 48.  So ``u_d`` is the d-th odd number that is coprime to T and distinct from
the earlier ones modulo T.  Then every dimension gets all T offsets ``0, 1/T, ..., (T-1)/T``, for
any T.  Only if T has fewer such residues than there are dimensions (e.g. T = 6, which has two,
1 and 5) do they repeat, from the first.  For Mountain Car (T = 10) this is (1, 3), as before. For
Acrobot (T = 48) it is (1, 5, 7, 11) instead of (1, 3, 5, 7).

Observation ``x`` falls, in tiling ``t``, into tile coordinates
``c_d = floor((clip(x_d, low_d, high_d) - low_d) / w_d + offset_{t,d})`` in ``[0, bins_d)``.
Its feature id is ``t * prod(bins) + ravel(c)`` (C order), in a full space of
``tilings * prod(bins)`` state features: 10 x 9 x 9 = 810 for Mountain Car and
48 x 6^4 = 62,208 for Acrobot.  Exactly one feature per tiling is active.

A state-action feature, where a layout needs one, is ``state_id * n_actions + action``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numba as nb
import numpy as np

__all__ = ["TileCoder", "TileArrays", "tile_ids", "displacements"]


class TileArrays(NamedTuple):
    """A tile coder as the compiled ``tile_ids`` takes it (``TileCoder.kernel_args``)."""

    low: np.ndarray  # float64[d]: the box's lower bounds
    high: np.ndarray  # float64[d]: its upper bounds
    inv_width: np.ndarray  # float64[d]: reciprocal tile widths
    offsets: np.ndarray  # float64[d, tilings]: each tiling's displacement in tile widths, contiguous along tilings
    strides: np.ndarray  # int64[d]: C-order strides of one tiling's grid
    bins: np.ndarray  # int64[d]: tiles per dimension


@nb.njit(cache=True)
def tile_ids(x, tiles, out):
    """Write the ``tilings`` active feature ids of observation ``x`` (float64[d]) into ``out`` (int64[tilings]).

    ``tiles`` is the coder's ``TileArrays``; its offsets are ``TileCoder.offsets`` transposed, contiguous along
    the tilings, the loop the compiler vectorises.
    """
    low, high, inv_width, offsets, strides, bins = tiles
    n_tilings = offsets.shape[1]
    per_tiling = strides[0] * bins[0]
    for t in range(n_tilings):
        out[t] = t * per_tiling
    # Dimension by dimension, so that the clipped and scaled coordinate is computed once for all
    # tilings (the same operations in the same order as per tiling, so the same ids).
    for k in range(x.shape[0]):
        v = x[k]
        if v < low[k]:
            v = low[k]
        elif v > high[k]:
            v = high[k]
        scaled = (v - low[k]) * inv_width[k]
        top = bins[k] - 1
        stride = strides[k]
        for t in range(n_tilings):
            # scaled >= 0 and offsets >= 0, so truncation is the floor (and NaN maps alike)
            c = np.int64(scaled + offsets[k, t])
            if c > top:
                c = top
            elif c < 0:
                c = 0
            out[t] += c * stride


def displacements(tilings: int, dims: int) -> tuple[int, ...]:
    """The displacement vector u: the first odd numbers coprime to ``tilings``, distinct modulo it.

    Coprime, so that ``t * u_d mod tilings`` runs over every residue as t does (all T offsets);
    distinct modulo T, so that no two dimensions are displaced alike.  T = 1 gives (1, 1, ...).
    """
    T = int(tilings)
    if T < 1 or int(dims) < 1:
        raise ValueError(f"tilings and dims must be >= 1, got {tilings} and {dims}")
    # Every unit modulo T has an odd representative below 2T (r or r + T), so this scan finds them
    # all, in the same order as a full scan; it stops once each dimension has one.  The residues seen
    # are a set: comparing each candidate with every earlier unit made 100,000 tilings take minutes.
    units: list[int] = []
    residues: set[int] = set()
    for u in range(1, 2 * T + 1, 2):
        if len(units) == int(dims):
            break
        if u % T not in residues and math.gcd(u, T) == 1:
            units.append(u)
            residues.add(u % T)
    return tuple(units[d % len(units)] for d in range(int(dims)))


@dataclass(frozen=True)
class TileCoder:
    """Displaced grid tilings of a box; see the module docstring for the offset scheme.

    :param low: lower bounds, one per dimension (finite).
    :param high: upper bounds, one per dimension (finite, > low).
    :param tilings: number of tilings n (active features per observation).
    :param bins: tiles per dimension in each tiling, an int or one per dimension (>= 2).
    """

    low: tuple[float, ...]
    high: tuple[float, ...]
    tilings: int
    bins: tuple[int, ...]
    _arrays: dict = field(init=False, repr=False, compare=False)

    def __init__(self, low, high, tilings: int, bins) -> None:
        low_a = np.asarray(low, dtype=np.float64).reshape(-1)
        high_a = np.asarray(high, dtype=np.float64).reshape(-1)
        d = low_a.shape[0]
        if high_a.shape[0] != d:
            raise ValueError(f"low has {d} dimensions but high has {high_a.shape[0]}")
        if not (np.all(np.isfinite(low_a)) and np.all(np.isfinite(high_a))):
            raise ValueError("tile bounds must be finite; give explicit low/high for unbounded spaces")
        if np.any(high_a <= low_a):
            raise ValueError("each high bound must exceed its low bound")
        bins_a = np.broadcast_to(np.asarray(bins, dtype=np.int64).reshape(-1), (d,)).copy()
        if np.any(bins_a < 2):
            raise ValueError("bins must be >= 2 in every dimension")
        if int(tilings) < 1:
            raise ValueError(f"tilings must be >= 1, got {tilings}")
        object.__setattr__(self, "low", tuple(float(v) for v in low_a))
        object.__setattr__(self, "high", tuple(float(v) for v in high_a))
        object.__setattr__(self, "tilings", int(tilings))
        object.__setattr__(self, "bins", tuple(int(b) for b in bins_a))
        t = np.arange(self.tilings)[:, None]
        u = np.asarray(displacements(self.tilings, d), dtype=np.int64)[None, :]
        offsets = ((t * u) % self.tilings) / self.tilings
        strides = np.ones(d, dtype=np.int64)
        for k in range(d - 2, -1, -1):
            strides[k] = strides[k + 1] * bins_a[k + 1]
        arrays = {
            "low": low_a,
            "high": high_a,
            "inv_width": (bins_a - 1) / (high_a - low_a),
            "offsets": np.ascontiguousarray(offsets, dtype=np.float64),
            "offsets_by_dim": np.ascontiguousarray(offsets.T, dtype=np.float64),
            "strides": strides,
            "bins": bins_a,
        }
        object.__setattr__(self, "_arrays", arrays)

    @property
    def dims(self) -> int:
        return len(self.low)

    @property
    def n_features(self) -> int:
        """Size of the full state-feature space: tilings * prod(bins)."""
        return self.tilings * int(np.prod(self.bins))

    @property
    def offsets(self) -> np.ndarray:
        """float64[tilings, d]: each tiling's displacement, in tile widths."""
        return self._arrays["offsets"]

    @property
    def kernel_args(self) -> TileArrays:
        """The arrays ``tile_ids`` takes."""
        a = self._arrays
        return TileArrays(a["low"], a["high"], a["inv_width"], a["offsets_by_dim"], a["strides"], a["bins"])

    def ids(self, x) -> np.ndarray:
        """Active feature ids (one per tiling) of one observation."""
        out = np.empty(self.tilings, dtype=np.int64)
        tile_ids(np.asarray(x, dtype=np.float64).reshape(-1), self.kernel_args, out)
        return out

    def ids_batch(self, xs) -> np.ndarray:
        """Vectorised form: int64[N, tilings] ids of N observations, computed with numpy."""
        a = self._arrays
        xs = np.clip(np.atleast_2d(np.asarray(xs, dtype=np.float64)), a["low"], a["high"])
        scaled = (xs - a["low"]) * a["inv_width"]  # [N, d]
        coords = np.floor(scaled[:, None, :] + a["offsets"][None, :, :]).astype(np.int64)
        coords = np.clip(coords, 0, a["bins"] - 1)
        per_tiling = int(np.prod(self.bins))
        return np.arange(self.tilings)[None, :] * per_tiling + coords @ a["strides"]
