"""Exact (zero-order-hold, matrix-exponential) discretization of the linear
blocks and the generic linear step shared by all of them."""

from __future__ import annotations

import control
import numpy as np
import scipy.linalg as sla

__all__ = ["zoh", "DiscreteLTI", "discretize", "lti_output", "lti_update"]


def zoh(A, B, h, ops=None, squarings=None):
    """ZOH discretization ``(Phi, Gamma)`` of ``x' = A x + B u`` at step ``h``:
    ``expm([[A, B], [0, 0]] h)``. ``A`` may be batched ``(..., n, n)``.

    With a casadi op set (``ops`` not None/numpy) ``A``, ``B`` are one
    casadi matrix each (possibly symbolic) and ``squarings`` must be given
    (see :func:`expm_small`)."""
    if ops is not None and not getattr(ops, "name", "numpy") == "numpy":
        ca = ops.ca
        n, m = A.shape[0], B.shape[1]
        M = ca.blockcat([[A * h, B * h], [ca.DM.zeros(m, n), ca.DM.zeros(m, m)]])
        E = expm_small(M, ops, squarings)
        return E[:n, :n], E[:n, n:]
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    n, m = A.shape[-1], B.shape[-1]
    M = np.zeros(A.shape[:-2] + (n + m, n + m))
    M[..., :n, :n] = A * h
    M[..., :n, n:] = B * h
    E = expm_small(M)
    return E[..., :n, :n], E[..., :n, n:]


def expm_squarings(M) -> int:
    """Squarings of :func:`expm_small` for ``M`` (numeric, batched): the
    scaled matrix has max row-sum norm <= 1/2."""
    nrm = np.max(np.sum(np.abs(np.asarray(M, float)), axis=-1))
    return max(0, int(np.ceil(np.log2(nrm))) + 1) if nrm > 0 else 0


def expm_small(M, ops=None, squarings=None):
    """Matrix exponential of small (batched) matrices by scaling and
    squaring with an order-16 Taylor polynomial (relative error ~1e-16 once
    the scaled norm is <= 1/2); much faster than :func:`scipy.linalg.expm`
    for the 2-8 state blocks here and vectorized over the batch.

    Generic over the op sets: numpy arrays (``ops`` None or numpy; the
    squarings from the batch's norm) or one casadi matrix (``ops`` a casadi
    set, e.g. symbolic in the reference model's parameters, for
    differentiation): then ``squarings`` is fixed by the caller (from a
    numeric value of ``M``, :func:`expm_squarings`; more is harmless)."""
    if ops is not None and not getattr(ops, "name", "numpy") == "numpy":
        if squarings is None:
            raise ValueError("expm_small on casadi matrices needs squarings (expm_squarings of a numeric value)")
        mm, eye, sq = ops.ca.mtimes, ops.ca.DM.eye(M.shape[0]), int(squarings)
    else:
        M = np.asarray(M, float)
        if M.ndim > 2:
            # a batch: each matrix scaled by its own norm (the result of one matrix must not
            # depend on the others in the batch)
            nrm = np.max(np.sum(np.abs(M), axis=-1), axis=-1)
            sqb = np.zeros(nrm.shape, int)
            pos = nrm > 0
            sqb[pos] = np.maximum(0, np.ceil(np.log2(nrm[pos])).astype(int) + 1)
            A = M / (2.0 ** sqb)[..., None, None]
            E = np.broadcast_to(np.eye(M.shape[-1]), M.shape).copy()
            term = E.copy()
            for k in range(1, 17):
                term = term @ A / k
                E = E + term
            for i in range(int(sqb.max(initial=0))):
                E = np.where((i < sqb)[..., None, None], E @ E, E)
            return E
        sq = expm_squarings(M)
        mm, eye = np.matmul, np.eye(M.shape[-1])
    A = M / 2.0 ** sq
    E = eye
    term = eye
    for k in range(1, 17):
        term = mm(term, A) / k
        E = E + term
    for _ in range(sq):
        E = mm(E, E)
    return E


class DiscreteLTI:
    """A discrete realization ``x+ = A x + B u``, ``y = C x + D u``."""

    def __init__(self, A, B, C, D):
        self.A, self.B, self.C, self.D = (np.atleast_2d(np.asarray(x, float)) for x in (A, B, C, D))
        n = self.A.shape[0] if np.asarray(A).size else 0
        if n == 0:
            self.A = np.zeros((0, 0))
            self.B = np.zeros((0, self.D.shape[1]))
            self.C = np.zeros((self.D.shape[0], 0))

    @property
    def n(self):
        return self.A.shape[0]


def discretize(sys: control.StateSpace, h: float) -> DiscreteLTI:
    """Exact ZOH discretization of a continuous ``StateSpace`` at step ``h``."""
    A, B, C, D = (np.asarray(x, float) for x in (sys.A, sys.B, sys.C, sys.D))
    if A.shape[0] == 0:
        return DiscreteLTI(np.zeros((0, 0)), np.zeros((0, B.shape[1])), np.zeros((C.shape[0], 0)), D)
    Phi, Gam = zoh(A, B, h)
    return DiscreteLTI(Phi, Gam, C, D)


def lti_output(x, u, blk, ops):
    """``y = C x + D u`` (generic over ``ops``)."""
    y = ops.mv(blk.D, u)
    if blk.n:
        y = y + ops.mv(blk.C, x)
    return y


def lti_update(x, u, blk, ops):
    """``x+ = A x + B u`` (generic over ``ops``)."""
    if not blk.n:
        return x
    return ops.mv(blk.A, x) + ops.mv(blk.B, u)
