"""Square-root balancing: the one implementation behind every balanced realization.

Three callers need a balancing similarity, each with its own numerical safeguard, and all of
them use :func:`sqrt_balancing` (from Gramian factors) or :func:`shifted_balancing` (of a
possibly unstable system, through the Gramians of ``A - shift I``):

- :func:`workbench.plant.shifted_balance`, the ``"balanced"`` realization of the generalized
  plant (``method="product"``, see :func:`shifted_balancing`);
- the preconditioning of the H∞ synthesis (:mod:`workbench.synthesis.precondition`, a floor
  on the singular values) and the X/Y balancing of the LMI routes
  (:func:`workbench.synthesis.lmi_projected.xy_balancing`, a bound on the condition number);
- balanced truncation of a controller (:func:`workbench.synthesis.implement.balanced_reduce`,
  the non-minimal part dropped).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from workbench.lti.realize import gramian_factor

__all__ = ["sqrt_balancing", "shifted_balancing"]


def sqrt_balancing(Lc, Lo, *, s_floor=None, max_cond=None, rank_rtol=None):
    """Square-root balancing from Gramian factors ``Wc = Lc Lc^T``, ``Wo = Lo Lo^T``.

    ``Lo^T Lc = U S V^T``: ``T = Lc V S^{-1/2}``, ``T^{-1} = S^{-1/2} U^T Lo^T``, so that
    ``T^{-1} Wc T^{-T} = T^T Wo T = S``.

    Parameters
    ----------
    Lc, Lo : numpy.ndarray
        Factors of the controllability and observability Gramians (n x n).
    s_floor : float, optional
        Clip S below ``s_floor * S[0]`` (an invertible T even for a nearly non-minimal system).
    max_cond : float, optional
        Raise :class:`numpy.linalg.LinAlgError` if ``S[0]/S[-1]`` is not below it.
    rank_rtol : float, optional
        Keep only the states with ``S > rank_rtol * S[0]`` (balanced truncation of the
        non-minimal part): T is then n x r and T^{-1} r x n.

    Returns
    -------
    (T, Tinv, hsv)
        The similarity, its (left) inverse and the singular values of ``Lo^T Lc`` (the Hankel
        singular values when the factors are of the Gramians), before any floor.
    """
    U, s, Vt = np.linalg.svd(Lo.T @ Lc)
    if max_cond is not None and not (s[-1] > 0 and s[0] / s[-1] < max_cond):
        raise np.linalg.LinAlgError(f"balancing is too ill-conditioned (singular values {s[0]:.2e}..{s[-1]:.2e})")
    k = s.size if rank_rtol is None else int(np.sum(s > rank_rtol * max(s[0], 1e-300)))
    sk = s[:k] if s_floor is None else np.maximum(s, s[0] * s_floor)[:k]
    return Lc @ Vt[:k].T / np.sqrt(sk), (U[:, :k] / np.sqrt(sk)).T @ Lo.T, s


def shifted_balancing(A, B, C, shift="auto", *, method="sqrt", s_floor=1e-14):
    """Balancing similarity of ``(A, B, C)`` from the Gramians of ``(A - shift I, B, C)``.

    The shift only serves to define Gramians for unstable or near-integrating systems; any
    invertible T is a valid similarity, applied by the caller to the *unshifted* matrices.

    Parameters
    ----------
    A, B, C : numpy.ndarray
    shift : float or "auto"
        rad/s; ``"auto"``: ``max(0, max Re eig A) + 1``, for a frequency-scaled A with O(1)
        poles (the synthesis' preconditioning).
    method : {"sqrt", "product"}
        ``"sqrt"``: Hammarling factors of the Gramians (:func:`workbench.lti.gramian_factor`,
        invertible) and :func:`sqrt_balancing` with ``s_floor``. ``"product"``: ``Wc`` and
        ``Wo`` by Bartels-Stewart, ``Lc`` from the eigen-decomposition of ``Wc`` (eigenvalues
        floored at 1e-14 of the largest: robust when Wc is only semi-definite numerically),
        ``Lc^T Wo Lc = U S U^T`` and ``T = Lc U S^{-1/4}`` (S floored at 1e-28 of the largest);
        the generalized plant's ``"balanced"`` realization has always been built this way, and
        the SB10AD result on it depends on the exact realization, so it is kept.
    s_floor : float
        For ``"sqrt"``, see :func:`sqrt_balancing`.

    Returns
    -------
    (T, Tinv)
    """
    n = A.shape[0]
    if isinstance(shift, str):
        if shift != "auto":
            raise ValueError(f"shift must be a number or 'auto', got {shift!r}")
        shift = max(0.0, float(np.max(np.linalg.eigvals(A).real))) + 1.0
    As = A - shift * np.eye(n)
    if method == "sqrt":
        T, Ti, _ = sqrt_balancing(gramian_factor(As, B, invertible=True), gramian_factor(As.T, C.T, invertible=True),
                                  s_floor=s_floor)
        return T, Ti
    if method != "product":
        raise ValueError(f"method must be 'sqrt' or 'product', got {method!r}")
    Wc = scipy.linalg.solve_continuous_lyapunov(As, -B @ B.T)
    Wo = scipy.linalg.solve_continuous_lyapunov(As.T, -C.T @ C)
    ew, ev = np.linalg.eigh((Wc + Wc.T) / 2)
    Lc = ev * np.sqrt(np.maximum(ew, 1e-14 * ew.max()))
    U, sv, _ = np.linalg.svd(Lc.T @ ((Wo + Wo.T) / 2) @ Lc)
    sv = np.maximum(sv, 1e-28 * sv.max())
    T = Lc @ U @ np.diag(sv ** -0.25)
    return T, np.linalg.solve(T, np.eye(n))
