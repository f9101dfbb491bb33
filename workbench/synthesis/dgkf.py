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
(finite, stabilizing, positive semidefinite; for the γ test's verdicts also a solution by its
residual) rather than trusted.  Plain
matrices in and out; nothing here knows about HinfResult or verification,
which the caller (:mod:`workbench.synthesis.regularized`) does on the original plant.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from workbench.errors import OK

__all__ = ["RegularSolution", "central_controller", "gamma_min", "regularize", "solve_ares", "gamma_test",
           "are_residual", "ARE_RESIDUAL_RTOL",
           "riccati_bracket", "riccati_assumptions", "GammaBracket", "FEASIBLE", "INFEASIBLE", "UNKNOWN"]

#: Relative tolerance on the eigenvalues of X, Y (>= -tol * max eig) and on
#: the closed-loop Hamiltonian being stable (Re < 0).
_PSD_RTOL = 1e-9
#: Largest relative residual (:func:`are_residual`) of an ARE solution that :func:`gamma_test`
#: takes as one (its verdicts are certificates; a controller built from a solution is verified).
#: scipy's ``solve_continuous_are`` does not always refuse a Hamiltonian with eigenvalues on the
#: imaginary axis: it can return a matrix whose closed loop is stable and which is positive
#: definite but solves nothing (relative residual 0.3 on a random 5-state plant with D11 != 0,
#: Hamiltonian eigenvalues at |Re λ| / |λ| ~ 1e-15, at every other γ of a 3 % band below the
#: optimum), so that a γ below the optimum read "feasible". The solutions of a synthesis are at
#: rounding (median 4e-14 on the DC motor's mixed-sensitivity problem, whose non-solutions are
#: at 0.5-1); 1e-6 is far from both.
ARE_RESIDUAL_RTOL = 1e-6


def are_residual(a, b, q, r, X, s=None) -> float:
    r"""The relative residual of ``X`` in ``a^T X + X a − (X b + s) r^{-1} (b^T X + s^T) + q = 0``.

    Returns
    -------
    float
        ``‖res‖_1 / (2 ‖a^T X‖_1 + ‖(X b + s) r^{-1} (b^T X + s^T)‖_1 + ‖q‖_1)``: rounding
        (~1e-15) for a solution, of order 1 for a matrix that solves nothing; ``inf`` when ``X``
        is not finite.
    """
    if not np.all(np.isfinite(X)):
        return np.inf
    s = np.zeros((a.shape[0], b.shape[1])) if s is None else s
    G = (X @ b + s) @ np.linalg.solve(r, b.T @ X + s.T)
    aX = a.T @ X
    res = aX + aX.T - G + q
    scale = 2.0 * np.linalg.norm(aX, 1) + np.linalg.norm(G, 1) + np.linalg.norm(q, 1)
    return float(np.linalg.norm(res, 1) / max(scale, 1e-300))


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
    """X finite, positive semidefinite and stabilizing for ``a - b r^-1 b^T X``.

    No residual test here (unlike :func:`gamma_test`'s verdicts): what is built from these
    solutions is a controller, verified on the plant by the caller; on the DC motor's
    near-integrator weight (1/(s + 1e-8)) a Y of relative residual ~1 still gives the
    loop-shifted central controller that verifies at 1.001 × the certified bracket's end."""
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


# ---------------------------------------------------------------------------
# The gamma test of the general problem (D11 != 0), and a certified bracket
# ---------------------------------------------------------------------------
#: Verdicts of :func:`gamma_test`.
FEASIBLE, INFEASIBLE, UNKNOWN = "feasible", "infeasible", "unknown"
#: Relative margins an "infeasible" verdict of :func:`gamma_test` must clear to be more than
#: rounding: an eigenvalue of X or Y below ``-_PSD_CERT_RTOL`` times its scale (a genuine
#: failure near the optimum is X blowing up through infinity, an eigenvalue of the order of
#: the largest; a near-integrator weight at 1e-8 rad/s gave spurious -1e-6 of the scale in
#: Y), ``rho(XY)`` beyond ``gamma^2 (1 + _CERT_RTOL)``, a Hamiltonian eigenvalue with
#: ``|Re λ| <= _AXIS_RTOL |λ|``.
_PSD_CERT_RTOL = 1e-3
_CERT_RTOL = 1e-4
_AXIS_RTOL = 1e-10


