"""Operation sets that make every block's update generic over numpy arrays
and casadi symbols.

Each block in :mod:`workbench.sim` is written once as a pure function
``step(state, inputs, params, ops)``. ``ops`` supplies the few operations
whose exact form is non-smooth:

* :data:`NUMPY` - exact, on numpy arrays shaped ``(n, B)`` (``B`` scenarios
  side by side) or ``(n,)``;
* :class:`CasadiOps` ``(sharpness=None)`` - exact, on casadi SX/MX
  (``fmin``/``fmax``/``if_else``): used to generate the compiled fast path;
* :class:`CasadiOps` ``(sharpness=k)`` - smooth relaxation for gradient-based
  tuning: softplus saturation, log-sum-exp maximum, sigmoid comparisons. As
  ``k -> inf`` it converges to the exact set (tested in
  ``tests/sim/test_ops.py`` and ``tests/sim/test_engine.py``).

Comparisons return indicator values (0/1 exactly, or a sigmoid in (0, 1)) so
that switching logic is written as arithmetic blending
``where(c, a, b) = c*a + (1-c)*b`` in the relaxed case.
"""

from __future__ import annotations

import numpy as np

__all__ = ["NumpyOps", "CasadiOps", "NUMPY"]


class NumpyOps:
    """Exact operations on numpy arrays (vectorized over scenarios)."""

    exact = True
    name = "numpy"

    @staticmethod
    def mv(A, x):
        """Matrix-vector product; ``A`` is ``(n, m)`` (shared) or ``(B, n, m)``
        (one matrix per scenario) and ``x`` is ``(m, B)``."""
        if A.ndim == 3:
            return np.einsum("bij,jb->ib", A, x)
        return A @ x

    @staticmethod
    def sat(x, lo, hi):
        return np.minimum(np.maximum(x, lo), hi)

    @staticmethod
    def max(a, b):
        return np.maximum(a, b)

    @staticmethod
    def min(a, b):
        return np.minimum(a, b)

    @staticmethod
    def abs(x):
        return np.abs(x)

    @staticmethod
    def lt(a, b):
        """Indicator of ``a < b`` (1.0 or 0.0)."""
        return (a < b).astype(float) if isinstance(a < b, np.ndarray) else float(a < b)

    @staticmethod
    def where(c, a, b):
        """``a`` where the indicator ``c`` is 1, else ``b``."""
        return np.where(np.asarray(c) > 0.5, a, b)

    @staticmethod
    def exp(x):
        return np.exp(x)

    @staticmethod
    def quantize(x, q):
        """``x`` rounded to the nearest multiple of the step ``q > 0`` (a constant)."""
        return q * np.floor(x / q + 0.5)

    @staticmethod
    def vcat(rows):
        return np.concatenate([np.atleast_2d(r) if np.ndim(r) < 2 else r for r in rows], axis=0)

    def deferred(self, fn, x, args, unchanged):
        """``fn(x, *args, ops)``: a block of the step whose value only feeds the next state and
        equals ``x`` wherever the indicator ``unchanged(x, *args, ops)`` is 1. Evaluated here as
        written; the compiled step (:func:`workbench.sim.compiled.split_step`) evaluates it only
        for the scenarios that need it."""
        return fn(x, *args, self)

    # -- small matrices of a batch (the RST re-solve, workbench.sim.rst): an entry is a float
    # or a (B,) array, a matrix a (B, r, c) array (one per scenario)
    @staticmethod
    def le(a, b):
        """Indicator of ``a <= b``."""
        return (a <= b).astype(float) if isinstance(a <= b, np.ndarray) else float(a <= b)

    @staticmethod
    def sqrt(x):
        return np.sqrt(x)

    @staticmethod
    def mat(rows):
        """The matrix of entry rows (entries broadcast to one batch)."""
        flat = np.broadcast_arrays(*[np.asarray(e, float) for r in rows for e in r])
        return np.stack(flat, axis=-1).reshape(flat[0].shape + (len(rows), len(rows[0])))

    @staticmethod
    def mm(A, B):
        return np.matmul(A, B)

    @staticmethod
    def mscale(M, s):
        """``M / s`` with ``s`` an entry (one number per scenario)."""
        return M / np.asarray(s, float)[..., None, None]

    @staticmethod
    def mwhere(c, A, B):
        return np.where(np.asarray(c)[..., None, None] > 0.5, A, B)

    @staticmethod
    def sub(M, r0, r1, c0, c1):
        return M[..., r0:r1, c0:c1]

    @staticmethod
    def squarings_bound(q, bound):
        """How many conditional squarings to apply: the batch's largest count (the rest are
        no-ops)."""
        return int(np.max(q, initial=0)) if np.size(q) else 0


