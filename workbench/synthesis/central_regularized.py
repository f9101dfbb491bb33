r"""The central route of singular plants: the DGKF central controller of the ε-regularized plant.

A plant whose ``D12`` lacks full column rank or ``D21`` full row rank (a noise-free
measurement, a control that z does not weigh: most of COMPleib) fails the Riccati assumptions,
so the central route of :mod:`workbench.synthesis.central` has no bisection to start from.
Adding only the missing rank,

.. math::

    z \leftarrow \begin{bmatrix} z \\ \varepsilon u \end{bmatrix}\ (\text{if } D_{12}
    \text{ is rank deficient}), \qquad
    y \leftarrow y + \varepsilon v,\ w \leftarrow \begin{bmatrix} w \\ v \end{bmatrix}\
    (\text{if } D_{21} \text{ is}),

(:func:`regularized_plant`; the full regularization of
:func:`workbench.synthesis.dgkf.regularize`, which also adds ``ε x`` to z and ``ε w_x`` to the
state, where the plant then still has an imaginary-axis zero) gives a regular plant whose
closed loop *contains* the original one for every controller: its optimum ``γ(ε)`` bounds the
original closed-loop norm from above, is non-increasing as ε falls, and tends to the singular
infimum as ε → 0, with controllers that grow faster (their fastest pole ~ 1/ε).

:func:`regularized_central_result` bisects ``γ(ε)``
(:func:`workbench.synthesis.bracket.riccati_start_level`) for ε = 1e-1, 1e-2, ...
(:data:`REGULARIZED_EPS`, in the preconditioned coordinates, where u and y have unit scale)
until one decade changes the bisection's feasible end by less than :data:`CONVERGED_RTOL` (both
bisections narrower than that), and returns the central controller of the *larger* ε of that
pair (the slower controller, at most ``CONVERGED_RTOL`` above the smaller ε's level), else of
the smaller one, through :func:`workbench.synthesis.central.central_result`: verified on the
original plant and accepted under the same gates as every central controller (recomputed
norm, stability, trusted fastest pole, the Hessenberg evaluation's agreement). Where ``γ(ε)``
has not settled by the last ε, nothing is returned and the LMIs answer.

What the bisections are not: certificates for the original plant. Their infeasible ends bound
the *regularized* optimum from below, which lies above the singular infimum; they are kept out
of the certified bracket (``gamma_lower`` stays Parrott's bound). The settling of ``γ(ε)`` over
a decade is the route's estimate of the infimum, as stage 1's minimum is the LMI route's;
COMPleib AC11 (``D21 = 0``): ``γ(ε)`` = 2.81268, 2.80840, 2.80816 at ε = 1e-1, 1e-2, 1e-3, the
controller at ε = 1e-2 verifies at 2.8112 with its fastest closed-loop pole at 1.4e3 rad/s (the
LMI route: 2.8089 in ~0.3 s CPU; the ε = 1e-5 controller of the ε scan of
:mod:`workbench.synthesis.regularized`: 2.8107, but its pole at 1.4e6 rad/s is beyond the
trusted 2e5).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from workbench.errors import OPTIMAL
from workbench.synthesis import dgkf
from workbench.synthesis.bracket import riccati_start_level
from workbench.synthesis.central import central_result, rejected_status
from workbench.synthesis.chain import Attempt, SynthesisChain
from workbench.synthesis.partition import PartitionedPlant

__all__ = ["REGULARIZED_EPS", "CONVERGED_RTOL", "RANK_RTOL", "rank_deficient", "singular", "regularized_plant",
           "regularized_central_result", "regularized_central_attempt"]

#: ε tried in turn, a decade apart (the preconditioned plant's u and y have unit scale, so ε is
#: a noise / control weight relative to them). Four decades: each costs one bisection (~10 ms
#: CPU on a 5-state plant); below 1e-4 the controller's fastest pole is ~1e4 times that at 1
#: and mostly beyond the trusted bound.
REGULARIZED_EPS = (1e-1, 1e-2, 1e-3, 1e-4)
#: ``γ(ε)`` counts as settled when one decade of ε lowers the bisection's feasible end by less
#: than this (relative): the central route's own back-off (1.001) is the same size, and the
#: bisection resolves 1e-4.
CONVERGED_RTOL = 1e-3
#: A singular value below this times the largest counts as a missing rank (as
#: :func:`workbench.synthesis.dgkf.riccati_assumptions`).
RANK_RTOL = 1e-8


def rank_deficient(M, rows: bool) -> bool:
    """Whether ``M`` lacks full row (``rows``) or column rank (relative to :data:`RANK_RTOL`)."""
    need = M.shape[0] if rows else M.shape[1]
    if need == 0:
        return False
    s = np.linalg.svd(M, compute_uv=False) if M.size else np.zeros(0)
    return s.size < need or s[-1] <= RANK_RTOL * max(s[0], 1e-300)


def singular(pl: PartitionedPlant) -> bool:
    """Whether ``D12`` lacks full column rank or ``D21`` full row rank (what this route regularizes)."""
    return rank_deficient(pl.D12, rows=False) or rank_deficient(pl.D21, rows=True)


def regularized_plant(pl: PartitionedPlant, eps: float, full: bool = False) -> PartitionedPlant:
    """``pl`` with only its missing rank regularized by ``eps`` (module docstring), or with
    :func:`workbench.synthesis.dgkf.regularize` (``full=True``). ``pl.D22`` must be 0; the
    control and measurement channels are unchanged, so a controller of the result is one of ``pl``."""
    if full:
        A, B1, B2, C1, C2, D11, D12, D21 = dgkf.regularize(pl.A, pl.B1, pl.B2, pl.C1, pl.C2, pl.D11, pl.D12,
                                                           pl.D21, eps)
        return dataclasses.replace(pl, B1=B1, C1=C1, D11=D11, D12=D12, D21=D21)
    n, nu, ny = pl.A.shape[0], pl.B2.shape[1], pl.C2.shape[0]
    B1, C1, D11, D12, D21 = pl.B1, pl.C1, pl.D11, pl.D12, pl.D21
    if rank_deficient(D12, rows=False):
        C1 = np.vstack([C1, np.zeros((nu, n))])
        D11 = np.vstack([D11, np.zeros((nu, D11.shape[1]))])
        D12 = np.vstack([D12, eps * np.eye(nu)])
    if rank_deficient(D21, rows=True):
        B1 = np.hstack([B1, np.zeros((n, ny))])
        D11 = np.hstack([D11, np.zeros((D11.shape[0], ny))])
        D21 = np.hstack([D21, eps * np.eye(ny)])
    return dataclasses.replace(pl, B1=B1, C1=C1, D11=D11, D12=D12, D21=D21)


def _bisection(pl_s, eps):
    """``(regularized plant, its bisection or None, which regularization)`` at ``eps``: the
    missing rank alone, the full regularization where that still fails the assumptions."""
    pr = regularized_plant(pl_s, eps)
    br = riccati_start_level(pr)
    if br is not None:
        return pr, br, "rank"
    pr = regularized_plant(pl_s, eps, full=True)
    return pr, riccati_start_level(pr), "full"


def regularized_central_result(P, nmeas, ncon, pl_s: PartitionedPlant, chain: SynthesisChain, *, pole_bound,
                               first_backoff, t0, times=None, gate=True):
    r"""The central controller of the ε-regularized plant, ``(HinfResult or None, scan)``.

    Parameters
    ----------
    P, nmeas, ncon
        As for :func:`workbench.synthesis.central.central_result` (verification runs on P).
    pl_s : PartitionedPlant
        The preconditioned plant (``D22 = 0``) that fails the Riccati assumptions by a missing
        rank of D12 or D21.
    chain : workbench.synthesis.chain.SynthesisChain
        The steps that made ``pl_s`` from P (the regularization adds only exogenous channels,
        so the same steps give the controller for P).
    pole_bound, first_backoff, t0, times, gate
        As for :func:`workbench.synthesis.central.central_result`.

    Returns
    -------
    (HinfResult or None, list of dict)
        The accepted result (``method="riccati_central"``, ``solver_stats.formulation``
        ``"central_regularized"``, ``gamma_solver_min`` the feasible end of its own ε's
        bisection, ``gamma_lmi`` the level, as on the central route; the smaller ε's is in
        the reason) and, for each ε, the bisection and the central levels tried.

    Notes
    -----
    For every controller K, ``F_l(P_ε, K)`` has ``F_l(P, K)`` as its (z, w) block, so
    ``||F_l(P, K)||_∞ ≤ ||F_l(P_ε, K)||_∞ < γ_b``; that inequality is not relied on either:
    ``central_result`` recomputes the original loop's norm and poles.
    """
    scan, prev = [], None
    for eps in REGULARIZED_EPS:
        pr, br, kind = _bisection(pl_s, eps)
        row = {"eps": eps, "regularization": kind, "gamma_upper": None if br is None else float(br.upper),
               "gamma_lower": None if br is None else float(br.lower)}
        scan.append(row)
        if br is None or br.upper - br.lower > CONVERGED_RTOL * br.upper:
            # no bisection, or one that stopped wide (unknown verdicts): its feasible end says
            # nothing about the settling (COMPleib FS: [74632, 79642] at two decades of ε, the
            # controller 2.3 % above the reference)
            prev = None
            continue
        cur = (eps, pr, br, row)
        if prev is not None and br.upper >= prev[2].upper * (1.0 - CONVERGED_RTOL):
            for e, p_e, b_e, r_e in (prev, cur):
                res, tries = central_result(P, nmeas, ncon, p_e, chain, b_e, pole_bound=pole_bound,
                                            first_backoff=first_backoff, t0=t0, times=times, gate=gate)
                r_e["central_levels"] = tries
                if res is not None:
                    stats = dataclasses.replace(res.solver_stats, formulation="central_regularized",
                                                regularization_eps=float(e), regularized_scan=tuple(scan))
                    how = ("the missing rank of D12 / D21" if r_e["regularization"] == "rank"
                           else "dgkf.regularize: the missing rank alone left an imaginary-axis zero")
                    # the bisection central_result names is the regularized plant's
                    head = res.reason.replace("the Riccati bisection's", f"the eps = {e:g} regularized plant's "
                                              "Riccati bisection's", 1)
                    reason = (f"{head}; regularized by eps = {e:g} ({how}); gamma(eps) settled: "
                              f"{prev[2].upper:.6g} at eps = {prev[0]:g}, {br.upper:.6g} at eps = {eps:g} "
                              "(those bisections bound the regularized optimum, which is above the original one)")
                    return dataclasses.replace(res, solver_stats=stats, reason=reason), scan
            return None, scan
        prev = cur
    return None, scan


def regularized_central_attempt(P, nmeas, ncon, pl_s: PartitionedPlant, chain: SynthesisChain, realization, **kw):
    """:func:`regularized_central_result` and its record: ``(HinfResult or None, Attempt)``
    (formulation ``"central_regularized"``; ``kw`` as for that function)."""
    res, scan = regularized_central_result(P, nmeas, ncon, pl_s, chain, **kw)
    tries = [t for row in scan for t in row.get("central_levels", ())]
    error = None if res is not None else ("gamma(eps) did not settle" if not tries else "no level accepted: "
                                          + "; ".join(f"{t['backoff']:g}: {t['why']}" for t in tries))
    return res, Attempt(realization=realization, formulation="central_regularized", gamma_normalization=1.0,
                        status=OPTIMAL if res is not None else rejected_status(tries), error=error,
                        verified=res is not None, regularized_scan=scan, gamma=None if res is None else res.gamma)
