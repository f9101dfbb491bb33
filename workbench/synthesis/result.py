"""The result of an H∞ synthesis and the rule that verifies it.

Every route (LMI, ε-regularized Riccati, SB10AD) returns a :class:`HinfResult` built by
:func:`build_result`, whose ``gamma`` is *recomputed* independently
(:func:`workbench.lti.norms.hinf_norm` of :func:`workbench.lti.norms.lft_lower`) and whose
``status`` is data, never an exception. :func:`verify` is the one verification rule: a
stable closed loop, a frequency response that double precision can evaluate, and a norm within
``VERIFY_NORM_RTOL`` of the bound the solver certified.
"""

from __future__ import annotations

import dataclasses
import time
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from workbench.errors import SOLUTION_PRESENT, VERIFICATION_FAILED, IllPosedInterconnectionError
from workbench.lti.freq import default_grid, frequency_response
from workbench.lti.norms import hinf_norm, is_stable, lft_lower, response_accuracy, ss_data
from workbench.synthesis.chain import Attempt

__all__ = ["HinfResult", "SampledDataCheck", "SolverStats", "build_result", "verify", "controller_fastest_pole", "parrott_lower_bound",
           "VERIFY_NORM_RTOL", "VERIFY_RESPONSE_RTOL", "VERIFY_STABILITY_RTOL"]

#: A controller is verified only if the recomputed closed-loop norm is
#: <= gamma_lmi * (1 + VERIFY_NORM_RTOL).
VERIFY_NORM_RTOL = 1e-3
#: ... and the double-precision closed-loop response it rests on is accurate
#: to this relative error (:func:`workbench.lti.norms.response_accuracy`), a
#: tenth of VERIFY_NORM_RTOL: SB10AD's controller for Skogestad's Example
#: 2.11 (a pole at -5.3e8 rad/s) has 3.4e-6 and passes; a -1.6e12 rad/s
#: controller pole on a plant with O(1) dynamics gave 7e-4 and fails.
VERIFY_RESPONSE_RTOL = 1e-4
#: ... and every closed-loop pole p satisfies Re p < -VERIFY_STABILITY_RTOL*|p| - 1e-12.
VERIFY_STABILITY_RTOL = 1e-9


