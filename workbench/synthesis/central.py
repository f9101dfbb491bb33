r"""The DGKF central controller at a backed-off level of the Riccati γ bisection, verified.

Where the preconditioned plant meets the Riccati assumptions, the γ bisection
(:func:`workbench.synthesis.dgkf.riccati_bracket`) already ends within ``1e-4`` of the
optimum; the central controller of Doyle, Glover, Khargonekar & Francis (1989)
(:func:`workbench.synthesis.dgkf.central_controller`) at ``γ_b = b · γ_upper`` (``γ_upper``:
the bisection's feasible end) then costs two AREs, against an interior-point solve of the
LMI stage 2. A plant with ``D11 != 0`` (the bisection tests the general conditions,
:func:`workbench.synthesis.dgkf.gamma_test`) gets at each level the central controller of its
loop-shifted plant (:mod:`workbench.synthesis.loop_shift`), the same two AREs on a transformed
plant; with ``D11 = 0`` nothing is transformed. It is accepted only when

* the closed loop verifies (:func:`workbench.synthesis.result.build_result`: stable,
  response accurate, recomputed norm ``<= γ_b (1 + VERIFY_NORM_RTOL)``), and
* its fastest closed-loop pole is within :data:`TRUSTED_POLE_RATIO` of the plant's fastest
  pole (:func:`trusted_pole_bound`): near the optimum ``Z = (I − γ^{-2} Y X)^{-1}`` grows and
  with it the controller's speed (SB10AD's controller *at* the optimum of the paper's plant
  has a pole at −1.06e8 rad/s), and a loop that stiff is one whose norm double precision
  evaluates with a few digits fewer than the verification tolerance assumes, and
* its closed-loop response as every later layer evaluates it (the Hessenberg form of
  :func:`workbench.lti.freq.frequency_response`: μ, margins, plots) agrees with the refined
  solve of the verification to :data:`AGREEMENT_RTOL` at ω = 0 and on a log grid over the
  closed-loop pole magnitudes (:func:`evaluation_agreement`). The verification's own solve
  is componentwise backward stable and can be right where an orthogonal reduction is not:
  a loop-shifted central controller of Skogestad & Postlethwaite's p. 325 problem, in
  coordinates where its slow states had input rows of 5e7 and output columns of 1e-7,
  verified (relative error 1e-11), yet its loop evaluated by the Hessenberg form was 14.2
  at ω = 0 against the true 1.18, and μ read 4.88 there, above the loop's H∞ norm.

The levels ``b`` of :func:`central_levels` are tried from the closest to the optimum up; the
first accepted controller is returned. Its γ is a little above ``γ_b`` at most, so the
back-off is the price paid against the LMI stage 2, which minimizes γ below its level; the
tradeoff is stated in :class:`workbench.synthesis.strategy.HinfOptions` (``central``).
"""

from __future__ import annotations

import time

import control
import numpy as np
import scipy.linalg

from workbench.errors import OPTIMAL, SOLVER_ERROR, VERIFICATION_FAILED
from workbench.synthesis import dgkf, loop_shift
from workbench.synthesis.chain import Attempt, SynthesisChain
from workbench.synthesis.partition import PartitionedPlant
from workbench.lti.norms import lft_lower, response_agreement, ss_data
from workbench.synthesis.result import VERIFY_RESPONSE_RTOL, build_result

__all__ = ["TRUSTED_POLE_RATIO", "CENTRAL_LEVELS", "AGREEMENT_RTOL", "trusted_pole_bound", "central_levels",
           "central_result", "central_attempt", "evaluation_agreement", "loop_balanced_controller",
           "rejected_status"]

