"""Exact (zero-order-hold, matrix-exponential) discretization of the linear
blocks and the generic linear step shared by all of them."""

from __future__ import annotations

import control
import numpy as np
import scipy.linalg as sla

__all__ = ["zoh", "DiscreteLTI", "discretize", "lti_output", "lti_update"]


def zoh(A, B, h):
    """ZOH discretization ``(Phi, Gamma)`` of ``x' = A x + B u`` at step ``h``:
    ``expm([[A, B], [0, 0]] h)``. ``A`` may be batched ``(..., n, n)``."""
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    n, m = A.shape[-1], B.shape[-1]
    M = np.zeros(A.shape[:-2] + (n + m, n + m))
    M[..., :n, :n] = A * h
    M[..., :n, n:] = B * h
    E = expm_small(M)
    return E[..., :n, :n], E[..., :n, n:]


def expm_small(M):
    """Matrix exponential of small (batched) matrices by scaling and
    squaring with an order-16 Taylor polynomial (relative error ~1e-16 once
    the scaled norm is <= 1/2); much faster than :func:`scipy.linalg.expm`
    for the 2-8 state blocks here and vectorized over the batch."""
    M = np.asarray(M, float)
    nrm = np.max(np.sum(np.abs(M), axis=-1))
    sq = max(0, int(np.ceil(np.log2(nrm))) + 1) if nrm > 0 else 0
    A = M / 2.0 ** sq
    n = M.shape[-1]
    E = np.broadcast_to(np.eye(n), M.shape).copy()
    term = E.copy()
    for k in range(1, 17):
        term = term @ A / k
        E = E + term
    for _ in range(sq):
        E = E @ E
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