def _orth_complement(M, side):
    """Orthonormal basis of the left (``side="left"``: columns U with U^T M = 0) or right
    (rows V with M V^T = 0) complement of a full-rank real matrix."""
    if side == "left":
        U, _, _ = np.linalg.svd(M, full_matrices=True)
        return U[:, M.shape[1]:]
    _, _, Vt = np.linalg.svd(M, full_matrices=True)
    return Vt[M.shape[0]:, :]


def _ric_general(a, b, q, r, s):
    """Stabilizing solution of ``a^T X + X a − (X b + s) r^{-1} (b^T X + s^T) + q = 0`` or
    ``(None, verdict, why)``: INFEASIBLE when the Hamiltonian has an eigenvalue on the
    imaginary axis (no stabilizing solution exists), UNKNOWN when the solver failed otherwise.
    A returned matrix counts only when it solves the equation (:func:`are_residual` at most
    :data:`ARE_RESIDUAL_RTOL`) and stabilizes."""
    try:
        with np.errstate(all="ignore"):
            X = sla.solve_continuous_are(a, b, 0.5 * (q + q.T), 0.5 * (r + r.T), s=s)
        # a returned X that does not solve the equation is no solution (scipy can return one
        # when the Hamiltonian has eigenvalues on the axis): then the Hamiltonian decides below
        if are_residual(a, b, 0.5 * (q + q.T), 0.5 * (r + r.T), 0.5 * (X + X.T), s) <= ARE_RESIDUAL_RTOL:
            X = 0.5 * (X + X.T)
            lam = np.linalg.eigvals(a - b @ np.linalg.solve(r, b.T @ X + s.T))
            if np.all(lam.real < -_PSD_RTOL * np.maximum(np.abs(lam), 1e-12)):
                return X, FEASIBLE, ""
    except (np.linalg.LinAlgError, ValueError):
        pass
    ri = np.linalg.inv(r)
    a1 = a - b @ ri @ s.T
    H = np.block([[a1, -b @ ri @ b.T], [-(q - s @ ri @ s.T), -a1.T]])
    lam = np.linalg.eigvals(H)
    # relative to |λ| itself: a slow but genuine mode (a weight's pole at -1e-6 rad/s gives
    # ±1e-6) is off the axis however large ||H|| is; only an exact 0 needs the absolute term
    if np.any(np.abs(lam.real) <= _AXIS_RTOL * np.abs(lam) + 1e-15 * np.linalg.norm(H, 1)):
        return None, INFEASIBLE, "the Hamiltonian has an eigenvalue on the imaginary axis"
    return None, UNKNOWN, "no stabilizing ARE solution found, and no imaginary-axis eigenvalue"


def gamma_test(A, B1, B2, C1, C2, D11, D12, D21, gamma):
    r"""Does a stabilizing controller with ``||T_zw||_inf < gamma`` exist? ``(verdict, why)``.

    The general (``D11 != 0``) conditions of Glover & Doyle (1988, Syst. Control Lett. 11) in
    the form of Zhou, Doyle & Glover (1996, §17.1; the form SB10AD implements): with the
    controls and measurements normalized (``D12^T D12 = I``, ``D21 D21^T = I``), a
    controller exists iff

    (i) ``gamma > max(σ̄(D12⊥^T D11), σ̄(D11 D21⊥^T))``;
    (ii) the stabilizing solution X of the ARE of
    ``R = [D11 D12]^T [D11 D12] − diag(γ² I, 0)`` exists and ``X ⪰ 0``;
    (iii) likewise Y of the dual ARE; (iv) ``ρ(XY) < γ²``;

    under the standing assumptions: (A, B2) stabilizable, (C2, A) detectable, D12 full
    column rank, D21 full row rank, and the pencils ``[A − jωI, B2; C1, D12]``,
    ``[A − jωI, B1; C2, D21]`` of full column / row rank for every ω.

    Returns
    -------
    (str, str)
        ``"feasible"``, ``"infeasible"`` (one of the conditions fails by more than rounding:
        then no controller reaches gamma, so gamma is a lower bound on the optimum when the
        standing assumptions hold) or ``"unknown"`` (a condition is within rounding of its
        limit, or the ARE solver failed for no reason that certifies anything); and why.
    """
    data = _normalized(A, B1, B2, C1, C2, D11, D12, D21)
    if data is None:
        return UNKNOWN, "D12 or D21 is rank deficient (a singular problem)"
    return _gamma_test_normalized(data, gamma)


