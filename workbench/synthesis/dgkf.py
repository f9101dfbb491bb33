r"""The H-infinity central controller from two Riccati equations, in scipy.

For a plant with ``D11 = 0`` and ``D22 = 0`` whose ``D12`` has full column
rank and ``D21`` full row rank, Doyle, Glover, Khargonekar & Francis (1989,
IEEE TAC 34(8)), in the form without the orthogonality assumptions
``D12^T C1 = 0``, ``B1 D21^T = 0`` (Zhou, Doyle & Glover, *Robust and Optimal
Control*, 1996, Ch. 14), give: after the normalization
``u = R_u u~`` (``R_u = (D12^T D12)^{-1/2}``) and ``y~ = R_y y``
(``R_y = (D21 D21^T)^{-1/2}``), so that below B2, D12, C2, D21 are the
normalized ones, a controller with closed-loop norm < gamma exists iff the
stabilizing solutions of

.. math::

    X:\ \bar A^T X + X \bar A + X(\gamma^{-2} B_1 B_1^T - B_2 B_2^T) X
        + C_1^T (I - D_{12} D_{12}^T) C_1 = 0, \quad \bar A = A - B_2 D_{12}^T C_1,

    Y:\ \tilde A Y + Y \tilde A^T + Y(\gamma^{-2} C_1^T C_1 - C_2^T C_2) Y
        + B_1 (I - D_{21}^T D_{21}) B_1^T = 0, \quad \tilde A = A - B_1 D_{21}^T C_2,

exist with ``X >= 0``, ``Y >= 0`` and ``rho(XY) < gamma^2``.  The central
controller is

.. math::

    F = -(B_2^T X + D_{12}^T C_1),\quad L = -(Y C_2^T + B_1 D_{21}^T),\quad
    Z = (I - \gamma^{-2} Y X)^{-1},

    \dot x_k = (A + \gamma^{-2} B_1 B_1^T X + B_2 F
               + Z L (C_2 + \gamma^{-2} D_{21} B_1^T X)) x_k - Z L y,\qquad u = F x_k .

*Singular* plants (D12, D21 rank deficient, or both zero, as in most of
COMPleib) are regularized: ``z <- [z; eps x; eps u]`` and
``w <- [w; eps w_x; eps w_y]``.  The regularized closed loop contains the
original one, so a controller with regularized norm < gamma has original norm
< gamma too; as eps -> 0 the regularized optimum tends to the singular
infimum, with controller gains that grow without bound (NN3: entries
~1e9 at eps = 1e-6).  That is the standard
route to singular problems in Riccati-based tools; here it complements the
LMIs where their interior-point solution cannot follow the growth in double
precision (COMPleib NN3, see :mod:`workbench.synthesis.lmi_reduced`).

The ARE solutions come from :func:`scipy.linalg.solve_continuous_are` with
the indefinite weight ``diag(-gamma^2 I, I)``; each is checked here
(finite, stabilizing, positive semidefinite) rather than trusted.  Plain
matrices in and out; nothing here knows about HinfResult or verification,
which the caller (:mod:`workbench.synthesis.regularized`) does on the original plant.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from workbench.errors import OK

__all__ = ["RegularSolution", "central_controller", "gamma_min", "regularize", "solve_ares"]

#: Relative tolerance on the eigenvalues of X, Y (>= -tol * max eig) and on
#: the closed-loop Hamiltonian being stable (Re < 0).
_PSD_RTOL = 1e-9


def _inv_sqrt(M):
    w, V = np.linalg.eigh(0.5 * (M + M.T))
    if not w[0] > 0:
        raise ValueError("matrix is not positive definite")
    return (V / np.sqrt(w)) @ V.T


def regularize(A, B1, B2, C1, C2, D11, D12, D21, eps):
    r"""The eps-regularized plant matrices ``(A, B1, B2, C1, C2, D11, D12, D21)``.

    ``z <- [z; eps x; eps u]``, ``w <- [w; eps w_x; eps w_y]``: then
    ``D12 = [D12; 0; eps I]`` has full column rank, ``D21 = [D21, 0, eps I]``
    full row rank, and no pencil loses rank on the imaginary axis.
    """
    n, nu, ny = A.shape[0], B2.shape[1], C2.shape[0]
    nw, nz = B1.shape[1], C1.shape[0]
    B1r = np.hstack([B1, eps * np.eye(n), np.zeros((n, ny))])
    D21r = np.hstack([D21, np.zeros((ny, n)), eps * np.eye(ny)])
    C1r = np.vstack([C1, eps * np.eye(n), np.zeros((nu, n))])
    D12r = np.vstack([D12, np.zeros((n, nu)), eps * np.eye(nu)])
    D11r = np.zeros((nz + n + nu, nw + n + ny))
    D11r[:nz, :nw] = D11
    return A, B1r, B2, C1r, C2, D11r, D12r, D21r


@dataclass(frozen=True)
class RegularSolution:
    """X, Y at ``gamma`` and the normalized data the controller needs."""
    gamma: float
    X: np.ndarray
    Y: np.ndarray
    B2n: np.ndarray
    D12n: np.ndarray
    C2n: np.ndarray
    D21n: np.ndarray
    Ru: np.ndarray
    Ry: np.ndarray

    @property
    def status(self) -> str:
        """Always "ok": :func:`solve_ares` returns None instead of a failed solution."""
        return OK

    @property
    def ok(self) -> bool:
        """X, Y finite and ``rho(XY) < gamma^2`` (what :func:`solve_ares` checked)."""
        return bool(np.all(np.isfinite(self.X)) and np.all(np.isfinite(self.Y))
                    and np.max(np.abs(np.linalg.eigvals(self.X @ self.Y))) < self.gamma ** 2)


def _stabilizing_psd(a, b, r, X):
    """X finite, positive semidefinite and stabilizing for ``a - b r^-1 b^T X``."""
    if not np.all(np.isfinite(X)):
        return False
    X = 0.5 * (X + X.T)
    ev = np.linalg.eigvalsh(X)
    if ev[0] < -_PSD_RTOL * max(1.0, abs(ev[-1])):
        return False
    Acl = a - b @ np.linalg.solve(r, b.T @ X)
    lam = np.linalg.eigvals(Acl)
    return bool(np.all(lam.real < -_PSD_RTOL * np.maximum(np.abs(lam), 1e-12)))


def solve_ares(A, B1, B2, C1, C2, D12, D21, gamma):
    """The two H-infinity AREs at ``gamma`` (``D11 = 0``); a RegularSolution,
    or None when a stabilizing PSD solution does not exist or
    ``rho(XY) >= gamma^2`` (gamma below the optimum)."""
    nw, nz = B1.shape[1], C1.shape[0]
    nu, ny = B2.shape[1], C2.shape[0]
    try:
        # eps^2 below the rounding level of D12^T D12 can leave it singular in
        # double precision (a regularized D12 = [[1, 1]; 0; eps I] at eps = 1e-8);
        # a tiny but positive eigenvalue is kept: what comes of it is verified
        # on the original plant, and a threshold above the rounding level would
        # refuse the smallest eps, where near-zero optima are reached (COMPleib AC1)
        Ru, Ry = _inv_sqrt(D12.T @ D12), _inv_sqrt(D21 @ D21.T)
    except ValueError:
        return None
    B2n, D12n, C2n, D21n = B2 @ Ru, D12 @ Ru, Ry @ C2, Ry @ D21
    g2 = gamma * gamma
    a = A - B2n @ D12n.T @ C1
    q = C1.T @ (np.eye(nz) - D12n @ D12n.T) @ C1
    b = np.hstack([B1, B2n])
    r = sla.block_diag(-g2 * np.eye(nw), np.eye(nu))
    aj = (A - B1 @ D21n.T @ C2n).T
    qj = B1 @ (np.eye(nw) - D21n.T @ D21n) @ B1.T
    bj = np.hstack([C1.T, C2n.T])
    rj = sla.block_diag(-g2 * np.eye(nz), np.eye(ny))
    try:
        with np.errstate(all="ignore"):
            X = sla.solve_continuous_are(a, b, 0.5 * (q + q.T), r)
            if not _stabilizing_psd(a, b, r, X):
                return None
            Y = sla.solve_continuous_are(aj, bj, 0.5 * (qj + qj.T), rj)
            if not _stabilizing_psd(aj, bj, rj, Y):
                return None
    except (np.linalg.LinAlgError, ValueError):
        return None
    X, Y = 0.5 * (X + X.T), 0.5 * (Y + Y.T)
    if not float(np.max(np.abs(np.linalg.eigvals(X @ Y)))) < g2:
        return None
    return RegularSolution(float(gamma), X, Y, B2n, D12n, C2n, D21n, Ru, Ry)


def gamma_min(A, B1, B2, C1, C2, D12, D21, upper, *, rtol=1e-6, max_doublings=20):
    """Bisection for the smallest gamma at which :func:`solve_ares` succeeds.

    ``upper`` is a first guess, doubled while infeasible.  Returns the
    feasible end of the final bracket, or None if no gamma up to
    ``upper * 2**max_doublings`` is feasible.
    """
    hi = float(upper)
    for _ in range(max_doublings):
        if solve_ares(A, B1, B2, C1, C2, D12, D21, hi) is not None:
            break
        hi *= 2.0
    else:
        return None
    lo = 0.0
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        if solve_ares(A, B1, B2, C1, C2, D12, D21, mid) is None:
            lo = mid
        else:
            hi = mid
    return hi


def central_controller(A, B1, C1, sol: RegularSolution):
    """``(Ak, Bk, Ck, Dk)`` of the central controller at ``sol`` (un-normalized:
    from the original y to the original u), in a well-conditioned
    realization (:func:`_schur_balanced`)."""
    g2 = sol.gamma ** 2
    X, Y = sol.X, sol.Y
    F = -(sol.B2n.T @ X + sol.D12n.T @ C1)
    L = -(Y @ sol.C2n.T + B1 @ sol.D21n.T)
    Z = np.linalg.inv(np.eye(A.shape[0]) - Y @ X / g2)
    Ak = A + B1 @ B1.T @ X / g2 + sol.B2n @ F + Z @ L @ (sol.C2n + sol.D21n @ B1.T @ X / g2)
    Bk = -Z @ L @ sol.Ry
    Ck = sol.Ru @ F
    Dk = np.zeros((Ck.shape[0], Bk.shape[1]))
    return (*_schur_balanced(Ak, Bk, Ck), Dk)


def _schur_balanced(Ak, Bk, Ck):
    """The same controller in real Schur form, diagonally balanced.

    Near the singular infimum ``Ak`` is far from normal (COMPleib NN3 at
    eps = 1e-6: entries ~1e9 for poles below 3e3 rad/s), and the closed-loop
    response evaluated in double precision from that realization is wrong
    by up to 40 %.  The orthogonal Schur transform followed by the diagonal
    balancing of the triangular factor (LAPACK gebal, no permutation) brings
    the estimated error below 1e-4 there.
    """
    T, U = sla.schur(Ak, output="real")
    _, (d, _perm) = sla.matrix_balance(T, permute=False, separate=True)
    return T * (d[None, :] / d[:, None]), (U.T @ Bk) / d[:, None], (Ck @ U) * d[None, :]
