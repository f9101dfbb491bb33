"""Preconditioning of the synthesis problem, and the way back to a controller for P.

Before any solver sees the plant, :func:`precondition_plant` scales frequency (``s -> w0 s``),
changes the state basis (balanced, or diagonally scaled) and scales the u and y channels to
unit norm; :func:`controller_for_plant` undoes all of it in the controller, and the D22 loop
shift (:func:`d22_shift`) gives the controller for a plant with ``D22 != 0``. None of these
changes the closed-loop norm any controller achieves.
"""

from __future__ import annotations

import control
import numpy as np
import scipy.linalg as sla

from workbench.errors import IllPosedInterconnectionError
from workbench.lti.balance import sectioned_balancing, shifted_balancing
from workbench.lti.norms import ss_data
from workbench.synthesis.partition import PartitionedPlant

__all__ = ["MAX_BALANCING_COND", "auto_omega0", "precondition_plant", "unscale_controller", "d22_shift",
           "controller_for_plant"]

#: A balancing transform of larger condition number is not used (the
#: diagonally 'scaled' realization is); 1e14 would let the 24-state D-scaled
#: paper plant (benchmarks/repro_dk_scaled_plant.py) verify, but at a gamma
#: about 9 % above SB10AD's, so the safer realization is preferred.
MAX_BALANCING_COND = 1e10


def auto_omega0(A) -> float:
    """Geometric mean of the pole magnitudes, near-zero ones excluded."""
    lam = np.abs(np.linalg.eigvals(A))
    if lam.size == 0 or np.max(lam) == 0:
        return 1.0
    keep = lam[lam > 1e-3 * np.max(lam)]
    return float(np.exp(np.mean(np.log(keep))))


def precondition_plant(pl: PartitionedPlant, realization: str, omega0):
    """Frequency scaling, state transform and u/y scaling (all undone later).

    Parameters
    ----------
    pl : PartitionedPlant
        With ``D22 = 0`` (the scaled plant has D22 = 0 in any case).
    realization : {"balanced", "sectioned", "scaled", "original"}
        ``"balanced"``: square-root balancing of the shifted system
        (:func:`workbench.lti.balance.shifted_balancing`), or ``"sectioned"`` if that transform
        is not finite or its condition number reaches :data:`MAX_BALANCING_COND`;
        ``"sectioned"``: each frequency section balanced on its own
        (:func:`workbench.lti.balance.sectioned_balancing`), or ``"scaled"`` if that fails too;
        ``"scaled"``: diagonal balancing of ``[[A, B], [C, 0]]``; ``"original"``: no state
        transform, and ``w0 = 1`` unless ``omega0`` is given.
    omega0 : float, "auto" or None
        ``s -> w0 s``; None or "auto": :func:`auto_omega0`.

    Returns
    -------
    (scaled plant, info, Su, Sy)
        ``info`` describes what was done (``omega0``, the realization used, the u/y scalings,
        the condition number of the state transform); ``u = Su u~``, ``y~ = Sy y``.
    """
    A, B1, B2, C1, C2 = pl.A, pl.B1, pl.B2, pl.C1, pl.C2
    w0 = auto_omega0(A) if omega0 in (None, "auto") else float(omega0)
    if realization == "original":
        w0 = 1.0 if omega0 in (None, "auto") else w0
    sq = np.sqrt(w0)
    # s -> w0 s:  (A/w0, B/sqrt(w0), C/sqrt(w0), D) realizes P(w0 s).
    A = A / w0
    B1, B2, C1, C2 = B1 / sq, B2 / sq, C1 / sq, C2 / sq
    n = A.shape[0]
    T = Tinv = np.eye(n)
    used = realization
    if realization == "balanced":
        try:
            T, Tinv = shifted_balancing(A, np.hstack([B1, B2]), np.vstack([C1, C2]), "auto", s_floor=1e-14)
            if not (np.all(np.isfinite(T)) and np.linalg.cond(T) < MAX_BALANCING_COND):
                raise np.linalg.LinAlgError("ill-conditioned balancing transform")
        except (np.linalg.LinAlgError, ValueError, sla.LinAlgError):
            used = "sectioned"
    if used == "sectioned":
        # poles over too many decades for one balancing (a D-scaled plant): each frequency
        # section balanced on its own; the diagonal scaling is not counted (powers of two)
        try:
            T, Tinv, cond = sectioned_balancing(A, np.hstack([B1, B2]), np.vstack([C1, C2]))
            if not (np.all(np.isfinite(T)) and np.all(np.isfinite(Tinv)) and cond < MAX_BALANCING_COND):
                raise np.linalg.LinAlgError("ill-conditioned sectioned balancing")
        except (np.linalg.LinAlgError, ValueError, sla.LinAlgError):
            T = Tinv = np.eye(n)
            used = "scaled"
    if used == "scaled":
        # Diagonal scaling of the whole system matrix [[A, B], [C, 0]].
        Bf, Cf = np.hstack([B1, B2]), np.vstack([C1, C2])
        q = n + max(Bf.shape[1], Cf.shape[0])
        M = np.zeros((q, q))
        M[:n, :n], M[:n, n:n + Bf.shape[1]], M[n:n + Cf.shape[0], :n] = A, Bf, Cf
        _, (sca, _perm) = sla.matrix_balance(M, permute=False, separate=True)
        d = sca[:n]
        T, Tinv = np.diag(d), np.diag(1.0 / d)
    A = Tinv @ A @ T
    B1, B2 = Tinv @ B1, Tinv @ B2
    C1, C2 = C1 @ T, C2 @ T
    # u and y channel scaling: u = Su u~, y~ = Sy y (changes K, not the norm).
    cu = np.linalg.norm(np.vstack([B2, pl.D12]), axis=0)
    ry = np.linalg.norm(np.hstack([C2, pl.D21]), axis=1)
    Su = np.where(cu > 0, 1.0 / np.where(cu > 0, cu, 1.0), 1.0)
    Sy = np.where(ry > 0, 1.0 / np.where(ry > 0, ry, 1.0), 1.0)
    B2 = B2 * Su
    D12 = pl.D12 * Su
    C2 = Sy[:, None] * C2
    D21 = Sy[:, None] * pl.D21
    scaled = PartitionedPlant(A, B1, B2, C1, C2, pl.D11.copy(), D12, D21, np.zeros_like(pl.D22))
    info = {"omega0": w0, "realization": used, "u_scaling": Su.tolist(), "y_scaling": Sy.tolist(),
            "state_transform_cond": float(np.linalg.cond(T))}
    return scaled, info, Su, Sy