@dataclass(frozen=True)
class _Normalized:
    """The γ-independent part of :func:`gamma_test`: the plant with its controls and
    measurements normalized, and the D11 bound. A bisection computes it once."""
    A: np.ndarray
    B1: np.ndarray
    C1: np.ndarray
    D11: np.ndarray
    B2n: np.ndarray
    D12n: np.ndarray
    C2n: np.ndarray
    D21n: np.ndarray
    dmax: float
    D1: np.ndarray          # [D11 D12n]
    Dc: np.ndarray          # [D11; D21n]
    qx: np.ndarray          # C1^T C1, the X-ARE's q
    qy: np.ndarray          # B1 B1^T, the Y-ARE's q
    sizes: tuple            # ||q||_2 / ||A||_2 of the X- and Y-ARE: the scale of a solution


def _normalized(A, B1, B2, C1, C2, D11, D12, D21):
    """:class:`_Normalized` of the plant, or None when D12 or D21 is rank deficient."""
    nw, nz = B1.shape[1], C1.shape[0]
    nu, ny = B2.shape[1], C2.shape[0]
    try:
        Ru, Ry = _inv_sqrt(D12.T @ D12), _inv_sqrt(D21 @ D21.T)
    except ValueError:
        return None
    B2n, D12n, C2n, D21n = B2 @ Ru, D12 @ Ru, Ry @ C2, Ry @ D21
    d_row = _orth_complement(D12n, "left").T @ D11 if nz > nu else np.zeros((0, nw))
    d_col = D11 @ _orth_complement(D21n, "right").T if nw > ny else np.zeros((nz, 0))
    dmax = max([np.linalg.norm(d_row, 2) if d_row.size else 0.0, np.linalg.norm(d_col, 2) if d_col.size else 0.0])
    qx, qy = C1.T @ C1, B1 @ B1.T
    sizes = tuple(np.linalg.norm(q, 2) / max(np.linalg.norm(A, 2), 1e-300) for q in (qx, qy))
    return _Normalized(A, B1, C1, D11, B2n, D12n, C2n, D21n, dmax, np.hstack([D11, D12n]), np.vstack([D11, D21n]),
                       qx, qy, sizes)


def _gamma_block(g2, k, m):
    """``diag(g2 I_k, 0_m)``, the same matrix as ``scipy.linalg.block_diag(g2 * eye(k), zeros((m, m)))``
    without its argument handling (a third of a bisection step's time on a 10-state plant)."""
    out = np.zeros((k + m, k + m))
    out[np.arange(k), np.arange(k)] = g2
    return out


