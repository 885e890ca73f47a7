"""Compiled damage-table look-ups and block maps of ``CrackStateSpace.propagate``.

The arithmetic of ``model.py`` (module docstring there: damage coordinate G(a), threshold
nodes), fused into one loop over the particles so that a particle-filter update costs one
pass instead of some thirty numpy temporaries. Deterministic only: the Gamma damage
increments are drawn by the caller (the numpy Generator), so seeded runs draw exactly as
before.

``_interp`` is np.interp for one query with numpy's branches and arithmetic (slope
(f_{j+1} - f_j)/(x_{j+1} - x_j) times (x - x_j) plus f_j, no fused multiply-add), so its
results are bit for bit those of np.interp on the same table; only the search differs: a
bucket index (``TableSet``) brackets the interval, so a query costs a few steps whatever the
order of the queries (np.interp needs sorted queries to be fast).

Threshold-node tables (``model._TableStack``) are concatenated in one ``TableSet``, each node
interpolated on its own table (not through offsets added to depth and damage, which cost
the old one-np.interp stack up to ~4e-10 of relative precision).
"""

from __future__ import annotations

import numba
import numpy as np


class TableSet:
    """Increasing tables a -> G concatenated (table i is rows ``start[i]:start[i + 1]`` of
    ``a_nodes``/``g_nodes``), with a bucket index per table and direction for ``_interp``:
    as many equal buckets b(x) = int((x - x_0) scale) as intervals and, per bucket, the number
    of the table's rows in lower buckets (``count``, from ``offset`` per table). b is monotone
    in x, so the interval of x lies between the last row of a lower bucket and the first of a
    higher one: a few bisection steps, whatever the order of the queries."""

    def __init__(self, a_nodes: list, g_nodes: list):
        self.start = np.cumsum([0] + [x.size for x in a_nodes], dtype=np.int64)
        self.a_nodes = np.concatenate(a_nodes).astype(float)
        self.g_nodes = np.concatenate(g_nodes).astype(float)
        self.a_index = self._index(self.a_nodes)
        self.g_index = self._index(self.g_nodes)

    def _index(self, xp: np.ndarray) -> tuple:
        s, e = self.start[:-1], self.start[1:]
        x0 = xp[s]
        scale = (e - s - 1) / (xp[e - 1] - x0)
        counts = []
        for i in range(s.size):
            bucket = ((xp[s[i]:e[i]] - x0[i]) * scale[i]).astype(np.int64)  # as in _interp
            counts.append(np.searchsorted(bucket, np.arange(bucket[-1] + 2), side="left"))
        offset = np.cumsum([0] + [c.size for c in counts[:-1]], dtype=np.int64)
        return x0, scale, offset, np.concatenate(counts).astype(np.int32)

    def arrays(self) -> tuple:
        """The kernels' table arguments: start, a_nodes, g_nodes, then both indexes."""
        return (self.start, self.a_nodes, self.g_nodes) + self.a_index + self.g_index


@numba.njit(cache=True, inline="always")
def _interp(x, xp, fp, s, e, x0, scale, count, c):
    """np.interp(x, xp[s:e], fp[s:e]) for finite, strictly increasing xp and finite fp (every
    damage table), where numpy's fallback for a NaN result never applies: numpy's branches
    and arithmetic, so the same value bit for bit; the table's bucket counts are ``count[c:]``.
    (One exit, the search outside the branches, and called outside branches: otherwise numba
    keeps reference counting the arrays on every call, several times slower.)"""
    inside = xp[s] <= x < xp[e - 1]
    b = int(((x if inside else x0) - x0) * scale)
    lo, hi = s + max(count[c + b] - 1, 0), s + count[c + b + 1]  # xp[lo] <= x < xp[hi]
    while hi - lo > 1:
        mid = (lo + hi) >> 1
        if xp[mid] <= x:
            lo = mid
        else:
            hi = mid
    if inside:
        y = fp[lo] if xp[lo] == x else (fp[lo + 1] - fp[lo]) / (xp[lo + 1] - xp[lo]) * (x - xp[lo]) + fp[lo]
    elif x != x:
        y = x
    else:
        y = fp[s] if x < xp[s] else fp[e - 1]
    return y


@numba.njit(cache=True, inline="always")
def _clip(x, lo, hi):
    """np.clip for one value (NaN stays NaN)."""
    return lo if x < lo else (hi if x > hi else x)


@numba.njit(cache=True)
def propagate_table(a_m, dg, start, a_nodes, g_nodes, ax0, ascale, aoff, acount, gx0, gscale, goff, gcount,
                    a_lo, arrest, a_failure, g_failure):
    """One block of damage ``dg`` [reference cycles] on one growing damage table G (table 0).

    g0 = G(a) (-inf below an arrest depth), g1 = g0 + dg; failed: a >= a_f or g1 >= G_f,
    crossing fraction clip((G_f - g0)/dg, 0, 1) (0 if failed before or dg = 0, NaN if not
    failed); new depth G^-1(g1), never below a, a unchanged when arrested or dg = 0, a_f when
    failed; the damage increment is 0 when arrested. Returns (a_new, failed, fraction, dg).
    """
    n = a_m.size
    a_new = np.empty(n)
    failed = np.empty(n, dtype=np.bool_)
    frac = np.empty(n)
    dg_out = np.empty(n)
    s, e = start[0], start[1]
    for p in range(n):
        a, d = a_m[p], dg[p]
        g0 = _interp(a, a_nodes, g_nodes, s, e, ax0[0], ascale[0], acount, aoff[0])
        arrested = arrest and a < a_lo
        if arrested:
            g0 = -np.inf
        already = a >= a_failure
        failed[p] = already or g0 + d >= g_failure
        if not failed[p]:
            frac[p] = np.nan
        else:
            frac[p] = 0.0 if already or not d > 0.0 else _clip((g_failure - g0) / d, 0.0, 1.0)
        moved = _interp(g0 + d, g_nodes, a_nodes, s, e, gx0[0], gscale[0], gcount, goff[0])
        moved = a if arrested or not d > 0.0 else max(moved, a)
        a_new[p] = a_failure if failed[p] else moved
        dg_out[p] = 0.0 if arrested else d
    return a_new, failed, frac, dg_out