#: The fastest closed-loop pole a returned central controller may have, as a multiple of the
#: plant's fastest pole: 1e4 spends four of double precision's sixteen digits on stiffness,
#: leaving the 1e-4 relative response accuracy the verification demands a wide margin (a
#: COMPleib AC11 LMI controller at 2.8e9 times its plant's poles is where SLICOT's own H∞
#: norm of the loop is 0.3 % off).
TRUSTED_POLE_RATIO = 1e4
#: Back-off levels above ``central_backoff`` tried in turn while the controller is not accepted.
CENTRAL_LEVELS = (1.003, 1.01, 1.03)
#: The largest relative difference between the Hessenberg evaluation of the closed loop and the
#: refined solve that an accepted central controller may show: the verification's own
#: accuracy demand on the response, applied to the evaluation the analysis layers use. The
#: shipped and benchmark problems' accepted loops show 1e-13..5e-7 (the paper's: 4.5e-7 at
#: 220 rad/s); the p. 325 loop it was made for showed 12.
AGREEMENT_RTOL = VERIFY_RESPONSE_RTOL
#: Points of the log grid of :func:`evaluation_agreement` (as the verification's grid).
AGREEMENT_POINTS = 24


def trusted_pole_bound(A) -> float:
    """``TRUSTED_POLE_RATIO`` times the largest ``|eig(A)|`` of the plant, rad/s (times 1 rad/s
    for a plant whose poles are all at the origin)."""
    lam = np.abs(np.linalg.eigvals(A)) if A.size else np.array([])
    scale = float(np.max(lam)) if lam.size and np.max(lam) > 0 else 1.0
    return TRUSTED_POLE_RATIO * scale


def evaluation_agreement(P, CL, poles) -> tuple:
    """:func:`workbench.lti.norms.response_agreement` of the closed loop ``CL`` (poles ``poles``)
    of plant ``P`` at ω = 0 and :data:`AGREEMENT_POINTS` log-spaced ω from a decade below the
    slowest to a decade above the fastest nonzero ``|pole|``; a response below 1e-9 of P's gain
    scale counts as zero (the verification's rule). Returns ``(difference, ω)``."""
    mags = np.abs(poles[np.abs(poles) > 0]) if np.size(poles) else np.array([1.0])
    lo, hi = (float(np.min(mags)), float(np.max(mags))) if mags.size else (1.0, 1.0)
    grid = np.concatenate([[0.0], np.logspace(np.log10(lo) - 1, np.log10(hi) + 1, AGREEMENT_POINTS)])
    Ap, Bp, Cp, Dp = ss_data(P)
    scale = max(np.linalg.norm(Dp, 2) if Dp.size else 0.0,
                np.linalg.norm(Cp, 2) * np.linalg.norm(Bp, 2) / max(np.linalg.norm(Ap, 2), 1e-300))
    return response_agreement(CL, grid, atol=1e-9 * scale)


def loop_balanced_controller(P, K, nmeas: int, ncon: int):
    r"""``K`` in the coordinates that balance its closed loop with ``P``: the same transfer
    matrix, a realization the Hessenberg evaluation of the loop can be trusted on.

    Parameters
    ----------
    P : control.StateSpace
        The plant the controller was synthesized for.
    K : control.StateSpace
    nmeas, ncon : int

    Returns
    -------
    control.StateSpace
        ``(d^{-1} A_k d, d^{-1} B_k, C_k d, D_k)``, ``d`` the controller states' part of the
        diagonal similarity of powers of two (LAPACK ``gebal``, no permutation) that balances
        ``[A B; C 0]`` of ``F_l(P, K)`` (states ``[x_P; x_K]``; padded square with zeros).

    Notes
    -----
    A similarity by powers of two is exact in floating point, so only the rounding of later
    evaluations changes. Balancing the plant's states too would evaluate better still, but the
    analysis layers close the loop on ``P`` as given, so only the controller's coordinates are
    the synthesis' to choose. A D-scaled plant of complex-cover D-K (Barros et al.'s spring-mass
    example, third K step) had central controllers whose loop's Hessenberg evaluation differed
    from the refined solve by 6e-3 at 1e-4 rad/s; in these coordinates by 2e-5.
    """
    K = control.ss(K)
    if K.nstates == 0:
        return K
    CL = lft_lower(P, K, nmeas, ncon)
    A, B, C, _ = ss_data(CL)
    n, nk = A.shape[0], K.nstates
    q = max(B.shape[1], C.shape[0])     # gebal needs a square matrix: [A B; C 0] padded with zeros
    M = np.zeros((n + q, n + q))
    M[:n, :n], M[:n, n:n + B.shape[1]], M[n:n + C.shape[0], :n] = A, B, C
    _, (scale, _) = scipy.linalg.matrix_balance(M, permute=False, separate=True)
    d = np.asarray(scale[n - nk:n], float)
    Ak, Bk, Ck, Dk = ss_data(K)
    return control.ss(Ak * d[None, :] / d[:, None], Bk / d[:, None], Ck * d[None, :], Dk)