def _gamma_test_normalized(data: _Normalized, gamma):
    """:func:`gamma_test` at ``gamma`` on the normalized plant (the same operations)."""
    A, B1, C1, D11, B2n, D12n, C2n, D21n = (data.A, data.B1, data.C1, data.D11, data.B2n, data.D12n, data.C2n,
                                            data.D21n)
    nw, nz = B1.shape[1], C1.shape[0]
    nu, ny = B2n.shape[1], C2n.shape[0]
    g2 = float(gamma) ** 2
    dmax = data.dmax
    if gamma <= dmax:
        return INFEASIBLE, f"gamma is not above the D11 bound {dmax:.6g} (Parrott at infinite frequency)"
    D1, Dc = data.D1, data.Dc
    R = D1.T @ D1 - _gamma_block(g2, nw, nu)
    X, v, why = _ric_general(A, np.hstack([B1, B2n]), data.qx, R, C1.T @ D1)
    if X is None:
        return v, "X: " + why
    Rt = Dc @ Dc.T - _gamma_block(g2, nz, ny)
    Y, v, why = _ric_general(A.T, np.hstack([C1.T, C2n.T]), data.qy, Rt, B1 @ Dc.T)
    if Y is None:
        return v, "Y: " + why
    for name, M, size in (("X", X, data.sizes[0]), ("Y", Y, data.sizes[1])):
        ev = np.linalg.eigvalsh(M)
        # the size of a solution the data can produce (||q|| / ||a||), so that a solution
        # that is 0 to rounding (Y of a plant with D21 square: no measurement-free noise)
        # is not read as indefinite
        scale = max(np.max(np.abs(ev)), size, 1e-300)
        # a solution with a null space (Y of a plant whose D21 is square) has eigenvalues
        # that are 0 to rounding: only a clearly negative one is a certificate
        if ev[0] < -_PSD_CERT_RTOL * scale:
            return INFEASIBLE, f"{name} is indefinite (eigenvalue {ev[0]:.3e}, scale {scale:.3e})"
    rho = float(np.max(np.abs(np.linalg.eigvals(X @ Y))))
    if rho >= g2 * (1 + _CERT_RTOL):
        return INFEASIBLE, f"rho(XY) = {rho:.6g} >= gamma^2 = {g2:.6g}"
    # "feasible" within rounding: only the infeasible verdicts are certificates (the
    # bracket's lower end); the feasible end is an estimate, the verified controller is not
    return FEASIBLE, ""


@dataclass(frozen=True)
class GammaBracket:
    """A Riccati γ bisection: ``lower`` certified infeasible, ``upper`` feasible.

    Attributes
    ----------
    lower : float
        The largest γ at which :func:`gamma_test` said "infeasible" (0 if none).
    upper : float
        The smallest γ at which it said "feasible" (``inf`` if none).
    lower_why : str
        The failed condition at ``lower``.
    tests : int
        γ tests run.
    note : str
        Why the bisection stopped short of ``rtol`` (an "unknown" verdict), or "".
    """
    lower: float
    upper: float
    lower_why: str
    tests: int
    note: str = ""

    @property
    def status(self) -> str:
        """"ok" when both ends are finite and positive (a bracket), else "unknown"."""
        return OK if 0 < self.lower <= self.upper < np.inf else UNKNOWN

    @property
    def ok(self) -> bool:
        """Both ends certified."""
        return self.status == OK


def riccati_bracket(A, B1, B2, C1, C2, D11, D12, D21, upper, *, lower=0.0, rtol=1e-4, max_doublings=40,
                    max_tests=80) -> GammaBracket:
    """Bisection of :func:`gamma_test` from a first guess ``upper`` (doubled while not
    feasible), in log γ, to the relative width ``rtol``; ``lower`` is a level already known
    to be infeasible (0 if none). Both ends are certified verdicts: an "unknown" verdict
    during the doubling ends it there; during the bisection the level is stepped over (one
    test between it and the upper end), and two unknowns in a row end the bisection with
    the bracket certified so far. An "unknown" verdict during the doubling moves neither end
    (at most three are stepped over)."""
    lo, why_lo, hi = float(lower), "", np.inf
    g, n = float(upper), 0
    data = _normalized(A, B1, B2, C1, C2, D11, D12, D21)

    def test(gamma):
        # the γ-independent normalization once for the whole bisection
        if data is None:
            return UNKNOWN, "D12 or D21 is rank deficient (a singular problem)"
        return _gamma_test_normalized(data, gamma)

    unknown = []
    for _ in range(max_doublings):
        v, why = test(g)
        n += 1
        if v == FEASIBLE:
            hi = g
            break
        if v == UNKNOWN:
            # not a certificate either way: the lower end stays where it is and the doubling goes
            # on (a D-scaled plant whose scales span nine decades has its X-Hamiltonian pencil
            # "too close to the axis" for scipy at γ = 1 and a clean verdict at 2)
            unknown.append(f"{g:.6g} ({why})")
            if len(unknown) > 3:
                return GammaBracket(lo, hi, why_lo, n, note=f"unknown verdicts at gamma {', '.join(unknown)}")
        else:
            lo, why_lo = g, why
        g *= 2.0
    if not np.isfinite(hi):
        return GammaBracket(lo, hi, why_lo, n, note="no feasible gamma found"
                            + (f"; unknown verdicts at gamma {', '.join(unknown)}" if unknown else ""))
    while (hi - lo) > rtol * hi and n < max_tests:
        mid = np.sqrt(lo * hi) if lo > 0 else 0.5 * hi
        v, why = test(mid)
        n += 1
        if v == UNKNOWN:
            # a degenerate level (a double root of an ARE, a pole of the normalization) is a
            # point, not a region: step off it toward the upper end and test there. Neither
            # end moves on an unknown verdict, so both ends stay certificates (an unknown level
            # taken as feasible can put the upper end below the optimum).
            unknown.append(f"{mid:.6g} ({why})")
            mid = np.sqrt(mid * hi)
            v, why = test(mid)
            n += 1
            if v == UNKNOWN:
                unknown.append(f"{mid:.6g} ({why})")
                break
        if v == INFEASIBLE:
            lo, why_lo = mid, why
        else:
            hi = mid
    note = f"unknown verdicts at gamma {', '.join(unknown)} (stepped over; both ends are tests')" if unknown else ""
    return GammaBracket(lo, hi, why_lo, n, note=note)