def unscale_controller(Ak, Bk, Ck, Dk, w0, Su, Sy):
    """Undo u/y scaling and s -> w0 s: K(s) = Su K~(s/w0) Sy."""
    sq = np.sqrt(w0)
    return (w0 * Ak, sq * Bk * Sy[None, :], sq * Su[:, None] * Ck, Su[:, None] * Dk * Sy[None, :])


def d22_shift(K0, D22):
    """K = K0 (I + D22 K0)^{-1}: the controller for the plant with D22 from
    the controller K0 designed for D22 = 0 (u = K0 (y - D22 u)).

    With K0 = (A, B, C, D) and E = (I + D D22)^{-1}:
    ``K = (A - B D22 E C, B (I - D22 E D), E C, E D)``.
    """
    A, B, C, D = ss_data(K0)
    nu = D.shape[0]
    Mx = np.eye(nu) + D @ D22
    if np.linalg.cond(Mx) > 1e12:
        raise IllPosedInterconnectionError("I + Dk D22 is singular: the D22 loop shift is not well posed")
    E = np.linalg.inv(Mx)
    return control.ss(A - B @ D22 @ E @ C, B @ (np.eye(D22.shape[0]) - D22 @ E @ D), E @ C, E @ D)


def controller_for_plant(Ak, Bk, Ck, Dk, pinfo, Su, Sy, D22):
    """K for P from a controller of the preconditioned plant: scalings undone
    (:func:`unscale_controller`) and, for a nonzero D22, the loop shift
    ``u = K0 (y - D22 u)`` (K0 was designed for ``y0 = y - D22 u``).  None if
    an entry is not finite."""
    Ak, Bk, Ck, Dk = unscale_controller(Ak, Bk, Ck, Dk, pinfo["omega0"], Su, Sy)
    if not all(np.all(np.isfinite(M)) for M in (Ak, Bk, Ck, Dk)):
        return None
    K = control.ss(Ak, Bk, Ck, Dk)
    return d22_shift(K, D22) if np.any(D22 != 0) else K
