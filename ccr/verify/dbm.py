"""Difference-bound matrices (Bengtsson & Yi, "Timed Automata: Semantics, Algorithms and Tools", 2004).

A DBM over clocks ``x_1 .. x_n`` (with ``x_0 = 0`` as the reference) stores in entry ``(i, j)`` an
upper bound on ``x_i - x_j``: a value ``c`` (``inf`` for none) and whether it is strict (``<``)
or not (``<=``).  Bounds are kept as two numpy arrays (values and a strictness mask) so that the
operations are vectorised: closure is Floyd-Warshall with ``k`` outermost, a single new constraint
is folded in with the O(n^2) update of the same paper.

The temporal network (``stn.py``) needs the canonical form and constraints; the zone operations
of timed-automata exploration (delay, reset, inclusion, extrapolation) live with the test suite's
reference zone checker (``tests/verify/zones.py``).

Times are floats (seconds).  Sums of the constants of a CCR show are exact enough that a tolerance
of :data:`EPS` decides ties: two bounds closer than ``EPS`` are equal, and a bound counts as tighter
only when it is so by more than ``EPS`` or by strictness.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

__all__ = ["DBM", "EPS", "INF", "close", "less_bound"]

#: Ties between float bounds closer than this (s) count as equal.
EPS = 1e-9
INF = float("inf")


def less_bound(va: FloatArray | float, sa: BoolArray | bool, vb: FloatArray | float, sb: BoolArray | bool) -> BoolArray:
    """Whether bound ``(va, sa)`` is strictly tighter than ``(vb, sb)`` (elementwise)."""
    va_ = np.asarray(va)
    vb_ = np.asarray(vb)
    # inf - inf is nan (compares False): two infinite bounds are equal and never tighter.
    with np.errstate(invalid="ignore"):
        tie = np.abs(va_ - vb_) <= EPS
        out: BoolArray = (va_ < vb_ - EPS) | (tie & np.asarray(sa) & ~np.asarray(sb))
    return out


def close(v: FloatArray, s: BoolArray) -> bool:
    """Floyd-Warshall closure in place (k outermost); ``False`` if the system is inconsistent.

    After it, every entry is the tightest bound implied by the others (the canonical form); the
    system is empty iff some diagonal entry is below ``(0, <=)``.
    """
    n = v.shape[0]
    # Without a strict bound none appears (a sum is strict only if a part is), and a bound is
    # then tighter only by value: less_bound's tie term is never true.
    plain = not s.any()
    for k in range(n):
        cv = v[:, k : k + 1] + v[k : k + 1, :]
        if plain:
            with np.errstate(invalid="ignore"):
                better = cv < v - EPS
            np.copyto(v, cv, where=better)
            d = np.diagonal(v)
            if (d < -EPS).any():
                return False
            continue
        cs = s[:, k : k + 1] | s[k : k + 1, :]
        better = less_bound(cv, cs, v, s)
        if better.any():
            v[better] = cv[better]
            s[better] = cs[better]
        d = np.diagonal(v)
        if (d < -EPS).any() or ((np.abs(d) <= EPS) & np.diagonal(s)).any():
            return False
    return True


class DBM:
    """Difference bounds over ``n`` variables (index 0 is the constant 0), kept canonical by
    every operation: the distance graphs of the temporal network (:mod:`ccr.verify.stn`).

    ``empty`` is set once an operation finds the zone empty; the arrays are then meaningless.
    """

    __slots__ = ("empty", "s", "v")

    def __init__(self, v: FloatArray, s: BoolArray, empty: bool = False) -> None:
        self.v = v
        self.s = s
        self.empty = empty

    def copy(self) -> DBM:
        """An independent copy."""
        return DBM(self.v.copy(), self.s.copy(), self.empty)

    @property
    def dim(self) -> int:
        """Number of rows (clocks + 1)."""
        return int(self.v.shape[0])

    # --- operations ---------------------------------------------------------------------------

    def canonicalize(self) -> DBM:
        """Close in place (Floyd-Warshall); marks the zone empty if inconsistent."""
        if not self.empty and not close(self.v, self.s):
            self.empty = True
        return self

    def constrain(self, i: int, j: int, c: float, strict: bool = False) -> DBM:
        """Intersect with ``x_i - x_j <= c`` (``<`` if ``strict``) and re-close in O(n^2)."""
        if self.empty:
            return self
        v, s = self.v, self.s
        # less_bound on the one entry, in plain floats (the array version costs more than the
        # test): the same comparisons, and an infinite entry against an infinite bound is a tie
        # that is never tighter (inf - inf is nan there too).
        old, old_strict = float(v[i, j]), bool(s[i, j])
        if not (c < old - EPS or (abs(c - old) <= EPS and strict and not old_strict)):
            return self
        # Negative cycle through the new edge: x_j - x_i bound plus the new one below (0, <=).
        tot = v[j, i] + c
        if tot < -EPS or (abs(tot) <= EPS and (s[j, i] or strict)):
            self.empty = True
            return self
        v[i, j] = c
        s[i, j] = strict
        # Every shortest path that improves goes x -> i -> j -> y through the new edge.
        cv = v[:, i : i + 1] + c + v[j : j + 1, :]
        if not strict and not s[:, i].any() and not s[j, :].any():
            # No path through the new edge is strict: a bound is tighter only by value (the
            # tie term of less_bound needs a strict new bound), and what it replaces turns
            # non-strict.  The same entries as the general test, in three array passes.
            with np.errstate(invalid="ignore"):
                better = cv < v - EPS
            np.copyto(v, cv, where=better)
            np.copyto(s, False, where=better)
            return self
        cs = s[:, i : i + 1] | strict | s[j : j + 1, :]
        better = less_bound(cv, cs, v, s)
        v[better] = cv[better]
        s[better] = cs[better]
        return self

    def __repr__(self) -> str:
        rows = []
        for i in range(self.dim):
            cells = []
            for j in range(self.dim):
                val = self.v[i, j]
                cells.append("inf" if np.isinf(val) else f"{'<' if self.s[i, j] else '<='}{val:g}")
            rows.append(" ".join(cells))
        return "DBM(" + ("empty" if self.empty else "; ".join(rows)) + ")"