def riccati_assumptions(A, B1, B2, C1, C2, D12, D21, *, rank_rtol=1e-8, axis_rtol=1e-9):
    """Whether the standing assumptions of :func:`gamma_test` hold, ``(bool, why)``.

    D12 full column rank and D21 full row rank (condition below ``1/rank_rtol``), and no
    invariant zero of ``(A, B2, C1, D12)`` or ``(A, B1, C2, D21)`` on the imaginary axis: with
    D12 of full column rank the first pencil loses rank exactly at the unobservable modes of
    ``(D12⊥^T C1, A − B2 D12^+ C1)`` (dually for D21), found by the PBH test at each
    eigenvalue with ``|Re λ| ≤ axis_rtol |λ|`` (plus rounding at λ = 0). An integrator of the
    plant that w does not drive (a DC motor's angle) fails it: its Riccati tests are then no
    certificates, whatever they say.
    """
    for name, M in (("D12", D12), ("D21", D21)):
        s = np.linalg.svd(M, compute_uv=False)
        if s.size == 0 or s[-1] <= rank_rtol * s[0] or min(M.shape) < (M.shape[1] if name == "D12" else M.shape[0]):
            return False, f"{name} is not of full {'column' if name == 'D12' else 'row'} rank (a singular problem)"
    scale = max(np.linalg.norm(A, 2), 1.0)

    def axis_modes(a, c):
        lam = np.linalg.eigvals(a)
        bad = []
        for l in lam[np.abs(lam.real) <= axis_rtol * np.abs(lam) + 1e-13 * scale]:
            M = np.vstack([a - l * np.eye(a.shape[0]), c]) if c.size else a - l * np.eye(a.shape[0])
            sv = np.linalg.svd(M, compute_uv=False)
            if sv[-1] <= 1e-10 * max(sv[0], 1e-300):
                bad.append(l)
        return bad

    D12p = np.linalg.pinv(D12)
    U = _orth_complement(D12, "left")
    bad = axis_modes(A - B2 @ D12p @ C1, U.T @ C1)
    if bad:
        return False, (f"[A - sI, B2; C1, D12] loses rank on the imaginary axis at s = {complex(bad[0]):.3g} "
                       "(a mode on the axis that z does not see through u)")
    D21p = np.linalg.pinv(D21)
    V = _orth_complement(D21, "right")
    bad = axis_modes((A - B1 @ D21p @ C2).T, (B1 @ V.T).T)
    if bad:
        return False, (f"[A - sI, B1; C2, D21] loses rank on the imaginary axis at s = {complex(bad[0]):.3g} "
                       "(a mode on the axis that w does not drive)")
    return True, ""