def central_levels(first: float) -> tuple:
    """The back-off factors tried: ``first``, then those of :data:`CENTRAL_LEVELS` above it."""
    return (float(first),) + tuple(b for b in CENTRAL_LEVELS if b > first)


def central_result(P, nmeas, ncon, pl_s: PartitionedPlant, chain: SynthesisChain, bracket, *, pole_bound,
                   first_backoff, t0, times=None, gate: bool = True):
    r"""The first accepted central controller, ``(HinfResult or None, tries)``.

    Parameters
    ----------
    P : control.StateSpace
        The plant as given (verification runs on it).
    nmeas, ncon : int
    pl_s : PartitionedPlant
        The preconditioned plant (``D22 = 0``; with ``D11 != 0`` each level's controller is
        that of the loop-shifted plant, :func:`workbench.synthesis.loop_shift.central_controller_d11`).
    chain : workbench.synthesis.chain.SynthesisChain
        The steps that made ``pl_s`` from P, whose inverses give the controller for P
        (the preconditioning undone, the D22 loop shift).
    bracket : workbench.synthesis.dgkf.GammaBracket
        The bisection on ``pl_s`` (``bracket.ok``).
    pole_bound : float
        :func:`trusted_pole_bound` of P's A: a controller whose closed loop has a faster pole is refused.
    first_backoff : float
        The closest level to the optimum tried (:func:`central_levels`).
    t0 : float
        ``time.perf_counter()`` at the start of the synthesis.
    times : dict, optional
        Wall times of earlier steps (preconditioning, bisection) for ``stage_times_s``.
    gate : bool
        Apply the evaluation gate (default); ``False`` leaves it to a caller that judges the
        controller on another loop (``HinfOptions.evaluation_gate``).

    Returns
    -------
    (HinfResult or None, list of dict)
        The result (``method="riccati_central"``, ``gamma_lmi = γ_b``, ``gamma_solver_min`` the
        bisection's feasible end) and, for every level tried, what happened.

    Notes
    -----
    At ``γ_b`` the stabilizing ARE solutions ``X, Y ⪰ 0`` with ``ρ(XY) < γ_b²``
    (:func:`workbench.synthesis.dgkf.solve_ares`) certify ``||F_l(P, K)||_∞ < γ_b`` for the
    central controller; that certificate is not trusted here: the loop is verified on ``P``
    as every other route's, and accepted only if ``max |p| <= trusted_pole_bound(P.A)`` and the
    loop's Hessenberg evaluation agrees with the refined one (:func:`evaluation_agreement`
    within :data:`AGREEMENT_RTOL`).
    """
    bound = pole_bound
    pinfo = chain.preconditioning.info
    d11_zero = bool(np.all(pl_s.D11 == 0))
    tries = []
    for b in central_levels(first_backoff):
        tl = time.perf_counter()
        g = b * bracket.upper
        if d11_zero:
            sol = dgkf.solve_ares(pl_s.A, pl_s.B1, pl_s.B2, pl_s.C1, pl_s.C2, pl_s.D12, pl_s.D21, g)
            parts = None if sol is None else dgkf.central_controller(pl_s.A, pl_s.B1, pl_s.C1, sol)
            level = g           # the AREs' level (rho(XY) is compared with its square)
        else:
            # D11 != 0: the loop-shifted plant at level 1 (loop_shift's docstring)
            out = loop_shift.central_controller_d11(pl_s, g)
            parts, sol = (None, None) if out is None else out[:2]
            level = 1.0
        if sol is None:
            tries.append({"backoff": b, "level": g, "accepted": False, "why": "no stabilizing ARE solution"})
            continue
        K = chain.controller(*parts)
        if K is None:
            tries.append({"backoff": b, "level": g, "accepted": False, "why": "controller not finite"})
            continue
        rho = float(np.max(np.abs(np.linalg.eigvals(sol.X @ sol.Y)))) / level ** 2
        ts = time.perf_counter() - tl
        stats = {"solver": "scipy.linalg.solve_continuous_are",
                 "formulation": "central" if d11_zero else "central_loop_shifted",
                 "stage_times_s": {**(times or {}), "central_controller": ts}, "iterations": {}, "cvxpy_status": "n/a",
                 "stage1_status": "riccati", "riccati_start": float(bracket.upper), "rho_XY_over_gamma2": rho,
                 "trusted_pole_bound": bound}
        reason = (f"DGKF central controller at gamma_b = {g:.6g} ({b:g} x the Riccati bisection's feasible end "
                  f"{bracket.upper:.6g}, certified infeasible at {bracket.lower:.6g}; rho(XY)/gamma_b^2 = {rho:.3g}); "
                  f"realization '{pinfo['realization']}', omega0={pinfo['omega0']:.4g}")

        def verified(Kc, why, g=g, b=b, stats=stats):
            return build_result(P, Kc, nmeas, ncon, gamma_lmi=g, gamma_solver_min=float(bracket.upper), backoff=b,
                                status=OPTIMAL, reason=why, method="riccati_central", t0=t0, solver_stats=stats,
                                preconditioning=dict(pinfo))

        res = verified(K, reason)
        fastest = res.closed_loop_fastest_pole
        entry = {"backoff": b, "level": float(g), "gamma": res.gamma, "verified": res.verified,
                 "closed_loop_fastest_pole": fastest, "rho_XY_over_gamma2": float(rho)}
        if not res.ok:
            tries.append(dict(entry, accepted=False, why=res.reason.split(". ")[0]))
            continue
        if not fastest <= bound:
            tries.append(dict(entry, accepted=False,
                              why=f"fastest closed-loop pole {fastest:.3g} rad/s above the trusted {bound:.3g}"))
            continue
        if not gate:
            tries.append(dict(entry, accepted=True, why="", evaluation_gate=False))
            return res, tries
        agree, w_agree = evaluation_agreement(P, res.closed_loop, res.closed_loop_poles)
        entry["evaluation_agreement"] = agree
        if not agree <= AGREEMENT_RTOL:
            # the gate judges the realization: the same controller in loop-balanced coordinates
            # is tried before the level is given up
            res_b = verified(loop_balanced_controller(P, K, nmeas, ncon), reason + "; controller states loop-balanced")
            if res_b.ok and res_b.closed_loop_fastest_pole <= bound:
                agree_b, _ = evaluation_agreement(P, res_b.closed_loop, res_b.closed_loop_poles)
                entry["evaluation_agreement_loop_balanced"] = agree_b
                if agree_b <= AGREEMENT_RTOL:
                    tries.append(dict(entry, accepted=True, why="", loop_balanced=True))
                    return res_b, tries
            tries.append(dict(entry, accepted=False,
                              why=(f"the closed loop's Hessenberg evaluation differs from the refined one by "
                                   f"{agree:.2g} (relative) at {w_agree:.3g} rad/s, above {AGREEMENT_RTOL:g}: "
                                   "the analysis of this realization cannot be trusted")))
            continue
        tries.append(dict(entry, accepted=True, why=""))
        return res, tries
    return None, tries


def rejected_status(tries) -> str:
    """The attempt status of a central route that returned nothing: ``verification_failed`` if
    a controller was built and refused, ``solver_error`` if none was."""
    return VERIFICATION_FAILED if any("verified" in t for t in tries) else SOLVER_ERROR


def central_attempt(P, nmeas, ncon, pl_s: PartitionedPlant, chain: SynthesisChain, bracket, realization, **kw):
    """:func:`central_result` and its record: ``(HinfResult or None, Attempt)`` (formulation
    ``"central"``; ``kw`` as for that function)."""
    res, tries = central_result(P, nmeas, ncon, pl_s, chain, bracket, **kw)
    return res, Attempt(realization=realization, formulation="central", gamma_normalization=1.0,
                        status=OPTIMAL if res is not None else rejected_status(tries), verified=res is not None,
                        error=None if res is not None else "no level accepted: " + "; ".join(
                            f"{t['backoff']:g}: {t['why']}" for t in tries),
                        riccati_start=float(bracket.upper), central_levels=tries,
                        gamma=None if res is None else res.gamma)
