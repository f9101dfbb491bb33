r"""The central controller of a plant with ``D11 != 0``: loop shifting to ``D11 = 0``.

The DGKF formulas (:mod:`workbench.synthesis.dgkf`) need ``D11 = 0``. A D-scaled or G-scaled
plant of μ-synthesis generally has ``D11 != 0``; Safonov, Limebeer & Chiang (1989, Int. J.
Control 50(6)) reduce such a problem at a level γ to one with ``D11 = 0`` by two
transformations that change no closed-loop norm relation (Zhou, Doyle & Glover, *Robust and
Optimal Control*, 1996, §17.2):

1. a constant feedthrough ``u = D_K y + u'`` (the loop shift) with ``D_K`` the Parrott
   completion (ZDG Theorem 17.1, in the coordinates where ``U^T D12 R_u = [0; I]`` and
   ``R_y D21 V^T = [0, I]``, ``U^T D11 V^T = [[M11, M12], [M21, M22]]``):

   .. math:: D_{Kn} = -M_{22} - M_{21} (γ^2 I - M_{11}^T M_{11})^{-1} M_{11}^T M_{12},
             \qquad D_K = R_u D_{Kn} R_y,

   so that ``D = (D11 + D12 D_K D21)/γ`` is a strict contraction whenever γ is above the
   D11 bound ``max(σ̄(D12⊥^T D11), σ̄(D11 D21⊥^T))``;
2. the constant unitary ``Θ = [[-D, (I - D D^T)^{1/2}], [(I - D^T D)^{1/2}, D^T]]`` closed on
   the ``(w, z)`` channels of the γ-normalized plant (Redheffer star product): a loop ``T``
   is a strict contraction and internally stable iff ``S(Θ, T)`` is, and the plant's new
   ``D11`` is 0. Its ``D22`` becomes ``D21 (I - D^T D)^{-1} D^T D12``, removed by the usual
   shift ``K' = K_0 (I + D22 K_0)^{-1}``.

The DGKF central controller ``K_0`` of the transformed plant at level 1 then gives
``K = D_K + K_0 (I + \tilde D_{22} K_0)^{-1}`` with ``||F_l(P, K)||_∞ < γ`` for the plant as
given. Nothing here is trusted: the caller (:mod:`workbench.synthesis.central`) verifies the
controller on the original plant like every other route's.

The controller is returned with its states scaled (:func:`state_scaling`, by powers of two,
exact): the central controller of the star-product plant carries copies of slow weight modes
whose input rows and output columns differ by 15 orders of magnitude (Skogestad &
Postlethwaite's p. 325 problem, the weight's pole at −1e-6 rad/s: rows 5e7, columns 1e-7), and
a closed loop in those coordinates is one that an orthogonal reduction (the Hessenberg form of
:func:`workbench.lti.freq.frequency_response`, behind μ and the margins) evaluates at ω = 0 as
14.2 where the true value is 1.18 (μ's grid peak 4.88 above the loop's own H∞ norm 1.181).
Scaled, the same transfer matrix evaluates there within 1.5e-8.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workbench.synthesis import dgkf
from workbench.synthesis.partition import PartitionedPlant

__all__ = ["parrott_feedthrough", "LoopShift", "d11_removed", "central_controller_d11", "state_scaling"]

#: ``σ̄(D)`` of the shifted, γ-normalized feedthrough must stay below ``1 - CONTRACTION_MARGIN``:
#: closer to 1, ``(I - D^T D)^{-1/2}`` amplifies rounding by more than 1e6.
CONTRACTION_MARGIN = 1e-12


def state_scaling(Ak, Bk, Ck):
    r"""A diagonal similarity of powers of two that balances each state's input and output gains.

    Parameters
    ----------
    Ak, Bk, Ck : ndarray
        A realization's state matrix, input and output matrices.

    Returns
    -------
    (Ak, Bk, Ck, d)
        ``d_i = 2^{e_i}``, ``e_i = round(½ log2(‖C_{:,i}‖ / ‖B_{i,:}‖))`` (1 where either norm is
        0), and ``(D Ak D^{-1}, D Bk, Ck D^{-1})`` with ``D = diag(d)``.

    Notes
    -----
    After the scaling ``‖C_{:,i}‖ / ‖B_{i,:}‖ ∈ [½, 2]`` for every state: a state the
    controller reads through a large gain and writes through a small one (or the reverse) is
    brought to the scale at which its signal is seen. Multiplying by a power of two is exact in
    floating point (barring under/overflow), so the transfer matrix is the same one to the last
    bit; only the rounding of later computations on the realization changes.
    """
    rb = np.linalg.norm(Bk, axis=1)
    cc = np.linalg.norm(Ck, axis=0)
    live = (rb > 0) & (cc > 0) & np.isfinite(rb) & np.isfinite(cc)
    e = np.zeros(Ak.shape[0])
    e[live] = np.round(0.5 * np.log2(cc[live] / rb[live]))
    d = np.exp2(e)
    return d[:, None] * Ak / d[None, :], d[:, None] * Bk, Ck / d[None, :], d


def _inv_sqrt(M):
    w, V = np.linalg.eigh(0.5 * (M + M.T))
    if not w[0] > 0:
        return None
    return (V / np.sqrt(w)) @ V.T


def _orth_full(M, side):
    """An orthogonal completion: ``[M⊥, M]`` (columns) for ``side="cols"``, ``[M⊥; M]`` (rows) else.
    ``M`` has orthonormal columns (rows)."""
    if side == "cols":
        U, _, _ = np.linalg.svd(M, full_matrices=True)
        return np.hstack([U[:, M.shape[1]:], M])
    _, _, Vt = np.linalg.svd(M, full_matrices=True)
    return np.vstack([Vt[M.shape[0]:, :], M])


def parrott_feedthrough(D11, D12, D21, gamma):
    r"""The feedthrough ``D_K`` of ZDG Theorem 17.1 at level ``gamma``, or None.

    Parameters
    ----------
    D11, D12, D21 : ndarray
        ``D12`` of full column rank, ``D21`` of full row rank.
    gamma : float

    Returns
    -------
    (ndarray or None, float)
        ``D_K`` (``ncon × nmeas``), None when ``D12``/``D21`` are rank deficient or γ is not
        above the D11 bound; and ``σ̄(D11 + D12 D_K D21)`` (``inf`` with None).

    Notes
    -----
    In the orthogonal coordinates of the module docstring the closed loop's feedthrough is
    ``[[M11, M12], [M21, M22 + D_Kn]]``; no ``D_K`` brings its norm below the D11 bound
    ``max(σ̄[M11, M12], σ̄[M11; M21])``, and for every γ above it the central completion at
    level γ has norm below γ (Parrott's theorem; it is the least-norm one only as γ tends to
    the bound).
    """
    nz, nu = D12.shape
    ny, nw = D21.shape
    Ru = _inv_sqrt(D12.T @ D12)
    Ry = _inv_sqrt(D21 @ D21.T)
    if Ru is None or Ry is None:
        return None, np.inf
    D12n, D21n = D12 @ Ru, Ry @ D21
    U = _orth_full(D12n, "cols")          # U^T D12n = [0; I]
    V = _orth_full(D21n, "rows")          # D21n V^T = [0, I]
    M = U.T @ D11 @ V.T
    r, c = nz - nu, nw - ny
    M11, M12, M21, M22 = M[:r, :c], M[:r, c:], M[r:, :c], M[r:, c:]
    g2 = float(gamma) ** 2
    if r and c:
        G = g2 * np.eye(c) - M11.T @ M11
        if np.linalg.eigvalsh(0.5 * (G + G.T))[0] <= 0:
            return None, np.inf
        DKn = -M22 - M21 @ np.linalg.solve(G, M11.T @ M12)
    else:
        DKn = -M22
    DK = Ru @ DKn @ Ry
    return DK, float(np.linalg.norm(D11 + D12 @ DK @ D21, 2))


@dataclass(frozen=True)
class LoopShift:
    """A plant with ``D11 = 0`` and ``D22 = 0`` equivalent at level 1 to the given one at γ.

    Attributes
    ----------
    plant : PartitionedPlant
        The transformed plant (solve it at γ = 1).
    DK : ndarray
        The feedthrough of step 1.
    D22 : ndarray
        The D22 the unitary transformation created (removed in ``plant``).
    gamma : float
        The level of the original problem.
    contraction : float
        ``σ̄`` of the γ-normalized feedthrough the unitary removed (< 1).
    """

    plant: PartitionedPlant
    DK: np.ndarray
    D22: np.ndarray
    gamma: float
    contraction: float

    def controller(self, Ak, Bk, Ck, Dk):
        """``D_K + K_0 (I + D22 K_0)^{-1}`` from ``K_0 = (Ak, Bk, Ck, Dk)`` for :attr:`plant`, its
        states scaled by :func:`state_scaling` (the module docstring says why)."""
        F = np.linalg.inv(np.eye(Dk.shape[0]) + Dk @ self.D22)
        # K_0 (I + D22 K_0)^{-1}: u = Ck x + Dk y0 with y0 = y - D22 u
        Ak2 = Ak - Bk @ self.D22 @ F @ Ck
        Bk2 = Bk @ (np.eye(self.D22.shape[0]) - self.D22 @ F @ Dk)
        Ck2 = F @ Ck
        Dk2 = F @ Dk
        Ak2, Bk2, Ck2, _ = state_scaling(Ak2, Bk2, Ck2)
        return Ak2, Bk2, Ck2, Dk2 + self.DK


def d11_removed(pl: PartitionedPlant, gamma: float):
    r"""The loop-shifted plant of ``pl`` (``D22 = 0``) at level ``gamma``, or None.

    Returns
    -------
    LoopShift or None
        None when γ is not above the D11 bound (no controller reaches γ: Parrott at infinite
        frequency) or ``D12``/``D21`` are rank deficient.

    Notes
    -----
    With ``D = (D11 + D12 D_K D21)/γ``, ``E = (I - D^T D)^{-1}`` and the γ-normalized
    ``C1/γ``, ``D12/γ`` (written ``C1``, ``D12`` below) the star product with Θ gives

    .. math::

        \tilde A = A_K + B_{1K} E D^T C_1,\quad \tilde B_1 = B_{1K} E^{1/2},\quad
        \tilde B_2 = B_2 + B_{1K} E D^T D_{12},

        \tilde C_1 = (I - D D^T)^{-1/2} C_1,\quad \tilde D_{12} = (I - D D^T)^{-1/2} D_{12},

        \tilde C_2 = C_2 + D_{21} E D^T C_1,\quad \tilde D_{21} = D_{21} E^{1/2},\quad
        \tilde D_{22} = D_{21} E D^T D_{12},\quad \tilde D_{11} = 0,

    ``A_K = A + B2 D_K C2``, ``B_{1K} = B1 + B2 D_K D21``, ``C_1 = (C1 + D12 D_K C2)/γ``.
    """
    if np.any(pl.D22 != 0):
        raise ValueError("d11_removed needs D22 = 0 (apply the D22 shift first)")
    g = float(gamma)
    DK, smax = parrott_feedthrough(pl.D11, pl.D12, pl.D21, g)
    if DK is None or not smax < g * (1 - CONTRACTION_MARGIN):
        return None
    A = pl.A + pl.B2 @ DK @ pl.C2
    B1 = pl.B1 + pl.B2 @ DK @ pl.D21
    C1 = (pl.C1 + pl.D12 @ DK @ pl.C2) / g
    D12 = pl.D12 / g
    D = (pl.D11 + pl.D12 @ DK @ pl.D21) / g
    nz, nw = D.shape
    Ew = np.linalg.inv(np.eye(nw) - D.T @ D)
    Sw = _inv_sqrt(np.linalg.inv(Ew))           # (I - D^T D)^{-1/2}
    Sz = _inv_sqrt(np.eye(nz) - D @ D.T)        # (I - D D^T)^{-1/2}
    if Sw is None or Sz is None:
        return None
    EDt = Ew @ D.T
    At = A + B1 @ EDt @ C1
    B1t = B1 @ Sw
    B2t = pl.B2 + B1 @ EDt @ D12
    C1t = Sz @ C1
    D12t = Sz @ D12
    C2t = pl.C2 + pl.D21 @ EDt @ C1
    D21t = pl.D21 @ Sw
    D22t = pl.D21 @ EDt @ D12
    plant = PartitionedPlant(At, B1t, B2t, C1t, C2t, np.zeros((nz, nw)), D12t, D21t, np.zeros_like(D22t))
    return LoopShift(plant, DK, D22t, g, smax / g)


def central_controller_d11(pl: PartitionedPlant, gamma: float):
    """The central controller of ``pl`` (``D22 = 0``, any D11) at level ``gamma``.

    Returns
    -------
    ((Ak, Bk, Ck, Dk), RegularSolution, LoopShift) or None
        None when γ is not above the D11 bound or the AREs of the transformed plant have no
        admissible solution at level 1 (:func:`workbench.synthesis.dgkf.solve_ares`).
    """
    ls = d11_removed(pl, gamma)
    if ls is None:
        return None
    p = ls.plant
    sol = dgkf.solve_ares(p.A, p.B1, p.B2, p.C1, p.C2, p.D12, p.D21, 1.0)
    if sol is None:
        return None
    Ak, Bk, Ck, Dk = dgkf.central_controller(p.A, p.B1, p.C1, sol)
    return ls.controller(Ak, Bk, Ck, Dk), sol, ls
