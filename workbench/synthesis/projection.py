r"""The projection (elimination) lemma: kernel bases, and the central solution.

``Psi + Gam Th Lam + (Gam Th Lam)^T < 0`` has a solution Th iff the two projections of Psi on
the kernels of ``Gam^T`` and ``Lam`` are negative definite (Gahinet & Apkarian 1994). The
projected LMIs (:mod:`~workbench.synthesis.lmi_projected`) and their reduction
(:mod:`~workbench.synthesis.lmi_reduced`) are built from the kernels; the controller variables
of the SGC LMI (:mod:`~workbench.synthesis.lmi_sgc`) from the central solution.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

__all__ = ["RANK_TOL", "PROJECTION_TOL", "kernel_basis", "central_solution", "max_eig"]

#: Relative rank tolerance of the kernels of the reduction (:mod:`workbench.synthesis.lmi_reduced`).
RANK_TOL = 1e-9
#: Relative rank tolerance of the kernels of [C2 D21] and [B2^T D12^T] that
#: define the projected LMIs (in the projected and in the reduced LMIs: the same LMIs).
PROJECTION_TOL = 1e-10


def kernel_basis(M, tol=RANK_TOL):
    """Orthonormal basis of ker M (columns); M with no rows has the identity."""
    if M.shape[0] == 0 or M.size == 0:
        return np.eye(M.shape[1])
    _, s, Vt = np.linalg.svd(M)
    r = int(np.sum(s > tol * max(float(s[0]), 1e-300))) if s.size else 0
    return Vt[r:].T


def max_eig(S):
    """Largest eigenvalue of the symmetric part of S."""
    return float(np.linalg.eigvalsh(0.5 * (S + S.T))[-1])


def central_solution(Psi, Gam, Lam):
    r"""Closed-form Th with ``Psi + Gam Th Lam + (Gam Th Lam)^T < 0``.

    The central solution of Iwasaki & Skelton (1994, Automatica 30(8),
    Thm. 1), for ``Gam`` of full column rank and ``Lam`` of full row rank:

    .. math::

        \Phi = (\rho^{-1}\Gamma\Gamma^T - \Psi)^{-1} \succ 0,\qquad
        \Theta = -\rho^{-1}\Gamma^T\Phi\Lambda^T(\Lambda\Phi\Lambda^T)^{-1};

    it exists exactly when the two projections of Psi are negative definite.
    rho is decreased until Phi > 0 and the LMI's largest eigenvalue is
    negative; the result is accepted only if that eigenvalue (computed here,
    not assumed) is below minus the rounding level of Psi.

    Returns ``(Th, max_eig, rho_inv)`` or None.
    """
    if np.linalg.matrix_rank(Gam) < Gam.shape[1] or np.linalg.matrix_rank(Lam) < Lam.shape[0]:
        return None
    scale = np.linalg.norm(Psi, 2) / max(np.linalg.norm(Gam, 2) ** 2, 1e-300)
    best = None
    first_pd = None
    for k in range(40):
        rinv = scale * 10.0 ** (0.5 * k - 3.0)
        if first_pd is not None and rinv > first_pd * 1e3:
            break
        Q = rinv * (Gam @ Gam.T) - Psi
        Q = 0.5 * (Q + Q.T)
        try:
            Lc = np.linalg.cholesky(Q)
        except np.linalg.LinAlgError:
            continue
        first_pd = rinv if first_pd is None else first_pd
        Phi = sla.cho_solve((Lc, True), np.eye(Q.shape[0]))
        Phi = 0.5 * (Phi + Phi.T)
        try:
            Th = -rinv * (Gam.T @ Phi @ Lam.T) @ np.linalg.inv(Lam @ Phi @ Lam.T)
        except np.linalg.LinAlgError:
            continue
        GTL = Gam @ Th @ Lam
        lmax = max_eig(Psi + GTL + GTL.T)
        if best is None or lmax < best[1]:
            best = (Th, lmax, rinv)
        if lmax < 0:
            break
    roundoff = 100.0 * np.finfo(float).eps * Psi.shape[0] * np.linalg.norm(Psi, 2)
    if best is None or not np.all(np.isfinite(best[0])) or best[1] >= -roundoff:
        return None
    return best