@dataclass(frozen=True)
class SolverStats:
    """What the solvers of one synthesis did: stages, times, iterations, attempts.

    A field that does not apply to the route is None and is left out of :meth:`to_dict` (the
    ``report.json["solver_stats"]`` entry).

    Attributes
    ----------
    solver : str
        cvxpy solver name, ``"SB10AD"`` or ``"scipy.linalg.solve_continuous_are"``.
    formulation : str
        ``"sgc"``, ``"projected"``, ``"reduced"``, ``"regularized"``, ``"central"`` or
        ``"central_regularized"``.
    stage_times_s, iterations : dict
        Per solve (keyed ``stage1_bound1e+04``, ``stage2_beta1.02``, ...): wall time and
        interior-point iterations.
    cvxpy_status : dict or str
        The solver's status per solve; ``"n/a"`` for the Riccati routes.
    attempts : tuple of Attempt
        Every (realization, formulation, gamma normalization) tried by :func:`hinfsyn_lmi`
        (:class:`workbench.synthesis.chain.Attempt`).
    stage1_bound, stage1_bound_active, stage1_status, stage1_rebalanced
        The compactness bound stage 1 succeeded at, whether it was active, stage 1's solver
        status (``"riccati"`` when the Riccati bisection replaced it), and the X/Y re-balancing
        rounds (or ``"stage2"``).
    riccati_start : float
        The Riccati bisection's feasible level stage 2 was solved at.
    beta, explicit_lmi_max_eig, sgc_lmi_max_eig, cond_I_minus_XY, stage2_fallback
        Stage 2's coupling margin, the certificate of the explicit controller variables (the
        discrete SGC LMIs' for the direct discrete route), the condition of ``I - XY`` in the
        reconstruction, and why stage 1 was used instead.
    gamma_opt, reduction, lift_tau, lifted_projected_lmi_max_eig, lifted_basis_cond
        Of the reduced LMIs.
    regularization_eps, regularized_scan
        Of the ε-regularized Riccati routes (the ε scan, the regularized central route).
    rho_XY_over_gamma2, trusted_pole_bound
        Of the DGKF central controller: ρ(XY)/γ², and the closed-loop pole bound it was held to.
    rcond, refused
        Of SB10AD: its condition estimates, or the regularity conditions it was refused for.
    extra : dict
        Any other key (kept, so that no statistic is lost).
    """

    solver: str | None = None
    formulation: str | None = None
    stage_times_s: dict | None = None
    iterations: dict | None = None
    cvxpy_status: dict | str | None = None
    attempts: tuple[Attempt, ...] | None = None
    stage1_bound: float | None = None
    stage1_bound_active: bool | None = None
    stage1_status: str | None = None
    stage1_rebalanced: int | str | None = None
    riccati_start: float | None = None
    beta: float | None = None
    explicit_lmi_max_eig: float | None = None
    sgc_lmi_max_eig: float | None = None
    cond_I_minus_XY: float | None = None
    stage2_fallback: str | None = None
    gamma_opt: float | None = None
    reduction: dict | None = None
    lift_tau: float | None = None
    lifted_projected_lmi_max_eig: float | None = None
    lifted_basis_cond: float | None = None
    regularization_eps: float | None = None
    regularized_scan: list | None = None
    rho_XY_over_gamma2: float | None = None
    trusted_pole_bound: float | None = None
    rcond: list | None = None
    refused: list | None = None
    extra: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.attempts is not None:
            # records given as their dicts (a route's working statistics) become Attempt records
            object.__setattr__(self, "attempts", tuple(a if isinstance(a, Attempt) else Attempt.from_dict(a)
                                                       for a in self.attempts))

    @classmethod
    def from_dict(cls, d) -> "SolverStats":
        """The statistics of a route's working dict, or of :meth:`to_dict` (unknown keys go to
        ``extra``)."""
        names = {f.name for f in dataclasses.fields(cls)} - {"extra"}
        return cls(**{k: v for k, v in d.items() if k in names},
                   extra={k: v for k, v in d.items() if k not in names})

    def to_dict(self) -> dict:
        """The plain dict of the statistics (fields that are None left out, the attempts as
        their dicts)."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "extra"}
        if self.attempts is not None:
            out["attempts"] = [a.to_dict() for a in self.attempts]
        return {**{k: v for k, v in out.items() if v is not None}, **self.extra}


@dataclass(frozen=True)
class SampledDataCheck:
    """The check of a discrete controller in the sampled-data loop (continuous P, Kd behind a
    sampler and a zero-order hold: :func:`workbench.synthesis.implement.sampled_data_check`).

    Attributes
    ----------
    exogenous : str
        How the design plant's exogenous columns were discretized ("foh", "zoh", "given").
    gamma_sampled : float
        The sampled-data norm (``inf`` if unstable; ``nan`` when no continuous plant was given).
    omega_peak : float
        rad/s where ``gamma_sampled`` peaks.
    closed_loop_stable : bool
        ``F_l(P_zoh, Kd)`` stable (exact at the sampling instants).
    closed_loop_max_abs_pole : float
        Largest ``|z|`` of that loop.
    """

    exogenous: str
    gamma_sampled: float = float("inf")
    omega_peak: float = float("nan")
    closed_loop_stable: bool = False
    closed_loop_max_abs_pole: float = float("nan")


@dataclass(frozen=True)
class HinfResult:
    """Result of an H-infinity synthesis (LMI or Riccati), with its evidence.

    Attributes
    ----------
    K : control.StateSpace or None
        Controller from the ``nmeas`` measurements to the ``ncon`` controls.
    gamma : float
        Closed-loop H-infinity norm of ``lft_lower(P, K)``, recomputed with
        :func:`workbench.lti.norms.hinf_norm` (``inf`` if unstable, ``nan`` if no K).
    gamma_lmi : float
        The bound certified for the returned K by the solver (LMI: the
        stage-2 level, at most ``backoff * gamma_solver_min``; Riccati: SB10AD's
        reported gamma).
    gamma_solver_min : float
        The smallest level the solver reported (LMI: the stage-1 minimum before the back-off;
        SB10AD: its gamma; regularized Riccati: the minimum at the chosen eps). An estimate of
        the optimum, *not* a bound on it: an ill-conditioned stage 1 can report far more than
        a verified controller achieves. Its old name ``gamma_opt`` is a deprecated alias.
    backoff : float
    closed_loop : control.StateSpace or None
    closed_loop_poles : numpy.ndarray
    closed_loop_max_real_pole : float
    controller_fastest_pole : float
        Largest ``|p|`` over the controller poles, rad/s (0 for a static K).
    controller_order : int
    status : str
        "optimal", "optimal_inaccurate", "infeasible", "verification_failed",
        "solver_error" or "unavailable" (constants of :mod:`workbench.errors`).
    reason : str
        What happened and what to do next.
    verified : bool
        Closed loop stable and ``gamma <= gamma_lmi * (1 + VERIFY_NORM_RTOL)``.
    method : str
    solve_time_s : float
        Wall time of the whole call.
    solver_stats : SolverStats
        A dict given here is converted.
    preconditioning : dict
    gamma_lower : float
        A certified lower bound on the optimal γ over every stabilizing controller of any
        order (``nan`` when none was computed): see :attr:`gamma_lower_method`.
    gamma_lower_method : str
        ``"riccati"`` (the largest γ the checked Riccati test of
        :func:`workbench.synthesis.dgkf.gamma_test` rejected, on a plant that meets its
        assumptions), ``"parrott"`` (:func:`parrott_lower_bound`), ``"none"`` (``gamma_lower``
        0: the Parrott value came out above the verified γ, which no true bound does, so it was
        rounding next to a j-axis pole and is not claimed; ``bounds_note`` says so) or ``""``.
    bounds_note : str
        What the bracket ``[gamma_lower, gamma]`` rests on, and whether ``gamma_solver_min``
        is consistent with it (e.g. "the stage-1 value is not trustworthy").
    dt : float
        0 for a continuous controller; the sample period of a discrete one (the direct discrete
        route, :func:`workbench.synthesis.discrete.hinfsyn_discrete`: then ``gamma`` is the
        design-model norm, the closed-loop poles are z-plane eigenvalues, and ``verified``
        means a stable sampled loop and a design-model norm within the LMI level).
    sampled : SampledDataCheck or None
        The sampled-data check of a discrete controller (None for a continuous one).
    """

    K: Any
    gamma: float
    gamma_lmi: float
    gamma_solver_min: float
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
    solver_stats: SolverStats = field(default_factory=SolverStats)
    preconditioning: dict = field(default_factory=dict)
    gamma_lower: float = np.nan
    gamma_lower_method: str = ""
    bounds_note: str = ""
    dt: float = 0.0
    sampled: Any = None

    @property
    def sample_rate_hz(self) -> float:
        """``1 / dt`` of a discrete controller (``nan`` for a continuous one)."""
        return 1.0 / self.dt if self.dt else float("nan")

    @property
    def gamma_opt(self) -> float:
        """Deprecated alias of :attr:`gamma_solver_min` (it was never a bound on the optimum;
        the certified lower bound is :attr:`gamma_lower`)."""
        warnings.warn("HinfResult.gamma_opt is deprecated: it is the solver's own minimum "
                      "(gamma_solver_min), not a bound on the optimum; the certified bracket is "
                      "[gamma_lower, gamma]", DeprecationWarning, stacklevel=2)
        return self.gamma_solver_min

    @property
    def closed_loop_fastest_pole(self) -> float:
        """Largest ``|p|`` over the closed-loop poles, rad/s (``nan`` without a closed loop): the
        stiffness the recomputed norm was evaluated through."""
        poles = np.asarray(self.closed_loop_poles)
        return float(np.max(np.abs(poles))) if poles.size else float("nan")

    @property
    def gamma_bracket(self) -> tuple:
        """``(gamma_lower, gamma)``: the optimum lies in it (lower certified, upper achieved
        by the verified K); ``(nan, gamma)`` when no lower bound was computed."""
        return (float(self.gamma_lower), float(self.gamma))

    def __post_init__(self):
        if not isinstance(self.solver_stats, SolverStats):
            object.__setattr__(self, "solver_stats", SolverStats.from_dict(self.solver_stats or {}))

    @property
    def ok(self) -> bool:
        """True iff the solve succeeded *and* the controller was verified."""
        return self.status in SOLUTION_PRESENT and self.verified


def controller_fastest_pole(K) -> float:
    """Largest ``|p|`` over the poles of K, rad/s (0 for None or a static K)."""
    if K is None or K.nstates == 0:
        return 0.0
    return float(np.max(np.abs(np.linalg.eigvals(K.A))))


def verify(P, K, nmeas, ncon, gamma_bound):
    """Check K on P independently of the solver that produced it.

    Returns
    -------
    (closed_loop, poles, max_real_pole, gamma, verified, why)
        ``why`` says what failed ("" if verified). With a non-finite ``gamma_bound`` only
        stability and the accuracy of the response are checked.
    """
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


def build_result(P, K, nmeas, ncon, *, gamma_lmi, gamma_solver_min, backoff, status, reason, method, t0,
                 solver_stats, preconditioning) -> HinfResult:
    """Verify K (if any) and build the HinfResult; demote the status on failure.

    ``solver_stats`` is the route's working dict (its ``stage_times_s`` gains the
    verification time); ``t0`` the ``time.perf_counter()`` at the start of the call.
    """
    if K is None:
        return HinfResult(K=None, gamma=np.nan, gamma_lmi=gamma_lmi, gamma_solver_min=gamma_solver_min,
                          backoff=backoff, closed_loop=None, closed_loop_poles=np.array([]),
                          closed_loop_max_real_pole=np.nan, controller_fastest_pole=0.0, controller_order=0,
                          status=status, reason=reason, verified=False, method=method,
                          solve_time_s=time.perf_counter() - t0, solver_stats=solver_stats,
                          preconditioning=preconditioning)
    tv = time.perf_counter()
    CL, poles, mrp, g, ok, why = verify(P, K, nmeas, ncon, gamma_lmi)
    solver_stats = dict(solver_stats)
    solver_stats.setdefault("stage_times_s", {})["verify"] = time.perf_counter() - tv
    if not ok and status in SOLUTION_PRESENT:
        status = VERIFICATION_FAILED
        reason = (f"{why}. The solver reported '{solver_stats.get('cvxpy_status', status)}' but the "
                  "controller does not pass independent verification; do not use it. Try a larger "
                  "backoff, a better-scaled realization of P, or check stabilizability/detectability.")
    return HinfResult(K=K, gamma=float(g), gamma_lmi=float(gamma_lmi), gamma_solver_min=float(gamma_solver_min),
                      backoff=float(backoff), closed_loop=CL, closed_loop_poles=poles, closed_loop_max_real_pole=mrp,
                      controller_fastest_pole=controller_fastest_pole(K), controller_order=int(K.nstates),
                      status=status, reason=reason, verified=bool(ok and status in SOLUTION_PRESENT), method=method,
                      solve_time_s=time.perf_counter() - t0, solver_stats=SolverStats.from_dict(solver_stats),
                      preconditioning=preconditioning)


def parrott_lower_bound(P, nmeas, ncon, omega=None):
    r"""A lower bound on ``||F_l(P, K)||_∞`` for *every* controller K, ``(value, ω)``.

    At each frequency the closed loop is ``P11 + P12 Q P21`` for some matrix Q, and by
    Parrott's theorem no Q gives less than
    ``max(σ̄(U⊥^H P11), σ̄(P11 V⊥))`` with ``U⊥`` orthogonal to the columns of ``P12`` and
    ``V⊥`` to the rows of ``P21`` (0 where ``P12`` has full row and ``P21`` full column
    rank). Each evaluated point is a valid bound, independently of any solver; the value is
    the largest over ``omega`` (default :func:`workbench.lti.freq.default_grid` of P, ω = 0
    included unless P has a pole there) and ω → ∞ (the D matrices). Complements are taken
    of generic rank (``min`` of the dimensions), which can only make the bound smaller.
    """
    A, B, C, D = ss_data(P)
    nz, nw = C.shape[0] - nmeas, B.shape[1] - ncon
    w = default_grid(P, 200) if omega is None else np.asarray(omega, float).ravel()
    try:
        F = frequency_response(P, w)
        mats = [(F[k], float(w[k])) for k in range(len(w))]
    except np.linalg.LinAlgError:
        # a grid point on a pole (e.g. omega = 0 of a plant whose origin pole is a few ulps off
        # zero): evaluate point by point and leave such points out, which can only lower the bound
        mats = []
        for wk in w:
            try:
                mats.append((frequency_response(P, [wk])[0], float(wk)))
            except np.linalg.LinAlgError:
                continue
    mats = [(M, wk) for M, wk in mats if np.all(np.isfinite(M))] + [(D.astype(complex), np.inf)]
    # every point at once: stacked SVDs are the same LAPACK calls as one point at a time
    Ms = np.stack([M for M, _ in mats])
    ws = [wk for _, wk in mats]
    P11, P12, P21 = Ms[:, :nz, :nw], Ms[:, :nz, nw:], Ms[:, nz:, :nw]
    vals = np.zeros(len(mats))
    if nz > ncon:
        U, _, _ = np.linalg.svd(P12, full_matrices=True)
        vals = np.maximum(vals, _sigma_max_stack(np.conj(np.swapaxes(U[:, :, ncon:], 1, 2)) @ P11))
    if nw > nmeas:
        _, _, Vh = np.linalg.svd(P21, full_matrices=True)
        vals = np.maximum(vals, _sigma_max_stack(P11 @ np.conj(np.swapaxes(Vh[:, nmeas:, :], 1, 2))))
    best, where = 0.0, np.nan
    for val, wk in zip(vals, ws):
        if val > best:
            best, where = float(val), wk
    return best, where


def _sigma_max_stack(M) -> np.ndarray:
    """The largest singular value of each matrix of a stack (0 for an empty one)."""
    if M.shape[1] == 0 or M.shape[2] == 0:
        return np.zeros(M.shape[0])
    return np.linalg.svd(M, compute_uv=False)[:, 0]
