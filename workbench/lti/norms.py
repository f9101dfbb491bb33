"""Independent verification tools: H-infinity norm, lower LFT, stability.

Everything here is deliberately independent of the synthesis code in
:mod:`workbench.synthesis`: a controller is only called verified when *these*
functions say the closed loop is stable and its norm is below the bound.

The H-infinity norm uses the Hamiltonian level-set iteration of Boyd and
Balakrishnan (1990) in the two-step form of Bruinsma and Steinbuch (1990):
a lower bound is evaluated on the frequency axis, the Hamiltonian at a level
slightly above it tells whether the level is crossed anywhere, and the
crossing intervals give new frequencies to evaluate.  Discrete systems are
mapped to continuous time by the bilinear (Cayley) transform, which leaves
the H-infinity norm exactly unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np
from scipy.optimize import minimize_scalar

from workbench.errors import IllPosedInterconnectionError, SystemShapeError
from workbench.lti.freq import frequency_response, transfer_matrix

__all__ = [
    "NormResult",
    "IllPosedInterconnectionError",
    "hinf_norm",
    "hamiltonian",
    "lft_lower",
    "response_accuracy",
    "response_agreement",
    "max_real_pole",
    "is_stable",
    "ss_data",
]



@dataclass(frozen=True)
class NormResult:
    """H-infinity norm and the frequency where it is attained.

    Attributes
    ----------
    value : float
        The H-infinity norm (``inf`` for unstable systems or poles on the
        stability boundary).
    peak_omega : float
        Frequency of the peak in rad/s (for discrete systems with a numeric
        ``dt``: rad/s as well, i.e. ``theta / dt``; with ``dt=True``: rad per
        sample).  ``inf`` when the peak is at infinite frequency (the D term),
        ``nan`` for unstable systems.
    iterations : int
        Number of Hamiltonian iterations used.
    """

    value: float
    peak_omega: float
    iterations: int = 0

    def __float__(self) -> float:  # convenience: float(hinf_norm(G))
        return float(self.value)


def ss_data(sys):
    """Return ``(A, B, C, D)`` of a state-space (or convertible) system as float arrays."""
    if not isinstance(sys, control.StateSpace):
        try:
            sys = control.ss(sys)
        except Exception as exc:  # pragma: no cover - defensive
            raise SystemShapeError(f"expected a control.StateSpace, got {type(sys).__name__}") from exc
    A = np.atleast_2d(np.asarray(sys.A, dtype=float))
    B = np.asarray(sys.B, dtype=float).reshape(A.shape[0], -1) if A.size else np.zeros((0, sys.ninputs))
    C = np.asarray(sys.C, dtype=float).reshape(-1, A.shape[0]) if A.size else np.zeros((sys.noutputs, 0))
    D = np.asarray(sys.D, dtype=float).reshape(sys.noutputs, sys.ninputs)
    if A.size == 0:
        A = np.zeros((0, 0))
        B = np.zeros((0, sys.ninputs))
        C = np.zeros((sys.noutputs, 0))
    return A, B, C, D


def _is_discrete(sys) -> bool:
    dt = getattr(sys, "dt", 0)
    return dt is not None and dt is not False and dt != 0


def max_real_pole(sys) -> float:
    """Largest real part of the eigenvalues of ``sys.A`` (``-inf`` for a static gain)."""
    A = ss_data(sys)[0]
    if A.shape[0] == 0:
        return -np.inf
    return float(np.max(np.linalg.eigvals(A).real))


def is_stable(sys, rtol: float = 1e-9, atol: float = 1e-12) -> bool:
    """Internal (eigenvalue) stability with a stated tolerance.

    Parameters
    ----------
    sys : control.StateSpace
    rtol : float
        Relative margin: a continuous pole ``p`` counts as stable only if
        ``Re p < -(rtol*|p| + atol)``, i.e. its damping ratio exceeds about
        ``rtol`` (a pole on or within round-off of the imaginary axis is not
        stable).  For discrete systems the test is ``|p| < 1 - rtol - atol``.
    atol : float
        Absolute margin in rad/s (continuous) - it keeps a computed pole at
        ``-1e-15`` from an uncancelled integrator from counting as stable.

    Returns
    -------
    bool
    """
    A = ss_data(sys)[0]
    if A.shape[0] == 0:
        return True
    lam = np.linalg.eigvals(A)
    if not np.all(np.isfinite(lam)):
        return False
    if _is_discrete(sys):
        return bool(np.all(np.abs(lam) < 1.0 - rtol - atol))
    return bool(np.all(lam.real < -(rtol * np.abs(lam) + atol)))


# ---------------------------------------------------------------------------
# H-infinity norm
# ---------------------------------------------------------------------------

def _sigma_max(A, B, C, D, omega: float) -> float:
    """Largest singular value of G(j omega) = C (j omega I - A)^{-1} B + D.

    One point of the realization the level-set iteration works on (scaled by the caller):
    :func:`workbench.lti.freq.transfer_matrix` directly, since a Hessenberg reduction of
    ``A`` for every single point would cost more than the solve it prepares.
    """
    if not np.isfinite(omega):
        return float(np.linalg.norm(D, 2)) if D.size else 0.0
    G = transfer_matrix(A, B, C, D, 1j * omega)
    return float(np.linalg.norm(G, 2)) if G.size else 0.0


def _sigma_max_many(A, B, C, D, omegas) -> np.ndarray:
    """:func:`_sigma_max` at every finite frequency of ``omegas`` at once (a stacked solve and a
    stacked SVD: the same LAPACK calls on the same matrices as one point at a time, so the same
    numbers, without the per-point Python overhead of the 400-point guard grid)."""
    w = np.asarray(omegas, dtype=float).ravel()
    n = A.shape[0]
    M = (1j * w)[:, None, None] * np.eye(n) - A
    G = C @ np.linalg.solve(M, B) + D
    return np.linalg.svd(G, compute_uv=False)[:, 0]


def response_accuracy(sys, omegas, atol: float = 0.0) -> tuple[float, float]:
    r"""Estimated relative error of double-precision ``sigma_max(G(j omega))``.

    At each frequency, ``X = (j omega I - A)^{-1} B`` is solved in double
    precision and refined once with the residual ``B - (j omega I - A) X``
    accumulated in extended precision (``numpy.clongdouble``); the relative
    change of ``sigma_max(C X + D)`` under the refinement estimates the
    error of every double-precision evaluation of the frequency response
    (and so of :func:`hinf_norm`).  It is ~1e-15 for well-conditioned loops
    and grows with stiffness: a controller pole at -1.6e12 rad/s on a plant
    with O(1) dynamics gave 7e-4.

    The error is relative to ``max(sigma_max, atol)``: a response that is
    zero to working precision (an exact cancellation) has no relative
    accuracy, and ``atol`` states the scale below which it counts as zero.

    Where ``numpy.longdouble`` is plain double (e.g. on some ARM builds)
    the refinement still corrects an inaccurate solve but no longer sees
    cancellation in ``C X``, so the estimate can be low there.

    Returns ``(max relative error, frequency where it occurs)``.
    """
    A, B, C, D = ss_data(sys)
    n = A.shape[0]
    if n == 0:
        return 0.0, 0.0
    worst, wworst = 0.0, 0.0
    Al, Bl = A.astype(np.longdouble), B.astype(np.clongdouble)
    for w in np.atleast_1d(np.asarray(omegas, dtype=float)):
        if not np.isfinite(w):
            continue
        M = 1j * w * np.eye(n) - A
        try:
            X = np.linalg.solve(M, B)
        except np.linalg.LinAlgError:
            return np.inf, float(w)
        Ml = 1j * np.longdouble(w) * np.eye(n, dtype=np.longdouble) - Al
        R = Bl - Ml @ X.astype(np.clongdouble)
        X1 = X.astype(np.clongdouble) + np.linalg.solve(M, R.astype(complex))
        G0 = C @ X + D
        G1 = (C.astype(np.longdouble) @ X1 + D).astype(complex)
        s0 = np.linalg.norm(G0, 2) if G0.size else 0.0
        s1 = np.linalg.norm(G1, 2) if G1.size else 0.0
        err = abs(s0 - s1) / max(s1, atol, np.finfo(float).tiny)
        if err > worst:
            worst, wworst = float(err), float(w)
    return worst, wworst


def response_agreement(sys, omegas, atol: float = 0.0) -> tuple[float, float]:
    r"""How far the response every later layer evaluates is from the refined one.

    :func:`workbench.lti.freq.frequency_response` (μ bounds, D-scale fits, margins, plots)
    reduces ``A`` to Hessenberg form by an orthogonal similarity: backward stable only
    *normwise*, so its error is ``≈ ε κ(ω)`` with the normwise condition number
    ``κ(ω) = ‖C R‖ ‖A‖ ‖R B‖ / ‖G(jω)‖``, ``R = (jωI − A)^{-1}``. The direct solve of
    :func:`response_accuracy` is backward stable componentwise on a sparse, badly scaled
    ``A`` and can be accurate where the Hessenberg evaluation is not: a realization whose
    states are badly scaled (input rows of 1e7 against output columns of 1e-8 on modes at
    −1e-6 rad/s) verified with a relative error of 1e-11 at ω = 0 while the Hessenberg
    evaluation there was 14.2 against the true 1.18.

    At each ω the difference ``‖G_H(jω) − G_R(jω)‖_2 / max(σ̄(G_R), atol)`` is formed, ``G_H``
    the Hessenberg evaluation and ``G_R`` the solve refined once with the residual in
    extended precision (as in :func:`response_accuracy`).

    Parameters
    ----------
    sys : control.StateSpace
        Continuous time.
    omegas : array_like
        rad/s (non-finite values skipped).
    atol : float
        The scale below which a response counts as zero (as in :func:`response_accuracy`).

    Returns
    -------
    (float, float)
        The largest relative difference and the ω where it occurs (``inf`` where the
        Hessenberg evaluation is not finite or a solve is singular).
    """
    if _is_discrete(sys):
        raise SystemShapeError("response_agreement is for continuous-time systems (G evaluated at s = jω)")
    A, B, C, D = ss_data(sys)
    n = A.shape[0]
    w_all = np.atleast_1d(np.asarray(omegas, dtype=float))
    w_all = w_all[np.isfinite(w_all)]
    if n == 0 or w_all.size == 0:
        return 0.0, 0.0
    try:
        H = frequency_response(control.ss(A, B, C, D), w_all)
    except np.linalg.LinAlgError:
        return np.inf, float(w_all[0])
    Al, Bl, Cl = A.astype(np.longdouble), B.astype(np.clongdouble), C.astype(np.longdouble)
    worst, wworst = 0.0, 0.0
    for w, Gh in zip(w_all, H):
        M = 1j * w * np.eye(n) - A
        try:
            X = np.linalg.solve(M, B)
            Ml = 1j * np.longdouble(w) * np.eye(n, dtype=np.longdouble) - Al
            X1 = X.astype(np.clongdouble) + np.linalg.solve(M, (Bl - Ml @ X.astype(np.clongdouble)).astype(complex))
        except np.linalg.LinAlgError:
            return np.inf, float(w)
        Gr = (Cl @ X1 + D).astype(complex)
        if not np.all(np.isfinite(Gh)):
            return np.inf, float(w)
        ref = np.linalg.norm(Gr, 2) if Gr.size else 0.0
        err = (np.linalg.norm(Gh - Gr, 2) if Gr.size else 0.0) / max(ref, atol, np.finfo(float).tiny)
        if err > worst:
            worst, wworst = float(err), float(w)
    return worst, wworst


def _hinf_continuous(A, B, C, D, rtol: float, maxiter: int = 200):
    """Bruinsma-Steinbuch level-set iteration for a stable continuous system.

    Returns ``(value, peak_omega, iterations)``.
    """
    n = A.shape[0]
    dnorm = float(np.linalg.norm(D, 2)) if D.size else 0.0
    if n == 0 or B.size == 0 or C.size == 0:
        return dnorm, np.inf, 0
    lam = np.linalg.eigvals(A)
    # Candidate frequencies for the initial lower bound: DC, the pole
    # frequencies (the most lightly damped one first), and infinity.
    cands = [0.0]
    mags = np.abs(lam)
    damp = np.where(mags > 0, np.abs(lam.real) / np.maximum(mags, 1e-300), 1.0)
    order = np.argsort(damp)
    for i in order[: min(len(order), 40)]:
        w = abs(lam[i].imag) if abs(lam[i].imag) > 0 else mags[i]
        cands.append(float(w))
    best, wbest = dnorm, np.inf
    for w, s in zip(cands, _sigma_max_many(A, B, C, D, cands)):
        if s > best:
            best, wbest = float(s), w
    if best == 0.0:
        return 0.0, 0.0, 0
    # Normalize to a level near 1 (B, C by 1/sqrt(best), D by 1/best: the
    # norm scales by 1/best exactly). For a tiny norm, R = D'D − γ²I would be
    # of order γ², the Hamiltonian badly scaled, and its crossings missed.
    g0 = best
    B, C, D = B / np.sqrt(g0), C / np.sqrt(g0), D / g0
    best, dnorm = 1.0, dnorm / g0
    val, wpk, it = _level_set(A, B, C, D, best, wbest, rtol, maxiter)
    # Guard against crossings lost to round-off: a log grid over the pole
    # magnitudes; if it beats the level-set value, restart from there.
    mags = np.abs(lam)
    lo = max(mags[mags > 0].min() if np.any(mags > 0) else 1.0, 1e-12) / 10.0
    hi = max(mags.max(), lo * 100.0) * 10.0
    grid = np.logspace(np.log10(lo), np.log10(hi), 400)
    # the grid's values do not depend on val: evaluated at once, then scanned in order
    for w, sw in zip(grid, _sigma_max_many(A, B, C, D, grid)):
        sw = float(sw)
        if sw > val * (1.0 + rtol):
            v2, w2, it2 = _level_set(A, B, C, D, sw, float(w), rtol, maxiter)
            val, wpk, it = v2, w2, it + it2
    # Polish the peak by a bounded scalar search around it: the level set's
    # crossings lose accuracy when the poles span many decades (a fast
    # controller mode beside slow plant dynamics). Any evaluated frequency is
    # a valid lower bound, so this can only move the value up towards the
    # true norm.
    if np.isfinite(wpk) and wpk > 0:
        for half in (0.4, 0.05):
            r = minimize_scalar(lambda lw: -_sigma_max(A, B, C, D, float(np.exp(lw))),
                                bounds=(np.log(wpk) - half, np.log(wpk) + half), method="bounded",
                                options={"xatol": 1e-13})
            if -r.fun > val:
                val, wpk = float(-r.fun), float(np.exp(r.x))
    return val * g0, wpk, it


def hamiltonian(A, B, C, D, gamma, eye_m=None, eye_p=None):
    r"""The Hamiltonian whose imaginary eigenvalues jω are the frequencies where ``gamma`` is a
    singular value of :math:`G(jω) = C (jωI - A)^{-1} B + D`:

    .. math:: H_γ = \begin{bmatrix} A - B R^{-1} D^H C & -γ B R^{-1} B^H \\
              γ C^H S^{-1} C & -A^H + C^H D R^{-1} B^H \end{bmatrix},\quad
              R = D^H D - γ^2 I,\ S = D D^H - γ^2 I

    (Boyd, Balakrishnan & Kabamba 1989; A without imaginary eigenvalues, γ not a singular
    value of D). Real or complex matrices.
    """
    m, p = B.shape[1], C.shape[0]
    eye_m = np.eye(m) if eye_m is None else eye_m
    eye_p = np.eye(p) if eye_p is None else eye_p
    Dh, Bh, Ch = D.conj().T, B.conj().T, C.conj().T
    R = Dh @ D - gamma**2 * eye_m
    S = D @ Dh - gamma**2 * eye_p
    Rinv_DT = np.linalg.solve(R, Dh)
    Rinv_BT = np.linalg.solve(R, Bh)
    H11 = A - B @ Rinv_DT @ C
    H12 = -gamma * B @ Rinv_BT
    H21 = gamma * Ch @ np.linalg.solve(S, C)
    H22 = -A.conj().T + Ch @ D @ Rinv_BT
    return np.block([[H11, H12], [H21, H22]])


def _level_set(A, B, C, D, best, wbest, rtol, maxiter):
    """The level-set iteration of :func:`_hinf_continuous` from a lower
    bound ``best`` attained at ``wbest`` (system normalized to best ~ 1)."""
    it = 0
    eye_m = np.eye(B.shape[1])
    eye_p = np.eye(C.shape[0])
    while it < maxiter:
        it += 1
        gam = (1.0 + 2.0 * rtol) * best
        ev = np.linalg.eigvals(hamiltonian(A, B, C, D, gam, eye_m, eye_p))
        scale = max(1.0, np.max(np.abs(ev)))
        tol_im = 1e-8 * scale
        im = np.sort(np.unique(np.round(ev[(np.abs(ev.real) < tol_im) & (ev.imag >= 0)].imag, 12)))
        if im.size == 0:
            break
        # Evaluate at the midpoints of consecutive crossings (and the
        # crossings themselves when there is only one).
        pts = list(im) if im.size == 1 else [0.5 * (im[i] + im[i + 1]) for i in range(im.size - 1)]
        improved = False
        for w in pts:
            s = _sigma_max(A, B, C, D, w)
            if s > best:
                best, wbest, improved = s, w, True
        if not improved:
            # Crossings found numerically but no improvement: the level is
            # within round-off of the peak.  Check crossings directly.
            for w in im:
                s = _sigma_max(A, B, C, D, w)
                if s > best:
                    best, wbest = s, w
            break
    return best, wbest, it


def hinf_norm(sys, rtol: float = 1e-7) -> NormResult:
    """H-infinity norm of a continuous or discrete ``control.StateSpace``.

    Parameters
    ----------
    sys : control.StateSpace
        Continuous (``dt == 0``) or discrete system.
    rtol : float, optional
        Relative accuracy.  The returned value ``g`` is attained at
        ``peak_omega`` (it is a true lower bound) and the Hamiltonian test
        certifies that the norm is below ``(1 + 2 rtol) g``.

    Returns
    -------
    NormResult
        ``value`` is ``inf`` if the system is unstable or has a pole on the
        stability boundary (checked with :func:`is_stable` at its default
        tolerance: internal stability, i.e. uncontrollable/unobservable
        unstable modes count).

    Notes
    -----
    Continuous time: for ``gamma > sigma_max(D)`` with
    ``R = D^T D - gamma^2 I`` and ``S = D D^T - gamma^2 I``, ``gamma`` is a
    singular value of ``G(j w)`` iff ``j w`` is an eigenvalue of

    .. math::

        H(\\gamma) = \\begin{bmatrix} A - B R^{-1} D^T C & -\\gamma B R^{-1} B^T \\\\
                      \\gamma C^T S^{-1} C & -A^T + C^T D R^{-1} B^T \\end{bmatrix}.

    Discrete time is handled by the bilinear map ``z = (1 + s)/(1 - s)``:
    ``Ac = (A + I)^{-1}(A - I)``, ``Bc = sqrt(2) (A + I)^{-1} B``,
    ``Cc = sqrt(2) C (A + I)^{-1}``, ``Dc = D - C (A + I)^{-1} B``, under
    which ``z = exp(j theta)`` corresponds to ``s = j tan(theta/2)``.
    """
    A, B, C, D = ss_data(sys)
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B)) and np.all(np.isfinite(C)) and np.all(np.isfinite(D))):
        return NormResult(np.inf, np.nan, 0)
    if not is_stable(sys):
        return NormResult(np.inf, np.nan, 0)
    n = A.shape[0]
    if _is_discrete(sys):
        if n == 0:
            return NormResult(float(np.linalg.norm(D, 2)) if D.size else 0.0, 0.0, 0)
        Ip = A + np.eye(n)
        IpB = np.linalg.solve(Ip, B)
        Ac = np.linalg.solve(Ip, A - np.eye(n))
        Bc = np.sqrt(2.0) * IpB
        Cc = np.sqrt(2.0) * np.linalg.solve(Ip.T, C.T).T
        Dc = D - C @ IpB
        val, wc, it = _hinf_continuous(Ac, Bc, Cc, Dc, rtol)
        theta = np.pi if not np.isfinite(wc) else 2.0 * np.arctan(wc)
        dt = sys.dt
        w = theta / dt if (dt is not True and isinstance(dt, (int, float)) and dt > 0) else theta
        return NormResult(float(val), float(w), it)
    # Continuous: scale frequency so that the realization is O(1) (the norm
    # is invariant under s -> w0 s), then iterate.
    lam = np.abs(np.linalg.eigvals(A)) if n else np.array([])
    lam = lam[lam > 0]
    w0 = float(np.exp(np.mean(np.log(lam)))) if lam.size else 1.0
    val, w, it = _hinf_continuous(A / w0, B / np.sqrt(w0), C / np.sqrt(w0), D, rtol)
    return NormResult(float(val), float(w * w0) if np.isfinite(w) else np.inf, it)


# ---------------------------------------------------------------------------
# Lower LFT
# ---------------------------------------------------------------------------

def lft_lower(P, K, nmeas: int, ncon: int) -> control.StateSpace:
    """Closed loop ``F_l(P, K)`` with ``u = K y``.

    Parameters
    ----------
    P : control.StateSpace
        Generalized plant with inputs ``[w; u]`` (last ``ncon`` are ``u``)
        and outputs ``[z; y]`` (last ``nmeas`` are ``y``).
    K : control.StateSpace or array_like
        Controller from ``y`` (``nmeas`` inputs) to ``u`` (``ncon`` outputs).
        A 2-D array is taken as a static gain.
    nmeas, ncon : int

    Returns
    -------
    control.StateSpace
        States ``[x_P; x_K]``, inputs ``w``, outputs ``z``; same ``dt`` as P.

    Raises
    ------
    SystemShapeError
        If the dimensions of P and K do not match ``nmeas``/``ncon``.
    IllPosedInterconnectionError
        If ``I - D22 Dk`` is singular (the loop is not well posed).

    Notes
    -----
    With ``y = C2 x + D21 w + D22 u`` and ``u = Ck xk + Dk y``,

    .. math::

        \\begin{bmatrix} I & -D_k \\\\ -D_{22} & I \\end{bmatrix}
        \\begin{bmatrix} u \\\\ y \\end{bmatrix} =
        \\begin{bmatrix} 0 & C_k & 0 \\\\ C_2 & 0 & D_{21} \\end{bmatrix}
        \\begin{bmatrix} x \\\\ x_k \\\\ w \\end{bmatrix},

    which is solvable iff ``I - D22 Dk`` is invertible.
    """
    if not isinstance(P, control.StateSpace):
        raise SystemShapeError(f"P must be a control.StateSpace, got {type(P).__name__}")
    if isinstance(K, control.StateSpace):
        Ak, Bk, Ck, Dk = ss_data(K)
        kdt = K.dt
    else:
        Dk = np.atleast_2d(np.asarray(K, dtype=float))
        Ak = np.zeros((0, 0))
        Bk = np.zeros((0, Dk.shape[1]))
        Ck = np.zeros((Dk.shape[0], 0))
        kdt = None
    nmeas, ncon = int(nmeas), int(ncon)
    if nmeas < 1 or ncon < 1:
        raise SystemShapeError(f"nmeas and ncon must be >= 1, got nmeas={nmeas}, ncon={ncon}")
    if nmeas >= P.noutputs or ncon >= P.ninputs:
        raise SystemShapeError(
            f"P has {P.noutputs} outputs and {P.ninputs} inputs; nmeas={nmeas} and ncon={ncon} "
            "must leave at least one performance output and one disturbance input")
    if Dk.shape != (ncon, nmeas):
        raise SystemShapeError(
            f"K must have {nmeas} inputs (measurements) and {ncon} outputs (controls); "
            f"its D matrix is {Dk.shape[0]}x{Dk.shape[1]}")
    A, B, C, D = ss_data(P)
    nw = P.ninputs - ncon
    nz = P.noutputs - nmeas
    B1, B2 = B[:, :nw], B[:, nw:]
    C1, C2 = C[:nz, :], C[nz:, :]
    D11, D12 = D[:nz, :nw], D[:nz, nw:]
    D21, D22 = D[nz:, :nw], D[nz:, nw:]
    n, nk = A.shape[0], Ak.shape[0]
    L = np.block([[np.eye(ncon), -Dk], [-D22, np.eye(nmeas)]])
    # Well-posedness: det(L) = det(I - D22 Dk).
    cond = np.linalg.cond(np.eye(nmeas) - D22 @ Dk) if np.any(D22) else 1.0
    if not np.isfinite(cond) or cond > 1e12:
        raise IllPosedInterconnectionError(
            f"I - D22*Dk is singular (condition number of the loop matrix {cond:.3g}); "
            "the interconnection F_l(P, K) is not well posed")
    Rhs = np.block([
        [np.zeros((ncon, n)), Ck, np.zeros((ncon, nw))],
        [C2, np.zeros((nmeas, nk)), D21],
    ])
    UY = np.linalg.solve(L, Rhs)
    U, Yv = UY[:ncon], UY[ncon:]
    Ux, Uk, Uw = U[:, :n], U[:, n:n + nk], U[:, n + nk:]
    Yx, Yk, Yw = Yv[:, :n], Yv[:, n:n + nk], Yv[:, n + nk:]
    Acl = np.block([[A + B2 @ Ux, B2 @ Uk], [Bk @ Yx, Ak + Bk @ Yk]])
    Bcl = np.vstack([B1 + B2 @ Uw, Bk @ Yw])
    Ccl = np.hstack([C1 + D12 @ Ux, D12 @ Uk])
    Dcl = D11 + D12 @ Uw
    dt = P.dt
    if kdt not in (None, 0) and dt != kdt and not (dt is True or kdt is True):
        raise SystemShapeError(f"P (dt={dt}) and K (dt={kdt}) have different sampling times")
    if (dt in (0, None)) and kdt not in (None, 0):
        dt = kdt
    return control.ss(Acl, Bcl, Ccl, Dcl, dt)