NUMPY = NumpyOps()


class CasadiOps:
    """casadi operations, exact (``sharpness=None``) or smooth.

    Parameters
    ----------
    sharpness : float or None
        ``None``: exact ``fmin``/``fmax``/``if_else``. A positive number ``k``:
        smooth relaxations whose error shrinks like ``1/k`` (in the units of
        the argument, so arguments are normalized by the caller where needed):
        ``max(a, b) = b + softplus(k (a - b)) / k``,
        ``sat`` from two softplus maxima, ``lt(a, b) = sigmoid(k (b - a))``.
    """

    def __init__(self, sharpness=None):
        import casadi as ca  # here, not at module top: the numpy evaluator runs without casadi

        self.ca = ca
        self.k = sharpness
        self.exact = sharpness is None
        self.name = "casadi" if sharpness is None else f"casadi-smooth(k={sharpness:g})"

    def mv(self, A, x):
        return self.ca.mtimes(A, x)

    def _softplus(self, x):
        ca = self.ca
        # numerically safe softplus: log(1 + e^x) = max(x, 0) + log(1 + e^-|x|)
        return ca.fmax(x, 0) + ca.log1p(ca.exp(-ca.fabs(x)))

    def max(self, a, b):
        if self.exact:
            return self.ca.fmax(a, b)
        return b + self._softplus(self.k * (a - b)) / self.k

    def min(self, a, b):
        if self.exact:
            return self.ca.fmin(a, b)
        return a - self._softplus(self.k * (a - b)) / self.k

    def sat(self, x, lo, hi):
        return self.min(self.max(x, lo), hi)

    def abs(self, x):
        if self.exact:
            return self.ca.fabs(x)
        # smooth |x| = sqrt(x^2 + 1/k^2)
        return self.ca.sqrt(x * x + 1.0 / self.k ** 2)

    def lt(self, a, b):
        if self.exact:
            return a < b
        return 1.0 / (1.0 + self.ca.exp(-self.k * (b - a)))

    def where(self, c, a, b):
        if self.exact:
            return self.ca.if_else(c, a, b)
        return c * a + (1 - c) * b

    def exp(self, x):
        return self.ca.exp(x)

    def quantize(self, x, q):
        """Exact: ``x`` rounded to the nearest multiple of ``q > 0``; smooth: ``x``, the
        staircase's mean line (its derivative is zero almost everywhere, useless to a gradient)."""
        if not self.exact:
            return x
        return q * self.ca.floor(x / q + 0.5)

    def vcat(self, rows):
        return self.ca.vertcat(*rows)

    def deferred(self, fn, x, args, unchanged):
        """:meth:`NumpyOps.deferred`: traced as written (the virtual machine, the relaxed model)."""
        return fn(x, *args, self)

    # -- small matrices (one scenario): see NumpyOps
    def le(self, a, b):
        if self.exact:
            return a <= b
        return self.lt(a, b)

    def sqrt(self, x):
        return self.ca.sqrt(x)

    def mat(self, rows):
        return self.ca.vertcat(*[self.ca.horzcat(*r) for r in rows])

    def mm(self, A, B):
        return self.ca.mtimes(A, B)

    @staticmethod
    def mscale(M, s):
        return M / s

    def mwhere(self, c, A, B):
        return self.where(c, A, B)

    @staticmethod
    def sub(M, r0, r1, c0, c1):
        return M[r0:r1, c0:c1]

    @staticmethod
    def squarings_bound(q, bound):
        """A traced count is symbolic: every one of the ``bound`` conditional squarings."""
        return bound
