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

Plants whose poles span many decades (a D-scaled plant of D-K iteration: 1e-5 to 1e5 rad/s)
have Gramians no double-precision balancing transform can equalize; :func:`sectioned_balancing`
splits the state space into frequency sections (block-diagonal Schur form) and balances each
in its own time scale.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from workbench.lti.realize import gramian_factor

__all__ = ["sqrt_balancing", "shifted_balancing", "sectioned_balancing", "frequency_sections"]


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


def frequency_sections(lam, *, span_decades=3.0, gap_decades=1.0):
    """Group eigenvalue magnitudes into frequency sections: index arrays into ``lam``.

    Sorted ``log10 |λ|`` (zero magnitudes at 1e-300) is cut at every gap of at least
    ``gap_decades``; adjacent groups are merged while the merged span stays within
    ``span_decades``. A complex pair has one magnitude, so it is never split.
    """
    mag = np.log10(np.maximum(np.abs(np.asarray(lam)), 1e-300))
    order = np.argsort(mag, kind="stable")
    groups = [[order[0]]] if order.size else []
    for a, b in zip(order[:-1], order[1:]):
        if mag[b] - mag[a] >= gap_decades:
            groups.append([b])
        else:
            groups[-1].append(b)
    merged = []
    for g in groups:
        if merged and mag[g[-1]] - mag[merged[-1][0]] <= span_decades:
            merged[-1] = merged[-1] + g
        else:
            merged.append(list(g))
    return [np.array(g, dtype=int) for g in merged]


def sectioned_balancing(A, B, C, *, span_decades=3.0, gap_decades=1.0, s_floor=1e-14, max_sep_cond=1e8):
    r"""A similarity that balances each frequency section of ``(A, B, C)`` separately.

    The real Schur form of A, reordered by :func:`frequency_sections` (slowest first), is
    block-diagonalized by Sylvester equations (``T11 X - X T22 = -T12``), and each diagonal
    block is balanced by :func:`shifted_balancing` after scaling it to unit frequency
    (``s -> w_i s``, ``w_i`` the geometric mean of its pole magnitudes; the similarity does not
    depend on the common input/output factor). Within a section the Hankel singular values
    span what the section's dynamics give, not the whole plant's, so that a slow near
    integrator and a fast weakly coupled D-scale state do not put the transform beyond double
    precision.

    Returns
    -------
    (T, Tinv, cond)
        ``x = T x~``; ``cond`` is the condition number of T without the diagonal power-of-two
        scaling applied first (which is exact in floating point). :class:`numpy.linalg.LinAlgError`
        if the sections cannot be decoupled with a transform of condition below
        ``max_sep_cond`` (sections too close to separate).
    """
    n = A.shape[0]
    lam = np.linalg.eigvals(A)
    secs = frequency_sections(lam, span_decades=span_decades, gap_decades=gap_decades)
    if len(secs) <= 1:
        T, Ti = shifted_balancing(A, B, C, "auto", s_floor=s_floor)
        return T, Ti, float(np.linalg.cond(T))
    # a diagonal scaling of the system matrix first (LAPACK gebal, no permutation): a
    # realization with entries over many decades (a D-scale appended by series connection)
    # otherwise needs a decoupling transform as badly conditioned as itself
    q = n + max(B.shape[1], C.shape[0])
    Ms = np.zeros((q, q))
    Ms[:n, :n], Ms[:n, n:n + B.shape[1]], Ms[n:n + C.shape[0], :n] = A, B, C
    _, (dsc, _perm) = scipy.linalg.matrix_balance(Ms, permute=False, separate=True)
    dsc = dsc[:n]
    A = A * (dsc[None, :] / dsc[:, None])
    B, C = B / dsc[:, None], C * dsc[None, :]
    # ordered real Schur form: split off the slowest section, recurse on the rest
    U = np.eye(n)
    Tm = np.array(A, float)
    sizes, start = [], 0
    bounds = [np.max(np.abs(lam[s])) for s in secs[:-1]]
    for cut in bounds:
        sub = Tm[start:, start:]
        Ts, Us, k = scipy.linalg.schur(sub, output="real", sort=lambda re, im: np.hypot(re, im) <= cut * (1 + 1e-9))
        Tm[start:, start:] = Ts
        Tm[:start, start:] = Tm[:start, start:] @ Us
        U[:, start:] = U[:, start:] @ Us
        sizes.append(k)
        start += k
    sizes.append(n - start)
    if any(k == 0 for k in sizes):
        raise np.linalg.LinAlgError("frequency sections could not be separated in the Schur form")
    # block-diagonalize: x_schur = W z, W unit upper block triangular
    edges = np.cumsum([0] + sizes)
    W = np.eye(n)
    Tb = Tm.copy()
    # block (j, i) is removed with S = I + E_ji X; that changes blocks (r < j, i) and (j, c > i)
    # only, so columns left to right and, within one, rows bottom to top, never refill a zero
    for i in range(1, len(sizes)):
        for j in range(i - 1, -1, -1):
            pa, pb = edges[j], edges[j + 1]
            ca, cb = edges[i], edges[i + 1]
            Xs = scipy.linalg.solve_sylvester(Tb[pa:pb, pa:pb], -Tb[ca:cb, ca:cb], -Tb[pa:pb, ca:cb])
            S = np.eye(n)
            S[pa:pb, ca:cb] = Xs
            Si = np.eye(n)
            Si[pa:pb, ca:cb] = -Xs
            Tb = Si @ Tb @ S
            W = W @ S
    if not np.all(np.isfinite(W)) or not np.linalg.cond(W) < max_sep_cond:
        raise np.linalg.LinAlgError("the frequency sections are too close to decouple")
    M = U @ W
    Minv = np.linalg.solve(W, U.T)
    Bm, Cm = Minv @ B, C @ M
    T = np.zeros((n, n))
    Ti = np.zeros((n, n))
    for i in range(len(sizes)):
        a, b = edges[i], edges[i + 1]
        Ai = Tb[a:b, a:b]
        w = float(np.exp(np.mean(np.log(np.maximum(np.abs(np.linalg.eigvals(Ai)), 1e-300)))))
        w = w if np.isfinite(w) and w > 0 else 1.0
        Ti_, Tii_ = shifted_balancing(Ai / w, Bm[a:b] / np.sqrt(w), Cm[:, a:b] / np.sqrt(w), "auto",
                                      s_floor=s_floor)
        T[a:b, a:b], Ti[a:b, a:b] = Ti_, Tii_
    core = M @ T
    return dsc[:, None] * core, (Ti @ Minv) / dsc[None, :], float(np.linalg.cond(core))