@numba.njit(cache=True, inline="always")
def _blend(x0, x1, w):
    """(1 - w) x0 + w x1, exactly x0 (and inf) where w = 0 (``model._blend``)."""
    return (1.0 - w) * x0 + w * x1 if w > 0.0 else x0


@numba.njit(cache=True, inline="always")
def _level(g, a, a_lo, arrest, g_failure, a_failure):
    """(G, remaining damage G_f - G) of one node's table at depth a, from g = the table at a:
    G = -inf below an arrest depth, remaining damage 0 at or beyond the failure depth."""
    if arrest and a < a_lo:
        g = -np.inf
    return g, (0.0 if a >= a_failure else g_failure - g)


@numba.njit(cache=True)
def node_levels(a_m, node, start, a_nodes, g_nodes, ax0, ascale, aoff, acount, a_lo, arrest, g_failure, a_failure):
    """(G_i(a), remaining damage G_f,i - G_i(a)) per query on node i = ``node`` (``_level``)."""
    g0 = np.empty(a_m.size)
    rem = np.empty(a_m.size)
    for p in range(a_m.size):
        a, i = a_m[p], node[p]
        g = _interp(_clip(a, a_lo[i], a_failure), a_nodes, g_nodes, start[i], start[i + 1], ax0[i], ascale[i],
                    acount, aoff[i])
        g0[p], rem[p] = _level(g, a, a_lo[i], arrest[i], g_failure[i], a_failure)
    return g0, rem


@numba.njit(cache=True)
def node_depths(g, node, start, a_nodes, g_nodes, gx0, gscale, goff, gcount, g_failure):
    """G_i^-1(g) per query on node i = ``node``."""
    out = np.empty(g.size)
    for p in range(g.size):
        i = node[p]
        out[p] = _interp(_clip(g[p], 0.0, g_failure[i]), g_nodes, a_nodes, start[i], start[i + 1], gx0[i], gscale[i],
                         gcount, goff[i])
    return out


@numba.njit(cache=True)
def propagate_nodes(a_m, dg, node, weight, start, a_nodes, g_nodes, ax0, ascale, aoff, acount, gx0, gscale, goff,
                    gcount, a_lo, arrest, g_failure, a_failure):
    """One block of damage ``dg`` between threshold nodes i = ``node`` and i + 1 (``weight`` w on i + 1).

    Per node j in (i, i + 1): G_j(a) and the remaining damage L_j (``_level``); depth
    a_j = G_j^-1(G_j(a) + dg), never below a (a itself when arrested on j or dg = 0). Blended:
    L = (1 - w) L_i + w L_j; failed: a >= a_f or dg > 0 and dg >= L (fraction clip(L/dg, 0, 1),
    0 if failed before, NaN if not failed); a_new = min((1 - w) a_i + w a_j, a_f), a_f when failed; the damage
    increment is 0 when arrested (L = inf). Returns (a_new, failed, fraction, dg).
    """
    n = a_m.size
    a_new = np.empty(n)
    failed = np.empty(n, dtype=np.bool_)
    frac = np.empty(n)
    dg_out = np.empty(n)
    for p in range(n):
        a, d, w = a_m[p], dg[p], weight[p]
        i, j = node[p], node[p] + 1
        g_i = _interp(_clip(a, a_lo[i], a_failure), a_nodes, g_nodes, start[i], start[j], ax0[i], ascale[i], acount,
                      aoff[i])
        g_j = _interp(_clip(a, a_lo[j], a_failure), a_nodes, g_nodes, start[j], start[j + 1], ax0[j], ascale[j],
                      acount, aoff[j])
        g_i, rem_i = _level(g_i, a, a_lo[i], arrest[i], g_failure[i], a_failure)
        g_j, rem_j = _level(g_j, a, a_lo[j], arrest[j], g_failure[j], a_failure)
        a_i = _interp(_clip(g_i + d, 0.0, g_failure[i]), g_nodes, a_nodes, start[i], start[j], gx0[i], gscale[i],
                      gcount, goff[i])
        a_j = _interp(_clip(g_j + d, 0.0, g_failure[j]), g_nodes, a_nodes, start[j], start[j + 1], gx0[j], gscale[j],
                      gcount, goff[j])
        a_i = a if g_i == -np.inf or not d > 0.0 else max(a_i, a)
        a_j = a if g_j == -np.inf or not d > 0.0 else max(a_j, a)
        rem = _blend(rem_i, rem_j, w)
        already = a >= a_failure
        failed[p] = already or (d > 0.0 and d >= rem)
        if not failed[p]:
            frac[p] = np.nan
        else:
            frac[p] = 0.0 if already else _clip(rem / d, 0.0, 1.0)
        a_new[p] = a_failure if failed[p] else min(_blend(a_i, a_j, w), a_failure)
        dg_out[p] = 0.0 if np.isinf(rem) else d
    return a_new, failed, frac, dg_out
