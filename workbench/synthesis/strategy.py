"""H-infinity synthesis: a preconditioned LMI route and a verified Riccati route.

Both routes return a :class:`HinfResult` whose ``gamma`` is *recomputed*
independently (:func:`workbench.norms.hinf_norm` of
:func:`workbench.norms.lft_lower`) and whose ``status`` is data, never an
exception: bad *input* raises :class:`~workbench.errors.SystemShapeError`,
solver trouble is reported.

LMI route (Scherer, Gahinet & Chilali 1997, "Multiobjective output-feedback
control via LMI optimization", IEEE TAC 42(7)): full order, no rank
assumption on D12/D21, D11 != 0 allowed, plant poles on/near the imaginary
axis allowed (only stabilizability/detectability is needed).  The problem is
preconditioned before it is handed to cvxpy/Clarabel (see
:func:`hinfsyn_lmi`) and all scalings are undone in the returned controller.
On singular plants whose LMI result stays above the back-off of the lowest
gamma_opt found, eps-regularized Riccati controllers (:mod:`workbench.dgkf`)
are tried last and kept if they verify better (``method="riccati_regularized"``).

For the paper's design (Zhang, Alleyne & Zheng 2005, Section 5, Fig. 7(b),
weights Eqs. 10-16, plant Eq. 17, reference Eq. 18) the generalized plant has
16 states, 5 disturbance inputs [w, d1..d4], 1 control, 3 performance
outputs [z, e1, e2] and 2 measurements [y1, y2].
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg as sla
import control

from workbench.errors import SystemShapeError
from workbench.synthesis import dgkf
from workbench.synthesis import lmi_reduced as lr
from workbench.lti.realize import gramian_factor
from workbench.lti.norms import hinf_norm, is_stable, lft_lower, max_real_pole, response_accuracy, ss_data, IllPosedInterconnectionError

__all__ = ["HinfResult", "hinfsyn", "hinfsyn_lmi", "hinfsyn_riccati", "partition_plant",
           "VERIFY_NORM_RTOL", "VERIFY_RESPONSE_RTOL", "VERIFY_STABILITY_RTOL"]

#: A controller is verified only if the recomputed closed-loop norm is
#: <= gamma_lmi * (1 + VERIFY_NORM_RTOL).
VERIFY_NORM_RTOL = 1e-3
#: ... and the double-precision closed-loop response it rests on is accurate
#: to this relative error (:func:`workbench.norms.response_accuracy`), a
#: tenth of VERIFY_NORM_RTOL: SB10AD's controller for Skogestad's Example
#: 2.11 (a pole at -5.3e8 rad/s) has 3.4e-6 and passes; a -1.6e12 rad/s
#: controller pole on a plant with O(1) dynamics gave 7e-4 and fails.
VERIFY_RESPONSE_RTOL = 1e-4
#: ... and every closed-loop pole p satisfies Re p < -VERIFY_STABILITY_RTOL*|p| - 1e-12.
VERIFY_STABILITY_RTOL = 1e-9

_OK = ("optimal", "optimal_inaccurate")
#: A balancing transform of larger condition number is not used (the
#: diagonally 'scaled' realization is); raising it to 1e14 let the 24-state
#: D-scaled paper plant (benchmarks/repro_dk_scaled_plant.py) verify, but at
#: gamma 1.069 against SB10AD's 0.9846, so it stays.
_MAX_BALANCING_COND = 1e10


@dataclass(frozen=True)
class HinfResult:
    """Result of an H-infinity synthesis (LMI or Riccati), with its evidence.

    Attributes
    ----------
    K : control.StateSpace or None
        Controller from the ``nmeas`` measurements to the ``ncon`` controls.
    gamma : float
        Closed-loop H-infinity norm of ``lft_lower(P, K)``, recomputed with
        :func:`workbench.norms.hinf_norm` (``inf`` if unstable, ``nan`` if no K).
    gamma_lmi : float
        The bound certified for the returned K by the solver (LMI: the
        stage-2 level, at most ``backoff * gamma_opt``; Riccati: SB10AD's
        reported gamma).
    gamma_opt : float
        The minimized gamma before back-off.
    backoff : float
    closed_loop : control.StateSpace or None
    closed_loop_poles : numpy.ndarray
    closed_loop_max_real_pole : float
    controller_fastest_pole : float
        Largest ``|p|`` over the controller poles, rad/s (0 for a static K).
    controller_order : int
    status : str
        "optimal", "optimal_inaccurate", "infeasible", "verification_failed",
        "solver_error" or "unavailable".
    reason : str
        What happened and what to do next.
    verified : bool
        Closed loop stable and ``gamma <= gamma_lmi * (1 + VERIFY_NORM_RTOL)``.
    method : str
    solve_time_s : float
        Wall time of the whole call.
    solver_stats : dict
    preconditioning : dict
    """

    K: Any
    gamma: float
    gamma_lmi: float
    gamma_opt: float
    backoff: float
    closed_loop: Any
    closed_loop_poles: np.ndarray
    closed_loop_max_real_pole: float
    controller_fastest_pole: float
    controller_order: int
    status: str
    reason: str
    verified: bool
    method: str
    solve_time_s: float
    solver_stats: dict = field(default_factory=dict)
    preconditioning: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """True iff the solve succeeded *and* the controller was verified."""
        return self.status in _OK and self.verified


# ---------------------------------------------------------------------------
# Input handling
# ---------------------------------------------------------------------------

@dataclass
class _Plant:
    A: np.ndarray
    B1: np.ndarray
    B2: np.ndarray
    C1: np.ndarray
    C2: np.ndarray
    D11: np.ndarray
    D12: np.ndarray
    D21: np.ndarray
    D22: np.ndarray

    @property
    def dims(self):
        return (self.A.shape[0], self.B1.shape[1], self.B2.shape[1], self.C1.shape[0], self.C2.shape[0])

    def ss(self):
        B = np.hstack([self.B1, self.B2])
        C = np.vstack([self.C1, self.C2])
        D = np.block([[self.D11, self.D12], [self.D21, self.D22]])
        return control.ss(self.A, B, C, D)


def _state_transformed(pl: _Plant, T, Ti) -> _Plant:
    """The plant in the state basis ``x = T x~`` (``Ti = T^-1``); the I/O map,
    hence any controller designed for it, is unchanged."""
    return _Plant(Ti @ pl.A @ T, Ti @ pl.B1, Ti @ pl.B2, pl.C1 @ T, pl.C2 @ T, pl.D11, pl.D12, pl.D21,
                  pl.D22)


def _gamma_normalized(pl: _Plant, c) -> _Plant:
    """z <- z/sqrt(c), w <- w/sqrt(c): the closed-loop norm of any controller
    is divided by c exactly (so that gamma ~ 1 in the solved problem)."""
    sc = 1.0 / np.sqrt(c)
    return _Plant(pl.A, pl.B1 * sc, pl.B2, pl.C1 * sc, pl.C2, pl.D11 / c, pl.D12 * sc, pl.D21 * sc, pl.D22)


def partition_plant(P, nmeas, ncon) -> _Plant:
    """Validate P and split it into the blocks of the standard problem.

    Raises
    ------
    SystemShapeError
        P not a continuous ``control.StateSpace``, non-finite entries, or
        ``nmeas``/``ncon`` inconsistent with the size of P.
    """
    if not isinstance(P, control.StateSpace):
        raise SystemShapeError(
            f"P must be a control.StateSpace (generalized plant), got {type(P).__name__}; "
            "convert transfer functions with control.ss first")
    if P.dt not in (0, None):
        raise SystemShapeError(f"P must be continuous-time (dt=0), got dt={P.dt}; "
                               "synthesize in continuous time and use reduce.discretize_controller")
    if isinstance(nmeas, bool) or isinstance(ncon, bool) or int(nmeas) != nmeas or int(ncon) != ncon:
        raise SystemShapeError(f"nmeas and ncon must be integers, got {nmeas!r}, {ncon!r}")
    nmeas, ncon = int(nmeas), int(ncon)
    if nmeas < 1 or nmeas >= P.noutputs:
        raise SystemShapeError(
            f"nmeas={nmeas} is inconsistent with P: P has {P.noutputs} outputs, and nmeas must be in "
            f"1..{P.noutputs - 1} (the last nmeas outputs are measurements, at least one output is z)")
    if ncon < 1 or ncon >= P.ninputs:
        raise SystemShapeError(
            f"ncon={ncon} is inconsistent with P: P has {P.ninputs} inputs, and ncon must be in "
            f"1..{P.ninputs - 1} (the last ncon inputs are controls, at least one input is w)")
    A, B, C, D = ss_data(P)
    for name, M in (("A", A), ("B", B), ("C", C), ("D", D)):
        if not np.all(np.isfinite(M)):
            raise SystemShapeError(f"P.{name} has non-finite entries (nan/inf)")
    if A.shape[0] == 0:
        raise SystemShapeError("P.A is empty: a static generalized plant needs no dynamic H-infinity synthesis")
    nw, nz = P.ninputs - ncon, P.noutputs - nmeas
    return _Plant(A, B[:, :nw].copy(), B[:, nw:].copy(), C[:nz].copy(), C[nz:].copy(),
                  D[:nz, :nw].copy(), D[:nz, nw:].copy(), D[nz:, :nw].copy(), D[nz:, nw:].copy())


# ---------------------------------------------------------------------------
# Verification (shared by both routes)
# ---------------------------------------------------------------------------

def _d22_shift(K0, D22):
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


def _controller_fastest_pole(K) -> float:
    if K is None or K.nstates == 0:
        return 0.0
    return float(np.max(np.abs(np.linalg.eigvals(K.A))))


def _verify(P, K, nmeas, ncon, gamma_bound):
    """Return (closed_loop, poles, max_real, gamma, verified, why)."""
    try:
        CL = lft_lower(P, K, nmeas, ncon)
    except IllPosedInterconnectionError as exc:
        return None, np.array([]), np.nan, np.inf, False, f"closed loop is ill posed: {exc}"
    poles = np.linalg.eigvals(CL.A) if CL.nstates else np.array([])
    mrp = float(np.max(poles.real)) if poles.size else -np.inf
    stable = is_stable(CL, rtol=VERIFY_STABILITY_RTOL)
    if not stable:
        return CL, poles, mrp, np.inf, False, (
            f"closed loop is not stable (max real pole {mrp:.3e} with the stability tolerance "
            f"Re p < -{VERIFY_STABILITY_RTOL:g}|p| - 1e-12)")
    hn = hinf_norm(CL)
    g = hn.value
    # The norm is only as good as double-precision evaluations of the
    # closed-loop response; a very stiff loop (a high-gain controller with
    # poles decades beyond the plant's) can make them wrong by more than the
    # verification tolerance, so estimate that error at the peak and on a
    # grid over the closed-loop pole magnitudes.
    mags = np.abs(poles[np.abs(poles) > 0]) if poles.size else np.array([1.0])
    lo, hi = (float(np.min(mags)), float(np.max(mags))) if mags.size else (1.0, 1.0)
    grid = np.concatenate([[0.0, hn.peak_omega], np.logspace(np.log10(lo) - 1, np.log10(hi) + 1, 24)])
    # below ~1e-9 of the plant's own gain scale a closed-loop gain is zero to
    # working precision (the plant of python-control's hinfsyn test: 4e-16)
    Ap, Bp, Cp, Dp = ss_data(P)
    scale = max(np.linalg.norm(Dp, 2) if Dp.size else 0.0,
                np.linalg.norm(Cp, 2) * np.linalg.norm(Bp, 2) / max(np.linalg.norm(Ap, 2), 1e-300))
    acc, wacc = response_accuracy(CL, grid, atol=1e-9 * scale)
    if not acc <= VERIFY_RESPONSE_RTOL:
        return CL, poles, mrp, g, False, (
            f"the closed-loop frequency response cannot be evaluated reliably in double precision "
            f"(estimated relative error {acc:.1e} at {wacc:.3g} rad/s > {VERIFY_RESPONSE_RTOL:g}; closed-loop "
            f"poles span {lo:.2e}..{hi:.2e} rad/s), so its norm {g:.6g} is not trustworthy")
    if not np.isfinite(gamma_bound):
        return CL, poles, mrp, g, True, ""
    if g > gamma_bound * (1.0 + VERIFY_NORM_RTOL):
        return CL, poles, mrp, g, False, (
            f"recomputed closed-loop norm {g:.6g} exceeds the certified bound {gamma_bound:.6g} "
            f"by more than {VERIFY_NORM_RTOL:g} (relative)")
    return CL, poles, mrp, g, True, ""


def _result(P, K, nmeas, ncon, *, gamma_lmi, gamma_opt, backoff, status, reason, method, t0,
            solver_stats, preconditioning):
    """Verify K (if any) and build the HinfResult; demote status on failure."""
    if K is None:
        return HinfResult(None, np.nan, gamma_lmi, gamma_opt, backoff, None, np.array([]), np.nan, 0.0, 0,
                          status, reason, False, method, time.perf_counter() - t0, solver_stats,
                          preconditioning)
    tv = time.perf_counter()
    CL, poles, mrp, g, ok, why = _verify(P, K, nmeas, ncon, gamma_lmi)
    solver_stats = dict(solver_stats)
    solver_stats.setdefault("stage_times_s", {})["verify"] = time.perf_counter() - tv
    if not ok and status in _OK:
        status = "verification_failed"
        reason = (f"{why}. The solver reported '{solver_stats.get('cvxpy_status', status)}' but the "
                  "controller does not pass independent verification; do not use it. Try a larger "
                  "backoff, a better-scaled realization of P, or check stabilizability/detectability.")
    return HinfResult(K, float(g), float(gamma_lmi), float(gamma_opt), float(backoff), CL, poles, mrp,
                      _controller_fastest_pole(K), int(K.nstates), status, reason,
                      bool(ok and status in _OK), method, time.perf_counter() - t0, solver_stats,
                      preconditioning)


# ---------------------------------------------------------------------------
# Preconditioning
# ---------------------------------------------------------------------------

def _auto_omega0(A) -> float:
    """Geometric mean of the pole magnitudes, near-zero ones excluded."""
    lam = np.abs(np.linalg.eigvals(A))
    if lam.size == 0 or np.max(lam) == 0:
        return 1.0
    keep = lam[lam > 1e-3 * np.max(lam)]
    return float(np.exp(np.mean(np.log(keep))))


def _gramian_factor(As, B):
    """Invertible L with L L^T = Wc (see :func:`workbench.lti.gramian_factor`)."""
    return gramian_factor(As, B, invertible=True)


def _balanced_transform(A, B, C):
    """Square-root balancing of the shifted system (A - alpha I, B, C).

    The shift only serves to define the Gramians for unstable or
    near-integrating plants; any invertible T is a valid similarity.
    Returns (T, Tinv).
    """
    n = A.shape[0]
    lam = np.linalg.eigvals(A)
    alpha = max(0.0, float(np.max(lam.real))) + 1.0  # A is frequency-scaled: O(1) poles
    As = A - alpha * np.eye(n)
    return _sqrt_balancing(_gramian_factor(As, B), _gramian_factor(As.T, C.T), s_floor=1e-14)


def _sqrt_balancing(Lc, Lo, *, s_floor=None, max_cond=None):
    """Square-root balancing from Gramian factors ``Wc = Lc Lc^T``, ``Wo = Lo Lo^T``.

    ``Lo^T Lc = U S V^T``: ``T = Lc V S^{-1/2}``, ``T^{-1} = S^{-1/2} U^T Lo^T``,
    so that ``T^{-1} Wc T^{-T} = T^T Wo T = S``.  ``s_floor`` clips S below
    ``s_floor * S[0]``; ``max_cond`` raises LinAlgError if ``S[0]/S[-1]`` is
    larger.  Returns (T, Tinv).
    """
    U, s, Vt = np.linalg.svd(Lo.T @ Lc)
    if max_cond is not None and not (s[-1] > 0 and s[0] / s[-1] < max_cond):
        raise np.linalg.LinAlgError(f"balancing is too ill-conditioned (singular values {s[0]:.2e}..{s[-1]:.2e})")
    if s_floor is not None:
        s = np.maximum(s, s[0] * s_floor)
    return Lc @ Vt.T / np.sqrt(s), (U / np.sqrt(s)).T @ Lo.T


def _precondition(pl: _Plant, realization: str, omega0):
    """Frequency scaling, state transform and u/y scaling (all undone later).

    Returns the scaled plant and a dict describing what was done.
    """
    A, B1, B2, C1, C2 = pl.A, pl.B1, pl.B2, pl.C1, pl.C2
    w0 = _auto_omega0(A) if omega0 in (None, "auto") else float(omega0)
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
            T, Tinv = _balanced_transform(A, np.hstack([B1, B2]), np.vstack([C1, C2]))
            if not (np.all(np.isfinite(T)) and np.linalg.cond(T) < _MAX_BALANCING_COND):
                raise np.linalg.LinAlgError("ill-conditioned balancing transform")
        except (np.linalg.LinAlgError, ValueError, sla.LinAlgError):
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
    scaled = _Plant(A, B1, B2, C1, C2, pl.D11.copy(), D12, D21, np.zeros_like(pl.D22))
    info = {"omega0": w0, "realization": used, "u_scaling": Su.tolist(), "y_scaling": Sy.tolist(),
            "state_transform_cond": float(np.linalg.cond(T))}
    return scaled, info, Su, Sy


def _controller_for_P(Ak, Bk, Ck, Dk, pinfo, Su, Sy, D22):
    """K for P from a controller of the preconditioned plant: scalings undone
    (:func:`_unscale_controller`) and, for a nonzero D22, the loop shift
    ``u = K0 (y - D22 u)`` (K0 was designed for ``y0 = y - D22 u``).  None if
    an entry is not finite."""
    Ak, Bk, Ck, Dk = _unscale_controller(Ak, Bk, Ck, Dk, pinfo["omega0"], Su, Sy)
    if not all(np.all(np.isfinite(M)) for M in (Ak, Bk, Ck, Dk)):
        return None
    K = control.ss(Ak, Bk, Ck, Dk)
    return _d22_shift(K, D22) if np.any(D22 != 0) else K


def _unscale_controller(Ak, Bk, Ck, Dk, w0, Su, Sy):
    """Undo u/y scaling and s -> w0 s: K(s) = Su K~(s/w0) Sy."""
    sq = np.sqrt(w0)
    return (w0 * Ak, sq * Bk * Sy[None, :], sq * Su[:, None] * Ck, Su[:, None] * Dk * Sy[None, :])


# ---------------------------------------------------------------------------
# The LMI (Scherer-Gahinet-Chilali change of variables)
# ---------------------------------------------------------------------------

def _build_lmi(pl: _Plant, gamma, eps):
    import cvxpy as cp
    n, nw, nu, nz, ny = pl.dims
    A, B1, B2, C1, C2, D11, D12, D21 = pl.A, pl.B1, pl.B2, pl.C1, pl.C2, pl.D11, pl.D12, pl.D21
    X = cp.Variable((n, n), symmetric=True, name="X")
    Y = cp.Variable((n, n), symmetric=True, name="Y")
    Ah = cp.Variable((n, n), name="Ahat")
    Bh = cp.Variable((n, ny), name="Bhat")
    Ch = cp.Variable((nu, n), name="Chat")
    Dh = cp.Variable((nu, ny), name="Dhat")
    M11 = A @ Y + B2 @ Ch
    M11 = M11 + M11.T
    M21 = Ah + (A + B2 @ Dh @ C2).T
    M22 = X @ A + Bh @ C2
    M22 = M22 + M22.T
    M31 = (B1 + B2 @ Dh @ D21).T
    M32 = (X @ B1 + Bh @ D21).T
    M41 = C1 @ Y + D12 @ Ch
    M42 = C1 + D12 @ Dh @ C2
    M43 = D11 + D12 @ Dh @ D21
    Iw, Iz, In = np.eye(nw), np.eye(nz), np.eye(n)
    L = cp.bmat([
        [M11, M21.T, M31.T, M41.T],
        [M21, M22, M32.T, M42.T],
        [M31, M32, -gamma * Iw, M43.T],
        [M41, M42, M43, -gamma * Iz],
    ])
    L = 0.5 * (L + L.T)
    Ntot = 2 * n + nw + nz
    cons = [L << -eps * np.eye(Ntot)]
    Pm = cp.bmat([[Y, In], [In, X]])
    Pm = 0.5 * (Pm + Pm.T)
    return dict(X=X, Y=Y, Ah=Ah, Bh=Bh, Ch=Ch, Dh=Dh, cons=cons, Pm=Pm, n=n)


def _solve(prob, solver, verbose, options):
    import cvxpy as cp
    t = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            prob.solve(solver=solver, verbose=verbose, **options)
        st = prob.status
        err = None
    except cp.error.SolverError as exc:
        st, err = "solver_error", str(exc)
    except Exception as exc:  # noqa: BLE001 - solver trouble is a status
        st, err = "solver_error", f"{type(exc).__name__}: {exc}"
    dt = time.perf_counter() - t
    iters = None
    try:
        iters = prob.solver_stats.num_iters if prob.solver_stats is not None else None
    except Exception:  # pragma: no cover
        pass
    return st, err, dt, iters


def _reconstruct(pl: _Plant, X, Y, Ah, Bh, Ch, Dh):
    """Controller from the SGC variables (scaled coordinates).

    With ``N M^T = I - X Y`` (SVD split ``N = U S^{1/2}``, ``M = V S^{1/2}``):
    ``Dk = Dh``, ``Ck = (Ch - Dk C2 Y) M^{-T}``, ``Bk = N^{-1}(Bh - X B2 Dk)``,
    ``Ak = N^{-1}(Ah - X(A + B2 Dk C2)Y - N Bk C2 Y - X B2 Ck M^T) M^{-T}``.
    (The inverse of the change of variables ``Ah = N Ak M^T + N Bk C2 Y +
    X B2 Ck M^T + X(A + B2 Dk C2)Y``, ``Bh = N Bk + X B2 Dk``,
    ``Ch = Ck M^T + Dk C2 Y``, ``Dh = Dk``.)
    """
    n = X.shape[0]
    X = 0.5 * (X + X.T)
    Y = 0.5 * (Y + Y.T)
    U, s, Vt = np.linalg.svd(np.eye(n) - X @ Y)
    rs = np.sqrt(s)
    N = U * rs
    M = Vt.T * rs
    Minv_T = Vt.T / rs         # M^{-T} = V S^{-1/2}
    Ninv = (U / rs).T          # N^{-1} = S^{-1/2} U^T
    Dk = Dh
    Ck = (Ch - Dk @ pl.C2 @ Y) @ Minv_T
    Bk = Ninv @ (Bh - X @ pl.B2 @ Dk)
    Ak = Ninv @ (Ah - X @ (pl.A + pl.B2 @ Dk @ pl.C2) @ Y - N @ Bk @ pl.C2 @ Y
                 - X @ pl.B2 @ Ck @ M.T) @ Minv_T
    cond_IXY = float(s[0] / s[-1]) if s[-1] > 0 else np.inf
    return Ak, Bk, Ck, Dk, cond_IXY


def _map_status(st):
    if st in ("optimal", "optimal_inaccurate"):
        return st
    if st in ("infeasible", "infeasible_inaccurate"):
        return "infeasible"
    return "solver_error"


def _stage1(pl_s, bound, eps, solver, verbose, options):
    """Minimize gamma subject to the SGC LMIs and the compactness bounds."""
    import cvxpy as cp
    n = pl_s.A.shape[0]
    g = cp.Variable(name="gamma")
    v = _build_lmi(pl_s, g, eps)
    H = cp.bmat([[v["Ah"], v["Bh"]], [v["Ch"], v["Dh"]]])
    cons = v["cons"] + [v["Pm"] >> eps * np.eye(2 * n), cp.trace(v["X"]) <= n * bound,
                        cp.trace(v["Y"]) <= n * bound, cp.norm(H, "fro") <= bound ** 2]
    prob = cp.Problem(cp.Minimize(g), cons)
    st, err, t, it = _solve(prob, solver, verbose, options)
    if _map_status(st) not in _OK or g.value is None or v["X"].value is None:
        return None, st, err, t, it
    sol = tuple(np.array(v[k].value) for k in ("X", "Y", "Ah", "Bh", "Ch", "Dh"))
    hn = float(np.linalg.norm(np.block([[sol[2], sol[3]], [sol[4], sol[5]]])))
    active = bool(np.trace(sol[0]) > 0.95 * n * bound or np.trace(sol[1]) > 0.95 * n * bound
                  or hn > 0.95 * bound ** 2)
    return (float(g.value), sol, hn, active), st, err, t, it


def _stage2(pl_s, gb, gopt, beta, size_cap, xy1, hn1, eps, solver, verbose, options):
    """Back-off stage: well-conditioned reconstruction at gamma <= gb.

    minimize  g2/gopt + w_s ((tr X + tr Y)/(n xy1) + ||[Ah Bh; Ch Dh]||_F/hn1)
    s.t.      LMI(g2),  g2 <= gb = backoff*gopt,
              [[Y, beta I], [beta I, X]] >= 0,  tr X, tr Y <= n*size_cap.

    ``[[Y, beta I], [beta I, X]] >= 0`` means ``X >= beta^2 Y^{-1}``, so the
    eigenvalues of XY are >= beta^2 and ``I - XY`` (hence M, N) stays away
    from singular - at gamma_opt itself this is generally infeasible, which
    is why the back-off is needed.  The small size penalty (w_s = 1e-3,
    sizes normalized by the stage-1 solution) keeps X, Y and the controller
    variables from drifting to large values.
    """
    import cvxpy as cp
    n = pl_s.A.shape[0]
    g2 = cp.Variable(name="gamma2")
    v = _build_lmi(pl_s, g2, eps)
    In = np.eye(n)
    H = cp.bmat([[v["Ah"], v["Bh"]], [v["Ch"], v["Dh"]]])
    Pb = cp.bmat([[v["Y"], beta * In], [beta * In, v["X"]]])
    Pb = 0.5 * (Pb + Pb.T)
    cons = v["cons"] + [g2 <= gb, Pb >> eps * np.eye(2 * n), cp.trace(v["X"]) <= n * size_cap,
                        cp.trace(v["Y"]) <= n * size_cap]
    ws = 1e-3
    obj = cp.Minimize(g2 / gopt + ws * ((cp.trace(v["X"]) + cp.trace(v["Y"])) / (n * max(xy1, 1e-12))
                                        + cp.norm(H, "fro") / max(hn1, 1e-12)))
    prob = cp.Problem(obj, cons)
    st, err, t, it = _solve(prob, solver, verbose, options)
    if _map_status(st) not in _OK or v["X"].value is None or g2.value is None:
        return None, st, err, t, it
    sol = tuple(np.array(v[k].value) for k in ("X", "Y", "Ah", "Bh", "Ch", "Dh"))
    return (sol, float(min(g2.value, gb))), st, err, t, it


# ---------------------------------------------------------------------------
# The projected LMIs (Gahinet & Apkarian 1994) and the explicit controller
# ---------------------------------------------------------------------------

def _projected_lmis(pl: _Plant, gamma, X, Y, eps):
    r"""The two projected H-infinity LMIs in X, Y (controller eliminated).

    .. math::

        \begin{bmatrix} N_Y & 0 \\ 0 & I \end{bmatrix}^T
        \begin{bmatrix} AY + YA^T & Y C_1^T & B_1 \\ C_1 Y & -\gamma I & D_{11} \\
                        B_1^T & D_{11}^T & -\gamma I \end{bmatrix}
        \begin{bmatrix} N_Y & 0 \\ 0 & I \end{bmatrix} \prec 0, \quad
        \begin{bmatrix} N_X & 0 \\ 0 & I \end{bmatrix}^T
        \begin{bmatrix} A^T X + XA & X B_1 & C_1^T \\ B_1^T X & -\gamma I & D_{11}^T \\
                        C_1 & D_{11} & -\gamma I \end{bmatrix}
        \begin{bmatrix} N_X & 0 \\ 0 & I \end{bmatrix} \prec 0

    with ``N_Y`` a basis of ker [B2^T D12^T] and ``N_X`` of ker [C2 D21]; no
    rank assumption (a rank-deficient D12/D21 only enlarges the kernels).
    """
    import cvxpy as cp
    n, nw, nu, nz, ny = pl.dims
    A, B1, C1, D11 = pl.A, pl.B1, pl.C1, pl.D11
    NY = lr.kernel_basis(np.hstack([pl.B2.T, pl.D12.T]), lr.PROJECTION_TOL)
    NX = lr.kernel_basis(np.hstack([pl.C2, pl.D21]), lr.PROJECTION_TOL)
    cons = []
    for L, T in (
            (cp.bmat([[A @ Y + Y @ A.T, Y @ C1.T, B1], [C1 @ Y, -gamma * np.eye(nz), D11],
                      [B1.T, D11.T, -gamma * np.eye(nw)]]), sla.block_diag(NY, np.eye(nw))),
            (cp.bmat([[A.T @ X + X @ A, X @ B1, C1.T], [B1.T @ X, -gamma * np.eye(nw), D11.T],
                      [C1, D11, -gamma * np.eye(nz)]]), sla.block_diag(NX, np.eye(nz)))):
        S = T.T @ L @ T
        S = 0.5 * (S + S.T)
        cons.append(S << -eps * np.eye(S.shape[0]))
    return cons


def _projected_options(solver, options):
    # Clarabel's chordal decomposition splits [[X, I], [I, Y]] along its
    # identity blocks; on the projected LMIs that stalled the paper's plant
    # in a NumericalError at a relative gap of 4e-4.  Off unless asked for.
    # One thread: at these sizes faer's threading costs more than it gives
    # (paper stage 1: 0.56 s on one thread, 1.1 s on two, 2-core machine).
    opts = dict(options)
    if str(solver).upper() == "CLARABEL":
        opts.setdefault("chordal_decomposition_enable", False)
        opts.setdefault("max_threads", 1)
    return opts


def _stage1_projected(pl_s, bound, eps, solver, verbose, options):
    """Minimize gamma subject to the projected LMIs and tr X, tr Y <= n bound."""
    import cvxpy as cp
    n = pl_s.A.shape[0]
    X = cp.Variable((n, n), symmetric=True, name="X")
    Y = cp.Variable((n, n), symmetric=True, name="Y")
    g = cp.Variable(name="gamma")
    In = np.eye(n)
    Pm = cp.bmat([[X, In], [In, Y]])
    cons = _projected_lmis(pl_s, g, X, Y, eps) + [
        0.5 * (Pm + Pm.T) >> eps * np.eye(2 * n), cp.trace(X) <= n * bound, cp.trace(Y) <= n * bound]
    prob = cp.Problem(cp.Minimize(g), cons)
    st, err, t, it = _solve(prob, solver, verbose, _projected_options(solver, options))
    if _map_status(st) not in _OK or g.value is None or X.value is None:
        return None, st, err, t, it
    Xv, Yv = np.array(X.value), np.array(Y.value)
    active = bool(np.trace(Xv) > 0.95 * n * bound or np.trace(Yv) > 0.95 * n * bound)
    return (float(g.value), (Xv, Yv), active), st, err, t, it


def _stage2_projected(pl_s, gb, gopt, beta, size_cap, xy1, eps, solver, verbose, options):
    """Back-off stage on the projected LMIs: the X, Y of the controller.

    minimize  g2/gopt + w_s (tr X + tr Y)/(n xy1)
    s.t.      projected LMIs(g2), g2 <= gb, [[X, beta I], [beta I, Y]] >= 0,
              tr X, tr Y <= n size_cap          (w_s = 1e-3, as in the SGC stage 2)
    """
    import cvxpy as cp
    n = pl_s.A.shape[0]
    X = cp.Variable((n, n), symmetric=True, name="X")
    Y = cp.Variable((n, n), symmetric=True, name="Y")
    g2 = cp.Variable(name="gamma2")
    In = np.eye(n)
    Pb = cp.bmat([[X, beta * In], [beta * In, Y]])
    cons = _projected_lmis(pl_s, g2, X, Y, eps) + [
        g2 <= gb, 0.5 * (Pb + Pb.T) >> eps * np.eye(2 * n), cp.trace(X) <= n * size_cap,
        cp.trace(Y) <= n * size_cap]
    obj = cp.Minimize(g2 / gopt + 1e-3 * (cp.trace(X) + cp.trace(Y)) / (n * max(xy1, 1e-12)))
    prob = cp.Problem(obj, cons)
    st, err, t, it = _solve(prob, solver, verbose, _projected_options(solver, options))
    if _map_status(st) not in _OK or X.value is None or g2.value is None:
        return None, st, err, t, it
    return (np.array(X.value), np.array(Y.value)), st, err, t, it


def _sgc_basic_lmi(pl: _Plant, X, Y, gamma):
    r"""The SGC LMI at fixed X, Y as ``Psi + Gam Th Lam + (Gam Th Lam)^T``.

    ``Th = [[Ah, Bh], [Ch, Dh]]``; rows/columns ordered (Y-block, X-block, w, z):

    .. math::

        \Psi = \begin{bmatrix} AY + YA^T & A & B_1 & Y C_1^T \\ A^T & XA + A^T X & X B_1 & C_1^T \\
               B_1^T & B_1^T X & -\gamma I & D_{11}^T \\ C_1 Y & C_1 & D_{11} & -\gamma I\end{bmatrix},\
        \Gamma = \begin{bmatrix} 0 & B_2 \\ I & 0 \\ 0 & 0 \\ 0 & D_{12}\end{bmatrix},\
        \Lambda = \begin{bmatrix} I & 0 & 0 & 0 \\ 0 & C_2 & D_{21} & 0 \end{bmatrix}.
    """
    n, nw, nu, nz, ny = pl.dims
    A, B1, B2, C1, C2, D11, D12, D21 = pl.A, pl.B1, pl.B2, pl.C1, pl.C2, pl.D11, pl.D12, pl.D21
    Z, I = np.zeros, np.eye
    Psi = np.block([[A @ Y + Y @ A.T, A, B1, Y @ C1.T],
                    [A.T, X @ A + A.T @ X, X @ B1, C1.T],
                    [B1.T, B1.T @ X, -gamma * I(nw), D11.T],
                    [C1 @ Y, C1, D11, -gamma * I(nz)]])
    Gam = np.block([[Z((n, n)), B2], [I(n), Z((n, nu))], [Z((nw, n)), Z((nw, nu))], [Z((nz, n)), D12]])
    Lam = np.block([[I(n), Z((n, n)), Z((n, nw)), Z((n, nz))], [Z((ny, n)), C2, D21, Z((ny, nz))]])
    return 0.5 * (Psi + Psi.T), Gam, Lam


def _explicit_controller_variables(pl: _Plant, X, Y, gamma):
    r"""Solve the SGC LMI for (Ah, Bh, Ch, Dh) at fixed X, Y in closed form.

    With ``L(Th) = Psi + Gam Th Lam + (Gam Th Lam)^T`` (:func:`_sgc_basic_lmi`),
    ``Gam`` of full column rank and ``Lam`` of full row rank, the central
    solution of Iwasaki & Skelton (1994, Automatica 30(8), Thm. 1) is

    .. math::

        \Phi = (\rho^{-1}\Gamma\Gamma^T - \Psi)^{-1} \succ 0,\qquad
        \Theta = -\rho^{-1}\Gamma^T\Phi\Lambda^T(\Lambda\Phi\Lambda^T)^{-1};

    it exists exactly when the projected LMIs hold at (X, Y, gamma).  rho is
    decreased until Phi > 0, and the result is accepted only if
    ``max eig L(Th) < 0`` (the LMI certificate, checked here, not assumed).

    Returns ``((Ah, Bh, Ch, Dh), max_eig, rho_inv)`` or None.
    """
    n = pl.A.shape[0]
    Psi, Gam, Lam = _sgc_basic_lmi(pl, X, Y, gamma)
    best = lr.central_solution(Psi, Gam, Lam)
    if best is None:
        return None
    if not _coupling_holds(X, Y):
        return None
    Th = best[0]
    return (Th[:n, :n], Th[:n, n:], Th[n:, :n], Th[n:, n:]), best[1], best[2]


def _coupling_holds(X, Y) -> bool:
    """``[[Y, I], [I, X]] > 0``, tested scale-invariantly: Y > 0 and
    ``eig(L^T X L) > 1`` with ``Y = L L^T`` (i.e. ``eig(XY) > 1``).

    The smallest eigenvalue of the 2n x 2n block matrix itself is of the
    order ``(eig(XY) - 1)/||Y||`` and drowns in rounding when X, Y are large
    (COMPleib AC4 on an AMD EPYC: -2e-7 at ||X|| ~ 1e4 for a stage-2
    solution with eig(XY) >= 1.02^2 imposed).
    """
    try:
        L = np.linalg.cholesky(0.5 * (Y + Y.T))
    except np.linalg.LinAlgError:
        return False
    S = L.T @ X @ L
    return bool(np.linalg.eigvalsh(0.5 * (S + S.T))[0] > 1.0)


def _record(stats, key, t, iters, status):
    """Wall time, iteration count and cvxpy status of one solve, under ``key``."""
    stats["stage_times_s"][key] = t
    stats["iterations"][key] = iters
    stats["cvxpy_status"][key] = status


def _xy_balancing(X, Y):
    """State transform T (and T^-1) with T^T X T = T^-1 Y T^-T = diag.

    Square-root balancing (:func:`_sqrt_balancing`) with Y as the
    controllability and X as the observability Gramian.
    """
    return _sqrt_balancing(np.linalg.cholesky(0.5 * (Y + Y.T)), np.linalg.cholesky(0.5 * (X + X.T)),
                           max_cond=1e14)


def _stage1_bounds(stage1, pl_s, bound, eps, solver, verbose, options, stats):
    """Run ``stage1`` at the compactness bound (default 1e4), then at the
    smaller ones of _BOUNDS while the solver fails; record each try in
    ``stats``.  Returns ``(s1, cvxpy status, error)``; ``s1[-1]`` tells
    whether the bound was active."""
    bounds = [bound] + [b for b in _BOUNDS if b < bound] if bound is not None else list(_BOUNDS)
    s1 = st = err = None
    for b in bounds:
        s1, st, err, t, it = stage1(pl_s, b, eps, solver, verbose, options)
        _record(stats, f"stage1_bound{b:g}", t, it, st)
        if s1 is not None:
            stats["stage1_bound"] = b
            stats["stage1_bound_active"] = s1[-1]
            break
    return s1, st, err


def _projected_attempt(pl_s, *, backoff, solver, verbose, options, bound, eps):
    """Stage 1 and 2 on the projected LMIs, controller variables in closed form.

    Same return convention as :func:`_lmi_attempt`.  About 4x cheaper per
    interior-point iteration than the SGC form (273 instead of 579 variables
    on the paper's plant); the SGC route remains the fallback.
    """
    stats = {"formulation": "projected", "stage_times_s": {}, "iterations": {}, "cvxpy_status": {}}
    s1, st, err = _stage1_bounds(_stage1_projected, pl_s, bound, eps, solver, verbose, options, stats)
    if s1 is None:
        return None, stats, _map_status(st), err
    gopt, (X1, Y1), active = s1
    stats["stage1_status"] = st
    # A bound-limited stage 1 is usually badly conditioned (COMPleib NN7:
    # eig Y from 1.6e-3 to 1.8e4): re-balance the state so that X and Y become
    # equal and diagonal and solve again while gamma_opt drops (NN7: 34.28 ->
    # 33.35 -> 33.20, reference 33.04).  Any state basis gives the same K.
    T_total = np.eye(pl_s.A.shape[0])
    for r in range(_REBALANCE_ROUNDS if active else 0):
        try:
            T, Ti = _xy_balancing(X1, Y1)
        except np.linalg.LinAlgError:
            break
        pl_r = _state_transformed(pl_s, T, Ti)
        s1r, str_, _, t, it = _stage1_projected(pl_r, stats["stage1_bound"], eps, solver, verbose, options)
        _record(stats, f"stage1_rebalanced{r + 1}", t, it, str_)
        if s1r is None or not s1r[0] < gopt * (1.0 - 1e-3):
            break
        gopt, (X1, Y1), active = s1r
        pl_s, T_total = pl_r, T_total @ T
        stats["stage1_status"], stats["stage1_bound_active"], stats["stage1_rebalanced"] = str_, active, r + 1
        if not active:
            break
    gb = backoff * gopt
    n = pl_s.A.shape[0]
    xy1 = (np.trace(X1) + np.trace(Y1)) / n
    err2 = None
    for beta in _BETAS:
        out2, st2, err2, t2, it2 = _stage2_projected(pl_s, gb, gopt, beta, stats["stage1_bound"], xy1, eps,
                                                    solver, verbose, options)
        _record(stats, f"stage2_beta{beta:g}", t2, it2, st2)
        if out2 is None:
            continue
        X2, Y2 = out2
        tr = time.perf_counter()
        ex = _explicit_controller_variables(pl_s, X2, Y2, gb)
        stats["stage_times_s"]["explicit_controller"] = time.perf_counter() - tr
        if ex is None and not _coupling_holds(X2, Y2):
            # The solver's X, Y miss the imposed eig(XY) >= beta^2 (within its
            # tolerance, in badly scaled coordinates: COMPleib AC4 on an AMD
            # EPYC, eig Y from 3.7e-4 to 3e3, eig(XY) 0.9995).  Re-solve once
            # in the basis that balances this X, Y.
            try:
                T, Ti = _xy_balancing(X2, Y2)
            except np.linalg.LinAlgError:
                T = None
            if T is not None:
                pl_b = _state_transformed(pl_s, T, Ti)
                sig = np.diag(T.T @ X2 @ T)
                outb, stb, _, tb, itb = _stage2_projected(
                    pl_b, gb, gopt, beta, max(stats["stage1_bound"], 10.0 * float(np.max(sig))),
                    2.0 * float(np.mean(sig)), eps, solver, verbose, options)
                _record(stats, f"stage2_beta{beta:g}_rebalanced", tb, itb, stb)
                if outb is not None:
                    exb = _explicit_controller_variables(pl_b, *outb, gb)
                    if exb is not None:
                        ex, (X2, Y2) = exb, outb
                        pl_s, T_total = pl_b, T_total @ T
                        stats["stage1_rebalanced"] = stats.get("stage1_rebalanced", 0) or "stage2"
        if ex is None:
            err2 = ("the SGC LMI at the stage-2 X, Y has no numerically certified explicit solution "
                    "(margin too small)")
            continue
        (Ah, Bh, Ch, Dh), lmax, rinv = ex
        stats["beta"] = beta
        stats["explicit_lmi_max_eig"] = lmax
        # Stage 2 only has to deliver a feasible (X, Y); feasibility is
        # certified here, in numpy, by the SGC LMI at (X, Y, Ah..Dh) (max eig
        # < 0 beyond rounding, [[Y, I], [I, X]] > 0), not by the solver's
        # claim, so an 'optimal_inaccurate' (stalled objective) stage 2 still
        # yields status 'optimal'.  The recomputed closed-loop norm is checked
        # on top of this by the caller.
        status = "optimal"
        X2, Y2 = 0.5 * (X2 + X2.T), 0.5 * (Y2 + Y2.T)
        if stats.get("stage1_rebalanced"):
            # back to the caller's state basis x = T x~:  X = T^-T X~ T^-1,
            # Y = T Y~ T^T, Ah = T^-T Ah~ T^T, Bh = T^-T Bh~, Ch = Ch~ T^T
            Tinv = np.linalg.inv(T_total)
            X2, Y2 = Tinv.T @ X2 @ Tinv, T_total @ Y2 @ T_total.T
            Ah, Bh, Ch = Tinv.T @ Ah @ T_total.T, Tinv.T @ Bh, Ch @ T_total.T
        return ((X2, Y2, Ah, Bh, Ch, Dh), gopt, gb), stats, status, None
    return None, stats, "solver_error", err2



def _reduced_attempt(pl_s, *, backoff, solver, verbose, options, bound, eps):
    """Stage 1 and 2 on the structurally reduced projected LMIs (singular problems).

    See :mod:`workbench.lmi_reduction`: the X, Y directions that the
    projected LMIs do not constrain (and along which a singular problem's
    X, Y grow without bound) are eliminated; stage 1 and the back-off stage
    run on the innermost blocks X_f, Y_f; the full X, Y are lifted back
    (X12 per level from a small margin SDP, X22 by a Schur margin tau
    raised until ``[[Y, I], [I, X]] > 0``), and Ah..Dh follow in closed form in the
    X/Y-balanced basis, as in :func:`_projected_attempt`.  Same return
    convention, with the plant of that basis as a fourth element of ``out``.
    """
    import cvxpy as cp

    stats = {"formulation": "reduced", "stage_times_s": {}, "iterations": {}, "cvxpy_status": {}}
    chains = (lr.chain(pl_s, "X"), lr.chain(pl_s, "Y"))
    stats["reduction"] = {c.side: {"levels": c.depth, "dim": int(c.Q.shape[1])} for c in chains}
    rx, ry = (c.Q.shape[1] for c in chains)
    C = chains[1].Q.T @ chains[0].Q
    opts = _projected_options(solver, options)

    def variables():
        return cp.Variable((rx, rx), symmetric=True), cp.Variable((ry, ry), symmetric=True)

    def coupling(Xf, Yf, beta, margin):
        M = cp.bmat([[Yf, beta * C], [beta * C.T, Xf]])
        return 0.5 * (M + M.T) >> margin * np.eye(rx + ry)

    def stage1(pl_, b, eps_, solver_, verbose_, options_):
        Xf, Yf = variables()
        g = cp.Variable()
        cons = lr.reduced_lmis(chains, g, Xf, Yf, eps_) + [
            coupling(Xf, Yf, 1.0, eps_), cp.trace(Xf) <= rx * b, cp.trace(Yf) <= ry * b]
        prob = cp.Problem(cp.Minimize(g), cons)
        st, err, t, it = _solve(prob, solver_, verbose_, opts)
        if _map_status(st) not in _OK or g.value is None or Xf.value is None:
            return None, st, err, t, it
        Xv, Yv = np.array(Xf.value), np.array(Yf.value)
        active = bool(np.trace(Xv) > 0.95 * rx * b or np.trace(Yv) > 0.95 * ry * b)
        return (float(g.value), (Xv, Yv), active), st, err, t, it

    s1, st, err = _stage1_bounds(stage1, pl_s, bound, eps, solver, verbose, options, stats)
    if s1 is None:
        return None, stats, _map_status(st), err
    gopt, (X1, Y1), _active = s1
    stats["stage1_status"] = st
    stats["gamma_opt"] = gopt      # kept even if the lift fails: an estimate of the infimum
    gb = backoff * gopt
    cap = stats["stage1_bound"]

    def isolve(prob):
        return _solve(prob, solver, False, opts)[0]

    err2 = "stage 2 failed for every coupling margin beta"
    for beta in _BETAS:
        # At the fixed gb, the most negative reduced LMIs: the lift below
        # needs a margin (X12 grows like 1/margin), a minimal-gamma solution
        # would have none.
        Xf, Yf = variables()
        mu = cp.Variable()
        cons = lr.reduced_lmis(chains, gb, Xf, Yf, mu) + [
            mu <= 1.0, coupling(Xf, Yf, beta, eps), cp.trace(Xf) <= rx * cap, cp.trace(Yf) <= ry * cap]
        prob = cp.Problem(cp.Maximize(mu), cons)
        st2, e2, t2, it2 = _solve(prob, solver, verbose, opts)
        if mu.value is not None and not float(mu.value) > 0:
            st2 = "infeasible"
        _record(stats, f"stage2_beta{beta:g}", t2, it2, st2)
        if _map_status(st2) not in _OK or Xf.value is None:
            err2 = e2 or err2
            continue
        Xf2, Yf2 = np.array(Xf.value), np.array(Yf.value)
        tl = time.perf_counter()
        ex = None
        for tau in _LIFT_TAUS:
            X, Y = (lr.lift(ch, V, gb, tau, isolve) for ch, V in zip(chains, (Xf2, Yf2)))
            if X is None or Y is None:
                err2 = "the reduced solution could not be lifted to full X, Y"
                break
            if not _coupling_holds(X, Y):
                err2 = f"the lifted X, Y do not satisfy [[Y, I], [I, X]] > 0 up to tau={tau:g}"
                continue
            # X, Y are huge along the eliminated directions (the high gain):
            # Ah..Dh are computed in the basis that balances them.
            try:
                T, Ti = _xy_balancing(X, Y)
            except np.linalg.LinAlgError:
                err2 = "the lifted X, Y could not be balanced"
                continue
            pl_r = _state_transformed(pl_s, T, Ti)
            Xr, Yr = T.T @ X @ T, Ti @ Y @ Ti.T
            Xr, Yr = 0.5 * (Xr + Xr.T), 0.5 * (Yr + Yr.T)
            stats["lifted_projected_lmi_max_eig"] = lr.projected_lmi_max_eig(pl_r, Xr, Yr, gb)
            ex = _explicit_controller_variables(pl_r, Xr, Yr, gb)
            if ex is not None:
                stats["lift_tau"] = tau
                break
            err2 = ("the SGC LMI at the lifted X, Y has no numerically certified explicit "
                    "solution (margin too small)")
        stats["stage_times_s"]["lift_and_explicit"] = time.perf_counter() - tl
        if ex is None:
            continue
        (Ah, Bh, Ch, Dh), lmax, _rinv = ex
        stats.update(beta=beta, explicit_lmi_max_eig=lmax, stage1_bound_active=bool(_active),
                     lifted_basis_cond=float(np.linalg.cond(T)))
        return ((Xr, Yr, Ah, Bh, Ch, Dh), gopt, gb, pl_r), stats, "optimal", None
    return None, stats, "solver_error", err2


#: Stage-1 compactness bounds tried in turn (scaled problem), and the stage-2
#: coupling margins beta tried in turn.
_BOUNDS = (1e4, 1e3, 1e2)
#: Looser stage-1 bounds tried in turn while the best verified controller's
#: stage 1 was limited by the bound (see hinfsyn_lmi's ``escalate``).
_ESCALATED_BOUNDS = (1e5, 1e6, 1e7)
#: Re-balancing rounds of a bound-limited projected stage 1.
_REBALANCE_ROUNDS = 3
_BETAS = (1.02, 1.005, 1.001)
#: Schur margins of the eliminated blocks when a reduced solution is lifted
#: (:func:`workbench.lmi_reduction.lift`), raised until the coupling holds.
_LIFT_TAUS = (1e-2, 1.0, 1e2, 1e4)


def _lmi_attempt(pl_s, *, backoff, solver, verbose, options, bound, eps):
    """Stage 1 (minimize gamma) and stage 2 (fixed backed-off gamma, well
    conditioned reconstruction) on an already preconditioned plant.

    Returns ``(out, stats, status, err)`` with ``out = (sol, gamma_opt,
    gamma_lmi)`` in the scaled problem's units (the caller undoes the
    z/w normalization), or None.
    """
    stats = {"stage_times_s": {}, "iterations": {}, "cvxpy_status": {}}
    s1, st, err = _stage1_bounds(_stage1, pl_s, bound, eps, solver, verbose, options, stats)
    if s1 is None:
        return None, stats, _map_status(st), err
    gopt, sol1, hn1, _active = s1
    st1 = st
    gb = backoff * gopt
    n = pl_s.A.shape[0]
    xy1 = (np.trace(sol1[0]) + np.trace(sol1[1])) / n
    for beta in _BETAS:
        out2, st2, err2, t2, it2 = _stage2(pl_s, gb, gopt, beta, stats["stage1_bound"], xy1, hn1, eps,
                                          solver, verbose, options)
        _record(stats, f"stage2_beta{beta:g}", t2, it2, st2)
        if out2 is not None:
            sol2, g2 = out2
            stats["beta"] = beta
            # The returned K is certified by the stage-2 solve, so its status
            # is the result's status; an inaccurate stage 1 only affects the
            # reported gamma_opt (recorded in solver_stats and the reason).
            status = "optimal" if st2 == "optimal" else "optimal_inaccurate"
            stats["stage1_status"] = st1
            return (sol2, gopt, g2), stats, status, None
    stats["stage2_fallback"] = ("stage 2 failed for every coupling margin beta; using the stage-1 "
                                "solution at gamma_opt (expect an ill-conditioned controller)")
    return (sol1, gopt, gopt), stats, "optimal_inaccurate", err2


def _lmi_result(P, pl, pl_c, sol, gopt, glmi, c, pinfo, Su, Sy, stats, attempts, status, nmeas, ncon,
                backoff, t0):
    """Controller from an LMI solution in scaled coordinates, unscaled and verified.

    Returns the verified-or-not HinfResult, or None (attempt marked
    ``solver_error``) when the reconstruction is not finite.
    """
    Ak, Bk, Ck, Dk, cond_ixy = _reconstruct(pl_c, *sol)
    stats["cond_I_minus_XY"] = cond_ixy
    K = _controller_for_P(Ak, Bk, Ck, Dk, pinfo, Su, Sy, pl.D22)
    if K is None:
        attempts[-1]["status"] = "solver_error"
        attempts[-1]["error"] = "controller reconstruction produced non-finite entries"
        return None
    info = dict(pinfo, gamma_normalization=c)
    if np.any(pl.D22 != 0):
        info["d22_loop_shift"] = True
    stats["attempts"] = list(attempts)
    reason = (f"gamma_opt={gopt:.6g} minimized, re-solved at gamma_lmi={glmi:.6g} "
              f"(backoff {backoff:g}); {stats.get('formulation', 'sgc')} LMIs, realization "
              f"'{pinfo['realization']}', omega0={pinfo['omega0']:.4g}, gamma normalization {c:.4g}")
    if stats.get("stage1_status") == "optimal_inaccurate":
        reason += "; gamma_opt comes from an inaccurate stage-1 solve (the certificate of K does not)"
    if stats.get("stage1_bound_active"):
        reason += ("; the compactness bound was active in stage 1 (singular problem: the "
                   "infimum is approached only by high-gain controllers)")
    if "stage2_fallback" in stats:
        reason += "; " + stats["stage2_fallback"]
    return _result(P, K, nmeas, ncon, gamma_lmi=glmi, gamma_opt=gopt, backoff=backoff,
                   status=status, reason=reason, method="lmi", t0=t0, solver_stats=stats,
                   preconditioning=info)


#: eps of the regularized Riccati route, in the balanced, gamma-normalized
#: coordinates (COMPleib NN3: 1e-5 gives 7.971, 1e-6 7.929 against the
#: reference 7.936; at 1e-7 the loop no longer evaluates in double precision).
_REG_EPS = tuple(10.0 ** (-0.5 * k) for k in range(4, 17))


def _regularized_result(P, pl0, D22, nmeas, ncon, *, backoff, upper, t0, why):
    """eps-regularized DGKF (Riccati) controllers, the best one that verifies.

    See :mod:`workbench.dgkf`.  For each eps in ``_REG_EPS`` (all of them:
    the verified gamma can fall again after several eps without improvement)
    the smallest
    gamma of the regularized plant is found by bisection (``gamma_min``);
    the central controllers at ``gamma_min (1 + (backoff - 1)/10)`` and
    ``gamma_min * backoff`` are verified on the *original* plant against
    that gamma (the regularized closed loop contains the original one, so
    its gamma bounds the original norm).  ``upper`` (a verified gamma, or
    None) sets the gamma normalization.  Returns a HinfResult
    (``method="riccati_regularized"``) or None if every candidate failed,
    with the list of candidates tried.  ``pl0`` must have D11 = 0 (the
    caller checks it: :func:`workbench.dgkf.solve_ares` assumes it).
    """
    tried = []
    pl_s, pinfo, Su, Sy = _precondition(pl0, "balanced", None)
    c = float(upper) if upper is not None and np.isfinite(upper) and upper > 0 else 1.0
    pn = _gamma_normalized(pl_s, c)
    base = (pn.A, pn.B1, pn.B2, pn.C1, pn.C2, pn.D11, pn.D12, pn.D21)
    best = None
    facs = (1.0 + 0.1 * (backoff - 1.0), backoff) if backoff > 1.0 else (1.0,)
    for eps in _REG_EPS:
        A, B1, B2, C1, C2, _D11, D12, D21 = dgkf.regularize(*base, eps)
        ts = time.perf_counter()
        gmin = dgkf.gamma_min(A, B1, B2, C1, C2, D12, D21, 1.0)
        row = {"eps": eps, "gamma_min": None if gmin is None else gmin * c, "candidates": []}
        tried.append(row)
        for fac in (facs if gmin is not None else ()):
            sol = dgkf.solve_ares(A, B1, B2, C1, C2, D12, D21, gmin * fac)
            if sol is None:
                row["candidates"].append({"factor": fac, "error": "AREs failed at this gamma"})
                continue
            try:
                Ak, Bk, Ck, Dk = dgkf.central_controller(A, B1, C1, sol)
            except (np.linalg.LinAlgError, ValueError, sla.LinAlgError) as exc:
                row["candidates"].append({"factor": fac, "error": f"central controller: {exc}"})
                continue
            K = _controller_for_P(Ak, Bk, Ck, Dk, pinfo, Su, Sy, D22)
            if K is None:
                row["candidates"].append({"factor": fac, "error": "non-finite controller"})
                continue
            _cl, _p, _m, g, ok, vwhy = _verify(P, K, nmeas, ncon, gmin * fac * c)
            row["candidates"].append({"factor": fac, "gamma": float(g), "verified": bool(ok),
                                      "why": vwhy})
            if ok and (best is None or g < best[0]):
                best = (g, K, eps, fac, gmin * c)
        row["time_s"] = time.perf_counter() - ts
    if best is None:
        return None, tried
    _g, K, eps, fac, gmin = best
    stats = {"formulation": "regularized", "solver": "scipy.linalg.solve_continuous_are",
             "regularization_eps": eps, "regularized_scan": tried, "cvxpy_status": "n/a",
             "stage_times_s": {"riccati_scan": sum(r["time_s"] for r in tried)}}
    reason = (f"{why}; eps-regularized Riccati (DGKF) central controller, eps={eps:g} (balanced, "
              f"gamma-normalized coordinates), gamma_min(eps)={gmin:.6g}, controller at "
              f"{fac:g} x gamma_min, verified on the original plant")
    return _result(P, K, nmeas, ncon, gamma_lmi=gmin * fac, gamma_opt=gmin, backoff=fac, status="optimal",
                   reason=reason, method="riccati_regularized", t0=t0, solver_stats=stats,
                   preconditioning=dict(pinfo, gamma_normalization=c)), tried


def hinfsyn_lmi(P, nmeas, ncon, *, backoff=1.01, precondition=True, solver="CLARABEL", verbose=False,
                **options) -> HinfResult:
    r"""Full-order H-infinity synthesis by LMI, preconditioned and verified.

    Parameters
    ----------
    P : control.StateSpace
        Continuous generalized plant; the last ``nmeas`` outputs are
        measurements, the last ``ncon`` inputs are controls.
    nmeas, ncon : int
    backoff : float, optional
        After minimizing gamma (``gamma_opt``), the LMI is re-solved at the
        fixed level ``gamma_lmi = backoff * gamma_opt`` (default 1.01, i.e.
        1 % above the optimum) with an objective that makes the controller
        reconstruction well conditioned.  Controllers at the optimum itself
        have near-singular ``I - XY`` and hence very fast poles.
    precondition : bool, optional
        Frequency scaling ``s -> w0 s`` (w0 = geometric mean of the plant
        pole magnitudes, those below 1e-3 of the largest excluded), a
        balanced realization of the shifted plant, and unit-norm scaling of
        the u and y channels.  All undone in the returned K.  If no verified
        controller results, the balanced realization at w0/100, a
        diagonally scaled realization, the balanced one at 100 w0 and the
        original realization are tried in turn.
    solver : str
        cvxpy solver name (default "CLARABEL").
    verbose : bool
    **options
        ``omega0`` (float, overrides the automatic w0), ``bound`` (compactness
        bound on X, Y in the scaled problem; default: 1e4, then 1e3, 1e2 if
        the solver fails), ``eps`` (strictness
        margin, default 1e-8), ``realizations`` (list to try),
        ``formulation`` ("auto" (default): for plants whose projected LMIs
        leave blocks of X or Y free (singular D12/D21 structure) the reduced
        LMIs of :mod:`workbench.lmi_reduction` first, kept if that
        controller is within half the back-off of their gamma_opt; then the
        projected LMIs, then the SGC LMIs if that controller does not verify
        or its stage 1 hit the compactness bound; "reduced"; "projected";
        "sgc"; "regularized": only the eps-regularized Riccati route below, which
        needs D11 = 0), ``regularize`` (default True: for a singular plant with
        D11 = 0 whose best verified LMI controller is more than the back-off
        above the lowest gamma_opt found, or when none verifies, also try
        eps-regularized Riccati (DGKF) controllers, :mod:`workbench.dgkf`,
        and keep the best verified result), ``escalate`` (default True:
        while the best verified controller's stage 1 was limited by the
        compactness bound, re-solve in its coordinates with the bound
        raised to 1e5, 1e6, 1e7 and keep the best verified), and any other
        keyword is passed to ``cvxpy.Problem.solve`` (e.g. Clarabel's
        ``tol_gap_rel``, ``max_iter``).

    Returns
    -------
    HinfResult
        ``method="lmi"``, or ``"riccati_regularized"`` when the regularized
        route gave the best verified controller (then ``gamma_lmi`` is the
        Riccati level of the regularized plant and ``gamma_opt`` its minimum
        at the chosen eps; the LMI attempts remain in
        ``solver_stats["attempts"]``).

    Notes
    -----
    With ``D22 = 0`` (a nonzero D22 is removed first and K is transformed
    back, ``K = K0 (I + D22 K0)^{-1}``), the closed loop satisfies
    ``||T_zw||_inf < gamma`` for some controller of order n iff there are
    symmetric X, Y and matrices Ah, Bh, Ch, Dh with

    .. math::

        \\begin{bmatrix}
        AY + YA^T + B_2\\hat C + (\\cdot)^T & * & * & * \\\\
        \\hat A + (A + B_2 \\hat D C_2)^T & XA + A^TX + \\hat B C_2 + (\\cdot)^T & * & * \\\\
        (B_1 + B_2 \\hat D D_{21})^T & (XB_1 + \\hat B D_{21})^T & -\\gamma I & * \\\\
        C_1 Y + D_{12}\\hat C & C_1 + D_{12}\\hat D C_2 & D_{11} + D_{12}\\hat D D_{21} & -\\gamma I
        \\end{bmatrix} \\prec 0, \\qquad
        \\begin{bmatrix} Y & I \\\\ I & X \\end{bmatrix} \\succ 0 .

    Eliminating Ah..Dh (projection lemma) leaves the projected LMIs of
    Gahinet & Apkarian (1994) in X, Y alone (see :func:`_projected_lmis`),
    about a quarter of the interior-point work per iteration; the default
    ``formulation="auto"`` solves both stages on them and then computes
    Ah..Dh at the stage-2 X, Y and ``gamma = backoff * gamma_opt`` from the
    SGC LMI in closed form (:func:`_explicit_controller_variables`, the LMI's
    maximum eigenvalue is checked < 0), falling back to the SGC stages
    below when that controller does not verify.  If the projected stage 1
    is limited by its compactness bound, the state is re-balanced with its
    X, Y (``T^T X T = T^{-1} Y T^{-T}`` diagonal) and stage 1 solved again
    while gamma_opt drops (up to 3 rounds).

    Strict inequalities are imposed with margin ``eps``; ``tr X, tr Y <= n bound``
    and ``||[Ah Bh; Ch Dh]||_F <= bound^2`` make the feasible set compact (singular
    problems have an unattained infimum; the bound is tried at 1e4, then
    1e3 and 1e2 if the solver fails).  Stage 2 (the back-off) solves

    .. math::

        \min\; \gamma_2/\gamma_{opt} + 10^{-3}\Big(\frac{tr X + tr Y}{n\,s_{XY}}
              + \frac{\|[\hat A\ \hat B; \hat C\ \hat D]\|_F}{s_H}\Big)
        \quad \text{s.t.}\quad LMI(\gamma_2),\ \gamma_2 \le backoff\cdot\gamma_{opt},\
        \begin{bmatrix} Y & \beta I \\ \beta I & X \end{bmatrix} \succeq 0,

    (s_XY, s_H: the stage-1 sizes) for beta = 1.02, then 1.005, 1.001 until
    feasible.  The coupling constraint gives ``eig(XY) >= beta^2``, keeping
    ``I - XY`` (hence M, N) away from singular - the cause of the
    near -1e8 rad/s pole of near-optimal Riccati controllers; at
    gamma_opt itself it is infeasible, hence the back-off.
    ``gamma_lmi`` is the certified gamma_2 (<= backoff * gamma_opt).  The
    controller follows from ``N M^T = I - XY``:
    ``Dk = Dh``, ``Ck = (Ch - Dk C2 Y) M^{-T}``, ``Bk = N^{-1}(Bh - X B2 Dk)``,
    ``Ak = N^{-1}(Ah - X(A + B2 Dk C2)Y - N Bk C2 Y - X B2 Ck M^T) M^{-T}``.

    If gamma_opt is far from 1 (outside [0.2, 5]) the problem is re-solved
    with z and w scaled by ``1/sqrt(gamma_opt)`` (the norm scales by
    ``1/gamma_opt`` exactly) and the better verified controller is kept.

    The returned ``gamma`` is recomputed from ``lft_lower(P, K)`` and the
    result is verified (stable closed loop, gamma <= gamma_lmi (1 + 1e-3)).
    """
    t0 = time.perf_counter()
    pl = partition_plant(P, nmeas, ncon)
    if not (np.isfinite(backoff) and backoff >= 1.0):
        raise SystemShapeError(f"backoff must be a finite number >= 1, got {backoff!r}")
    omega0 = options.pop("omega0", None)
    bound = options.pop("bound", None)
    bound = None if bound is None else float(bound)
    eps = float(options.pop("eps", 1e-8))
    realizations = options.pop("realizations", None)
    formulation = options.pop("formulation", "auto")
    escalate = bool(options.pop("escalate", True))
    regularize = bool(options.pop("regularize", True))
    forms = {"auto": ("reduced", "projected", "sgc"), "reduced": ("reduced",), "projected": ("projected",),
             "sgc": ("sgc",), "regularized": ()}.get(formulation)
    if forms is None:
        raise SystemShapeError(
            f"formulation must be 'auto', 'reduced', 'projected', 'sgc' or 'regularized', got {formulation!r}")
    if formulation == "regularized" and np.any(pl.D11 != 0):
        raise SystemShapeError("formulation='regularized' needs D11 = 0 (the DGKF formulas of "
                               "workbench.dgkf); this plant has a nonzero D11: use 'auto'")
    try:
        import cvxpy as cp  # noqa: F401
    except ImportError as exc:  # pragma: no cover
        return _result(P, None, nmeas, ncon, gamma_lmi=np.nan, gamma_opt=np.nan, backoff=backoff,
                       status="unavailable", reason=f"cvxpy is not installed ({exc})", method="lmi",
                       t0=t0, solver_stats={}, preconditioning={})
    if realizations is None:
        # (realization, factor on the automatic omega0), tried in turn until
        # a controller verifies.  A slower frequency scale rescues plants
        # whose slow (integrating) dynamics dominate, e.g. COMPleib FS.
        realizations = ([("balanced", 1.0), ("balanced", 1e-2), ("scaled", 1.0), ("balanced", 1e2),
                         ("original", None)] if precondition else [("original", None)])
    realizations = [r if isinstance(r, tuple) else (r, 1.0) for r in realizations]
    pl0 = _Plant(pl.A, pl.B1, pl.B2, pl.C1, pl.C2, pl.D11, pl.D12, pl.D21, np.zeros_like(pl.D22))
    # The reduced LMIs exist only when the projected ones leave part of X or
    # Y out (a structural property: invariant under the preconditioning).
    if not lr.reducible((lr.chain(pl0, "X"), lr.chain(pl0, "Y"))):
        if forms == ("reduced",):
            raise SystemShapeError("formulation='reduced' needs a plant whose projected LMIs leave a "
                                   "block of X or Y free (singular D12/D21 structure); this one has none")
        forms = tuple(f for f in forms if f != "reduced")
    attempts = []
    best = None
    verified = []
    w_auto = _auto_omega0(pl.A)
    for real, wfac in realizations:
        if not precondition:
            w_use = 1.0
        elif omega0 is not None:
            w_use = float(omega0)
        elif wfac is None:
            w_use = None
        else:
            w_use = w_auto * wfac
        if omega0 is not None and wfac not in (1.0, None):
            continue            # a user-given omega0 is not varied
        tp = time.perf_counter()
        pl_s, pinfo, Su, Sy = _precondition(pl0, real, w_use)
        tprep = time.perf_counter() - tp
        norms_to_try = [1.0]
        while norms_to_try:
            c = norms_to_try.pop(0)
            pl_c = _gamma_normalized(pl_s, c)
            for form in forms:
                attempt = {"reduced": _reduced_attempt, "projected": _projected_attempt,
                           "sgc": _lmi_attempt}[form]
                out, stats, status, err = attempt(pl_c, backoff=backoff, solver=solver, verbose=verbose,
                                                  options=dict(options), bound=bound, eps=eps)
                stats["formulation"] = form
                stats["stage_times_s"]["precondition"] = tprep
                stats["solver"] = solver
                attempts.append({"realization": pinfo["realization"], "formulation": form,
                                 "gamma_normalization": c, "status": status, "error": err,
                                 "cvxpy_status": dict(stats["cvxpy_status"])})
                if "gamma_opt" in stats:
                    attempts[-1]["gamma_opt"] = stats["gamma_opt"] * c
                if out is None:
                    continue
                sol, gopt, glmi = out[:3]
                attempts[-1]["gamma_opt"] = gopt * c
                pl_rec = out[3] if len(out) > 3 else pl_c   # the basis sol is in
                gopt, glmi = gopt * c, glmi * c
                if (c == 1.0 and precondition and not (0.2 <= gopt <= 5.0) and gopt > 0
                        and not any(abs(x - gopt) <= 0.05 * gopt for x in norms_to_try)):
                    norms_to_try.append(gopt)
                res = _lmi_result(P, pl, pl_rec, sol, gopt, glmi, c, pinfo, Su, Sy, stats, attempts,
                                  status, nmeas, ncon, backoff, t0)
                if res is None:
                    continue
                attempts[-1]["verified"] = res.verified
                attempts[-1]["gamma"] = res.gamma
                if res.ok:
                    verified.append(res)
                    # The SGC form is the fallback; it is also tried when the
                    # projected stage 1 was limited by its compactness bound
                    # (its bound differs, so its gamma_opt may be lower).  A
                    # reduced-LMI controller is kept as final only if it is
                    # within half the back-off of the reduced gamma_opt (an
                    # estimate of the infimum; COMPleib HE1: 1.0056 above it,
                    # the projected route then does better).
                    near_inf = (form != "reduced"
                                or res.gamma <= res.gamma_opt * (1.0 + 0.5 * (backoff - 1.0)))
                    if near_inf and not res.solver_stats.get("stage1_bound_active"):
                        break
                elif best is None:
                    best = res
        # Stop at the first realization that verifies, unless its stage 1 was
        # limited by the compactness bound: then gamma_opt depends on the
        # coordinates (frequency scale) and the remaining realizations may
        # reach a lower gamma (Skogestad's p325 plant: 1.466 at the automatic
        # omega0, 1.189 at 100 omega0, Riccati 1.180); the best verified wins.
        if verified and not min(verified, key=lambda r: r.gamma).solver_stats.get("stage1_bound_active"):
            break
    if verified and escalate and bound is None:
        # Singular problems: the infimum is approached only as X, Y (and the
        # controller gain) grow, so a stage 1 limited by the compactness
        # bound leaves gamma on the table.  Re-solve in the best verified
        # coordinates with a looser bound, up to _ESCALATED_BOUNDS[-1], while
        # the bound limits the result; the best verified result wins
        # (COMPleib UWV 7.7e-5 -> 1e-10, NN17 1.005 -> 1.003 x reference).
        for b in _ESCALATED_BOUNDS:
            cur = min(verified, key=lambda r: r.gamma)
            # A verified gamma below gamma_opt shows the same thing: a better
            # controller exists outside the bounded feasible set of stage 1.
            limited = (cur.solver_stats.get("stage1_bound_active")
                       or cur.gamma < cur.gamma_opt * (1.0 - 1e-3))
            if not limited:
                break
            pc = cur.preconditioning
            sub = hinfsyn_lmi(P, nmeas, ncon, backoff=backoff, precondition=precondition, solver=solver,
                              verbose=verbose, omega0=pc["omega0"], bound=b, eps=eps,
                              realizations=[(pc["realization"], 1.0)], formulation=formulation,
                              escalate=False, regularize=False, **options)
            attempts.extend(dict(a, escalated_bound=b) for a in sub.solver_stats.get("attempts", []))
            if sub.ok:
                verified.append(sub)
    # Singular plants: when the LMI routes end more than the back-off above
    # the lowest gamma_opt they found (NN3: 8.64 against the reduced LMIs'
    # 7.905, whose lift cannot follow the growth of X, Y in double
    # precision), or verify nothing, try eps-regularized Riccati controllers
    # (workbench.dgkf) and keep the best verified result.
    gopts = [a["gamma_opt"] for a in attempts if np.isfinite(a.get("gamma_opt", np.nan))]
    cur = min(verified, key=lambda r: r.gamma) if verified else None
    if formulation == "regularized":
        want_reg, why = True, "formulation='regularized'"
    elif (formulation == "auto" and regularize and np.all(pl.D11 == 0)
          and riccati_regularity(P, nmeas, ncon)):
        want_reg = cur is None or (bool(gopts) and cur.gamma > backoff * min(gopts))
        why = ("no LMI controller verified" if cur is None else
               f"singular plant: the best verified LMI controller ({cur.gamma:.6g}) is more than "
               f"the back-off above the lowest LMI gamma_opt ({min(gopts):.6g})" if want_reg else "")
    else:
        want_reg, why = False, ""
    if want_reg:
        reg, tried = _regularized_result(P, pl0, pl.D22, nmeas, ncon, backoff=backoff,
                                         upper=None if cur is None else cur.gamma, t0=t0, why=why)
        attempts.append({"realization": "balanced", "formulation": "regularized", "status":
                         "optimal" if reg is not None and reg.ok else "verification_failed",
                         "error": None if reg is not None else "no regularized controller verified",
                         "verified": bool(reg is not None and reg.ok),
                         "gamma": None if reg is None else reg.gamma, "regularized_scan": tried})
        if reg is not None and reg.ok:
            verified.append(reg)
    if verified:
        res = min(verified, key=lambda r: r.gamma)
        stats = dict(res.solver_stats, attempts=attempts)
        return HinfResult(**{**res.__dict__, "solver_stats": stats,
                             "solve_time_s": time.perf_counter() - t0})
    if best is not None:
        return best
    last = attempts[-1] if attempts else {"status": "solver_error", "error": "no attempt"}
    status = "infeasible" if all(a["status"] == "infeasible" for a in attempts) else last["status"]
    if status in _OK:
        status = "solver_error"
    what = "; ".join(f"{a['realization']}: {a['status']}" + (f" ({a['error']})" if a["error"] else "")
                     for a in attempts)
    reason = (f"LMI synthesis failed on every realization tried [{what}]. "
              + ("The LMIs are infeasible: check that (A, B2) is stabilizable and (C2, A) detectable, "
                 "or raise options bound=." if status == "infeasible"
                 else "Try precondition=True, a different omega0=, or a better-scaled P."))
    return _result(P, None, nmeas, ncon, gamma_lmi=np.nan, gamma_opt=np.nan, backoff=backoff,
                   status=status, reason=reason, method="lmi", t0=t0,
                   solver_stats={"solver": solver, "attempts": attempts}, preconditioning={})


# ---------------------------------------------------------------------------
# Riccati (SLICOT SB10AD through control.hinfsyn), verified
# ---------------------------------------------------------------------------

def _pencil_jaxis_zero(A, B, C, D, tol=1e-9):
    """True if the pencil [[A - sI, B], [C, D]] (full column rank D assumed
    tall) has an invariant zero on the imaginary axis (or is rank deficient)."""
    n = A.shape[0]
    p, m = D.shape
    # Invariant zeros: generalized eigenvalues of ([[A, B],[C, D]], [[I,0],[0,0]])
    # for square pencils; make it square by projecting with a random
    # orthogonal matrix on the longer side.
    if p > m:
        Q = np.linalg.qr(np.random.default_rng(0).standard_normal((p, p)))[0][:, :m]
        C, D = Q.T @ C, Q.T @ D
    elif m > p:
        Q = np.linalg.qr(np.random.default_rng(0).standard_normal((m, m)))[0][:, :p]
        B, D = B @ Q, D @ Q
    M = np.block([[A, B], [C, D]])
    E = np.block([[np.eye(n), np.zeros((n, B.shape[1]))], [np.zeros((C.shape[0], n + B.shape[1]))]])
    z = sla.eigvals(M, E)
    z = z[np.isfinite(z)]
    scale = max(1.0, np.linalg.norm(A, 2))
    return bool(np.any(np.abs(z.real) < tol * np.maximum(1.0, np.abs(z)) * scale ** 0))


def riccati_regularity(P, nmeas, ncon):
    """Check the assumptions of SB10AD; return a list of violated conditions."""
    pl = partition_plant(P, nmeas, ncon)
    n, nw, nu, nz, ny = pl.dims
    bad = []
    tol = 1e-10
    s12 = np.linalg.svd(pl.D12, compute_uv=False)
    if nz < nu or s12.size < nu or s12[-1] <= tol * max(1.0, s12[0]):
        bad.append(f"D12 ({nz}x{nu}) does not have full column rank {nu}")
    s21 = np.linalg.svd(pl.D21, compute_uv=False)
    if nw < ny or s21.size < ny or s21[-1] <= tol * max(1.0, s21[0]):
        bad.append(f"D21 ({ny}x{nw}) does not have full row rank {ny}")
    if not bad:
        if _pencil_jaxis_zero(pl.A, pl.B2, pl.C1, pl.D12):
            bad.append("the P12 pencil [[A - jwI, B2], [C1, D12]] loses column rank on the imaginary axis")
        if _pencil_jaxis_zero(pl.A, pl.B1, pl.C2, pl.D21):
            bad.append("the P21 pencil [[A - jwI, B1], [C2, D21]] loses row rank on the imaginary axis")
    return bad


def hinfsyn_riccati(P, nmeas, ncon, **options) -> HinfResult:
    """H-infinity synthesis by ``control.hinfsyn`` (SLICOT SB10AD), verified.

    Parameters
    ----------
    P : control.StateSpace
    nmeas, ncon : int
    **options
        ``check_regularity`` (default True): refuse, with status
        "solver_error", problems violating SB10AD's rank assumptions (D12
        full column rank, D21 full row rank, no imaginary-axis zeros of the
        P12/P21 pencils).  SB10AD has been seen never to return on exactly
        zero D12/D21.
        ``precondition`` (default True): hand SB10AD the same balanced,
        frequency- and u/y-scaled realization as the LMI route (undone in K).

    Returns
    -------
    HinfResult
        ``method="riccati"``; ``gamma_lmi`` and ``gamma_opt`` hold SB10AD's
        reported gamma, ``gamma`` the recomputed closed-loop norm.  SB10AD
        has been seen to report gamma below the true optimum (COMPleib EB1,
        EB2, EB4), so its controller is verified like any other.
    """
    t0 = time.perf_counter()
    pl = partition_plant(P, nmeas, ncon)
    check = options.pop("check_regularity", True)
    precondition = options.pop("precondition", True)
    try:
        import slycot  # noqa: F401
    except ImportError as exc:
        return _result(P, None, nmeas, ncon, gamma_lmi=np.nan, gamma_opt=np.nan, backoff=1.0,
                       status="unavailable", reason=f"slycot is not installed ({exc}); use method='lmi'",
                       method="riccati", t0=t0, solver_stats={"solver": "SB10AD"}, preconditioning={})
    if check:
        bad = riccati_regularity(P, nmeas, ncon)
        if bad:
            return _result(P, None, nmeas, ncon, gamma_lmi=np.nan, gamma_opt=np.nan, backoff=1.0,
                           status="solver_error",
                           reason="refused: the Riccati route needs a regular problem, but "
                                  + "; ".join(bad) + ". Use hinfsyn_lmi, which has no rank assumptions.",
                           method="riccati", t0=t0, solver_stats={"solver": "SB10AD", "refused": bad},
                           preconditioning={})
    pl0 = _Plant(pl.A, pl.B1, pl.B2, pl.C1, pl.C2, pl.D11, pl.D12, pl.D21, np.zeros_like(pl.D22))
    # Preconditioned realization first (SB10AD has been seen to run for
    # minutes on a poorly scaled realization of the paper's plant), the
    # original one if that result does not verify.
    modes = [True, False] if precondition else [False]
    failed = []
    for mode in modes:
        res = _riccati_once(P, pl, pl0, nmeas, ncon, mode, t0)
        if res.ok:
            return res
        failed.append(res)
    # Nothing verified: report a stabilizing attempt if there is one.
    stab = [r for r in failed if np.isfinite(r.gamma)]
    return stab[0] if stab else failed[0]


def _riccati_once(P, pl, pl0, nmeas, ncon, precondition, t0):
    if precondition:
        pl_s, pinfo, Su, Sy = _precondition(pl0, "balanced", None)
    else:
        pl_s, Su, Sy = pl0, np.ones(ncon), np.ones(nmeas)
        pinfo = {"omega0": 1.0, "realization": "original"}
    Pz = pl_s.ss()
    ts = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            K, _cl, gam, rcond = control.hinfsyn(Pz, nmeas, ncon)
            Ak, Bk, Ck, Dk = _unscale_controller(*ss_data(K), pinfo["omega0"], Su, Sy)
            K = control.ss(Ak, Bk, Ck, Dk)
    except Exception as exc:  # noqa: BLE001 - solver trouble is a status
        return _result(P, None, nmeas, ncon, gamma_lmi=np.nan, gamma_opt=np.nan, backoff=1.0,
                       status="solver_error", reason=f"control.hinfsyn failed: {type(exc).__name__}: {exc}",
                       method="riccati", t0=t0,
                       solver_stats={"solver": "SB10AD", "stage_times_s": {"sb10ad": time.perf_counter() - ts}},
                       preconditioning=pinfo)
    tsb = time.perf_counter() - ts
    if np.any(pl.D22 != 0):
        K = _d22_shift(K, pl.D22)
    stats = {"solver": "SB10AD", "rcond": [float(r) for r in np.ravel(rcond)],
             "stage_times_s": {"sb10ad": tsb}, "cvxpy_status": "n/a"}
    return _result(P, K, nmeas, ncon, gamma_lmi=float(gam), gamma_opt=float(gam), backoff=1.0,
                   status="optimal", reason=f"SB10AD reported gamma={float(gam):.6g} "
                   f"(realization '{pinfo['realization']}')", method="riccati",
                   t0=t0, solver_stats=stats, preconditioning=pinfo)


def hinfsyn(P, nmeas, ncon, method="lmi", **options) -> HinfResult:
    """Dispatch to :func:`hinfsyn_lmi` (default) or :func:`hinfsyn_riccati`."""
    if method == "lmi":
        return hinfsyn_lmi(P, nmeas, ncon, **options)
    if method == "riccati":
        return hinfsyn_riccati(P, nmeas, ncon, **options)
    raise SystemShapeError(f"method must be 'lmi' or 'riccati', got {method!r}")
